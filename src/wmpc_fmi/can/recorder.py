"""The bus logger: a listener node that writes every frame it sees with python-can's writers.

``.blf`` goes through ``can.BLFWriter`` and ``.asc`` through ``can.ASCWriter`` (any suffix that
``can.Logger`` knows works). In lock-step runs each frame is stamped with the simulated time of its
cycle plus its position in the cycle (1 µs apart), so a log replays the simulated timeline; in
real-time runs the bus timestamps are kept.
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import can

from ..errors import CanError
from .bus import drain

#: spacing of the frames of one cycle in lock-step logs [s]
FRAME_SPACING_S = 1e-6


class Recorder:
    """Listens on its own bus and writes the frames to log files.

    Args:
        bus: the recorder's bus (opened on the run's channel).
        paths: log files to write (``.blf``, ``.asc``, ...); may be empty (count only).
        codec: names frame IDs for :attr:`frames`.
        base_time: epoch [s] added to the simulated time of lock-step logs.
        keep: also keep every frame in :attr:`messages` (tests compare logs against it).

    Raises:
        CanError: a log file cannot be opened.
    """

    def __init__(self, bus, paths=(), *, codec=None, base_time: float = 0.0, keep: bool = False):
        self.bus = bus
        self.paths = [Path(p) for p in paths]
        self.codec = codec
        self.base_time = float(base_time)
        self.keep = keep
        self.messages: list[can.Message] = []
        self.frames = Counter()
        self.n = 0
        self.writers = []
        for p in self.paths:
            p.parent.mkdir(parents=True, exist_ok=True)
            try:
                self.writers.append(can.Logger(str(p)))
            except (ValueError, OSError) as exc:
                raise CanError(f"{p}: cannot open a CAN log for writing: {exc}") from exc

    def collect(self, t: float | None) -> int:
        """Write the frames that arrived since the last call; ``t`` = simulated time of the cycle (lock-step)
        or ``None`` (keep the bus timestamps). Returns the number of frames."""
        msgs = drain(self.bus)
        for j, m in enumerate(msgs):
            if t is not None:
                m.timestamp = self.base_time + t + j * FRAME_SPACING_S
            m.channel = 0
            for w in self.writers:
                w.on_message_received(m)
            if self.codec is not None:
                self.frames[self.codec.name_of(m.arbitration_id) or f"0x{m.arbitration_id:x}"] += 1
            if self.keep:
                self.messages.append(m)
        self.n += len(msgs)
        return len(msgs)

    def close(self) -> None:
        for w in self.writers:
            w.stop()
        self.writers = []
        self.bus.shutdown()
