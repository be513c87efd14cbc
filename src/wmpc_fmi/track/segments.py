"""Split a lap into a curve group and a straight group by curvature (the segment groups of MOBO).

The paper optimises one weight set per segment group; each segment is simulated on its own. A segment
is a run of consecutive points of one group. On a closed lap a run that crosses the start/finish line
is stored as it lies, as two segments (one ending at the last point, one starting at point 0) of the
same group; the minimum-length rule treats the two as one run.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import TrackFormatError

STRAIGHT = 0
CURVE = 1
GROUP_NAMES = {STRAIGHT: "straight", CURVE: "curve"}

#: Default thresholds, tuned so Monteblanco and Modena give several segments of each group.
KAPPA_ON = 1.0 / 150.0   # [1/m] enter a curve above this smoothed |kappa| (radius 150 m)
KAPPA_OFF = 1.0 / 300.0  # [1/m] leave a curve below this (radius 300 m)
MIN_LENGTH = 40.0        # [m] shorter runs are merged into their neighbours
SMOOTH_WINDOW = 20.0     # [m] width of the moving average on |kappa|


@dataclass(frozen=True)
class Segment:
    """One run of points of one group.

    Attributes:
        group: ``"curve"`` or ``"straight"``.
        i_start: first point index.
        i_end: one past the last point index (``i_start < i_end <= n``; no wrap).
        s_start: arc length of the first point [m].
        s_end: arc length where the segment ends [m]: ``s[i_end]``, or the lap length for a segment
            that ends at the last point of a closed lap (``s[-1]`` for an open path).
    """

    group: str
    i_start: int
    i_end: int
    s_start: float
    s_end: float

    def __post_init__(self):
        if self.group not in ("curve", "straight"):
            raise ValueError(f"Segment.group must be 'curve' or 'straight', got {self.group!r}")
        if not 0 <= self.i_start < self.i_end:
            raise ValueError(f"Segment needs 0 <= i_start < i_end, got {self.i_start}, {self.i_end}")

    @property
    def length(self) -> float:
        """Segment length [m]."""
        return self.s_end - self.s_start


def _moving_average(values: np.ndarray, ds: np.ndarray, width: float, closed: bool) -> np.ndarray:
    h = float(np.median(ds))
    half = int(round(0.5 * width / h))
    if half < 1:
        return values
    k = np.ones(2 * half + 1) / (2 * half + 1)
    if closed:
        padded = np.concatenate((values[-half:], values, values[:half]))
    else:
        padded = np.concatenate((np.full(half, values[0]), values, np.full(half, values[-1])))
    return np.convolve(padded, k, mode="valid")


def _hysteresis(k: np.ndarray, on: float, off: float, closed: bool) -> np.ndarray:
    state = bool(k[0] > on)
    out = np.empty(len(k), dtype=np.int8)
    laps = 2 if closed else 1  # a second lap makes the state at point 0 consistent with the lap's end
    for _ in range(laps):
        for i, val in enumerate(k.tolist()):
            if state and val < off:
                state = False
            elif not state and val > on:
                state = True
            out[i] = state
    return out


def _runs(group: np.ndarray) -> list[list[int]]:
    """Runs ``[value, i_start, i_end]`` of equal values."""
    change = np.flatnonzero(np.diff(group)) + 1
    starts = np.concatenate(([0], change))
    ends = np.concatenate((change, [len(group)]))
    return [[int(group[a]), int(a), int(b)] for a, b in zip(starts, ends)]


def segment_lap(s: np.ndarray, kappa: np.ndarray, *, closed: bool, kappa_on: float = KAPPA_ON,
                kappa_off: float = KAPPA_OFF, min_length: float = MIN_LENGTH, smooth_window: float = SMOOTH_WINDOW,
                length: float | None = None) -> tuple[np.ndarray, tuple[Segment, ...]]:
    """Curve/straight split of a path with hysteresis and a minimum segment length.

    Steps: (1) ``|kappa|`` is smoothed by a moving average of ``smooth_window`` metres (periodic on a
    closed lap); (2) a point enters the curve group when the smoothed value rises above ``kappa_on`` and
    leaves it when it falls below ``kappa_off``; (3) the shortest run shorter than ``min_length`` is
    given to its neighbours, repeatedly, until every run is long enough (or one run is left).

    Args:
        s: ``(n,)`` arc length [m], strictly increasing.
        kappa: ``(n,)`` curvature [1/m].
        closed: the path is a lap (runs wrap round the start/finish line).
        kappa_on: curve entry threshold [1/m].
        kappa_off: curve exit threshold [1/m], ``<= kappa_on``.
        min_length: minimum run length [m].
        smooth_window: moving-average width [m].
        length: lap length [m] of a closed lap (default ``s[-1]`` plus the mean spacing).

    Returns:
        ``(group, segments)``: ``(n,)`` int8 group per point (0 straight, 1 curve) and the segments in
        order along ``s``.

    Raises:
        TrackFormatError: bad shapes or thresholds.
    """
    s = np.asarray(s, float)
    kappa = np.asarray(kappa, float)
    n = len(s)
    if s.ndim != 1 or kappa.shape != s.shape or n < 2:
        raise TrackFormatError(f"segment_lap: s and kappa must be 1-D of equal length >= 2, got {s.shape}, {kappa.shape}")
    if not (0 < kappa_off <= kappa_on):
        raise TrackFormatError(f"segment_lap: need 0 < kappa_off <= kappa_on, got kappa_off={kappa_off}, kappa_on={kappa_on}")
    if length is None:
        length = s[-1] + (s[-1] - s[0]) / (n - 1) if closed else s[-1]
    s_ext = np.append(s, length)
    ds = np.diff(s_ext)
    # 1.-2. smoothed |kappa| and hysteresis
    group = _hysteresis(_moving_average(np.abs(kappa), ds, smooth_window, closed), kappa_on, kappa_off, closed)
    # 3. merge short runs; on a closed lap the first and last run are one run when they share a group
    runs = _runs(group)
    wrap = closed and len(runs) > 1 and runs[0][0] == runs[-1][0]

    def run_len(r: list[int]) -> float:
        return s_ext[r[2]] - s_ext[r[1]]

    while len(runs) > 1:
        lens = [run_len(r) for r in runs]
        if wrap:
            lens[0] = lens[-1] = lens[0] + lens[-1]
        j = int(np.argmin(lens))
        if lens[j] >= min_length:
            break
        runs[j][0] = 1 - runs[j][0]
        if wrap and j in (0, len(runs) - 1):
            runs[len(runs) - 1 - j][0] = runs[j][0]
        merged = [runs[0]]
        for r in runs[1:]:
            if r[0] == merged[-1][0]:
                merged[-1][2] = r[2]
            else:
                merged.append(r)
        runs = merged
        if closed and len(runs) > 1:
            wrap = runs[0][0] == runs[-1][0]
            if wrap and len(runs) == 2:
                runs = [[runs[0][0], 0, n]]
                wrap = False
        else:
            wrap = False
    out = np.empty(n, dtype=np.int8)
    segments = []
    for g, a, b in runs:
        out[a:b] = g
        segments.append(Segment(GROUP_NAMES[g], a, b, float(s_ext[a]), float(s_ext[b])))
    return out, tuple(segments)


def merge_wrap(segments: tuple[Segment, ...], n: int, length: float) -> tuple[Segment, ...]:
    """Join the two halves of a closed lap's run that crosses the start/finish line.

    :func:`segment_lap` stores such a run as it lies, as the last and the first segment (same group).
    This returns the logical runs instead: the joined run comes last, with ``i_end = n + j`` and
    ``s_end = length + s_j`` (indices and arc length past the lap; take them modulo ``n`` and ``length``).

    Args:
        segments: segments of a closed lap, in order along ``s``.
        n: number of points of the lap.
        length: lap length [m].

    Returns:
        The segments with the wrapped run joined (unchanged if no run crosses the line).
    """
    if len(segments) < 2 or segments[0].group != segments[-1].group or segments[-1].i_end != n:
        return tuple(segments)
    first, last = segments[0], segments[-1]
    joined = Segment(last.group, last.i_start, n + first.i_end, last.s_start, length + first.s_end)
    return (*segments[1:-1], joined)


#: The authors' segmentation (``BO_WMPC/track_segmentation.py`` of bzarr/TUM-CONTROL, facts only): thresholds
#: on ``|psi[i+1] - psi[i]| / v[i]`` of their 2 m reference grid, points of overlap and of minimum length.
PAPER_C_ON = 1e-3
PAPER_C_OFF = 2e-5
PAPER_OVERLAP = 10
PAPER_MIN_POINTS = 20
PAPER_SPACING = 2.0  # [m] spacing of the authors' references, to which their thresholds and counts refer


def _paper_indicator(s, psi, v) -> tuple[float, np.ndarray, np.ndarray]:
    """``(scale, c, curve)``: the spacing scale, the authors' measure ``c`` ``(n-1,)`` and its hysteresis state."""
    s, v = np.asarray(s, float), np.asarray(v, float)
    h = float(np.median(np.diff(s))) if len(s) > 1 else PAPER_SPACING
    scale = PAPER_SPACING / h  # per-point measure -> per-2 m measure
    c = np.abs(np.diff(np.unwrap(np.asarray(psi, float)))) * scale / np.maximum(v[:-1], 0.1)
    state = False
    ind = np.empty(len(c), bool)
    for i, val in enumerate(c.tolist()):
        state = (val > PAPER_C_OFF) if state else (val > PAPER_C_ON)
        ind[i] = state
    return scale, c, ind


