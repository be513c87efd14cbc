"""The reference trajectory of a lap: path, heading, curvature, speed and segments."""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import TrackFormatError
from ..vehicle import VehicleParams, load_vehicle_params
from . import geometry
from .segments import segment_lap
from .velocity import velocity_profile

logger = logging.getLogger(__name__)

#: Default resampling step [m] for paths that carry no speed.
DEFAULT_DS = 1.0
#: Smoothing [m] applied to measured centre lines before resampling (see :func:`geometry.resample`).
DEFAULT_SMOOTHING = 0.0


def default_vehicle() -> VehicleParams:
    """The vehicle in use (``$WMPC_VEHICLE``, else the packaged research car; cached by the loader)."""
    return load_vehicle_params()


def _frozen(a: np.ndarray | None, dtype=float) -> np.ndarray | None:
    if a is None:
        return None
    a = np.array(a, dtype=dtype)
    a.flags.writeable = False
    return a


@dataclass(frozen=True, eq=False)
class Reference:
    """Reference trajectory of a lap (or an open path). Arrays are read-only.

    Attributes:
        name: track name.
        s: ``(n,)`` arc length [m], ``s[0] = 0``, strictly increasing.
        x: ``(n,)`` east [m].
        y: ``(n,)`` north [m].
        psi: ``(n,)`` heading [rad] from ``atan2(dy, dx)``, unwrapped (may leave (-pi, pi]).
        kappa: ``(n,)`` curvature [1/m], left turn positive.
        v: ``(n,)`` reference speed [m/s].
        a: ``(n,)`` reference longitudinal acceleration [m/s^2].
        yaw_rate: ``(n,)`` reference yaw rate ``kappa * v`` [rad/s].
        closed: the path is a lap; the last point connects back to the first (not repeated).
        length: path length [m]; for a closed lap including the closing piece.
        group: ``(n,)`` int8 segment group per point, 0 straight, 1 curve.
        segments: segments in order along ``s`` (see :mod:`wmpc_fmi.track.segments`).
        left: ``(m, 2)`` left boundary [m] where known, else ``None``.
        right: ``(m, 2)`` right boundary [m] where known, else ``None``.
        source: file path or ``"builtin:NAME"``.
    """

    name: str
    s: np.ndarray
    x: np.ndarray
    y: np.ndarray
    psi: np.ndarray
    kappa: np.ndarray
    v: np.ndarray
    a: np.ndarray
    yaw_rate: np.ndarray
    closed: bool
    length: float
    group: np.ndarray
    segments: tuple = field(default=())
    left: np.ndarray | None = None
    right: np.ndarray | None = None
    source: str = ""

    def __post_init__(self):
        n = len(self.s)
        for name in ("x", "y", "psi", "kappa", "v", "a", "yaw_rate", "group"):
            if len(getattr(self, name)) != n:
                raise TrackFormatError(f"{self.source or self.name}: field {name} has {len(getattr(self, name))} values, s has {n}")

    @property
    def n_points(self) -> int:
        """Number of points."""
        return len(self.s)

    @property
    def ds(self) -> np.ndarray:
        """``(n,)`` step after each point [m] on a closed lap (the last one closes), ``(n-1,)`` otherwise."""
        d = np.diff(self.s)
        return np.append(d, self.length - self.s[-1]) if self.closed else d

    def index_before(self, index: int, seconds: float) -> int:
        """The point ``seconds`` of reference time before point ``index`` (at ``v``, at least 1 m/s), wrapping on
        a closed lap (at most once round) and stopping at point 0 on an open one."""
        ds, n = self.ds, self.n_points
        i, t = int(index) % n, 0.0
        while t < seconds and (self.closed or i > 0):
            j = (i - 1) % n
            t += float(ds[j % len(ds)]) / max(0.5 * (self.v[i] + self.v[j]), 1.0)
            i = j
            if i == int(index) % n:
                break
        return i

    @property
    def lap_time(self) -> float:
        """Time to drive the path at ``v`` [s], constant acceleration between points.

        Each step takes ``2 ds_i / (v_i + v_{i+1})``; a closed lap includes the closing step.
        """
        v_next = np.roll(self.v, -1) if self.closed else self.v[1:]
        v_here = self.v if self.closed else self.v[:-1]
        with np.errstate(divide="ignore"):
            return float(np.sum(2.0 * self.ds / (v_here + v_next)))

    def to_dict(self) -> dict:
        """Summary for ``wmpc track info --json`` and run summaries."""
        counts = {"curve": 0, "straight": 0}
        for seg in self.segments:
            counts[seg.group] += 1
        return {
            "name": self.name,
            "length_m": round(float(self.length), 3),
            "n_points": self.n_points,
            "lap_time_s": round(self.lap_time, 3),
            "v_min_mps": round(float(np.min(self.v)), 3),
            "v_max_mps": round(float(np.max(self.v)), 3),
            "closed": bool(self.closed),
            "segments": counts,
            "source": self.source,
        }


