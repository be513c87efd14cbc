"""Observation of the RL agent (paper, section V-C): ego speed, the last interval's deviations and
the reference speed and yaw-rate preview, sampled in time along the reference.

Layout and bounds are documented in :class:`~wmpc_fmi.rl.config.ObservationOptions`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import WmpcError
from ..mpc.catalog import Catalog
from .config import ObservationOptions, RewardOptions

#: reference speeds below this [m/s] are taken as it when the preview assigns each point its time
PREVIEW_MIN_SPEED = 0.1
#: how far along the path [m] from its hint :func:`project` searches for the nearest reference point
PROJECT_WINDOW_M = 60.0


class ObservationError(WmpcError, ValueError):
    """An observation has the wrong shape, dtype or non-finite values."""


class PolicyError(WmpcError, ValueError):
    """A policy does not fit its catalog or environment (action count, observation size)."""


def observation_bounds(options: ObservationOptions) -> tuple[np.ndarray, np.ndarray]:
    """``(low, high)`` of the normalised observation, each ``(3 + 2 n,)`` float32."""
    n = options.n_preview
    low = np.concatenate([np.zeros(3 + n), -np.ones(n)]).astype(np.float32)
    high = np.ones(3 + 2 * n, dtype=np.float32)
    return low, high


def check_observation(obs, size: int, *, where: str = "observation") -> np.ndarray:
    """Return ``obs`` as float32 ``(size,)`` or ``(batch, size)``.

    Raises:
        ObservationError: wrong shape or non-finite values.
    """
    a = np.asarray(obs, dtype=np.float32)
    if a.ndim not in (1, 2) or a.shape[-1] != size:
        raise ObservationError(f"{where}: expected shape ({size},) or (batch, {size}), got {a.shape}")
    finite = np.isfinite(a)
    if not np.all(finite):
        bad = np.argwhere(~finite)
        first = tuple(int(i) for i in bad[0])
        at = first[0] if a.ndim == 1 else first
        raise ObservationError(f"{where}: the observation is not finite: element {at} = {a[first]} "
                               f"({len(bad)} non-finite of {a.size}); a policy does not act on NaN or inf")
    return a


def check_action_count(n_actions: int, catalog: Catalog | None, *, where: str = "policy") -> None:
    """Raise :class:`PolicyError` when a policy's action count differs from the catalog's size."""
    if catalog is not None and int(n_actions) != len(catalog):
        raise PolicyError(f"{where}: the policy has {n_actions} actions but the catalog "
                          f"{catalog.source or ''} has {len(catalog)} sets; train or export it for this catalog")


def preview_offsets(options: ObservationOptions) -> np.ndarray:
    """The preview instants ``t_i = i T_la / (n - 1)`` [s] after the car's point, ``(n,)``."""
    return np.linspace(0.0, options.lookahead, options.n_preview)


class ReferencePreview:
    """Reference speed and yaw rate at future instants from a point of the reference.

    Each reference point gets the time at which a car on the speed profile reaches it
    (``t_i = sum ds / mean(v)``); preview instants ``t(s_0) + t_k`` are mapped back to arc length,
    wrapping around a closed lap and holding the last point of an open one.

    Args:
        ref: a :class:`wmpc_fmi.track.Reference`.
        options: preview count and horizon.
    """

    def __init__(self, ref, options: ObservationOptions):
        self.ref = ref
        s = np.asarray(ref.s, float)
        v = np.maximum(np.asarray(ref.v, float), PREVIEW_MIN_SPEED)
        r = np.asarray(ref.yaw_rate, float)
        if ref.closed:
            s = np.append(s, ref.length)
            v = np.append(v, v[0])
            r = np.append(r, r[0])
        ds = np.diff(s)
        t = np.concatenate([[0.0], np.cumsum(2.0 * ds / (v[:-1] + v[1:]))])
        self._s, self._v, self._r, self._t = s, v, r, t
        self.period = float(t[-1])
        self.offsets = preview_offsets(options)

    def arc_ahead(self, s0: float, dt) -> np.ndarray:
        """Arc length [m] a car on the speed profile reaches ``dt`` seconds (scalar or array) after ``s0``
        (in ``[0, length)`` on a closed lap; held at the end of an open path)."""
        s, t = self._s, self._t
        if self.ref.closed:
            s0 = float(s0) % float(self.ref.length)
        tk = np.interp(s0, s, t) + np.asarray(dt, float)
        if self.ref.closed:
            tk = np.mod(tk, self.period)
        sk = np.interp(tk, t, s)
        return np.mod(sk, float(self.ref.length)) if self.ref.closed else sk

    def sample(self, s0: float) -> tuple[np.ndarray, np.ndarray]:
        """Reference speed [m/s] and yaw rate [rad/s] at the preview instants, each ``(n,)``."""
        sk = self.arc_ahead(s0, self.offsets)
        return np.interp(sk, self._s, self._v), np.interp(sk, self._s, self._r)


