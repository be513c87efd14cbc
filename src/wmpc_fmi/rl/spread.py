"""Evaluation with error bars: each policy from N spread starts per track, with intervals across starts
(``wmpc rl evaluate --starts N`` and the pipeline's ``evaluate`` stage).

Per track and start, :func:`wmpc_fmi.rl.evaluate.evaluate` drives the policies, the untrained net and every
catalog set as a nominal NMPC from that start; each policy's exclusive hypervolume is taken against *that
start's* nominal front. Across the starts of a track: the mean of each policy's and of the paired differences
``policy - rule`` and ``policy - untrained``, with a bootstrap 95 % interval (``scipy.stats.bootstrap``,
BCa, 10 000 resamples; with fewer than 3 starts no interval is given).

Starts (:func:`start_points`): the ``report`` set is certification's ``start_index(ref, k, N)``; the
``validation`` set lies half a spacing after each of them, so a policy can be chosen on points the reported
figures never use. Each run is placed as certification places a car (:func:`wmpc_fmi.sim.lap.run_in_start`):
``run_in_s`` of reference time before the start point, on the path's own motion (``consistent``, unless the
environment names another start mode), and driven there unscored; a switching policy decides as always
during the run-in (every switching interval from the placement on), only the scoring starts at the point.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np

from ..errors import ConfigError

logger = logging.getLogger(__name__)

#: run-in before each spread start [s]: the certification run-in of the pipelines (training/pipeline_*.yaml)
DEFAULT_RUN_IN_S = 2.0
#: the start sets of :func:`start_points`
START_SETS = ("report", "validation")


def start_points(ref, starts: int, start_set: str = "report") -> list[int]:
    """The reference points of ``starts`` spread starts on ``ref``.

    ``report``: certification's points ``k n // N`` (:func:`wmpc_fmi.mobo.certify.start_index`);
    ``validation``: ``(2k + 1) n // 2N``, half a spacing after each, never one of the reported points.

    Raises:
        ConfigError: an unknown set, or a track too short for ``starts`` validation points apart from the
            reported ones (fewer than ``2 starts`` points).
    """
    from ..mobo.certify import start_index

    n, starts = len(ref.s), int(starts)
    if start_set == "report":
        return [start_index(ref, k, starts) for k in range(starts)]
    if start_set == "validation":
        if n < 2 * starts:
            raise ConfigError(f"--start-set validation: {starts} starts need at least {2 * starts} points apart from "
                              f"the reported ones; track {ref.name!r} has {n}")
        return [int((2 * k + 1) * n // (2 * starts)) for k in range(starts)]
    raise ConfigError(f"--start-set {start_set!r}; valid: {', '.join(START_SETS)}")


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


def _start_row(policies: dict, catalog, env, track: str, i: int, duration: float, run_in_s: float, seed: int,
               out_dir: str, perturb=None) -> dict:
    """One start: :func:`~wmpc_fmi.rl.evaluate.evaluate` from point ``i`` of ``track`` (one task of
    :func:`evaluate_starts`), reduced to what the intervals need."""
    import dataclasses

    from .evaluate import evaluate

    s = evaluate(dict(policies), catalog=catalog, track=track, out_dir=out_dir, duration=duration, start_index=i,
                 env_options=dataclasses.replace(env, tracks=(track,)), figures=False, seed=seed, run_in_s=run_in_s,
                 perturb=perturb)
    return {"start_index": i, "run_in_from": s["run_in_from"],
            "exclusive_hv_pct": {n: p["exclusive_hv_pct"] for n, p in s["policies"].items()},
            "completed": {n: p["completed"] for n, p in s["policies"].items()}}


def evaluate_starts(policies: dict, catalog_path, env, *, starts: int, duration: float, out_dir,
                    seed: int = 0, run_in_s: float = DEFAULT_RUN_IN_S, start_set: str = "report",
                    executor: str = "local", workers: int = 1, address: str | None = None, perturb=None) -> Path:
    """Evaluate ``policies`` (``{name: file}``; a ``"rule"`` entry is the group rule baseline) on every track
    of ``env.tracks`` from ``starts`` spread starts; write ``evaluation.json`` and a plot into ``out_dir``.

    Args:
        run_in_s: run-in before each start off the start line [s] (:func:`wmpc_fmi.sim.lap.run_in_start`),
            unscored.
        start_set: ``report`` or ``validation`` (:func:`start_points`).
        executor, workers, address: where the starts run, one task per (track, start)
            (:func:`wmpc_fmi.mobo.executor.map_calls`: ``local`` processes, ``workers`` 1 in this process, or
            ``ray`` at ``address``); the results are the same.
        perturb: the plant's perturbation of every lap of every start (:mod:`wmpc_fmi.sim.perturb`: a
            Perturbation, mapping or file; ``None``: the plant is the model): the policies, the untrained net
            and the nominal sets all drive the perturbed plant, so each start's front is the perturbed one.

    Tracks (built-in names, files, shared-data names such as the racetrack-database centre line ``Budapest``)
    load with the usage factors the catalog was certified at (:attr:`Catalog.track_options`) where its
    certification records them, else the environment's; ``evaluation.json`` records which. With several tracks
    it also says on how many each policy lies above the rule and the untrained net (:func:`circuits_above`).

    Returns:
        The path of ``evaluation.json``.

    Raises:
        ConfigError: a bad run-in or start set, a track that does not load.
    """
    import dataclasses

    from ..mobo.executor import map_calls
    from ..mpc.catalog import Catalog
    from ..sim.perturb import as_perturbation
    from .switching import load_references

    if not (isinstance(run_in_s, (int, float)) and 0 <= run_in_s < 60):
        raise ConfigError(f"evaluate: --run-in {run_in_s!r}; valid: seconds in [0, 60)")
    out = Path(out_dir)
    cat = catalog_path if isinstance(catalog_path, Catalog) else Catalog.load(catalog_path)
    usage = {"usage_lat": env.usage_lat, "usage_lon": env.usage_lon}
    certified = {k: cat.track_options[k] for k in usage if k in cat.track_options}
    if certified and certified != {k: usage[k] for k in certified}:
        logger.info("evaluate: speed profiles at the catalog's certified usage %s (the environment's: %s)",
                    certified, usage)
    env = dataclasses.replace(env, start=env.start or "consistent", **certified)
    perturb = as_perturbation(perturb)
    result = {"starts": int(starts), "start_set": start_set, "duration_s": float(duration), "run_in_s": float(run_in_s),
              "start_mode": env.start, "catalog_hash": cat.content_hash, "policies": list(policies),
              "track_options": {"usage_lat": env.usage_lat, "usage_lon": env.usage_lon},
              "track_options_from": "catalog certification" if certified else "environment",
              "perturbation": None if perturb is None else {**perturb.to_dict(), "content_hash": perturb.content_hash},
              "tracks": {}}
    # every track loads and has its points before any lap is driven
    points = {t: start_points(ref, starts, start_set) for t, ref in zip(env.tracks, load_references(env))}
    calls = [(dict(policies), cat, env, track, i, float(duration), float(run_in_s), int(seed),
              str(out / Path(str(track)).stem / f"start_{i}"), perturb) for track, pts in points.items() for i in pts]
    logger.info("evaluate: %d starts x (%d policies, untrained, %d sets, expert) on %s (%d worker(s))", len(calls),
                len(policies), len(cat), executor, int(workers))
    done = iter(map_calls(_start_row, calls, executor=executor, workers=int(workers), address=address))
    for track, pts in points.items():
        rows = [next(done) for _ in pts]
        for r in rows:
            logger.info("evaluate %s from point %d: %s", track, r["start_index"], ", ".join(
                f"{n} {v:+.2f} %" for n, v in r["exclusive_hv_pct"].items() if not n.startswith("set_")))
        result["tracks"][str(track)] = track_summary(rows, policies)
    if len(points) > 1:
        result["across_tracks"] = circuits_above(result)
    path = out / "evaluation.json"
    path.write_text(json.dumps(result, indent=1) + "\n")
    plot_intervals(result, out / "evaluation_intervals.png")
    return path


def track_summary(rows: list[dict], policies) -> dict:
    """One track's starts: each run's mean exclusive hypervolume and the paired differences to ``rule`` and
    ``untrained``, each with its interval (:func:`mean_interval`)."""
    names = [n for n in (*policies, "untrained") if all(n in r["exclusive_hv_pct"] for r in rows)]
    summary = {n: mean_interval([r["exclusive_hv_pct"][n] for r in rows]) for n in names}
    diffs = {}
    for base in ("rule", "untrained"):
        for n in policies:
            if n != base and base in names and n in names:
                diffs[f"{n} - {base}"] = mean_interval([r["exclusive_hv_pct"][n] - r["exclusive_hv_pct"][base]
                                                        for r in rows])
    return {"per_start": rows, "exclusive_hv_pct": summary, "paired_differences": diffs}


def circuits_above(result: dict) -> dict:
    """Per policy (other than ``rule``): the tracks on which its paired differences to the rule (where there is
    one) and to the untrained net both have a 95 % interval above 0, ``k`` of ``n``, and the sentence that
    says so. A track with fewer than 3 starts has no interval and does not count."""
    tracks = result["tracks"]
    out = {}
    for name in result["policies"]:
        if name == "rule":
            continue
        bases = [b for b in ("rule", "untrained") if any(f"{name} - {b}" in r["paired_differences"]
                                                         for r in tracks.values())]
        above = [t for t, r in tracks.items()
                 if bases and all((r["paired_differences"].get(f"{name} - {b}") or {}).get("low") is not None
                                  and r["paired_differences"][f"{name} - {b}"]["low"] > 0 for b in bases)]
        line = (f"{name} above {' and '.join(bases)} (interval > 0) on {len(above)} of {len(tracks)} circuits"
                + (f": {', '.join(above)}" if above else ""))
        out[name] = {"above": above, "k": len(above), "n": len(tracks), "versus": bases, "line": line}
    return out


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
        ax.set_title(f"{t}: {result['starts']} {result.get('start_set', 'report')} starts, "
                     f"{result.get('run_in_s', 0.0):g} s run-in", fontsize=9)
        ax.set_ylabel("exclusive hypervolume [% of front]")
    save_figure(fig, path)
    return path
