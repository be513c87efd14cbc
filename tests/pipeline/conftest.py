"""Helpers of the pipeline tests."""

from __future__ import annotations

from pathlib import Path

import pytest

TRAINING = Path(__file__).resolve().parents[2] / "training"


def quick_pipeline_file(folder: Path, vehicle: str | None = "car.yaml") -> Path:
    """The quick pipeline file written to ``folder/pipe.yaml`` (its config files by absolute path, ``out: out``),
    naming ``vehicle`` (relative to ``folder``; ``None``: no ``vehicle:``)."""
    text = (TRAINING / "pipeline_quick.yaml").read_text()
    text = text.replace("file: mobo_quick.yaml", f"file: {TRAINING / 'mobo_quick.yaml'}")
    text = text.replace("file: rl_quick.yaml", f"file: {TRAINING / 'rl_quick.yaml'}")
    text = text.replace("out: ../runs/pipeline_quick", "out: out")
    if vehicle is not None:
        text += f"vehicle: {vehicle}\n"
    path = Path(folder) / "pipe.yaml"
    path.write_text(text)
    return path


@pytest.fixture
def pipeline_file():
    """:func:`quick_pipeline_file`."""
    return quick_pipeline_file
