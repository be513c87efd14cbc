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


def applied_gg_ratio(vehicle, X, u_applied, derived, mu_scale: float = 1.0, brake_limit: float | None = None):
    """g-g usage of what the plant did, against the plant's own friction: ``(a/(mu a_x,lim(v)))^2 +
    (a_y/(mu a_y,max(v)))^2`` per step, ``a`` the applied acceleration (after a perturbation's actuators),
    ``a_y`` the lateral acceleration from the applied tyre forces after the step (the plant's derived
    ``a_lat``), the g-g-v limits scaled by the plant's friction factor ``mu_scale`` (a friction change moves
    the tyre's limits, and the table is the tyres' at the model's friction). ``(n,)``; NaN where the plant gives
    no derived signals (a user FMU without them).

    Args:
        vehicle: the vehicle (its g-g-v table).
        X: ``(n, 7)`` plant states before each step (``v_lon`` for the limits).
        u_applied: ``(n, 2)`` applied [a, delta_dot].
        derived: ``(n, 6)`` the plant's derived signals after each step.
        mu_scale: the plant's friction factor.
        brake_limit: the constant braking limit of the loop profile (else the table's ``a_x,min``).
    """
    X, u_applied, derived = (np.asarray(a, float) for a in (X, u_applied, derived))
    if len(X) == 0:
        return np.zeros(0)
    v = X[:, 3]
    a = u_applied[:, 0]
    brake = -vehicle.ggv.ax_min_at(v) if brake_limit is None else brake_limit
    ax = mu_scale * np.where(a >= 0, vehicle.ggv.ax_max_at(v), brake)
    ay = mu_scale * vehicle.ggv.ay_max_at(v)
    return (a / ax) ** 2 + (derived[:, 1] / ay) ** 2


def tyre_usage(vehicle, derived):
    """``(n, 2)`` lateral tyre force against its peak, ``|F_y| / (mu F_z)`` front and rear (1: the Pacejka peak;
    ``vehicle`` the plant's own parameters, so a friction factor is in ``mu``)."""
    derived = np.asarray(derived, float)
    ch, ty = vehicle.chassis, vehicle.tyre
    return np.column_stack((np.abs(derived[:, 4]) / (ty.mu_f * ch.F_zf), np.abs(derived[:, 5]) / (ty.mu_r * ch.F_zr)))


def _nanmax(a) -> float | None:
    a = np.asarray(a, float)
    return float(np.nanmax(a)) if a.size and np.isfinite(a).any() else None


def departure(log, max_lat_dev: float = 2.0, ref=None) -> dict | None:
    """Where the car first left the corridor (``|lateral| > max_lat_dev``), or ``None``: the step, time, arc length,
    position (:func:`lap_findings`' ``where``), the side (``left``/``right`` of the path) and the speed; with
    ``ref`` also the reference point and, in a curve, whether it was the ``outside`` or ``inside`` of it."""
    lat = np.abs(np.asarray(log.lat_dev, float))
    over = ~(lat <= max_lat_dev)  # NaN counts as out
    if not over.any():
        return None
    k = int(np.argmax(over))
    w = _where(log, k, ref)
    sgn = float(np.sign(log.lat_dev[k])) if np.isfinite(log.lat_dev[k]) else 0.0
    w.update(side="left" if sgn > 0 else "right" if sgn < 0 else "unknown", v_mps=float(log.x[k, 3]))
    if ref is not None and "ref_index" in w:
        kappa = float(ref.kappa[w["ref_index"]])
        if abs(kappa) > 1e-4 and sgn != 0:
            w["curve_side"] = "inside" if np.sign(kappa) == sgn else "outside"
    return w


def unwrapped_s(s, lap_length: float | None = None) -> np.ndarray:
    """Arc length made monotonic across the lap's end (a drop of more than half a lap adds a lap)."""
    s = np.asarray(s, float)
    if len(s) < 2:
        return s.copy()
    L = float(lap_length) if lap_length else float(np.nanmax(s))
    jumps = np.diff(s) < -0.5 * L
    return s + L * np.concatenate(([0.0], np.cumsum(jumps)))


def deviation_from_nominal(log, nominal, lap_length: float | None = None) -> dict:
    """How far a run is from the nominal closed-loop run of the same start (same controller, the plant its model).

    The two are compared at the same reference arc length (the nominal's lateral deviation and speed interpolated
    at each of the run's samples within the stretch both drove), so a run that is slower or faster is not
    penalised for being elsewhere at the same time. rms lateral deviation alone misreads mismatch (docs/envelope.md:
    under the ``paper`` loop lower friction can track tighter); the difference from the nominal does not.

    Returns:
        ``rms_lat_diff_m``, ``max_lat_diff_m``, ``rms_vel_diff_mps`` (speed difference), ``time_diff_s`` (time the
        run took over the common stretch minus the nominal's), ``compared_m`` (its length); NaN where they share
        no stretch.
    """
    s1, s0 = unwrapped_s(log.s, lap_length), unwrapped_s(nominal.s, lap_length)
    nan = {"rms_lat_diff_m": float("nan"), "max_lat_diff_m": float("nan"), "rms_vel_diff_mps": float("nan"),
           "time_diff_s": float("nan"), "compared_m": 0.0}
    if len(s1) < 2 or len(s0) < 2:
        return nan
    order = np.argsort(s0, kind="stable")
    s0, lat0, v0, t0 = s0[order], nominal.lat_dev[order], nominal.x[order, 3], nominal.t[order]
    lo, hi = max(s0[0], s1[0]), min(s0[-1], s1[-1])
    m = (s1 >= lo) & (s1 <= hi) & np.isfinite(log.lat_dev)
    if hi <= lo or not m.any():
        return nan
    dlat = log.lat_dev[m] - np.interp(s1[m], s0, lat0)
    dv = log.x[m, 3] - np.interp(s1[m], s0, v0)
    t1 = log.t[m]
    dt = float((t1[-1] - t1[0]) - (np.interp(s1[m][-1], s0, t0) - np.interp(s1[m][0], s0, t0)))
    return {"rms_lat_diff_m": _rms(dlat), "max_lat_diff_m": _maxabs(dlat), "rms_vel_diff_mps": _rms(dv),
            "time_diff_s": dt, "compared_m": float(hi - lo)}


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
    d["departure"] = departure(log, max_lat_dev)
    # what the plant did, against its own friction (the g-g ratio above is the commanded one against the table)
    d["max_gg_applied"] = _nanmax(getattr(log, "gg_applied", None) if getattr(log, "gg_applied", None) is not None else [])
    tu = getattr(log, "tyre_usage", None)
    d["max_tyre_usage"] = ({"front": _nanmax(tu[:, 0]), "rear": _nanmax(tu[:, 1])}
                           if tu is not None and len(tu) else None)
    d["plant_mu_scale"] = float(getattr(log, "mu_scale", 1.0))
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
