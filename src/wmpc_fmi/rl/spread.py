"""Evaluation with error bars: each policy from N spread starts per track, with intervals across starts
(``wmpc rl evaluate --starts N`` and the pipeline's ``evaluate`` stage).

Per track and start (``start_index(ref, k, N)`` of :mod:`wmpc_fmi.mobo.certify`, the points certification
drives from), :func:`wmpc_fmi.rl.evaluate.evaluate` drives the policies, the untrained net and every catalog
set as a nominal NMPC from that start; each policy's exclusive hypervolume is taken against *that start's*
nominal front. Across the starts of a track: the mean of each policy's and of the paired differences
``policy - rule`` and ``policy - untrained``, with a bootstrap 95 % interval (``scipy.stats.bootstrap``,
BCa, 10 000 resamples; with fewer than 3 starts no interval is given).
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np

logger = logging.getLogger(__name__)


def mean_interval(x, *, seed: int = 0) -> dict:
    """``{"mean", "low", "high", "n"}`` of ``x``: the mean with a bootstrap 95 % interval (``None`` for n < 3
    or values that are all equal, where the interval is the point itself)."""
    from scipy.stats import bootstrap

    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    out = {"mean": float(x.mean()) if len(x) else float("nan"), "low": None, "high": None, "n": int(len(x))}
    if len(x) >= 3:
        if np.ptp(x) == 0:
            out["low"] = out["high"] = float(x[0])
        else:
            ci = bootstrap((x,), np.mean, confidence_level=0.95, n_resamples=10_000, method="BCa",
                           random_state=np.random.default_rng(seed)).confidence_interval
            out["low"], out["high"] = float(ci.low), float(ci.high)
    return out


def evaluate_starts(policies: dict, catalog_path, env, *, starts: int, duration: float, out_dir,
                    seed: int = 0) -> Path:
    """Evaluate ``policies`` (``{name: file}``; a ``"rule"`` entry is the group rule baseline) on every track
    of ``env.tracks`` from ``starts`` spread starts; write ``evaluation.json`` and a plot into ``out_dir``.

    Returns:
        The path of ``evaluation.json``.
    """
    import dataclasses

    from ..mobo.certify import start_index
    from ..mpc.catalog import Catalog
    from ..track import load_track
    from .evaluate import evaluate

    out = Path(out_dir)
    cat = catalog_path if isinstance(catalog_path, Catalog) else Catalog.load(catalog_path)
    result = {"starts": int(starts), "duration_s": float(duration), "catalog_hash": cat.content_hash,
              "policies": list(policies), "tracks": {}}
    for track in env.tracks:
        ref = load_track(track, usage_lat=env.usage_lat, usage_lon=env.usage_lon)
        rows = []
        for k in range(int(starts)):
            i = start_index(ref, k, int(starts))
            s = evaluate(dict(policies), catalog=cat, track=track, out_dir=out / Path(str(track)).stem / f"start_{i}",
                         duration=duration, start_index=i, env_options=dataclasses.replace(env, tracks=(track,)),
                         figures=False, seed=seed)
            pct = {n: p["exclusive_hv_pct"] for n, p in s["policies"].items()}
            rows.append({"start_index": i, "exclusive_hv_pct": pct,
                         "completed": {n: p["completed"] for n, p in s["policies"].items()}})
            logger.info("evaluate %s from point %d: %s", track, i, ", ".join(f"{n} {v:+.2f} %" for n, v in pct.items()
                                                                            if not n.startswith("set_")))
        names = [n for n in (*policies, "untrained") if all(n in r["exclusive_hv_pct"] for r in rows)]
        summary = {n: mean_interval([r["exclusive_hv_pct"][n] for r in rows]) for n in names}
        diffs = {}
        for base in ("rule", "untrained"):
            for n in policies:
                if n != base and base in names and n in names:
                    diffs[f"{n} - {base}"] = mean_interval([r["exclusive_hv_pct"][n] - r["exclusive_hv_pct"][base]
                                                            for r in rows])
        result["tracks"][str(track)] = {"per_start": rows, "exclusive_hv_pct": summary, "paired_differences": diffs}
    path = out / "evaluation.json"
    path.write_text(json.dumps(result, indent=1) + "\n")
    plot_intervals(result, out / "evaluation_intervals.png")
    return path


def plot_intervals(result: dict, path: Path) -> Path:
    """Per track, each policy's mean exclusive hypervolume and paired difference with its 95 % interval."""
    import matplotlib

    from ..common.figures import save_figure

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tracks = list(result["tracks"])
    fig, axes = plt.subplots(1, max(1, len(tracks)), figsize=(4.5 * max(1, len(tracks)), 3.6), squeeze=False)
    for ax, t in zip(axes[0], tracks):
        items = {**result["tracks"][t]["exclusive_hv_pct"], **result["tracks"][t]["paired_differences"]}
        for j, (name, m) in enumerate(items.items()):
            lo = m["low"] if m["low"] is not None else m["mean"]
            hi = m["high"] if m["high"] is not None else m["mean"]
            ax.errorbar([j], [m["mean"]], yerr=[[m["mean"] - lo], [hi - m["mean"]]], fmt="o", capsize=4)
        ax.axhline(0.0, color="0.6", lw=0.8)
        ax.set_xticks(range(len(items)), list(items), rotation=30, ha="right", fontsize=8)
        ax.set_title(f"{t}: {result['starts']} starts", fontsize=9)
        ax.set_ylabel("exclusive hypervolume [% of front]")
    save_figure(fig, path)
    return path