def paper_groups(s: np.ndarray, psi: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``(n,)`` int8 group of every point by the authors' indicator (1 curve, 0 straight; see :func:`paper_segments`).

    The group of point ``i`` is the hysteresis state of the heading change from ``i`` to ``i + 1`` (the last
    point repeats the one before it), without the segments' overlap.
    """
    _, _, ind = _paper_indicator(s, psi, v)
    return np.append(ind, ind[-1:]).astype(np.int8)


def paper_segments(s: np.ndarray, psi: np.ndarray, v: np.ndarray, *, closed: bool, length: float) -> tuple[Segment, ...]:
    """The authors' MOBO segments: overlapping runs split at the changes of a hysteresis on heading change.

    The indicator is ``c_i = |psi[i+1] - psi[i]| / v[i]`` (heading change per point over speed, the authors'
    measure, not a curvature); a point enters the curve group when ``c`` rises above ``1e-3`` and leaves it
    when it falls below ``2e-5``, starting in the straight group at point 0. Each segment spans from one change
    to the next, extended by ``10`` points on both sides (so consecutive segments overlap by 20 points and
    each starts a little before its group begins); spans under 20 points are dropped; on a closed lap the last
    change joins the first across the start/finish line. Counts and thresholds refer to the authors' 2 m point
    spacing and are scaled to the median spacing of ``s``.

    Args:
        s: ``(n,)`` arc length [m].
        psi: ``(n,)`` heading [rad] (unwrapped or not).
        v: ``(n,)`` reference speed [m/s], positive.
        closed: the path is a lap.
        length: lap length [m] (closed) or path length.

    Returns:
        Segments in order of their start; indices and arc length may run past the lap's end (``i_end > n``,
        ``s_end > length``) for the joined segment and for a start moved before point 0 (then shifted by
        one lap), as in :func:`merge_wrap`. Empty when the path has fewer than two changes.
    """
    s = np.asarray(s, float)
    n = len(s)
    scale, c, ind = _paper_indicator(s, psi, v)
    changes = np.flatnonzero(ind[:-1] != ind[1:])
    overlap = int(round(PAPER_OVERLAP * scale))
    min_points = int(round(PAPER_MIN_POINTS * scale))
    s_ext = np.append(s, length)
    pairs = list(zip(changes[:-1], changes[1:]))
    if closed and len(changes) >= 2:
        pairs.append((changes[-1], changes[0] + n))
    out = []
    for a, b in pairs:
        i0, i1 = int(a) - overlap, int(b) + overlap
        if i1 - i0 < min_points:
            continue
        if closed and i0 < 0:
            i0, i1 = i0 + n, i1 + n
        elif not closed:
            i0, i1 = max(i0, 0), min(i1, n - 1)
        group = "curve" if c[(int(a) + 1) % len(c)] > PAPER_C_OFF else "straight"

        def arc(i):
            return float(s_ext[i % n] + (i // n) * length) if closed else float(s_ext[i])

        out.append(Segment(group, i0, i1, arc(i0), arc(i1)))
    return tuple(out)
