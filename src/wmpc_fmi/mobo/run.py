"""A MOBO run that survives being killed: Algorithm 1 of the paper, batch by batch, checkpointed.

Run folder::

    config.yaml          the configuration the run uses (after the SMOKE_TEST merge)
    proposals.jsonl      one line per batch, written before it is evaluated: its θ (unit cube), the group
                         it was chosen for, the method and the optimiser's timing
    trials.jsonl         one line per finished evaluation, appended and flushed at once
    optimizer_state.pt   the models' hyper-parameters after the last proposal (warm starts on resume)
    summary.json         hypervolume history (per evaluation and wall time), cost breakdown

Batch 0 is the Sobol design of ``n_initial`` points; batch ``b >= 1`` has ``batch_size`` points chosen for
group ``GROUPS[(b - 1) % 2]`` (the groups alternate). A batch is proposed only when every earlier batch is
complete, from the trials in trial-id order, with a seed derived from the run seed and the batch number, so
the same seed gives the same run. ``resume`` reads both files, evaluates the members of the last proposed
batch that have no trial yet, and carries on.
"""

from __future__ import annotations

import json
import logging
import os
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import ConfigError
from .config import MoboConfig, Strategy
from .evaluate import GROUPS

logger = logging.getLogger(__name__)

TRIALS = "trials.jsonl"
PROPOSALS = "proposals.jsonl"
STATE = "optimizer_state.pt"
CONFIG = "config.yaml"
SUMMARY = "summary.json"


# ------------------------------------------------------------------------------------------ files
def read_jsonl(path: Path) -> list[dict]:
    """Records of a JSON-lines file; a torn last line (the run was killed while writing it) is dropped."""
    if not path.exists():
        return []
    out = []
    lines = path.read_text().splitlines()
    for i, line in enumerate(lines):
        if not line.strip():
            continue
        try:
            out.append(json.loads(line))
        except json.JSONDecodeError as exc:
            if i == len(lines) - 1:
                logger.warning("%s: dropping a torn last line", path)
                continue
            raise ConfigError(f"{path}:{i + 1}: not valid JSON: {exc}") from exc
    return out


def _append(path: Path, record: dict) -> None:
    with path.open("a") as fh:
        fh.write(json.dumps(record) + "\n")
        fh.flush()
        os.fsync(fh.fileno())


def _repair_tail(path: Path) -> None:
    """Cut a torn last line so that appends start on a fresh line."""
    if not path.exists():
        return
    data = path.read_bytes()
    if data and not data.endswith(b"\n"):
        path.write_bytes(data[: data.rfind(b"\n") + 1])


_TRIAL_KEYS = ("trial", "batch", "x", "theta", "J", "feasible")


def check_trials(records: list[dict], path) -> list[dict]:
    """Check trial records (keys, shapes, groups, no repeated id).

    Raises:
        ConfigError: a record lacks a key or has a malformed value; names the file, line and field.
    """
    seen = {}
    for n, r in enumerate(records, 1):
        where = f"{path}: record {n}"
        if not isinstance(r, dict):
            raise ConfigError(f"{where}: expected a JSON object, got {type(r).__name__}")
        missing = [k for k in _TRIAL_KEYS if k not in r]
        if missing:
            raise ConfigError(f"{where}: missing key(s) {missing} (a trial has {list(_TRIAL_KEYS)})")
        if isinstance(r["trial"], bool) or not isinstance(r["trial"], int) or r["trial"] < 0:
            raise ConfigError(f"{where}: trial={r['trial']!r} is not a non-negative integer")
        for k in ("x", "theta"):
            if not isinstance(r[k], list) or len(r[k]) != 7:
                raise ConfigError(f"{where}: '{k}' must be a list of 7 numbers, got {r[k]!r}")
        if not isinstance(r["J"], dict) or any(not isinstance(r["J"].get(g), list) or len(r["J"][g]) != 2
                                                for g in GROUPS):
            raise ConfigError(f"{where}: 'J' must map {list(GROUPS)} to [J0, J1], got {r['J']!r}")
        if r["trial"] in seen:
            raise ConfigError(f"{where}: trial {r['trial']} repeats record {seen[r['trial']]}")
        seen[r["trial"]] = n
    return records


