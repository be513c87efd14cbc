"""``python -m wmpc_fmi.mobo.bench``: cost of one θ evaluation and of one optimiser iteration, and the
projected wall time of the paper's budget (50 + 400 × 5 evaluations on Monteblanco and Modena) here.

Writes ``<out>/mobo_bench.json``. Evaluation cost: :class:`~wmpc_fmi.mobo.evaluate.SegmentEvaluator` on the
quick config's segments and, where the shared data is there, on the paper config's (every segment of
Monteblanco and Modena), for the expert θ and two Sobol θ. Optimiser cost: one batch of 5 proposed by
:class:`~wmpc_fmi.mobo.optimizer.MoboOptimizer` with the default settings on synthetic 7-D data of ``n``
trials (objectives smooth in θ, 10 % infeasible): cold (first proposal), with the previous hyper-parameters
kept (``reuse``) and re-optimised from them (``warm``), and with the stock ``joint`` batch mode for
comparison; the projection averages ``warm`` and ``reuse`` by the paper config's ``refit_every``. The machine is shared, so the numbers carry the
load average at the time (in the JSON).
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np


def _synthetic(n: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    X = rng.random((n, 7))
    a = X[:, 0] * 0.7 + 0.3 * X[:, 4]
    J = np.stack([0.1 + 0.3 * a + 0.05 * np.sin(6 * X[:, 2]) + 0.01 * rng.standard_normal(n),
                  0.15 + 0.3 * (1 - a) ** 2 + 0.05 * np.cos(5 * X[:, 3]) + 0.01 * rng.standard_normal(n)], 1)
    feas = rng.random(n) > 0.1
    J[~feas] = np.nan
    return X, J, feas


def optimiser_cost(n: int, mode: str = "believer", q: int = 5, settings=None) -> dict:
    """Seconds per phase of proposals of ``q`` points on ``n`` synthetic trials: ``cold`` (first fit),
    ``warm`` (hyper-parameters re-optimised, from the previous fit if ``settings.warm_start``) and ``reuse``
    (the previous hyper-parameters kept, as between refits with ``refit_every > 1``). ``settings``: the
    :class:`OptimizerSettings` to time (default: the stock defaults)."""
    import dataclasses

    from .optimizer import MoboOptimizer, OptimizerSettings

    X, J, feas = _synthetic(n)
    base = settings if settings is not None else OptimizerSettings()
    opt = MoboOptimizer(dataclasses.replace(base, batch_mode=mode, refit_every=2))
    out = {}
    # refit_every=2: proposals 0 and 2 of the group refit, proposal 1 reuses
    for label, seed in (("cold", 1), ("reuse", 2), ("warm", 3)):
        t0 = time.perf_counter()
        p = opt.propose(X, J, feas, "curve", q, seed)
        out[label] = {**{k: round(v, 3) for k, v in p.timing.items()}, "total": round(time.perf_counter() - t0, 3)}
    return out


def evaluation_cost(config: str, n_theta: int = 3) -> dict:
    """Wall seconds and steps of evaluating the expert θ and ``n_theta - 1`` Sobol θ under ``config``."""
    from ..mpc.ocp import THETA_EXPERT
    from .config import load_config
    from .evaluate import SegmentEvaluator
    from .executor import load_refs
    from .optimizer import sobol_points
    from .run import unnormalize

    cfg = load_config(config, smoke=False)
    t0 = time.perf_counter()
    ev = SegmentEvaluator(cfg.evaluation, load_refs(cfg.evaluation, cfg.track_options))
    setup = time.perf_counter() - t0
    thetas = [THETA_EXPERT] + [unnormalize(x, cfg.bounds) for x in sobol_points(n_theta - 1, 7, 0).numpy()]
    rows = []
    for th in thetas:
        e = ev.evaluate(th)
        rows.append({"wall_s": round(e.wall_s, 3), "steps": e.steps, "ms_per_step": round(1e3 * e.wall_s / max(e.steps, 1), 3),
                     "feasible": e.feasible})
    ev.close()
    full = [r for r in rows if r["feasible"]] or rows
    return {"config": config, "tracks": list(cfg.evaluation.tracks), "segments": len(ev.tasks),
            "setup_s": round(setup, 3), "per_theta": rows,
            "mean_wall_s": round(float(np.mean([r["wall_s"] for r in full])), 3),
            "ms_per_step": round(float(np.mean([r["ms_per_step"] for r in rows])), 3)}


def pipeline_ab(run_dir: str | Path, config: str, *, batches: int = 10, rounds: int = 2,
                workers: int | None = None) -> dict:
    """The same continuation of a run, one after the other (``sequential``) and pipelined, alternating.

    Each leg copies ``run_dir``'s trials, proposals and optimiser state into a temporary folder and resumes it
    for ``batches`` batches under ``config`` with ``pipeline`` off or on, so both modes start from the same
    data and optimiser state, under the same load. Per leg: wall seconds per batch, the seconds the
    evaluations waited for proposals, the optimiser's compute seconds, and the hypervolume reached.
    """
    import dataclasses
    import shutil
    import tempfile

    from .config import load_config
    from .run import CONFIG, PROPOSALS, STATE, TRIALS, _config_text, hypervolumes, load_trials, read_jsonl, run_mobo

    base = load_config(config, smoke=False)
    src = Path(run_dir)
    n0 = len(load_trials(src))
    legs = []
    for r in range(rounds):
        for mode in (("sequential", "pipelined") if r % 2 == 0 else ("pipelined", "sequential")):
            cfg = dataclasses.replace(base, pipeline=mode == "pipelined",
                                      raw={**base.raw, "pipeline": mode == "pipelined"})
            with tempfile.TemporaryDirectory(prefix="mobo_ab_") as tmp:
                d = Path(tmp)
                for f in (TRIALS, PROPOSALS, STATE):  # a committed run folder holds only its trial file
                    if (src / f).exists():
                        shutil.copy2(src / f, d / f)
                (d / CONFIG).write_text(_config_text(cfg))
                n_props = len(read_jsonl(d / PROPOSALS)) if (d / PROPOSALS).exists() else 0
                t0 = time.perf_counter()
                run_mobo(cfg, d, resume=True, workers=workers, progress=False,
                         stop_after=batches * cfg.budget.batch_size)
                wall = time.perf_counter() - t0
                props = read_jsonl(d / PROPOSALS)[n_props:]
                trials = load_trials(d)
                legs.append({"mode": mode, "round": r, "batches": batches, "wall_s": round(wall, 2),
                             "wall_s_per_batch": round(wall / batches, 3),
                             "wait_s": round(sum(p["timing"].get("wait", 0.0) for p in props), 2),
                             "propose_s": round(sum(p["timing"].get("propose", 0.0) for p in props), 2),
                             "trials": len(trials), "hypervolume": hypervolumes(trials, cfg.optimizer.ref_point),
                             "load_average": os.getloadavg()[0]})
    out = {"run": str(src), "config": config, "from_trials": n0, "legs": legs}
    for mode in ("sequential", "pipelined"):
        ls = [leg for leg in legs if leg["mode"] == mode]
        out[mode] = {"wall_s_per_batch": float(np.median([leg["wall_s_per_batch"] for leg in ls])),
                     "wait_share": float(np.sum([leg["wait_s"] for leg in ls]) / np.sum([leg["wall_s"] for leg in ls])),
                     "propose_share": float(np.sum([leg["propose_s"] for leg in ls]) / np.sum([leg["wall_s"] for leg in ls]))}
    out["ratio_wall_pipelined_over_sequential"] = out["pipelined"]["wall_s_per_batch"] / out["sequential"]["wall_s_per_batch"]
    return out


def profile_proposal(run_dir: str | Path, config: str, n_trials: int = 1000, top: int = 25) -> str:
    """cProfile of one proposal (hyper-parameters kept from a first one, as between refits) on the first
    ``n_trials`` trials of a run: where a late proposal's time goes. Returns the printed statistics."""
    import cProfile
    import io
    import pstats

    import torch

    from .config import load_config
    from .optimizer import MoboOptimizer
    from .run import data_arrays, load_trials

    torch.set_num_threads(1)
    cfg = load_config(config, smoke=False)
    X, J, feas = data_arrays(load_trials(run_dir)[:n_trials])
    opt = MoboOptimizer(cfg.optimizer)
    opt.propose(X, J["curve"], feas, "curve", cfg.budget.batch_size, 1)  # the fit
    prof = cProfile.Profile()
    t0 = time.perf_counter()
    prof.enable()
    p = opt.propose(X, J["curve"], feas, "curve", cfg.budget.batch_size, 2)
    prof.disable()
    out = io.StringIO()
    out.write(f"{n_trials} trials ({int(np.sum(feas))} feasible): proposal {time.perf_counter() - t0:.2f} s, "
              f"timing {json.dumps({k: round(v, 3) for k, v in p.timing.items()})}\n")
    pstats.Stats(prof, stream=out).sort_stats("cumulative").print_stats(top)
    return out.getvalue()


