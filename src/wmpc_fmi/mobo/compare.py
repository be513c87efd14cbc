"""Catalogs compared as fronts of nominal NMPCs: every set driven for a lap with fixed weights, each set a
point ``(RMS lateral deviation, RMS velocity deviation)``, the catalog scored by the hypervolume of its
feasible points.

The reference point is shared by all catalogs of one comparison: 1.2 × the worst value of each metric over
every feasible set of every catalog (the convention DESIGN.md uses for the authors' results), unless given.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class CatalogFront:
    """One catalog's nominal laps: per-set metrics, the feasible points and their hypervolume."""

    name: str
    laps: tuple
    points: np.ndarray
    hypervolume: float


def compare_catalogs(catalogs: dict, track: str, *, duration: float | None = 110.0, track_options: dict | None = None,
                     ref_point=None, workers: int = 1, profile: str = "paper") -> tuple[dict, tuple]:
    """Drive every set of every catalog on ``track`` and score each catalog's front.

    Args:
        catalogs: ``{name: Catalog}``.
        track: track name or path.
        duration: seconds per lap (``None``: one lap at reference speed + 2 %).
        track_options: keyword arguments of :func:`wmpc_fmi.track.load_track`.
        ref_point: ``(rms_lat_m, rms_vel_mps)`` of the hypervolume (default: 1.2 × the worst feasible).
        workers: processes.
        profile: loop profile of every lap (default ``paper``: the conditions the paper's figures come from).

    Returns:
        ``({name: CatalogFront}, ref_point)``.

    Raises:
        ConfigError: no catalog given, or no feasible set in any catalog.
    """
    from .certify import nominal_laps
    from .optimizer import hypervolume

    if not catalogs:
        raise ConfigError("compare: no catalog given")
    laps = {name: nominal_laps(cat.theta, track, duration=duration, track_options=track_options, workers=workers,
                               profile=profile)
            for name, cat in catalogs.items()}
    pts = {name: np.array([[r["rms_lat_m"], r["rms_vel_mps"]] for r in rows if r["feasible"]]).reshape(-1, 2)
           for name, rows in laps.items()}
    every = np.concatenate(list(pts.values()))
    if len(every) == 0:
        raise ConfigError(f"compare: no set of any catalog completes a feasible lap on {track}")
    ref = tuple(float(v) for v in (ref_point if ref_point is not None else 1.2 * every.max(0)))
    out = {name: CatalogFront(name, tuple(laps[name]), pts[name], hypervolume(pts[name], ref)) for name in catalogs}
    return out, ref