def load_trials(run_dir: str | Path) -> list[dict]:
    """The trials of a run folder, sorted by trial id.

    Raises:
        ConfigError: no trial file in ``run_dir``, or a malformed line or record.
    """
    path = Path(run_dir) / TRIALS
    if not path.exists():
        raise ConfigError(f"{run_dir}: no {TRIALS} (not a MOBO run folder)")
    return sorted(check_trials(read_jsonl(path), path), key=lambda r: r["trial"])


# ------------------------------------------------------------------------------------------ helpers
def unnormalize(x: np.ndarray, bounds: np.ndarray) -> np.ndarray:
    """θ in natural units from ``x`` ``(..., 7)`` in the unit cube of ``bounds`` ``(7, 2)``."""
    return bounds[:, 0] + np.clip(x, 0.0, 1.0) * (bounds[:, 1] - bounds[:, 0])


def group_of_batch(b: int) -> str | None:
    """The segment group batch ``b`` is chosen for (``None`` for the initial design)."""
    return None if b == 0 else GROUPS[(b - 1) % len(GROUPS)]


def batch_seed(seed: int, b: int) -> int:
    return int(seed) * 100_003 + int(b)


def trial_id(cfg: MoboConfig, b: int, slot: int) -> int:
    return slot if b == 0 else cfg.budget.n_initial + (b - 1) * cfg.budget.batch_size + slot


def data_arrays(trials: list[dict]):
    """``X`` ``(n, 7)`` unit cube, ``J`` ``{group: (n, 2)}`` (NaN where infeasible), ``feasible`` ``(n,)``."""
    X = np.array([t["x"] for t in trials], float).reshape(-1, 7)
    feas = np.array([bool(t["feasible"]) for t in trials])
    J = {}
    for g in GROUPS:
        a = np.array([t["J"][g] for t in trials], float).reshape(-1, 2)
        a[~feas] = np.nan
        J[g] = a
    return X, J, feas


def hypervolumes(trials: list[dict], ref_point: dict) -> dict:
    """Hypervolume per group of the feasible trials."""
    from .optimizer import hypervolume

    if not trials:
        return {g: 0.0 for g in GROUPS}
    _, J, feas = data_arrays(trials)
    return {g: hypervolume(J[g][feas], ref_point[g]) for g in GROUPS}


def hypervolume_history(trials: list[dict], ref_point: dict) -> dict:
    """Hypervolume per group after each trial (trials in trial-id order) and the run time at each."""
    from .optimizer import hypervolume

    _, J, feas = data_arrays(trials)
    out = {"evaluations": list(range(1, len(trials) + 1)), "t_run_s": [t.get("t_run", float("nan")) for t in trials]}
    for g in GROUPS:
        hv, pts = [], []
        for i in range(len(trials)):
            if feas[i]:
                pts.append(J[g][i])
            hv.append(hypervolume(np.array(pts), ref_point[g]) if pts else 0.0)
        out[g] = hv
    return out


