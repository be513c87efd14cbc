"""The multi-objective Gaussian (MOG) reward of the paper (section V-B, eq. reward_func)."""

from __future__ import annotations

import math

from .config import RewardOptions


def normalise(value: float, bounds: tuple) -> float:
    """``(clip(value, lo, hi) - lo) / (hi - lo)`` in [0, 1]; NaN counts as the upper bound."""
    lo, hi = bounds
    if not math.isfinite(value):
        return 1.0
    return (min(max(value, lo), hi) - lo) / (hi - lo)


def mog_reward(rms_lat: float, rms_vel: float, options: RewardOptions | None = None) -> float:
    """Reward of one switching interval.

    ``R = A exp(-(z_lat^2 / (2 σ_lat^2) + z_vel^2 / (2 σ_vel^2)))`` with the targets at 0 and
    ``z`` the deviations clipped to their normalisation bounds and scaled to [0, 1]
    (see :class:`~wmpc_fmi.rl.config.RewardOptions`).

    Args:
        rms_lat: RMS lateral deviation of the interval [m].
        rms_vel: RMS velocity deviation of the interval [m/s].
        options: reward options (default: the paper's).

    Returns:
        The reward in ``(0, A]``.
    """
    o = options or RewardOptions()
    z_lat = normalise(rms_lat, o.lat_bounds)
    z_vel = normalise(rms_vel, o.vel_bounds)
    # 1. squared distances to the targets (0), each over twice its variance; 2. Gaussian bell of height A
    q = z_lat ** 2 / (2.0 * o.sigma_lat ** 2) + z_vel ** 2 / (2.0 * o.sigma_vel ** 2)
    return float(o.amplitude * math.exp(-q))