def max_curvature(vehicle: VehicleParams) -> float:
    """Tightest curvature the car can steer [1/m]: ``tan(delta_max) / wheelbase``."""
    return math.tan(vehicle.limits.delta_max) / vehicle.chassis.wheelbase


def build_reference(name: str, s, x, y, psi, kappa, *, closed: bool, length: float, vehicle: VehicleParams | None,
                    v=None, a=None, usage_lat: float = 1.0, usage_lon: float = 1.0, left=None, right=None,
                    source: str = "", segment_kw: dict | None = None) -> Reference:
    """Assemble a :class:`Reference` from a finished geometry, computing speed and segments as needed.

    Args:
        name: track name.
        s, x, y, psi, kappa: ``(n,)`` arc length [m], position [m], unwrapped heading [rad], curvature [1/m].
        closed: closed lap.
        length: path length [m] (with the closing piece on a closed lap).
        vehicle: vehicle for the velocity profile and the curvature check (default: the research car).
        v: ``(n,)`` reference speed [m/s] to use as given, or ``None`` to compute the profile.
        a: ``(n,)`` reference acceleration [m/s^2] to use as given with ``v``; computed from ``v`` if ``None``.
        usage_lat, usage_lon: usage factors for the computed profile.
        left, right: ``(m, 2)`` boundaries [m] or ``None``.
        source: where it came from.
        segment_kw: keyword arguments for :func:`segment_lap`.

    Raises:
        TrackFormatError: a curvature beyond what the car can steer.
    """
    vehicle = vehicle or default_vehicle()
    s = np.asarray(s, float)
    kappa = np.asarray(kappa, float)
    k_lim = max_curvature(vehicle)
    bad = np.flatnonzero(np.abs(kappa) > k_lim)
    if len(bad):
        i = int(bad[np.argmax(np.abs(kappa[bad]))])
        raise TrackFormatError(
            f"{source or name}: field kappa: |kappa|={abs(kappa[i]):.4f} 1/m at point {i} (s={s[i]:.1f} m, "
            f"radius {1 / abs(kappa[i]):.2f} m) exceeds what the car can steer, tan(delta_max)/wheelbase="
            f"{k_lim:.4f} 1/m ({len(bad)} point(s) affected)")
    if v is None:
        v, a = velocity_profile(s, kappa, vehicle, closed=closed, usage_lat=usage_lat, usage_lon=usage_lon,
                                length=length if closed else None)
    else:
        v = np.asarray(v, float)
        if a is None:
            ds = np.diff(np.append(s, length)) if closed else np.diff(s)
            vn = np.roll(v, -1) if closed else v[1:]
            a = (vn ** 2 - (v if closed else v[:-1]) ** 2) / (2 * ds)
            if not closed:
                a = np.append(a, a[-1])
    group, segments = segment_lap(s, kappa, closed=closed, length=length if closed else None, **(segment_kw or {}))
    return Reference(
        name=name, s=_frozen(s), x=_frozen(x), y=_frozen(y), psi=_frozen(psi), kappa=_frozen(kappa), v=_frozen(v),
        a=_frozen(a), yaw_rate=_frozen(kappa * v), closed=bool(closed), length=float(length),
        group=_frozen(group, np.int8), segments=segments, left=_frozen(left), right=_frozen(right), source=source)


