"""Observation of the RL agent (paper, section V-C): ego speed, the last interval's deviations and
the reference speed and yaw-rate preview, sampled in time along the reference.

Layout and bounds are documented in :class:`~wmpc_fmi.rl.config.ObservationOptions`.
"""

from __future__ import annotations

import numpy as np

from ..errors import WmpcError
from .config import ObservationOptions, RewardOptions
from .reward import normalise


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
    if not np.all(np.isfinite(a)):
        raise ObservationError(f"{where}: contains NaN or inf")
    return a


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
        v = np.maximum(np.asarray(ref.v, float), 0.1)
        r = np.asarray(ref.yaw_rate, float)
        if ref.closed:
            s = np.append(s, ref.length)
            v = np.append(v, v[0])
            r = np.append(r, r[0])
        ds = np.diff(s)
        t = np.concatenate([[0.0], np.cumsum(2.0 * ds / (v[:-1] + v[1:]))])
        self._s, self._v, self._r, self._t = s, v, r, t
        self.period = float(t[-1])
        self.offsets = np.linspace(0.0, options.lookahead, options.n_preview)

    def sample(self, s0: float) -> tuple[np.ndarray, np.ndarray]:
        """Reference speed [m/s] and yaw rate [rad/s] at the preview instants, each ``(n,)``."""
        s, t = self._s, self._t
        if self.ref.closed:
            s0 = float(s0) % float(self.ref.length)
        t0 = np.interp(s0, s, t)
        tk = t0 + self.offsets
        if self.ref.closed:
            tk = np.mod(tk, self.period)
        sk = np.interp(tk, t, s)
        return np.interp(sk, s, self._v), np.interp(sk, s, self._r)


def project(ref, x: float, y: float, s_hint: float, window: float = 60.0) -> float:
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


def build_observation(v: float, rms_lat: float, rms_vel: float, v_preview: np.ndarray, r_preview: np.ndarray,
                      options: ObservationOptions, reward: RewardOptions) -> np.ndarray:
    """Normalise the raw quantities into the observation vector ``(3 + 2 n,)`` float32."""
    out = np.empty(options.size, dtype=np.float32)
    n = options.n_preview
    out[0] = normalise(float(v), (0.0, options.v_max))
    out[1] = normalise(float(rms_lat), reward.lat_bounds)
    out[2] = normalise(float(rms_vel), reward.vel_bounds)
    out[3:3 + n] = np.clip(np.asarray(v_preview) / options.v_max, 0.0, 1.0)
    out[3 + n:] = np.clip(np.asarray(r_preview) / options.yaw_rate_max, -1.0, 1.0)
    return out
