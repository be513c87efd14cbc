"""Lap metrics: per step (signed lateral deviation, velocity deviation, g-g ratio, solver stats),
per lap and per segment group. Pure functions of a :class:`~wmpc_fmi.sim.lap.LapLog`."""

from __future__ import annotations

import numpy as np

GROUPS = ("straight", "curve")  # index = Reference.group value


def _rms(a) -> float:
    return float(np.sqrt(np.mean(np.square(a)))) if len(a) else float("nan")


def _maxabs(a) -> float:
    return float(np.max(np.abs(a))) if len(a) else float("nan")


def deviation_metrics(lat, vel, gg) -> dict:
    return {
        "rms_lat_m": _rms(lat),
        "max_abs_lat_m": _maxabs(lat),
        "rms_vel_mps": _rms(vel),
        "max_abs_vel_mps": _maxabs(vel),
        "max_gg_ratio": float(np.max(gg)) if len(gg) else float("nan"),
        "steps": int(len(lat)),
    }


def summarize(log, *, max_lat_dev: float = 2.0, max_gg_ratio: float = 1.02) -> dict:
    """Summary dict of a lap (the keys ``wmpc lap`` writes to ``summary.json``).

    ``feasible`` follows the paper's MOBO label: lateral deviation within ``max_lat_dev``, combined
    acceleration ratio within ``max_gg_ratio``, no solver failure and the lap not stopped early.
    """
    d = deviation_metrics(log.lat_dev, log.vel_dev, log.gg_ratio)
    if (getattr(log, "meta", None) or {}).get("profile_conditions", {}).get("gg_label") == "norm":
        max_gg_ratio = max_gg_ratio ** 2  # the limit bounds the norm (the authors' label); the log holds squares
    ok = log.status <= 1
    d["solver_failures"] = int(np.sum(~ok))
    d["feasible"] = bool(d["max_abs_lat_m"] <= max_lat_dev and d["max_gg_ratio"] <= max_gg_ratio
                         and d["solver_failures"] == 0 and not log.stopped_early)
    d["stopped_early"] = bool(log.stopped_early)
    d["distance_m"] = float(log.distance)
    ms = log.solve_ms
    d["solve_ms"] = {"median": float(np.median(ms)), "p99": float(np.percentile(ms, 99)), "max": float(np.max(ms)),
                     "mean": float(np.mean(ms))} if len(ms) else {}
    d["qp_iter"] = {"mean": float(np.mean(log.qp_iter)), "max": int(np.max(log.qp_iter))} if len(ms) else {}
    d["groups"] = {}
    for gi, name in enumerate(GROUPS):
        m = log.group == gi
        d["groups"][name] = deviation_metrics(log.lat_dev[m], log.vel_dev[m], log.gg_ratio[m])
    return d
