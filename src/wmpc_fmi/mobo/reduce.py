"""Reduction of the Pareto fronts to the catalog A (Algorithm 2 of the paper).

Per segment group: (1) the Pareto front of the feasible trials, (2) min–max normalised, (3) the minimum of
each objective kept, (4) k-means on the normalised front for the remaining sets, each centre replaced by
the evaluated Pareto point nearest to it (so every entry is a θ that was run and found feasible); then the
groups are merged (a θ chosen by both keeps both origins) and the default set is the best trade-off, the
set nearest to the utopia point of its group's normalised front.
"""

from __future__ import annotations

import hashlib
import logging
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..common.files import portable_path
from ..errors import ConfigError
from .evaluate import GROUPS, OBJECTIVES

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class ReduceOptions:
    """Options of :func:`reduce_trials`.

    Attributes:
        per_group: sets kept per group (``n_A`` of Algorithm 2 per group), including the per-objective minima.
        seed: seed of the k-means initialisation.
        kmeans_iter: k-means iterations.
    """

    per_group: int = 15
    seed: int = 0
    kmeans_iter: int = 50

    def __post_init__(self):
        if int(self.per_group) < len(OBJECTIVES):
            raise ConfigError(f"--per-group must be >= {len(OBJECTIVES)} (one per objective minimum), got {self.per_group}")
        if int(self.kmeans_iter) < 1:
            raise ConfigError(f"kmeans_iter must be >= 1, got {self.kmeans_iter}")


def pareto_indices(J: np.ndarray) -> np.ndarray:
    """Indices of the non-dominated rows of ``J`` ``(n, m)`` (minimisation; duplicates kept once)."""
    from .optimizer import pareto_mask

    if len(J) == 0:
        return np.zeros(0, int)
    idx = np.flatnonzero(pareto_mask(J).numpy())
    _, first = np.unique(np.round(J[idx], 12), axis=0, return_index=True)
    return idx[np.sort(first)]