def versus(run: list[dict], baseline: list[dict], ref_point: dict, *, at=(50, 100, 250, 500, 1000, 2000),
           workers: int = 2, same_load: bool = True) -> dict:
    """Hypervolume per group of two runs at equal evaluations and at equal wall time.

    Equal evaluations: the first ``n`` trials of each (in trial order) for each ``n`` of ``at`` that both
    reached. Equal wall time: the run's measured time (``t_run``: evaluations and its optimiser) against the
    baseline's evaluation time spread over ``workers`` processes (the sum of its ``eval_s`` / ``workers``,
    no optimiser: what a Sobol baseline costs on the run's workers). With ``same_load`` the baseline's
    evaluation times are first scaled by the ratio of the two runs' times on the θ both evaluated (the shared
    initial design), so a baseline that ran on a busier or quieter machine is timed as if under the run's load.

    Returns:
        ``{"evaluations": [{n, run: {group: hv}, baseline: {group: hv}}], "wall": [{t_s, n_run, n_baseline, ...}]}``.
    """
    run = sorted(run, key=lambda r: r["trial"])
    baseline = sorted(baseline, key=lambda r: r["trial"])
    out = {"evaluations": [], "wall": [], "workers": int(workers)}
    for n in at:
        if n <= min(len(run), len(baseline)):
            out["evaluations"].append({"n": int(n), "run": hypervolumes(run[:n], ref_point),
                                       "baseline": hypervolumes(baseline[:n], ref_point)})
    t_run = np.array([float(r.get("t_run", np.nan)) for r in run])
    scale = 1.0
    if same_load:
        mine = {tuple(np.round(r["x"], 9)): float(r.get("eval_s", np.nan)) for r in run}
        pairs = [(mine[k], float(r.get("eval_s", np.nan))) for r in baseline
                 if (k := tuple(np.round(r["x"], 9))) in mine]
        pairs = [(a, b) for a, b in pairs if np.isfinite(a) and np.isfinite(b) and b > 0]
        if pairs:
            scale = sum(a for a, _ in pairs) / sum(b for _, b in pairs)
        out["load_scale"] = {"shared_trials": len(pairs), "factor": round(scale, 4)}
    t_base = scale * np.cumsum([float(r.get("eval_s", 0.0)) for r in baseline]) / max(int(workers), 1)
    for n in at:
        if n > len(run) or not np.isfinite(t_run[n - 1]):
            continue
        t = float(np.nanmax(t_run[:n]))
        m = int(np.searchsorted(t_base, t, side="right"))
        if m > len(baseline) or (m == len(baseline) and t_base[-1] < t):
            continue  # the baseline did not last that long
        out["wall"].append({"t_s": round(t, 1), "n_run": int(n), "n_baseline": m,
                            "run": hypervolumes(run[:n], ref_point), "baseline": hypervolumes(baseline[:m], ref_point)})
    return out


# ------------------------------------------------------------------------------------------ the run
@dataclass(frozen=True)
class RunResult:
    """Outcome of :func:`run_mobo`: the folder, trial count, hypervolumes and cost breakdown [s]."""

    run_dir: Path
    n_trials: int
    hypervolume: dict
    timing: dict


class _StopAfter(Exception):
    """Raised by the test hook ``stop_after`` to imitate a run killed mid-batch."""


#: keys of a configuration that say how the loop runs, not what it optimises: a run may be resumed with others
RUN_ONLY_KEYS = ("pipeline", "worker_nice", "workers")


def _config_text(cfg: MoboConfig) -> str:
    import yaml

    return yaml.safe_dump(cfg.raw, sort_keys=True)


def _same_problem(text_a: str, text_b: str) -> bool:
    """Whether two stored configurations describe the same optimisation (:data:`RUN_ONLY_KEYS` aside)."""
    import yaml

    def problem(text: str) -> dict:
        return {k: v for k, v in (yaml.safe_load(text) or {}).items() if k not in RUN_ONLY_KEYS}

    return problem(text_a) == problem(text_b)


def _save_state(opt, path: Path, b: int) -> None:
    import torch

    tmp = path.with_suffix(".tmp")
    torch.save({"after_batch": b, "objectives": opt._obj_state, "classifier": opt._clf_state,
                "n_proposals": opt._n_proposals}, tmp)
    return tmp


def _load_state(opt, run_dir: Path, last_batch: int) -> None:
    import torch

    path, tmp = run_dir / STATE, (run_dir / STATE).with_suffix(".tmp")
    for p in (tmp, path):
        if p.exists():
            try:
                st = torch.load(p, weights_only=False)
            except (OSError, RuntimeError, EOFError) as exc:
                logger.warning("%s unreadable (%s); models start cold", p, exc)
                continue
            if st.get("after_batch") == last_batch or p == path:
                opt._obj_state, opt._clf_state = st["objectives"], st["classifier"]
                opt._n_proposals = st["n_proposals"]
                if p == tmp:
                    os.replace(tmp, path)
                return


