"""The in-process evaluation a SIL run is checked against: the same policy, catalog, track and start,
driven by :func:`wmpc_fmi.rl.evaluate.drive` in the RL environment's closed loop
(:class:`~wmpc_fmi.rl.switching.SwitchingLoop`: in-process NMPC and plant step, no bus, no gymnasium).

The issue's acceptance check is that a SIL lap's metrics lie within 5% of these.
"""

from __future__ import annotations

from ..vehicle import SIM_DT

#: the metrics compared (keys of both ``summary.json`` and :func:`wmpc_fmi.rl.evaluate.summarize_run`)
COMPARED = ("rms_lat_m", "max_abs_lat_m", "rms_vel_mps", "max_abs_vel_mps")
#: relative tolerance of the comparison
REL_TOL = 0.05
#: absolute tolerance [m, m/s] of each metric, the floor below which a difference is bus-resolution noise
FLOOR = {"rms_lat_m": 0.03, "max_abs_lat_m": 0.10, "rms_vel_mps": 0.03, "max_abs_vel_mps": 0.10}


def in_process_metrics(ref, catalog, policy, *, duration: float, start_index: int = 0, env_options=None,
                       profile: str | None = None, perturb=None) -> dict:
    """Metrics of the in-process run (:func:`~wmpc_fmi.rl.evaluate.summarize_run` keys).

    Args:
        ref: the reference. catalog: the controller's :class:`~wmpc_fmi.mpc.catalog.Catalog`.
        policy: the policy object the SIL's policy node ran (``step(obs)``; ``raw_input`` honoured).
        duration: simulated time [s]. start_index: start point.
        env_options: the policy's :class:`~wmpc_fmi.rl.config.EnvOptions` (observation, switching time).
        profile: the loop profile of the SIL's controller package (the in-process run uses the same).
    """
    from dataclasses import replace

    from ..rl.config import EnvOptions
    from ..rl.evaluate import drive, summarize_run
    from ..rl.switching import SwitchingLoop

    o = env_options or EnvOptions(tracks=(ref.name,))
    if profile is not None:
        o = replace(o, profile=profile)
    n_int = int(duration / o.switching_time) + 2
    o = replace(o, tracks=(ref.name,), random_start=False, start_index=int(start_index), episode_length=n_int)
    env = SwitchingLoop(o, catalog, references=[ref], perturb=perturb)
    try:
        tr = drive(env, policy, name="in_process", kind="in_process", duration=duration, start_index=start_index)
    finally:
        env.close()
    d = summarize_run(tr, o.reward)
    d["steps"] = len(tr.s)
    d["sim_s"] = len(tr.s) * SIM_DT
    return d


def compare(sil: dict, ref_metrics: dict, keys=COMPARED) -> dict:
    """Per metric: both values, ``rel_diff = (sil - in_process) / in_process``, ``abs_diff`` and ``ok``
    (``|rel_diff| <= REL_TOL`` or ``|abs_diff| <= FLOOR``)."""
    out = {}
    for k in keys:
        a, b = float(sil[k]), float(ref_metrics[k])
        rel = (a - b) / b if b else float("nan")
        ok = bool(abs(rel) <= REL_TOL or abs(a - b) <= FLOOR.get(k, 0.0))
        out[k] = {"sil": a, "in_process": b, "rel_diff": rel, "abs_diff": a - b, "ok": ok}
    return out
