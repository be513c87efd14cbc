"""Velocity profile from the vehicle's g-g-v limits: lateral limit, forward and backward passes."""

from __future__ import annotations

import logging
import math

import numpy as np

from ..errors import TrackFormatError
from ..vehicle import VehicleParams

logger = logging.getLogger(__name__)

_DV_TABLE = 0.01  # [m/s] resolution of the g-g-v lookup tables used inside the passes


def _lateral_limit(kappa: np.ndarray, vehicle: VehicleParams, usage_lat: float, v_max: float) -> np.ndarray:
    """Largest speed with ``v^2 |kappa| <= usage_lat * ay_max(v)`` and ``v <= v_max`` (vectorised bisection)."""
    k = np.abs(kappa)
    lo = np.zeros_like(k)
    hi = np.full_like(k, v_max)
    ok_hi = hi ** 2 * k <= usage_lat * vehicle.ggv.ay_max_at(hi)
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        ok = mid ** 2 * k <= usage_lat * vehicle.ggv.ay_max_at(mid)
        lo = np.where(ok, mid, lo)
        hi = np.where(ok, hi, mid)
    return np.where(ok_hi, v_max, lo)


def velocity_profile(s: np.ndarray, kappa: np.ndarray, vehicle: VehicleParams, *, closed: bool,
                     usage_lat: float = 1.0, usage_lon: float = 1.0, v_max: float | None = None,
                     length: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Fastest speed profile along a path within the vehicle's g-g-v limits.

    The profile is the minimum of three limits: the lateral limit ``v^2 |kappa| <= usage_lat *
    ay_max(v)`` (and ``v <= v_max``), a forward pass that accelerates with ``usage_lon * ax_max(v)``
    and a backward pass that brakes with ``usage_lon * |ax_min(v)|``. In both passes the longitudinal
    budget shrinks on the friction circle, ``sqrt(1 - (v^2 |kappa| / (usage_lat * ay_max(v)))^2)``,
    evaluated at the point the step starts from. A closed lap starts both passes at the slowest point
    of the lateral limit, where the speed is known, and runs once round, so the start and end speeds
    agree; no iteration is needed.

    Use the reference speed a file carries instead when laps must compare with the file authors'
    results (see :func:`wmpc_fmi.track.load_track`).

    Args:
        s: ``(n,)`` arc length [m], strictly increasing, ``s[0] = 0``.
        kappa: ``(n,)`` curvature [1/m].
        vehicle: vehicle parameters (``limits.v_max`` and the g-g-v table).
        closed: the path is a lap; point ``n-1`` connects back to point 0.
        usage_lat: fraction of the lateral limit to use, in (0, 1].
        usage_lon: fraction of the longitudinal limits to use, in (0, 1].
        v_max: speed cap [m/s]; default ``vehicle.limits.v_max`` (a larger value is clipped to it).
        length: lap length [m] of a closed lap, so the closing piece is ``length - s[-1]``; default:
            the closing piece is the mean spacing of ``s``.

    Returns:
        ``(v, a)``: ``(n,)`` speed [m/s] and ``(n,)`` longitudinal acceleration [m/s^2]
        (``a_i = (v_{i+1}^2 - v_i^2) / (2 ds_i)``, the constant acceleration of the step after point i).

    Raises:
        TrackFormatError: shapes differ, fewer than 2 points, non-finite values, ``s`` not strictly
            increasing, or a usage factor outside (0, 1].
    """
    s = np.asarray(s, float)
    kappa = np.asarray(kappa, float)
    if s.ndim != 1 or s.shape != kappa.shape or len(s) < 2:
        raise TrackFormatError(f"velocity_profile: s and kappa must be 1-D of equal length >= 2, got {s.shape}, {kappa.shape}")
    if not (np.all(np.isfinite(s)) and np.all(np.isfinite(kappa))):
        raise TrackFormatError("velocity_profile: s and kappa must be finite")
    ds = np.diff(s)
    if np.any(ds <= 0):
        i = int(np.argmax(ds <= 0))
        raise TrackFormatError(f"velocity_profile: s must be strictly increasing, s[{i}]={s[i]} s[{i + 1}]={s[i + 1]}")
    if closed:
        close = (s[-1] - s[0]) / (len(s) - 1) if length is None else float(length) - s[-1]
        if not close > 0:
            raise TrackFormatError(f"velocity_profile: length={length!r} must exceed s[-1]={s[-1]}")
        ds = np.append(ds, close)
    return _profile(ds, kappa, vehicle, closed=closed, usage_lat=usage_lat, usage_lon=usage_lon, v_max=v_max)


def _profile(ds: np.ndarray, kappa: np.ndarray, vehicle: VehicleParams, *, closed: bool, usage_lat: float = 1.0,
             usage_lon: float = 1.0, v_max: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    for name, val in (("usage_lat", usage_lat), ("usage_lon", usage_lon)):
        if not (0.0 < val <= 1.0):
            raise TrackFormatError(f"velocity_profile: {name} must be in (0, 1], got {val!r}")
    cap = vehicle.limits.v_max if v_max is None else min(float(v_max), vehicle.limits.v_max)
    if not cap > 0:
        raise TrackFormatError(f"velocity_profile: v_max must be > 0, got {v_max!r}")
    n = len(kappa)
    # 1. lateral limit
    v_lat = _lateral_limit(kappa, vehicle, usage_lat, cap)

    # 2. g-g-v lookup tables on a uniform speed grid, as python lists for the scalar loops
    grid = np.arange(0.0, cap + 2 * _DV_TABLE, _DV_TABLE)
    ax_pos = (usage_lon * vehicle.ggv.ax_max_at(grid)).tolist()
    ax_neg = (usage_lon * np.abs(vehicle.ggv.ax_min_at(grid))).tolist()
    ay_lim = (usage_lat * vehicle.ggv.ay_max_at(grid)).tolist()
    inv = 1.0 / _DV_TABLE
    last = len(grid) - 1
    kabs = np.abs(kappa).tolist()

    def step(v: float, k: float, d: float, table: list) -> float:
        j = min(int(v * inv), last)
        ay = v * v * k
        r = ay / ay_lim[j]
        budget = table[j] * math.sqrt(1.0 - r * r) if r < 1.0 else 0.0
        return math.sqrt(v * v + 2.0 * d * budget)

    # 3. forward pass (acceleration), then backward pass (braking) on its result
    start = int(np.argmin(v_lat)) if closed else 0
    order = [(start + i) % n for i in range(n)] if closed else list(range(n))
    lim = v_lat.tolist()
    dsl = ds.tolist()
    v = lim[:]
    prev = order[0]
    for i in order[1:]:
        v[i] = min(lim[i], step(v[prev], kabs[prev], dsl[prev], ax_pos))
        prev = i
    if closed:
        start = int(np.argmin(v))
        order = [(start - i) % n for i in range(n)]
    else:
        order = list(range(n - 1, -1, -1))
    nxt = order[0]
    for i in order[1:]:
        v[i] = min(v[i], step(v[nxt], kabs[nxt], dsl[i], ax_neg))
        nxt = i
    v = np.asarray(v)
    # 4. acceleration of the step after each point
    if closed:
        a = (np.roll(v, -1) ** 2 - v ** 2) / (2.0 * ds)
    else:
        a = np.empty(n)
        a[:-1] = np.diff(v ** 2) / (2.0 * ds)
        a[-1] = a[-2]
    logger.debug("velocity profile: n=%d v in [%.2f, %.2f] m/s", n, v.min(), v.max())
    return v, a


def brake_into_seam(v: np.ndarray, ds: np.ndarray, *, min_decel: float = 1.0) -> tuple[np.ndarray, int, float]:
    """A closed lap's file speed made continuous where the lap's end is faster than its start allows.

    The authors' Modena reference starts mid-braking (27.9 m/s, -2.58 m/s^2) and ends on the straight at 37.5
    m/s, so a car crossing the seam meets a 10 m/s drop in one point: a full lap or a mid-lap start then brakes
    at the limit there (g-g ratio up to 1.44 where the catalog's sets are certified at 1.02). This continues the
    lap's own braking backwards across the seam: ``v[i] = min(v[i], sqrt(v[i+1]^2 + 2 d ds_i))`` from the last
    point back until the file's speed is the lower, with ``d`` the deceleration at point 0 (at least
    ``min_decel``). The lap's start is left as it is, so laps from the start line that end before the changed
    points are unchanged.

    Args:
        v: ``(n,)`` speed [m/s] of the lap's points.
        ds: ``(n,)`` distance from each point to the next, the closing piece last [m].
        min_decel: the smallest deceleration used [m/s^2].

    Returns:
        ``(v, changed, decel)``: the speed, the number of points changed and the deceleration used.
    """
    v = np.array(v, dtype=float)
    n = len(v)
    a0 = (v[1] ** 2 - v[0] ** 2) / (2.0 * ds[0]) if n > 1 else 0.0
    decel = max(-a0, float(min_decel))
    changed = 0
    for i in range(n - 1, 0, -1):
        lim = math.sqrt(v[(i + 1) % n] ** 2 + 2.0 * decel * ds[i])
        if v[i] <= lim:
            break
        v[i] = lim
        changed += 1
    return v, changed, decel
