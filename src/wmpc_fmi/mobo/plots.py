"""Figures of a MOBO run: both fronts with every trial and the chosen sets; hypervolume history."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..common.figures import save_figure
from .evaluate import GROUPS


def _summary(run_dir: Path) -> dict:
    """A run's summary.json, or (a run stopped before it wrote one) name, strategy and reference points from
    the config.yaml it saved; the history is then computed from its trials."""
    from ..common.files import read_yaml_mapping
    from .optimizer import PAPER_REF_POINTS
    from .run import SUMMARY

    if (run_dir / SUMMARY).exists():
        return json.loads((run_dir / SUMMARY).read_text())
    cfg = read_yaml_mapping(run_dir / "config.yaml", "run configuration")  # as the run saved it
    ref = (cfg.get("optimizer") or {}).get("ref_point") or PAPER_REF_POINTS
    return {"name": cfg.get("name", run_dir.name), "strategy": cfg.get("strategy", "run"),
            "ref_point": {g: list(v) for g, v in ref.items()}}


def plot_run(run_dir, prefix, *, catalog=None, baseline=None) -> list[Path]:
    """Write ``<prefix>_fronts.png`` and ``<prefix>_hypervolume.png``.

    Args:
        run_dir: the run folder.
        prefix: output path prefix.
        catalog: optional catalog JSON whose sets are marked (matched by their trial id).
        baseline: optional second run folder (e.g. the Sobol baseline) drawn in the history plots.

    Returns:
        The written paths.

    Raises:
        ConfigError: not a run folder.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..mpc.catalog import Catalog
    from .reduce import pareto_indices
    from .run import hypervolume_history, load_trials

    run_dir, prefix = Path(run_dir), Path(prefix)
    prefix.parent.mkdir(parents=True, exist_ok=True)
    trials = load_trials(run_dir)
    summary = _summary(run_dir)
    ref = summary.get("ref_point", {})
    chosen = set()
    if catalog:
        cat = Catalog.load(catalog)
        chosen = {int(o["trial"]) for o in cat.objectives if o and "trial" in o}
    feas = np.array([t["feasible"] for t in trials])
    out = []
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.5))
    for ax, g in zip(axes, GROUPS):
        J = np.array([t["J"][g] for t in trials], float)
        ok = feas & np.isfinite(J).all(1)
        bad = ~feas & np.isfinite(J).all(1)
        ax.scatter(J[bad, 0], J[bad, 1], s=12, marker="x", c="tab:red", alpha=0.6, label=f"infeasible ({(~feas).sum()})")
        ax.scatter(J[ok, 0], J[ok, 1], s=14, c="tab:blue", alpha=0.6, label=f"feasible ({ok.sum()})")
        idx = np.flatnonzero(ok)
        front = idx[pareto_indices(J[idx])] if len(idx) else idx
        fr = front[np.argsort(J[front, 0])]
        ax.plot(J[fr, 0], J[fr, 1], "-", c="tab:blue", lw=1, label=f"Pareto front ({len(fr)})")
        pick = [i for i, t in enumerate(trials) if t["trial"] in chosen]
        if pick:
            ax.scatter(J[pick, 0], J[pick, 1], s=70, facecolors="none", edgecolors="k", lw=1.4,
                       label=f"catalog sets ({len(pick)})")
        if g in ref:
            ax.axvline(ref[g][0], c="0.6", ls=":", lw=1)
            ax.axhline(ref[g][1], c="0.6", ls=":", lw=1)
            fin = J[ok] if ok.any() else np.array([[ref[g][0], ref[g][1]]])
            ax.set_xlim(0, max(ref[g][0] * 1.15, np.percentile(fin[:, 0], 90) * 1.1))
            ax.set_ylim(0, max(ref[g][1] * 1.15, np.percentile(fin[:, 1], 90) * 1.1))
        ax.set_xlabel("J0 = max |lateral deviation| [m]")
        ax.set_ylabel("J1 = RMS velocity deviation [m/s]")
        ax.set_title(f"{g} segments ({summary.get('name', run_dir.name)})")
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
    p = save_figure(fig, prefix.with_name(prefix.name + "_fronts.png"), dpi=120)
    out.append(p)

    runs = [(summary.get("strategy", "run"), run_dir, summary)]
    if baseline:
        bs = _summary(Path(baseline))
        runs.append((bs.get("strategy", "baseline"), Path(baseline), bs))
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for label, rd, s in runs:
        rs = s["ref_point"]
        tr = load_trials(rd)
        h = s.get("history") or hypervolume_history(tr, rs)
        # against wall time the trials count in the order they finished (parallel workers finish out of order)
        ht = hypervolume_history(sorted(tr, key=lambda t: t.get("t_run", 0.0)), rs)
        for g, ls in zip(GROUPS, ("-", "--")):
            axes[0].plot(h["evaluations"], h[g], ls, label=f"{label} {g}")
            axes[1].plot(np.array(ht["t_run_s"]) / 60.0, ht[g], ls, label=f"{label} {g}")
    axes[0].set_xlabel("evaluations")
    axes[1].set_xlabel("wall time [min]")
    for ax in axes:
        ax.set_ylabel("hypervolume")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    p = save_figure(fig, prefix.with_name(prefix.name + "_hypervolume.png"), dpi=120)
    out.append(p)
    return out
