"""Whether a run's trials still hold under today's evaluation: a sample of its θ evaluated again.

A run's trial file records J and the feasibility label under the evaluation of its day (the code, the track
files, the loop profile). When any of those changes, a resumed run mixes two evaluations and its hypervolume
history jumps where the new trials start. The MOBO run of ``training/mobo_paper.yaml`` is one: its trials
predate the fix of the Modena seam (docs/tracks.md), which lowers the straight group's J1 of the same θ.
:func:`recheck` evaluates the run's feasible θ (or all of them) again, evenly spread over the run, and
reports per group the recorded and the current J and the labels that changed.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .config import MoboConfig
from .evaluate import GROUPS


def recheck(run_dir: str | Path, cfg: MoboConfig, n: int = 10, feasible_only: bool = True,
            tolerance: float = 0.01) -> dict:
    """Evaluate ``n`` of the run's θ again under ``cfg``'s evaluation and compare with what the run recorded.

    Args:
        run_dir: the run folder.
        cfg: the configuration whose evaluation is used (the run's own, normally).
        n: θ to evaluate, evenly spread over the (feasible) trials in run order.
        feasible_only: draw from the feasible trials only (their J is defined for every segment).
        tolerance: a relative change of J above this counts as drift.

    Returns:
        ``{"rows": [...], "drift": {group: {"J0": median relative change, "J1": ...}}, "labels_changed": k,
        "consistent": bool, "evaluation_version": today's, "trial_eval_versions": {id: trials},
        "same_version": bool, "version_differences": [...]}``; each row holds the trial, its recorded and
        current J and labels. ``consistent`` is the re-evaluation's verdict; the version fields say whether
        the code and inputs that score a lap changed since the trials were recorded (``"None"``: trials
        recorded before versions were).

    Raises:
        ConfigError: the folder holds no trials, or none that match ``feasible_only``.
    """
    from ..errors import ConfigError
    from ..sim.version import compare_versions
    from .evaluate import SegmentEvaluator, settings_version
    from .executor import load_refs
    from .run import SUMMARY, load_trials

    trials = load_trials(run_dir)
    version = settings_version(cfg.evaluation, cfg.track_options)
    recorded = {}
    for t in trials:
        recorded[str(t.get("eval_version"))] = recorded.get(str(t.get("eval_version")), 0) + 1
    summary_path = Path(run_dir) / SUMMARY
    stored = None
    if summary_path.is_file():
        import json

        stored = json.loads(summary_path.read_text()).get("evaluation_version")
    pool = [t for t in trials if t["feasible"]] if feasible_only else trials
    if not pool:
        raise ConfigError(f"{run_dir}: no {'feasible ' if feasible_only else ''}trials to evaluate again")
    idx = np.unique(np.linspace(0, len(pool) - 1, max(1, int(n))).round().astype(int))
    ev = SegmentEvaluator(cfg.evaluation, load_refs(cfg.evaluation, cfg.track_options))
    rows = []
    try:
        for i in idx:
            t = pool[int(i)]
            e = ev.evaluate(np.asarray(t["theta"], float))
            rows.append({"trial": t["trial"], "recorded": {g: list(t["J"][g]) for g in GROUPS},
                         "now": {g: list(e.J[g]) for g in GROUPS},
                         "feasible_recorded": bool(t["feasible"]), "feasible_now": bool(e.feasible)})
    finally:
        ev.close()
    drift = {}
    for g in GROUPS:
        rel = np.array([[(now - rec) / abs(rec) if np.isfinite(rec) and np.isfinite(now) and rec != 0 else np.nan
                         for rec, now in zip(r["recorded"][g], r["now"][g])] for r in rows])
        drift[g] = {f"J{k}": (float(np.nanmedian(rel[:, k])) if np.isfinite(rel[:, k]).any() else float("nan"))
                    for k in range(2)}
    changed = sum(r["feasible_recorded"] != r["feasible_now"] for r in rows)
    consistent = changed == 0 and all(not np.isfinite(v) or abs(v) <= tolerance
                                      for d in drift.values() for v in d.values())
    return {"run": str(run_dir), "evaluation_version": version, "trial_eval_versions": recorded,
            "same_version": set(recorded) == {version["id"]}, "version_differences": compare_versions(stored, version),
            "n": len(rows), "feasible_only": feasible_only, "tolerance": tolerance,
            "rows": rows, "drift": drift, "labels_changed": int(changed), "consistent": bool(consistent)}