def run_mobo(cfg: MoboConfig, run_dir: str | Path, *, resume: bool = False, workers: int | None = None,
             executor: str = "local", address: str | None = None, progress: bool = True,
             stop_after: int | None = None) -> RunResult:
    """Run (or resume) the optimisation described by ``cfg`` in ``run_dir``.

    Args:
        cfg: the configuration.
        run_dir: the run folder (created).
        resume: continue the run in ``run_dir``; without it a folder that already holds trials is an error.
        workers: evaluation processes (default ``cfg.workers``, else CPU cores).
        executor: ``"local"`` or ``"ray"``.
        address: Ray cluster address.
        progress: show a tqdm bar.
        stop_after: test hook: stop (as if killed) after this many evaluations of this session.

    Returns:
        The :class:`RunResult`.

    Raises:
        ConfigError: the folder holds another run (different config) or, without ``resume``, any run; with
            ``resume``, no run.
    """
    import torch

    from .executor import make_executor
    from .optimizer import MoboOptimizer, sobol_points

    run_dir = Path(run_dir)
    cfg_path, trials_path, props_path = run_dir / CONFIG, run_dir / TRIALS, run_dir / PROPOSALS
    if resume and not (trials_path.is_file() or props_path.is_file()):  # (a committed run may keep only its trials)
        raise ConfigError(f"--resume: {run_dir} holds no run to resume (no {TRIALS} or {PROPOSALS}); drop --resume "
                          "to start one there")
    run_dir.mkdir(parents=True, exist_ok=True)
    text = _config_text(cfg)
    if cfg_path.exists() and (trials_path.exists() or props_path.exists()):
        if not resume:
            raise ConfigError(f"{run_dir}: holds a run already; pass --resume to continue it or choose another --out")
        if not _same_problem(cfg_path.read_text(), text):
            raise ConfigError(f"{run_dir}: was started with a different configuration ({cfg_path}); "
                              f"resume it with that configuration or choose another --out")
    cfg_path.write_text(text)
    from .evaluate import settings_version

    version = settings_version(cfg.evaluation, cfg.track_options)
    for p in (trials_path, props_path):
        _repair_tail(p)
    trials = {r["trial"]: r for r in check_trials(read_jsonl(trials_path), trials_path)}
    others = sorted({str(r.get("eval_version")) for r in trials.values()} - {version["id"]})
    if others:
        logger.warning("%s: %d trial(s) were scored under another evaluation version (%s; today's %s): the run "
                       "mixes two evaluations (wmpc mobo recheck says how far they differ)", run_dir,
                       sum(str(r.get("eval_version")) in others for r in trials.values()), ", ".join(others),
                       version["id"])
    proposals = {r["batch"]: r for r in read_jsonl(props_path)}
    bud = cfg.budget
    n_batches = 1 + bud.n_iterations
    total = bud.total
    opt = MoboOptimizer(cfg.optimizer)
    if proposals:
        _load_state(opt, run_dir, max(proposals))
    t_offset = max([r.get("t_run", 0.0) for r in trials.values()] + [r.get("t_run", 0.0) for r in proposals.values()]
                   + [0.0])
    t_start = time.perf_counter()

    def now() -> float:
        return t_offset + time.perf_counter() - t_start

    torch.set_num_threads(int(cfg.optimizer.threads))
    sobol_all = None
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=total, initial=len(trials), desc=f"mobo {cfg.name}", unit="eval", dynamic_ncols=True)

    def show():
        if bar is None:
            return
        done = list(trials.values())
        hv = hypervolumes(sorted(done, key=lambda r: r["trial"]), cfg.optimizer.ref_point)
        fs = np.mean([r["feasible"] for r in done]) if done else 0.0
        bar.set_postfix_str(f"feasible {100 * fs:.0f}% hv curve {hv['curve']:.4f} straight {hv['straight']:.4f}")

    show()
    n_session = 0
    ex = None

    def compute(b: int, done: list[dict], pending):
        """The proposal of batch ``b`` from ``done`` (Sobol for batch 0 and the Sobol strategy)."""
        nonlocal sobol_all
        q = bud.n_initial if b == 0 else bud.batch_size
        t0 = time.perf_counter()
        group = group_of_batch(b)
        if b == 0 or cfg.strategy is Strategy.SOBOL:
            if sobol_all is None:
                sobol_all = sobol_points(total, 7, cfg.seed).numpy()
            start = 0 if b == 0 else bud.n_initial + (b - 1) * bud.batch_size
            Xb, method, timing, values = sobol_all[start:start + q], "sobol", {}, None
        else:
            X, J, feas = data_arrays(done)
            p = opt.propose(X, J[group], feas, group, q, batch_seed(cfg.seed, b), pending=pending)
            Xb, method, timing, values = p.X.numpy(), p.method, p.timing, p.acq_values
        timing = {**timing, "propose": time.perf_counter() - t0}
        return {"batch": b, "group": group, "method": method, "x": np.asarray(Xb, float).tolist(),
                "timing": {k: round(v, 4) for k, v in timing.items()}, "acq_values": values,
                "seed": batch_seed(cfg.seed, b), **({"pipelined": True} if pending is not None else {})}

    def commit(prop: dict, waited: float) -> dict:
        b = prop["batch"]
        prop = {**prop, "timing": {**prop["timing"], "wait": round(waited, 4)}, "t_run": round(now(), 3)}
        tmp = _save_state(opt, run_dir / STATE, b) if b > 0 else None
        _append(props_path, prop)
        if tmp is not None:
            os.replace(tmp, run_dir / STATE)
        proposals[b] = prop
        return prop

    def batch_x(b: int) -> list:
        """The points of batch ``b``: its proposal's, else (a run folder holding only its trial file, as
        committed) those of its trials, in slot order."""
        if b in proposals:
            return proposals[b]["x"]
        return [r["x"] for r in sorted((r for r in trials.values() if r["batch"] == b), key=lambda r: r["slot"])]

    # pipeline: batch b+1 is proposed in a thread while batch b is evaluated, from the trials of the batches
    # before b and with b's points pending - the same data whenever it runs, so a resumed run proposes the same
    pool = ahead = None
    if cfg.pipeline and cfg.strategy is Strategy.MOBO:
        from concurrent.futures import ThreadPoolExecutor

        pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="mobo-propose")
    try:
        for b in range(n_batches):
            q = bud.n_initial if b == 0 else bud.batch_size
            ids = [trial_id(cfg, b, j) for j in range(q)]
            if all(i in trials for i in ids):
                continue
            prop = proposals.get(b)
            # 1. propose the batch (once; a proposed batch is kept across restarts)
            if prop is None:
                t0 = time.perf_counter()
                if ahead is not None and ahead[0] == b:
                    fresh = ahead[1].result()
                else:
                    done = [trials[i] for i in sorted(trials)]
                    pending = None
                    if pool is not None and b >= 2:  # the pipelined rule, also when the thread did not run
                        done = [r for r in done if r["batch"] <= b - 2]
                        pending = batch_x(b - 1)
                    fresh = compute(b, done, pending)
                prop = commit(fresh, time.perf_counter() - t0)
            ahead = None
            if pool is not None and 1 <= b < n_batches - 1 and (b + 1) not in proposals:
                done = [trials[i] for i in sorted(trials) if trials[i]["batch"] <= b - 1]
                ahead = (b + 1, pool.submit(compute, b + 1, done, prop["x"]))
            # 2. evaluate the members that have no trial yet, appending each as it finishes
            if ex is None:
                ex = make_executor(executor, cfg.evaluation, cfg.track_options, workers=workers or cfg.workers,
                                   address=address, nice=cfg.worker_nice)
            Xb = np.asarray(prop["x"], float)
            todo = [(i, unnormalize(Xb[j], cfg.bounds)) for j, i in enumerate(ids) if i not in trials]
            slot = {i: j for j, i in enumerate(ids)}
            for key, rec in ex.map_unordered(todo):
                j = slot[key]
                record = {"trial": key, "batch": b, "slot": j, "group": prop["group"], "method": prop["method"],
                          "seed": cfg.seed, "theta": unnormalize(Xb[j], cfg.bounds).tolist(), "x": Xb[j].tolist(),
                          **rec, "t_run": round(now(), 3), "eval_version": version["id"]}
                _append(trials_path, record)
                trials[key] = record
                n_session += 1
                if bar is not None:
                    bar.update(1)
                    show()
                if stop_after is not None and n_session >= stop_after:
                    raise _StopAfter
    except _StopAfter:
        logger.info("stopped after %d evaluations (test hook)", n_session)
    finally:
        if pool is not None:
            pool.shutdown(wait=True, cancel_futures=True)
        if ex is not None:
            ex.close()
        if bar is not None:
            bar.close()
    result = _summarise(cfg, run_dir, [trials[i] for i in sorted(trials)], list(proposals.values()), version)
    return result


