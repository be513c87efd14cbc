"""``python -m wmpc_fmi.bench.mobo``: cost of one θ evaluation and of one optimiser iteration, and the
projected wall time of the paper's budget (50 + 400 × 5 evaluations on Monteblanco and Modena) here.

Writes ``<out>/mobo_bench.json``:

- evaluation cost: :class:`~wmpc_fmi.mobo.evaluate.SegmentEvaluator` on the quick config's segments and,
  where the shared data is there, on the paper config's (every segment of Monteblanco and Modena) for the
  expert θ and a Sobol θ; where the paper config's run (``--run``, default ``runs/mobo_paper``) is there, also
  ``--run-sample`` of its θ evaluated again (the search's own mix of feasible and early-stopped θ);
- optimiser cost: one batch of 5 proposed by :class:`~wmpc_fmi.mobo.optimizer.MoboOptimizer` with the paper
  config's settings on ``n`` trials, synthetic (7-D, objectives smooth in θ, 10 % infeasible) and the run's
  first ``n``: cold (first proposal), with the previous hyper-parameters kept (``reuse``) and re-optimised
  (``warm``); the stock ``joint`` batch mode for comparison;
- projection, one batch after the other: 2050 evaluations over the workers plus 400 proposals at 1050
  trials (``warm`` and ``reuse`` averaged by ``refit_every``), from the run's numbers where it is there;
- projection as the config runs (``pipeline``, ``worker_nice``): ``--pipeline-batches`` of the run continued
  sequentially and as configured (:func:`pipeline_ab`); the sequential projection scaled by their wall-time
  ratio, and the optimiser's share as the share of the wall time the evaluations waited for a proposal.

The machine is shared, so the numbers carry the load average at the time (in the JSON).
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


def optimiser_cost(n: int, mode: str = "believer", q: int = 5, settings=None, data=None) -> dict:
    """Seconds per phase of proposals of ``q`` points on ``n`` synthetic trials: ``cold`` (first fit),
    ``warm`` (hyper-parameters re-optimised, from the previous fit if ``settings.warm_start``) and ``reuse``
    (the previous hyper-parameters kept, as between refits with ``refit_every > 1``). ``settings``: the
    :class:`OptimizerSettings` to time (default: the stock defaults). ``data``: ``(X, J, feasible)`` of the
    curve group to use instead of the synthetic trials."""
    import dataclasses

    from ..mobo.optimizer import MoboOptimizer, OptimizerSettings

    X, J, feas = data if data is not None else _synthetic(n)
    base = settings if settings is not None else OptimizerSettings()
    opt = MoboOptimizer(dataclasses.replace(base, batch_mode=mode, refit_every=2))
    out = {}
    # refit_every=2: proposals 0 and 2 of the group refit, proposal 1 reuses
    for label, seed in (("cold", 1), ("reuse", 2), ("warm", 3)):
        t0 = time.perf_counter()
        p = opt.propose(X, J, feas, "curve", q, seed)
        out[label] = {**{k: round(v, 3) for k, v in p.timing.items()}, "total": round(time.perf_counter() - t0, 3)}
    return out


def evaluation_cost(config: str, n_theta: int = 3, thetas=None) -> dict:
    """Wall seconds and steps of evaluating the expert θ and ``n_theta - 1`` Sobol θ under ``config`` (or the
    natural-unit ``thetas`` given; the mean is then over all of them)."""
    from ..mobo.config import load_config
    from ..mobo.evaluate import SegmentEvaluator
    from ..mobo.executor import load_refs
    from ..mobo.optimizer import sobol_points
    from ..mobo.run import unnormalize
    from ..mpc.ocp import THETA_EXPERT

    cfg = load_config(config, smoke=False)
    t0 = time.perf_counter()
    ev = SegmentEvaluator(cfg.evaluation, load_refs(cfg.evaluation, cfg.track_options))
    setup = time.perf_counter() - t0
    given = thetas is not None
    if not given:
        thetas = [THETA_EXPERT] + [unnormalize(x, cfg.bounds) for x in sobol_points(n_theta - 1, 7, 0).numpy()]
    rows = []
    for th in thetas:
        e = ev.evaluate(th)
        rows.append({"wall_s": round(e.wall_s, 3), "steps": e.steps, "ms_per_step": round(1e3 * e.wall_s / max(e.steps, 1), 3),
                     "feasible": e.feasible})
    ev.close()
    full = rows if given else ([r for r in rows if r["feasible"]] or rows)
    return {"config": config, "tracks": list(cfg.evaluation.tracks), "segments": len(ev.tasks),
            "setup_s": round(setup, 3), "per_theta": rows,
            "mean_wall_s": round(float(np.mean([r["wall_s"] for r in full])), 3),
            "ms_per_step": round(float(np.mean([r["ms_per_step"] for r in rows])), 3)}


DEFAULT_LEGS = {"sequential": {"pipeline": False}, "pipelined": {"pipeline": True}}


def leg_config(base, overrides: dict):
    """``base`` (a :class:`MoboConfig`) with top-level keys or ``optimizer.<key>`` entries of ``overrides``
    replaced, checked again as a configuration.

    Raises:
        ConfigError: an unknown key or an invalid value.
    """
    import copy

    from ..mobo.config import config_from_dict

    raw = copy.deepcopy({k: v for k, v in base.raw.items() if k != "smoke_test"})
    for key, value in overrides.items():
        section, _, sub = key.partition(".")
        if sub:
            raw.setdefault(section, {})
            raw[section][sub] = value
        else:
            raw[key] = value
    return config_from_dict(raw, where=base.source or "config", smoke=False)


def pipeline_ab(run_dir: str | Path, config: str, *, batches: int = 10, rounds: int = 2,
                workers: int | None = None, legs: dict | None = None) -> dict:
    """The same continuation of a run under each of ``legs`` (default sequential and pipelined), alternating.

    Each leg copies ``run_dir``'s trials, proposals and optimiser state into a temporary folder and resumes it
    for ``batches`` batches under ``config`` with the leg's settings (``{label: {key: value}}``, top-level
    keys or ``optimizer.<key>``), so every leg starts from the same data and optimiser state; the order of
    the legs is reversed every other round, so they share the load. Per leg: wall seconds per batch, the
    seconds the evaluations waited for proposals, the optimiser's compute seconds, and the hypervolume
    reached; per label the medians and shares, and the wall time per batch as a ratio to the first label's.
    """
    import shutil
    import tempfile

    from ..mobo.config import load_config
    from ..mobo.run import (
        CONFIG,
        PROPOSALS,
        STATE,
        TRIALS,
        _config_text,
        hypervolumes,
        load_trials,
        read_jsonl,
        run_mobo,
    )

    base = load_config(config, smoke=False)
    legs = dict(legs or DEFAULT_LEGS)
    cfgs = {label: leg_config(base, over) for label, over in legs.items()}
    src = Path(run_dir)
    n0 = len(load_trials(src))
    order = list(legs)
    done_legs = []
    for r in range(rounds):
        for label in (order if r % 2 == 0 else order[::-1]):
            cfg = cfgs[label]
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
                done_legs.append({"mode": label, "settings": legs[label], "round": r, "batches": batches,
                                  "wall_s": round(wall, 2), "wall_s_per_batch": round(wall / batches, 3),
                                  "wait_s": round(sum(p["timing"].get("wait", 0.0) for p in props), 2),
                                  "propose_s": round(sum(p["timing"].get("propose", 0.0) for p in props), 2),
                                  "trials": len(trials), "hypervolume": hypervolumes(trials, cfg.optimizer.ref_point),
                                  "load_average": os.getloadavg()[0]})
    out = {"run": str(src), "config": config, "from_trials": n0, "legs": done_legs}
    for label in order:
        ls = [leg for leg in done_legs if leg["mode"] == label]
        wall = np.sum([leg["wall_s"] for leg in ls])
        out[label] = {"wall_s_per_batch": float(np.median([leg["wall_s_per_batch"] for leg in ls])),
                      "wait_share": float(np.sum([leg["wait_s"] for leg in ls]) / wall),
                      "wait_share_per_round": [round(leg["wait_s"] / leg["wall_s"], 3) for leg in ls],
                      "propose_share": float(np.sum([leg["propose_s"] for leg in ls]) / wall)}
    for label in order[1:]:
        out[f"ratio_wall_{label}_over_{order[0]}"] = out[label]["wall_s_per_batch"] / out[order[0]]["wall_s_per_batch"]
    return out


def profile_proposal(run_dir: str | Path, config: str, n_trials: int = 1000, top: int = 25) -> str:
    """cProfile of one proposal (hyper-parameters kept from a first one, as between refits) on the first
    ``n_trials`` trials of a run: where a late proposal's time goes. Returns the printed statistics."""
    import cProfile
    import io
    import pstats

    import torch

    from ..mobo.config import load_config
    from ..mobo.optimizer import MoboOptimizer
    from ..mobo.run import data_arrays, load_trials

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

    from ..mobo.config import load_config
    from ..mobo.optimizer import MoboOptimizer
    from ..mobo.run import data_arrays, load_trials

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
        ap = argparse.ArgumentParser(prog="python -m wmpc_fmi.bench.mobo profile-proposal",
                                     description=profile_proposal.__doc__.splitlines()[0])
        ap.add_argument("--run", type=Path, default=Path("runs/mobo_paper"))
        ap.add_argument("--config", default="training/mobo_paper.yaml")
        ap.add_argument("--trials", type=int, default=1000)
        a = ap.parse_args(argv[1:])
        print(profile_proposal(a.run, a.config, a.trials))
        return 0
    if argv[:1] == ["proposal-cost"]:
        ap = argparse.ArgumentParser(prog="python -m wmpc_fmi.bench.mobo proposal-cost",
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

        from ..mobo.optimizer import OptimizerSettings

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
        ap = argparse.ArgumentParser(prog="python -m wmpc_fmi.bench.mobo pipeline",
                                     description=pipeline_ab.__doc__.splitlines()[0])
        ap.add_argument("--run", type=Path, default=Path("runs/mobo_paper"), help="run to continue (default runs/mobo_paper)")
        ap.add_argument("--config", default="training/mobo_paper.yaml")
        ap.add_argument("--batches", type=int, default=10)
        ap.add_argument("--rounds", type=int, default=2)
        ap.add_argument("--workers", type=int, default=None)
        ap.add_argument("--leg", nargs="+", action="append", default=None, metavar=("LABEL", "KEY=VALUE"),
                        help="a leg: its label and the settings it changes (top-level keys or optimizer.<key>, "
                             "YAML values); repeatable; default: --leg sequential pipeline=false "
                             "--leg pipelined pipeline=true")
        ap.add_argument("--out", type=Path, default=Path("docs/bench/mobo_pipeline.json"),
                        help="JSON file (default docs/bench/mobo_pipeline.json)")
        a = ap.parse_args(argv[1:])
        import yaml

        from ..errors import ConfigError

        legs = None
        if a.leg:
            legs = {}
            for label, *items in a.leg:
                if label in legs or "=" in label:
                    ap.error(f"--leg {label!r}: a leg starts with a new label (no '='), then KEY=VALUE items")
                over = {}
                for item in items:
                    key, sep, value = item.partition("=")
                    if not sep:
                        ap.error(f"--leg {label} {item!r}: expected KEY=VALUE")
                    over[key.strip()] = yaml.safe_load(value)
                legs[label] = over
        try:
            res = pipeline_ab(a.run, a.config, batches=a.batches, rounds=a.rounds, workers=a.workers, legs=legs)
        except ConfigError as exc:
            ap.error(str(exc))
        path = a.out if a.out.suffix == ".json" else a.out / "mobo_pipeline.json"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(res, indent=1))
        labels = list(dict.fromkeys(leg["mode"] for leg in res["legs"]))
        print(json.dumps({k: v for k, v in res.items() if k in labels or k.startswith("ratio_")}, indent=1))
        print(f"wrote {path}")
        return 0
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("docs/bench"))
    ap.add_argument("--sizes", type=int, nargs="*", default=[50, 250, 500, 1000, 2000],
                    help="trial counts of the optimiser cost")
    ap.add_argument("--joint-size", type=int, default=50, help="trial count of the stock joint-batch comparison (0: skip)")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="evaluation workers of the projection")
    ap.add_argument("--run", type=Path, default=Path("runs/mobo_paper"),
                    help="the paper config's run, whose trials ground the projection where it is there")
    ap.add_argument("--run-sample", type=int, default=40, help="θ of the run evaluated again for the cost per θ")
    ap.add_argument("--pipeline-batches", type=int, default=8,
                    help="batches of each measured continuation of the run (0: skip)")
    args = ap.parse_args(argv)
    import torch

    from ..mobo.config import load_config
    from ..mobo.run import TRIALS, data_arrays, load_trials

    torch.set_num_threads(1)
    args.out.mkdir(parents=True, exist_ok=True)
    paper_path = "training/mobo_paper.yaml"
    res = {"load_average_start": os.getloadavg(), "cores": os.cpu_count(), "torch_threads": 1}
    # 1. evaluation cost
    res["evaluation"] = {"quick": evaluation_cost("training/mobo_quick.yaml")}
    try:
        res["evaluation"]["paper"] = evaluation_cost(paper_path, n_theta=2)
    except Exception as exc:  # noqa: BLE001 - the shared data may be absent; the bench reports it and goes on
        res["evaluation"]["paper"] = {"error": f"{type(exc).__name__}: {exc}"}
    trials = load_trials(args.run) if (args.run / TRIALS).exists() and "error" not in res["evaluation"]["paper"] \
        else []
    if trials and args.run_sample:
        # the search's own mix: most late θ are infeasible and stop at their first failing segment
        idx = np.unique(np.linspace(0, len(trials) - 1, args.run_sample).round().astype(int))
        res["evaluation"]["paper_run_sample"] = {
            **evaluation_cost(paper_path, thetas=[np.asarray(trials[i]["theta"]) for i in idx]),
            "run": str(args.run), "trials": idx.tolist(),
            "run_recorded_mean_eval_s": round(float(np.mean([r["eval_s"] for r in trials])), 3)}
    # 2. optimiser cost per batch of 5
    paper_cfg = load_config(paper_path, smoke=False)
    res["optimizer"] = {"believer": {str(n): optimiser_cost(n, settings=paper_cfg.optimizer) for n in args.sizes},
                        "settings": {k: (v.value if hasattr(v, "value") else v)
                                     for k, v in paper_cfg.optimizer.__dict__.items()}}
    if trials:  # on the run's own data (its first n trials, where the proposal is EHVI's), the curve group
        res["optimizer"]["believer_run"] = {}
        for n in [n for n in args.sizes if n <= len(trials)]:
            X, J, feas = data_arrays(trials[:n])
            if int(np.sum(feas & ~np.isnan(J["curve"]).any(-1))) < paper_cfg.optimizer.min_feasible:
                continue  # too few feasible trials: the proposal would be Sobol points
            res["optimizer"]["believer_run"][str(n)] = optimiser_cost(n, settings=paper_cfg.optimizer,
                                                                      data=(X, J["curve"], feas))
    if 1000 in args.sizes:  # the same without the training-set cap, for the record of what the cap buys
        import dataclasses

        res["optimizer"]["believer_uncapped"] = {"1000": optimiser_cost(
            1000, settings=dataclasses.replace(paper_cfg.optimizer, max_train=None))}
    if args.joint_size:
        res["optimizer"]["joint"] = {str(args.joint_size): optimiser_cost(args.joint_size, "joint")}
    # 3. paper budget, one batch after the other: 2050 evaluations over the workers, 400 proposals at the mean
    # trial count (about 1050)
    evals = res["evaluation"]
    source = "paper_run_sample" if "paper_run_sample" in evals else ("paper" if "mean_wall_s" in evals["paper"] else "quick")
    ev_s = evals[source]["mean_wall_s"]
    table = res["optimizer"].get("believer_run") or res["optimizer"]["believer"]
    refit = paper_cfg.optimizer.refit_every
    sizes = sorted(int(n) for n in table)
    cost = [(table[str(n)]["warm"]["total"] + (refit - 1) * table[str(n)]["reuse"]["total"]) / refit for n in sizes]
    it_s = float(np.interp(1050, sizes, cost)) if len(sizes) > 1 else cost[0]
    eval_h = 2050 * ev_s / args.workers / 3600
    opt_h = 400 * it_s / 3600
    seq = {"evaluation_s_per_theta": ev_s, "evaluation_source": source, "workers": args.workers,
           "evaluations_h": round(eval_h, 2), "refit_every": refit,
           "optimizer_s_per_iteration_at_1050_trials": round(it_s, 2),
           "optimizer_source": "believer_run" if "believer_run" in res["optimizer"] else "believer",
           "optimizer_h": round(opt_h, 2), "wall_h": round(eval_h + opt_h, 2),
           "optimizer_share": round(opt_h / (eval_h + opt_h), 3),
           "note": "optimiser and evaluations one after the other (a batch is proposed when the previous is done)"}
    proj = {"sequential": seq, "wall_h": seq["wall_h"], "optimizer_share": seq["optimizer_share"]}
    # 4. the config as it runs (pipelined, niced workers): a measured continuation of the run against a
    # sequential one; the projection scales the sequential wall time by their ratio, and the optimiser's share
    # is the share of the wall time the evaluations waited for it
    if trials and args.pipeline_batches and paper_cfg.pipeline:
        legs = {"sequential": {"pipeline": False, "worker_nice": 0}, "config": {}}
        pipe = pipeline_ab(args.run, paper_path, batches=args.pipeline_batches, rounds=1, workers=args.workers,
                           legs=legs)
        res["pipeline"] = pipe
        ratio = pipe["ratio_wall_config_over_sequential"]
        proj["config"] = {"pipeline": True, "worker_nice": paper_cfg.worker_nice,
                          "measured_from_trials": pipe["from_trials"], "batches": args.pipeline_batches,
                          "ratio_wall_over_sequential": round(ratio, 3),
                          "wall_h": round(seq["wall_h"] * ratio, 2),
                          "optimizer_share": round(pipe["config"]["wait_share"], 3),
                          "sequential_optimizer_share_measured": round(pipe["sequential"]["wait_share"], 3),
                          "note": "optimizer_share: the share of the wall time the evaluations waited for a "
                                  "proposal, measured on the continuation"}
        proj["wall_h"], proj["optimizer_share"] = proj["config"]["wall_h"], proj["config"]["optimizer_share"]
    res["projection_paper_budget"] = proj
    res["load_average_end"] = os.getloadavg()
    path = args.out / "mobo_bench.json"
    path.write_text(json.dumps(res, indent=1))
    print(json.dumps(res["projection_paper_budget"], indent=1))
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