def reduce_front(J: np.ndarray, n_keep: int, seed: int = 0, iters: int = 50) -> list[int]:
    """Algorithm 2 on one front: indices (into ``J``) of at most ``n_keep`` representative points.

    Args:
        J: ``(n, m)`` objectives of the Pareto points (minimisation).
        n_keep: number of points to keep.
        seed: k-means seed.
        iters: k-means iterations.

    Returns:
        Indices into ``J``: first the per-objective minima, then the points nearest to the k-means
        centres (no duplicates; all points if ``n <= n_keep``).
    """
    from scipy.cluster.vq import kmeans2

    n, m = J.shape
    if n <= n_keep:
        return list(range(n))
    # 1. min-max normalise
    lo, hi = J.min(0), J.max(0)
    P = (J - lo) / np.where(hi > lo, hi - lo, 1.0)
    # 2. per-objective minima
    chosen: list[int] = []
    for i in range(m):
        k = int(np.argmin(P[:, i]))
        if k not in chosen:
            chosen.append(k)
    # 3. k-means representatives: the evaluated point nearest each centre, taking the next nearest unused one
    n_clusters = n_keep - len(chosen)
    if n_clusters > 0:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # an empty cluster only means fewer distinct centres
            centres, _ = kmeans2(P, n_clusters, iter=int(iters), minit="++", seed=np.random.default_rng(seed))
        for c in centres:
            order = np.argsort(np.linalg.norm(P - c, axis=1))
            for k in order:
                if int(k) not in chosen:
                    chosen.append(int(k))
                    break
    return chosen


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def reduce_trials(trials: list[dict], opts: ReduceOptions = ReduceOptions(), *, provenance: dict | None = None):
    """Build the catalog from MOBO trials.

    Args:
        trials: trial records (``theta``, ``J`` per group, ``feasible``), as in ``trials.jsonl``.
        opts: reduction options.
        provenance: merged into the catalog's provenance.

    Returns:
        ``(catalog, info)``: the :class:`~wmpc_fmi.mpc.catalog.Catalog` and, per group, the trial indices of
        its front and of the chosen sets.

    Raises:
        ConfigError: no feasible trial.
    """
    from ..mpc.catalog import Catalog

    feas = [t for t in trials if t.get("feasible")]
    if not feas:
        raise ConfigError("no feasible trial to build a catalog from")
    theta = np.array([t["theta"] for t in feas], float)
    order: list[int] = []  # indices into feas, in catalog order
    origin: dict[int, list[str]] = {}
    info, utopia_dist = {}, {}
    for g in GROUPS:
        J = np.array([t["J"][g] for t in feas], float)
        front = pareto_indices(J)
        pick = [int(front[i]) for i in reduce_front(J[front], int(opts.per_group), opts.seed, opts.kmeans_iter)]
        info[g] = {"front": [feas[i]["trial"] for i in front], "chosen": [feas[i]["trial"] for i in pick]}
        lo, hi = J[front].min(0), J[front].max(0)
        for i in pick:
            if i not in origin:
                order.append(i)
                origin[i] = []
            origin[i].append(g)
            d = float(np.linalg.norm((J[i] - lo) / np.where(hi > lo, hi - lo, 1.0)))
            utopia_dist[i] = min(utopia_dist.get(i, np.inf), d)
    default = int(np.argmin([utopia_dist[i] for i in order]))
    objectives = tuple({"trial": int(feas[i]["trial"]),
                        **{g: {OBJECTIVES[0]: float(feas[i]["J"][g][0]), OBJECTIVES[1]: float(feas[i]["J"][g][1])}
                           for g in GROUPS}} for i in order)
    prov = {"method": "Algorithm 2 (per-objective minima + k-means representatives)",
            "per_group": int(opts.per_group), "seed": int(opts.seed), "n_trials": len(trials),
            "n_feasible": len(feas), "fronts": {g: len(info[g]["front"]) for g in GROUPS}, **(provenance or {})}
    cat = Catalog(theta[order], default, tuple("+".join(origin[i]) for i in order), objectives, prov)
    return cat, info


def run_evaluation_version(run_dir: Path, trials: list[dict]) -> dict:
    """``{"evaluation_version": ..., "trial_eval_versions": {id: count}}`` of a run folder: the version its
    ``summary.json`` records when every trial carries that version's id, else ``None`` (trials recorded before
    versions were, ``"None"`` in the counts, or a run that mixes two evaluations)."""
    import json

    from .run import SUMMARY

    counts: dict[str, int] = {}
    for t in trials:
        counts[str(t.get("eval_version"))] = counts.get(str(t.get("eval_version")), 0) + 1
    stored = None
    if (run_dir / SUMMARY).is_file():
        stored = json.loads((run_dir / SUMMARY).read_text()).get("evaluation_version")
    same = stored is not None and set(counts) == {stored.get("id")}
    return {"evaluation_version": stored if same else None, "trial_eval_versions": counts}


def reduce_run(run_dir: str | Path, opts: ReduceOptions = ReduceOptions(), *, provenance: dict | None = None):
    """:func:`reduce_trials` on a run folder, with the config and the trial file's SHA-256 in the provenance
    (and ``provenance``, e.g. the command line).

    Raises:
        ConfigError: not a run folder, or no feasible trial.
    """
    import yaml

    from .run import CONFIG, TRIALS, load_trials

    run_dir = Path(run_dir)
    trials = load_trials(run_dir)
    cfg_path = run_dir / CONFIG
    config = yaml.safe_load(cfg_path.read_text()) if cfg_path.exists() else None
    prov = {"run": portable_path(run_dir), "trials_file": TRIALS, "trials_sha256": _sha256(run_dir / TRIALS),
            "config": config, **run_evaluation_version(run_dir, trials), **(provenance or {})}
    return reduce_trials(trials, opts, provenance=prov)