def reference_from_path(x, y, *, name: str, vehicle: VehicleParams | None = None, closed: bool = True,
                        ds: float = DEFAULT_DS, usage_lat: float = 1.0, usage_lon: float = 1.0, source: str = "",
                        smoothing: float = DEFAULT_SMOOTHING, left=None, right=None) -> Reference:
    """Reference trajectory from a bare path: resample, heading, curvature, speed, segments.

    The path is resampled every ``ds`` metres of arc length on a cubic spline through the points
    (periodic when closed), which gives continuous heading and curvature; the speed is the fastest
    profile of :func:`velocity_profile`. Use :func:`wmpc_fmi.track.load_track` for files, which keeps
    a speed the file carries.

    Args:
        x: ``(n,)`` east [m]; a closed path must not repeat its first point at the end.
        y: ``(n,)`` north [m].
        name: track name.
        vehicle: vehicle parameters (default: the research car).
        closed: the path is a lap.
        ds: resampling step [m] (closed laps use ``length / round(length / ds)``).
        usage_lat, usage_lon: fractions of the lateral and longitudinal limits to use, in (0, 1].
        source: recorded in the result.
        smoothing: width [m] of a Gaussian pre-filter on the points (0: none).
        left, right: ``(m, 2)`` boundaries [m] to attach, or ``None``.

    Returns:
        The reference, ``~length/ds`` points.

    Raises:
        TrackFormatError: fewer than 10 points, non-finite values, duplicate consecutive points, or a
            curvature the car cannot steer.
    """
    x = np.asarray(x, float)
    y = np.asarray(y, float)
    problems = check_points(x, y, closed=closed)
    if problems:
        raise TrackFormatError(f"{source or name}: " + "; ".join(problems))
    if not ds > 0:
        raise TrackFormatError(f"{source or name}: ds must be > 0, got {ds!r}")
    s, xr, yr, psi, kappa, length = geometry.resample(x, y, closed=closed, ds=ds, smoothing=smoothing)
    return build_reference(name, s, xr, yr, psi, kappa, closed=closed, length=length, vehicle=vehicle,
                           usage_lat=usage_lat, usage_lon=usage_lon, left=left, right=right, source=source)


MIN_POINTS = 10
DUPLICATE_TOL = 1e-3  # [m]


def check_points(x: np.ndarray, y: np.ndarray, *, closed: bool, fields: tuple[str, str] = ("x", "y")) -> list[str]:
    """Problems of a point sequence: shape, count, non-finite values, duplicate consecutive points.

    Returns:
        One message per problem (empty when fine); messages name the field, index and value.
    """
    problems = []
    if x.ndim != 1 or x.shape != y.shape:
        return [f"fields {fields[0]}/{fields[1]} must be 1-D of equal length, got {x.shape} and {y.shape}"]
    for f, arr in zip(fields, (x, y)):
        bad = np.flatnonzero(~np.isfinite(arr))
        if len(bad):
            problems.append(f"field {f}: non-finite value {arr[bad[0]]} at index {bad[0]} ({len(bad)} in all)")
    if len(x) < MIN_POINTS:
        problems.append(f"fields {fields[0]}/{fields[1]}: {len(x)} points, need at least {MIN_POINTS}")
    if problems:
        return problems
    d = geometry.chord_lengths(x, y, closed=closed)
    dup = np.flatnonzero(d < DUPLICATE_TOL)
    if len(dup):
        i = int(dup[0])
        j = (i + 1) % len(x)
        problems.append(f"fields {fields[0]}/{fields[1]}: duplicate consecutive points at index {i} and {j} "
                        f"({x[i]}, {y[i]}) ({len(dup)} in all)")
    return problems
