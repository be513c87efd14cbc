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


def _where(log, k: int, ref=None) -> dict:
    """Where step ``k`` of ``log`` was: time, arc length, nearest reference point, position."""
    w = {"step": int(k), "t_s": float(log.t[k]), "s_m": float(log.s[k]), "x_m": float(log.x[k, 0]),
         "y_m": float(log.x[k, 1])}
    if ref is not None and np.isfinite(log.s[k]):
        w["ref_index"] = int(np.clip(np.searchsorted(ref.s, log.s[k], side="right") - 1, 0, ref.n_points - 1))
    return w


def lap_findings(log, ref=None, *, max_lat_dev: float = 2.0, max_gg_ratio: float = 1.02) -> list[dict]:
    """Why a lap is not :func:`summarize`'s ``feasible``, each with where it first happened.

    One entry per reason, in this order: the state or deviation became non-finite; the car left the corridor
    (``|lateral| > max_lat_dev``); the g-g ratio exceeded ``max_gg_ratio``; the solver failed (status above
    MAX_ITER; the entry says how often and the status the run ended with); the run was stopped early. Each entry
    has ``why`` (one line of text), ``kind``, ``fails``, the value and limit where they apply, and ``where``:
    ``step``, ``t_s``, ``s_m``, ``x_m``, ``y_m`` and, with ``ref``, ``ref_index`` (the reference point at ``s``).
    The list is empty exactly when the lap is feasible under the same limits.

    ``fails`` marks what fails a lap (``wmpc lap`` exits 1): a non-finite state, leaving the corridor, a
    stopped run, and solver failures that the run ended in (the safe stop or a failed last step). A g-g ratio
    above the label's limit, and solver failures the controller recovered from, make the lap infeasible by
    the paper's label but are reported only (``fails`` false): the car stayed on its path under NMPC control.
    """
    from ..mpc.controller import StepStatus

    out: list[dict] = []
    n = len(log.lat_dev)
    if n == 0:
        return [{"kind": "empty", "fails": True, "why": "no step was driven", "where": {}}]
    bad = ~(np.isfinite(log.lat_dev) & np.all(np.isfinite(log.x), axis=1))
    if bad.any():
        k = int(np.argmax(bad))
        out.append({"kind": "non_finite", "fails": True, "why": "the state or its lateral deviation became non-finite",
                    "where": _where(log, k, ref)})
    lat = np.abs(log.lat_dev)
    over = lat > max_lat_dev
    if over.any():
        k, kmax = int(np.argmax(over)), int(np.nanargmax(lat))
        out.append({"kind": "corridor", "fails": True, "value": float(lat[k]), "limit": float(max_lat_dev),
                    "max": float(lat[kmax]), "max_where": _where(log, kmax, ref), "where": _where(log, k, ref),
                    "why": f"left the corridor: |lateral| {lat[k]:.2f} m > {max_lat_dev:g} m "
                           f"(max {lat[kmax]:.2f} m at t = {log.t[kmax]:.2f} s)"})
    gg = np.asarray(log.gg_ratio)
    over = gg > max_gg_ratio
    if over.any():
        k, kmax = int(np.argmax(over)), int(np.nanargmax(gg))
        out.append({"kind": "gg_ratio", "fails": False, "value": float(gg[k]), "limit": float(max_gg_ratio), "max": float(gg[kmax]),
                    "where": _where(log, k, ref),
                    "why": f"g-g ratio {gg[k]:.3f} > {max_gg_ratio:g} (max {gg[kmax]:.3f} at t = {log.t[kmax]:.2f} s)"})
    failed = np.asarray(log.status) > int(StepStatus.MAX_ITER)
    if failed.any():
        k = int(np.argmax(failed))
        first, last = StepStatus(int(log.status[k])).name, StepStatus(int(log.status[-1])).name
        ended = bool(failed[-1])
        out.append({"kind": "solver", "fails": ended, "value": int(failed.sum()), "first_status": first,
                    "last_status": last, "where": _where(log, k, ref),
                    "why": f"solver failures on {int(failed.sum())} of {n} steps (first {first}); the run ended in "
                           f"{last}" + ("" if ended else " (recovered)")})
    if log.stopped_early:
        out.append({"kind": "stopped", "fails": True, "why": "the run was stopped early (a stop rule's limit was crossed)",
                    "where": _where(log, n - 1, ref)})
    return out


def describe_where(w: dict) -> str:
    """``t = 1.24 s, s = 512.3 m (reference point 512), x = 10.0 m, y = -3.2 m`` of a finding's ``where``."""
    if not w:
        return "before the first step"
    point = f" (reference point {w['ref_index']})" if "ref_index" in w else ""
    return f"t = {w['t_s']:.2f} s, s = {w['s_m']:.1f} m{point}, x = {w['x_m']:.1f} m, y = {w['y_m']:.1f} m"