def proposal_cost(run_dir: str | Path, config: str, sizes=(250, 500, 1000), rounds: int = 3,
                  alt: dict | None = None) -> dict:
    """Seconds per proposal of a batch on the first ``n`` trials of a run, for each ``n`` in ``sizes``: the
    config's optimiser settings against the same with ``alt`` changed (default ``cached_variance: false``),
    alternated ``rounds`` times in this process (hyper-parameters refitted every time, as ``refit_every: 1``).
    What each buys is the mean log acquisition value of its picks (each scored by its own acquisition, so
    comparable where only the optimisation effort differs) and whether both chose the same first candidate."""
    import dataclasses

    import torch

    from .config import load_config
    from .optimizer import MoboOptimizer
    from .run import data_arrays, load_trials

    torch.set_num_threads(1)
    cfg = load_config(config, smoke=False)
    alt = dict(alt or {"cached_variance": False})
    trials = load_trials(run_dir)
    q = cfg.budget.batch_size
    out = {"run": str(run_dir), "config": config, "alt": alt, "load_average_start": os.getloadavg(), "sizes": {}}
    variants = {"config": cfg.optimizer, "alt": dataclasses.replace(cfg.optimizer, **alt)}
    for n in sizes:
        X, J, feas = data_arrays(trials[:n])
        opts = {k: MoboOptimizer(v) for k, v in variants.items()}
        times = {k: [] for k in variants}
        acq = {k: [] for k in variants}
        same = True
        for r in range(rounds + 1):
            got = {}
            for k, opt in opts.items():
                t0 = time.perf_counter()
                got[k] = opt.propose(X, J["curve"], feas, "curve", q, 10 + r)
                if r:  # the first round warms up (imports, first fits)
                    times[k].append(time.perf_counter() - t0)
                    acq[k].extend(got[k].acq_values or [])
            same &= bool(torch.allclose(got["config"].X[0], got["alt"].X[0], atol=1e-6))
        med = {k: float(np.median(v)) for k, v in times.items()}
        out["sizes"][str(n)] = {"feasible": int(np.sum(feas)),
                                "seconds": {k: [round(t, 3) for t in v] for k, v in times.items()},
                                "median_s": {k: round(v, 3) for k, v in med.items()},
                                "ratio_config_over_alt": round(med["config"] / med["alt"], 3),
                                "same_first_candidate": same,
                                "mean_log_acq": {k: round(float(np.mean(v)), 4) for k, v in acq.items()}}
    out["load_average_end"] = os.getloadavg()
    return out