def _summarise(cfg: MoboConfig, run_dir: Path, trials: list[dict], proposals: list[dict],
               version: dict | None = None) -> RunResult:
    """Write ``summary.json``: hypervolume history, the cost breakdown and the evaluation version (today's, and
    how many trials carry each version: ``null`` for trials recorded before versions were)."""
    timing = {"fit_objectives": 0.0, "fit_feasibility": 0.0, "acquisition": 0.0, "propose": 0.0, "wait": 0.0}
    n_bo = 0
    for p in proposals:
        if p.get("method") == "ehvi":
            n_bo += 1
        for k in timing:
            timing[k] += float(p.get("timing", {}).get(k, 0.0))
    wall = max([t.get("t_run", 0.0) for t in trials] + [0.0])
    timing["wall"] = wall
    timing["evaluation_cpu"] = float(sum(t.get("eval_s", 0.0) for t in trials))
    timing["bo_iterations"] = n_bo
    # what the optimiser costs the run: the time the evaluations waited for proposals (all of "propose" when
    # the run is not pipelined; older runs have no "wait" and were not pipelined)
    timing["wait"] = sum(float(p.get("timing", {}).get("wait", p.get("timing", {}).get("propose", 0.0)))
                         for p in proposals)
    # the shares are over the span the recorded proposals cover: a folder resumed from a committed trial file
    # has no proposals of its earlier batches, whose waits are unknown
    starts = [float(p["t_run"]) - float(p.get("timing", {}).get("wait", p.get("timing", {}).get("propose", 0.0)))
              for p in proposals if "t_run" in p]
    span = wall - max(0.0, min(starts)) if starts else wall
    timing["proposals_span"] = span
    timing["optimizer_share_of_wall"] = timing["wait"] / span if span > 0 else float("nan")
    timing["optimizer_compute_share_of_wall"] = timing["propose"] / span if span > 0 else float("nan")
    hv = hypervolumes(trials, cfg.optimizer.ref_point)
    summary = {"name": cfg.name, "strategy": cfg.strategy.value, "n_trials": len(trials),
               "n_planned": cfg.budget.total, "complete": len(trials) >= cfg.budget.total,
               "feasible_share": float(np.mean([t["feasible"] for t in trials])) if trials else 0.0,
               "hypervolume": hv, "ref_point": {g: list(v) for g, v in cfg.optimizer.ref_point.items()},
               "timing": timing, "evaluation_version": version,
               "trial_eval_versions": dict(Counter(str(t.get("eval_version")) for t in trials)),
               "history": hypervolume_history(trials, cfg.optimizer.ref_point) if trials else {}}
    (run_dir / SUMMARY).write_text(json.dumps(summary, indent=1))
    return RunResult(run_dir, len(trials), hv, timing)