def project(ref, x: float, y: float, s_hint: float, window: float = PROJECT_WINDOW_M) -> float:
    """Arc length [m] of the projection of ``(x, y)`` on the reference near ``s_hint``.

    Only points within ``window`` metres (along the path) of ``s_hint`` are searched, so a path that
    passes close to itself is not mistaken for its other part.
    """
    s = ref.s
    d = np.abs(s - s_hint)
    if ref.closed:
        d = np.minimum(d, ref.length - d)
    idx = np.flatnonzero(d <= window)
    if idx.size == 0:
        idx = np.arange(ref.n_points)
    i = int(idx[np.argmin((ref.x[idx] - x) ** 2 + (ref.y[idx] - y) ** 2)])
    n = ref.n_points
    best_s, best_d = float(s[i]), np.inf
    for j0, j1 in ((i - 1, i), (i, i + 1)):
        if not ref.closed and (j0 < 0 or j1 >= n):
            continue
        a, b = j0 % n, j1 % n
        px, py = ref.x[b] - ref.x[a], ref.y[b] - ref.y[a]
        seg2 = px * px + py * py
        if seg2 <= 0:
            continue
        u = min(max(((x - ref.x[a]) * px + (y - ref.y[a]) * py) / seg2, 0.0), 1.0)
        dist = (ref.x[a] + u * px - x) ** 2 + (ref.y[a] + u * py - y) ** 2
        if dist < best_d:
            seg_len = (ref.length - s[a]) if (b == 0 and a == n - 1) else (s[b] - s[a])
            best_s, best_d = float(s[a] + u * seg_len), dist
    return best_s


@dataclass(frozen=True)
class Normalisation:
    """The affine map and clip from the raw observation (SI units) to the policy's input.

    ``normalised = min(max(raw * scale + offset, low), high)`` entry by entry, in float32. The same
    map runs in :func:`build_observation` (the environment) and inside the exported ONNX graph, so a
    deployed policy is fed SI values.

    Attributes:
        scale, offset, low, high: ``(3 + 2 n,)`` float32.
        names: ``(3 + 2 n,)`` entry names with units, e.g. ``"v [m/s]"``.
    """

    scale: np.ndarray
    offset: np.ndarray
    low: np.ndarray
    high: np.ndarray
    names: tuple

    @classmethod
    def from_options(cls, options: ObservationOptions, reward: RewardOptions) -> Normalisation:
        """The map of :class:`~wmpc_fmi.rl.config.ObservationOptions` (layout and bounds there)."""
        n = options.n_preview
        (la, ha), (lv, hv) = reward.lat_bounds, reward.vel_bounds
        scale = [1.0 / options.v_max, 1.0 / (ha - la), 1.0 / (hv - lv)] + [1.0 / options.v_max] * n \
            + [1.0 / options.yaw_rate_max] * n
        offset = [0.0, -la / (ha - la), -lv / (hv - lv)] + [0.0] * 2 * n
        low, high = observation_bounds(options)
        names = ("v [m/s]", "rms_lat [m]", "rms_vel [m/s]", *(f"v_ref[{i}] [m/s]" for i in range(n)),
                 *(f"yaw_rate_ref[{i}] [rad/s]" for i in range(n)))
        f32 = np.float32
        return cls(np.asarray(scale, f32), np.asarray(offset, f32), low, high, names)

    @property
    def size(self) -> int:
        return len(self.scale)

    def __call__(self, raw) -> np.ndarray:
        """Normalise ``raw`` ``(size,)`` or ``(batch, size)`` [SI] (float32 arithmetic)."""
        a = np.asarray(raw, dtype=np.float32)
        return np.minimum(np.maximum(a * self.scale + self.offset, self.low), self.high)

    def metadata(self) -> dict:
        """The map as strings for the ONNX file's metadata."""
        import json

        return {"wmpc.obs_names": json.dumps(list(self.names)),
                "wmpc.obs_scale": json.dumps(self.scale.astype(float).tolist()),
                "wmpc.obs_offset": json.dumps(self.offset.astype(float).tolist()),
                "wmpc.obs_low": json.dumps(self.low.astype(float).tolist()),
                "wmpc.obs_high": json.dumps(self.high.astype(float).tolist())}


def raw_observation(v: float, rms_lat: float, rms_vel: float, v_preview, r_preview, reward: RewardOptions) -> np.ndarray:
    """The observation in SI units ``(3 + 2 n,)`` float32: ``[v, rms_lat, rms_vel, v_ref..., r_ref...]``.

    A non-finite deviation (a diverged interval) is reported as its normalisation bound's upper end.
    """
    rms_lat = float(rms_lat) if np.isfinite(rms_lat) else reward.lat_bounds[1]
    rms_vel = float(rms_vel) if np.isfinite(rms_vel) else reward.vel_bounds[1]
    return np.concatenate([[float(v), rms_lat, rms_vel], np.asarray(v_preview, float),
                           np.asarray(r_preview, float)]).astype(np.float32)


def build_observation(v: float, rms_lat: float, rms_vel: float, v_preview: np.ndarray, r_preview: np.ndarray,
                      options: ObservationOptions, reward: RewardOptions) -> np.ndarray:
    """Normalise the raw quantities into the observation vector ``(3 + 2 n,)`` float32."""
    return Normalisation.from_options(options, reward)(
        raw_observation(v, rms_lat, rms_vel, v_preview, r_preview, reward))
