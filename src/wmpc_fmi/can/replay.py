"""Reading a SIL log back: every frame of a ``.blf``/``.asc`` file through ``can.LogReader``, checked with the
E2E profile-2 CRC and decoded with the DBC into per-signal time series."""

from __future__ import annotations

from collections import Counter, defaultdict
from pathlib import Path

import numpy as np

import can

from ..errors import CanError
from .codec import Codec


def read_frames(path: str | Path) -> list[can.Message]:
    """Every frame of a log file, in order.

    Raises:
        CanError: missing file, a format python-can cannot read, or no frames.
    """
    path = Path(path)
    if not path.is_file():
        raise CanError(f"{path}: no such CAN log")
    try:
        with can.LogReader(str(path)) as reader:
            msgs = [m for m in reader if not m.is_error_frame]
    except Exception as exc:  # noqa: BLE001 - python-can's parsers raise struct, zlib, BLFParseError and bare errors
        raise CanError(f"{path}: cannot read it as a CAN log ({type(exc).__name__}: {str(exc)[:200]})") from exc
    if not msgs:
        raise CanError(f"{path}: no CAN frames in this log")
    return msgs


def read_log(path: str | Path, codec: Codec | None = None) -> dict:
    """Decode a log.

    Returns:
        ``{"frames": {message: count}, "crc_errors": {message: count}, "unknown": count,
        "duration_s": float, "signals": {message: {"t": (n,), signal: (n,)}}}``; times relative to the
        first frame, frames failing the CRC left out of ``signals``.

    Raises:
        CanError: as :func:`read_frames`.
    """
    codec = codec or Codec()
    msgs = read_frames(path)
    frames, crc_bad = Counter(), Counter()
    unknown = 0
    cols: dict = defaultdict(lambda: defaultdict(list))
    t0 = msgs[0].timestamp if msgs else 0.0
    for m in msgs:
        name = codec.name_of(m.arbitration_id)
        if name is None:
            unknown += 1
            continue
        frames[name] += 1
        data = bytes(m.data)
        if len(data) != codec.length(name) or codec.crc(name, data) != data[0]:
            crc_bad[name] += 1
            continue
        fr = codec.decode(m)
        c = cols[name]
        c["t"].append(m.timestamp - t0)
        c["Counter"].append(fr.counter)
        for k, v in fr.signals.items():
            c[k].append(v)
    signals = {name: {k: np.asarray(v, float) for k, v in c.items()} for name, c in cols.items()}
    return {"frames": dict(sorted(frames.items())), "crc_errors": dict(sorted(crc_bad.items())), "unknown": unknown,
            "duration_s": (msgs[-1].timestamp - t0) if msgs else 0.0, "signals": signals}