def main(argv=None) -> int:
    if argv is None:
        import sys

        argv = sys.argv[1:]
    if argv[:1] == ["profile-proposal"]:
        ap = argparse.ArgumentParser(prog="python -m wmpc_fmi.mobo.bench profile-proposal",
                                     description=profile_proposal.__doc__.splitlines()[0])
        ap.add_argument("--run", type=Path, default=Path("runs/mobo_paper"))
        ap.add_argument("--config", default="training/mobo_paper.yaml")
        ap.add_argument("--trials", type=int, default=1000)
        a = ap.parse_args(argv[1:])
        print(profile_proposal(a.run, a.config, a.trials))
        return 0
    if argv[:1] == ["proposal-cost"]:
        ap = argparse.ArgumentParser(prog="python -m wmpc_fmi.mobo.bench proposal-cost",
                                     description=proposal_cost.__doc__.splitlines()[0])
        ap.add_argument("--run", type=Path, default=Path("runs/mobo_paper"))
        ap.add_argument("--config", default="training/mobo_paper.yaml")
        ap.add_argument("--trials", type=int, nargs="+", default=[250, 500, 1000])
        ap.add_argument("--rounds", type=int, default=3)
        ap.add_argument("--alt", action="append", default=[], metavar="KEY=VALUE",
                        help="optimizer setting of the compared variant, YAML value (repeatable; default "
                             "cached_variance=false)")
        ap.add_argument("--out", type=Path, default=None,
                        help="JSON file (default docs/bench/mobo_proposal_cost.json)")
        a = ap.parse_args(argv[1:])
        from dataclasses import fields

        import yaml

        from .optimizer import OptimizerSettings

        valid = sorted(f.name for f in fields(OptimizerSettings))
        alt = {}
        for item in a.alt:
            key, sep, value = item.partition("=")
            if not sep:
                ap.error(f"--alt {item!r}: expected KEY=VALUE")
            if key.strip() not in valid:
                ap.error(f"--alt {item!r}: unknown optimizer setting {key.strip()!r}; valid: {', '.join(valid)}")
            alt[key.strip()] = yaml.safe_load(value)
        res = proposal_cost(a.run, a.config, a.trials, a.rounds, alt or None)
        path = a.out or Path("docs/bench/mobo_proposal_cost.json")
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(res, indent=1))
        print(f"config against {res['alt']}:")
        for n, r in res["sizes"].items():
            print(f"{n} trials: config {r['median_s']['config']:.2f} s, alt {r['median_s']['alt']:.2f} s "
                  f"({r['ratio_config_over_alt']:.2f}x), same first candidate: {r['same_first_candidate']}, "
                  f"mean log acquisition {r['mean_log_acq']['config']:.3f} / {r['mean_log_acq']['alt']:.3f}")
        print(f"wrote {path}")
        return 0
    if argv[:1] == ["pipeline"]:
        ap = argparse.ArgumentParser(prog="python -m wmpc_fmi.mobo.bench pipeline",
                                     description=pipeline_ab.__doc__.splitlines()[0])
        ap.add_argument("--run", type=Path, default=Path("runs/mobo_paper"), help="run to continue (default runs/mobo_paper)")
        ap.add_argument("--config", default="training/mobo_paper.yaml")
        ap.add_argument("--batches", type=int, default=10)
        ap.add_argument("--rounds", type=int, default=2)
        ap.add_argument("--workers", type=int, default=None)
        ap.add_argument("--out", type=Path, default=Path("docs/bench"))
        a = ap.parse_args(argv[1:])
        res = pipeline_ab(a.run, a.config, batches=a.batches, rounds=a.rounds, workers=a.workers)
        a.out.mkdir(parents=True, exist_ok=True)
        path = a.out / "mobo_pipeline.json"
        path.write_text(json.dumps(res, indent=1))
        print(json.dumps({k: res[k] for k in ("sequential", "pipelined", "ratio_wall_pipelined_over_sequential")}, indent=1))
        print(f"wrote {path}")
        return 0
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("docs/bench"))
    ap.add_argument("--sizes", type=int, nargs="*", default=[50, 250, 500, 1000, 2000],
                    help="trial counts of the optimiser cost")
    ap.add_argument("--joint-size", type=int, default=50, help="trial count of the stock joint-batch comparison (0: skip)")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="evaluation workers of the projection")
    args = ap.parse_args(argv)
    import torch

    torch.set_num_threads(1)
    args.out.mkdir(parents=True, exist_ok=True)
    res = {"load_average_start": os.getloadavg(), "cores": os.cpu_count(), "torch_threads": 1}
    # 1. evaluation cost
    res["evaluation"] = {"quick": evaluation_cost("training/mobo_quick.yaml")}
    try:
        res["evaluation"]["paper"] = evaluation_cost("training/mobo_paper.yaml", n_theta=2)
    except Exception as exc:  # noqa: BLE001 - the shared data may be absent; the bench reports it and goes on
        res["evaluation"]["paper"] = {"error": f"{type(exc).__name__}: {exc}"}
    # 2. optimiser cost per batch of 5
    from .config import load_config

    paper_cfg = load_config("training/mobo_paper.yaml", smoke=False)
    res["optimizer"] = {"believer": {str(n): optimiser_cost(n, settings=paper_cfg.optimizer) for n in args.sizes},
                        "settings": {k: (v.value if hasattr(v, "value") else v)
                                     for k, v in paper_cfg.optimizer.__dict__.items()}}
    if 1000 in args.sizes:  # the same without the training-set cap, for the record of what the cap buys
        import dataclasses

        res["optimizer"]["believer_uncapped"] = {"1000": optimiser_cost(
            1000, settings=dataclasses.replace(paper_cfg.optimizer, max_train=None))}
    if args.joint_size:
        res["optimizer"]["joint"] = {str(args.joint_size): optimiser_cost(args.joint_size, "joint")}
    # 3. paper budget: 2050 evaluations over the workers, 400 proposals at the mean trial count (about 1050)
    paper = res["evaluation"].get("paper", {})
    ev_s = paper.get("mean_wall_s") or res["evaluation"]["quick"]["mean_wall_s"]
    refit = paper_cfg.optimizer.refit_every
    sizes = sorted(args.sizes)
    cost = [(res["optimizer"]["believer"][str(n)]["warm"]["total"]
             + (refit - 1) * res["optimizer"]["believer"][str(n)]["reuse"]["total"]) / refit for n in sizes]
    it_s = float(np.interp(1050, sizes, cost)) if len(sizes) > 1 else cost[0]
    eval_h = 2050 * ev_s / args.workers / 3600
    opt_h = 400 * it_s / 3600
    res["projection_paper_budget"] = {
        "evaluation_s_per_theta": ev_s, "workers": args.workers, "evaluations_h": round(eval_h, 2),
        "refit_every": refit, "optimizer_s_per_iteration_at_1050_trials": round(it_s, 2),
        "optimizer_h": round(opt_h, 2),
        "wall_h": round(eval_h + opt_h, 2), "optimizer_share": round(opt_h / (eval_h + opt_h), 3),
        "note": "optimiser and evaluations run one after the other (a batch is proposed when the previous is done)"}
    res["load_average_end"] = os.getloadavg()
    path = args.out / "mobo_bench.json"
    path.write_text(json.dumps(res, indent=1))
    print(json.dumps(res["projection_paper_budget"], indent=1))
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
