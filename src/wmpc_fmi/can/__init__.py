"""Software-in-the-loop over CAN: the plant FMU, the exported NMPC and the ONNX policy as nodes on one bus.

- :mod:`~wmpc_fmi.can.dbc` / :mod:`~wmpc_fmi.can.codec`: the vehicle DBC and its E2E-protected frames;
- :mod:`~wmpc_fmi.can.bus`: python-can bus configuration (``virtual`` by default, ``socketcan`` ...);
- :mod:`~wmpc_fmi.can.nodes`: plant, controller, policy nodes and the planner emulator;
- :mod:`~wmpc_fmi.can.faults`: fault injection between senders and the bus;
- :mod:`~wmpc_fmi.can.loop`: the lock-step loop (real-time pacing optional);
- :mod:`~wmpc_fmi.can.scenario`: scenario files with pass criteria, JUnit reports;
- :mod:`~wmpc_fmi.can.replay`: decoding and plotting a ``.blf``/``.asc`` log;
- :mod:`~wmpc_fmi.can.pytest_plugin`: a pytest fixture for SIL tests.

See ``docs/sil.md``.
"""

from .bus import BusConfig, bus_load, frame_bits
from .codec import Codec, E2eReceiver, E2eStatus, Frame
from .dbc import DBC_PATH, VehicleDbc, load_dbc

__all__ = ["BusConfig", "Codec", "DBC_PATH", "E2eReceiver", "E2eStatus", "Frame", "VehicleDbc", "bus_load",
           "frame_bits", "load_dbc"]
