"""Fitting the group rule (:mod:`wmpc_fmi.rl.rule`): the fixed-set laps it picks from, the per-group lap
statistics, and the sweep over the cost weight ``w``. This is evaluation code (it drives laps); the rule
itself, what a policy user loads, lives in :mod:`wmpc_fmi.rl.rule` and imports none of it.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import logging
import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from ..common.files import portable_path
from ..mpc.catalog import Catalog
from ..mpc.profile import profile_for
from ..track.segments import paper_groups
from .config import EnvOptions
from .evaluate import drive, front_analysis, summarize_run
from .observation import PolicyError
from .policy import ConstantPolicy
from .rule import GROUPS, LOOKAHEAD_S, GroupRulePolicy, LapStatistics, check_weight
from .switching import SwitchingLoop, env_evaluation_version

logger = logging.getLogger(__name__)


def sample_groups(ref, s) -> np.ndarray:
    """``(n,)`` int8 group (1 curve, 0 straight) of the reference point at or before each arc length ``s``."""
    groups = paper_groups(ref.s, ref.psi, ref.v)
    s = np.asarray(s, float)
    if ref.closed:
        s = np.mod(s, float(ref.length))
    i = np.clip(np.searchsorted(ref.s, s, side="right") - 1, 0, ref.n_points - 1)
    return groups[i]


def _lap_env(catalog: Catalog, track, *, profile, duration: float, start_index: int, env_options, references=None):
    base = env_options or EnvOptions()
    opts = dataclasses.replace(base, tracks=(str(track),), random_start=False, start_index=int(start_index),
                               episode_length=int(math.ceil(duration / base.switching_time)) + 1,
                               profile=profile if profile is not None else base.profile)
    return SwitchingLoop(opts, catalog, references=references)


def _version(catalog: Catalog, tracks: Sequence[str], profile: str, env_options: EnvOptions | None) -> dict:
    """The evaluation version of the fitting laps (the environment's tracks, usage and profile)."""
    opts = dataclasses.replace(env_options or EnvOptions(), tracks=tuple(str(t) for t in tracks), profile=profile)
    return env_evaluation_version(opts, catalog)


def fixed_set_laps(catalog: Catalog, track, *, profile: str | None = None, duration: float = 110.0,
                   start_index: int = 0, env_options: EnvOptions | None = None) -> tuple[object, list]:
    """Drive every set of ``catalog`` as a nominal NMPC on ``track`` (the evaluation's loop and start).

    Returns:
        ``(reference, traces)``: the track's reference and one :class:`~wmpc_fmi.rl.evaluate.RunTrace` per
        set, named ``set_KK``, kind ``nominal``.
    """
    env = _lap_env(catalog, track, profile=profile, duration=duration, start_index=start_index,
                   env_options=env_options)
    try:
        traces = [drive(env, ConstantPolicy(k), name=f"set_{k:02d}", kind="nominal", duration=duration,
                        start_index=start_index) for k in range(len(catalog))]
        return env.references[0], traces
    finally:
        env.close()


def lap_statistics(catalog: Catalog, tracks: Sequence[str], *, profile: str | None = None, duration: float = 110.0,
                   start_index: int = 0, env_options: EnvOptions | None = None,
                   traces: Mapping | None = None) -> LapStatistics:
    """Per-group sample statistics of the fixed-set laps on ``tracks`` (see :class:`LapStatistics`).

    Args:
        traces: already driven laps ``{track: (reference, traces)}`` (:func:`fixed_set_laps`); the
            others are driven here.
    """
    if not tracks:
        raise PolicyError("group rule: at least one training track is needed")
    prof = profile_for(catalog, profile).name
    n = len(catalog)
    sums = np.zeros((3, n, 2))  # count, sum lat^2, sum vel^2
    completed = np.ones(n, bool)
    laps = {}
    for track in tracks:
        if traces is not None and track in traces:
            ref, runs = traces[track]
        else:
            logger.info("group rule: %d fixed-set laps of %.0f s on %s (%s profile)", n, duration, track, prof)
            ref, runs = fixed_set_laps(catalog, track, profile=prof, duration=duration, start_index=start_index,
                                       env_options=env_options)
        laps[str(track)] = [summarize_run(r) for r in runs]
        for k, tr in enumerate(runs):
            completed[k] &= bool(tr.completed)
            g = sample_groups(ref, tr.s)
            for col, code in enumerate(GROUPS):
                m = g == code
                sums[:, k, col] += (np.count_nonzero(m), np.sum(np.square(tr.lat_dev[m])),
                                    np.sum(np.square(tr.vel_dev[m])))
    with np.errstate(invalid="ignore", divide="ignore"):
        lat2, vel2 = sums[1] / sums[0], sums[2] / sums[0]
    return LapStatistics(tuple(str(t) for t in tracks), prof, float(duration), int(start_index), catalog.content_hash,
                         sums[0], lat2, vel2, completed, laps)


def fit_rule(catalog: Catalog, tracks: Sequence[str], w: float, *, profile: str | None = None,
             duration: float = 110.0, start_index: int = 0, env_options: EnvOptions | None = None,
             lookahead: float = LOOKAHEAD_S) -> GroupRulePolicy:
    """Drive the fixed-set laps on ``tracks`` (:func:`lap_statistics`) and pick per group
    (:meth:`GroupRulePolicy.from_statistics`)."""
    check_weight(w)
    stats = lap_statistics(catalog, tracks, profile=profile, duration=duration, start_index=start_index,
                           env_options=env_options)
    version = _version(catalog, tracks, stats.profile, env_options)
    return GroupRulePolicy.from_statistics(stats, w, catalog, lookahead=lookahead, evaluation_version=version)


def sweep(catalog: Catalog, tracks: Sequence[str], eval_track: str, weights: Sequence[float], *,
          out_dir: str | Path, profile: str | None = None, duration: float = 110.0, start_index: int = 0,
          env_options: EnvOptions | None = None, lookaheads: Sequence[float] = (LOOKAHEAD_S,)) -> dict:
    """Fit the rule on ``tracks`` for each ``w`` of ``weights`` and measure it on ``eval_track`` against the
    catalog's nominal front (the evaluation's reference point, 1.2 x each metric's worst nominal value).

    The fixed-set laps are driven once per track; when ``eval_track`` is a training track its nominal points
    are those same laps (same start and duration as the evaluation). Rules with the same picks and lookahead
    share one lap. Several ``lookaheads`` [s] give one rule per (lookahead, w).

    Writes ``results.csv`` (nominal and rule rows), ``sweep.csv`` (one row per rule), ``summary.json`` and
    ``rule_w<W>.json`` (``rule_w<W>_la<L>.json`` with several lookaheads) per rule into ``out_dir``.

    Returns:
        The summary dict (``rules``: per w its picks, point and exclusive hypervolume).
    """
    weights = [check_weight(w, "--w") for w in weights]
    if not weights or not lookaheads:
        raise PolicyError("sweep: at least one --w and one --lookahead are needed")
    for la in lookaheads:
        if not (math.isfinite(la) and la >= 0):
            raise PolicyError(f"--lookahead {la!r}: must be a finite number of seconds >= 0")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    cache = {}
    for track in dict.fromkeys([*tracks, eval_track]):
        logger.info("sweep: %d fixed-set laps on %s", len(catalog), track)
        cache[track] = fixed_set_laps(catalog, track, profile=profile, duration=duration, start_index=start_index,
                                      env_options=env_options)
    stats = lap_statistics(catalog, tracks, profile=profile, duration=duration, start_index=start_index,
                           env_options=env_options, traces=cache)
    ref, nominal = cache[eval_track]
    rows = [summarize_run(r) for r in nominal]
    env = _lap_env(catalog, eval_track, profile=stats.profile, duration=duration, start_index=start_index,
                   env_options=env_options, references=[ref])
    driven, rules = {}, []
    try:
        for la, w in ((la, w) for la in lookaheads for w in weights):
            rule = GroupRulePolicy.from_statistics(stats, w, catalog, lookahead=la,
                                                   evaluation_version=_version(catalog, tracks, stats.profile, env_options))
            name = f"rule_w{w:g}" + (f"_la{la:g}" if len(lookaheads) > 1 else "")
            rule.save(out / f"{name}.json")
            key = (rule.picks["curve"], rule.picks["straight"], float(la))
            if key not in driven:
                logger.info("sweep: w %g lookahead %g s picks %s on %s", w, la, rule.picks, eval_track)
                driven[key] = summarize_run(drive(env, rule, name=name, kind="rule", duration=duration,
                                                  start_index=start_index))
            rows.append({**driven[key], "name": name})
            rules.append((w, name, rule))
    finally:
        env.close()
    front = front_analysis(rows)
    summary = {"catalog_hash": catalog.content_hash, "catalog_source": portable_path(catalog.source), "profile": stats.profile,
               "tracks": list(tracks), "eval_track": eval_track, "duration_s": duration, "start_index": start_index,
               "front": front["front"], "ref_point": front["ref_point"], "hv_front": front["hv_front"], "rules": []}
    for w, name, rule in rules:
        p = front["policies"][name]
        summary["rules"].append({"w": w, "lookahead_s": rule.lookahead, "curve": rule.picks["curve"], "straight": rule.picks["straight"],
                                 **{k: p[k] for k in ("rms_lat_m", "rms_vel_mps", "completed", "exclusive_hv_pct",
                                                      "dominated_by")}})
    (out / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")
    for fname, table in (("results.csv", rows), ("sweep.csv", summary["rules"])):
        with (out / fname).open("w", newline="") as fh:
            wr = csv.DictWriter(fh, fieldnames=list(table[0]))
            wr.writeheader()
            for r in table:
                wr.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})
    return summary
