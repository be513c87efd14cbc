"""wmpc-fmi: a Safe-RL-driven weights-varying NMPC and its deployment path (FMU, C, ONNX, CAN)."""

__version__ = "0.1.0"
