"""``wmpc mobo``: run (or resume) a constrained multi-objective Bayesian optimisation of θ, plot a run, compare
it with a baseline, check it against today's evaluation."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..common.extras import require_extra
from . import checks


def _run_folder(text: str) -> Path:
    """A MOBO run folder: one that holds ``trials.jsonl``."""
    p = Path(text)
    if not (p / "trials.jsonl").is_file():
        raise argparse.ArgumentTypeError(f"{text}: no MOBO run here (no trials.jsonl)")
    return p


run_folder = checks._Check("run_folder", _run_folder)
yaml_file = checks.in_file(".yaml", ".yml", ".json", what="configuration")


def _run(args: argparse.Namespace) -> int:
    require_extra("mobo", "wmpc mobo run")
    if args.executor == "ray":
        require_extra("ray", "wmpc mobo run --executor ray")
    from ..mobo.config import load_config, with_strategy
    from ..mobo.run import run_mobo

    cfg = load_config(args.config)
    if args.strategy:
        cfg = with_strategy(cfg, args.strategy)
    if args.pipeline:  # how the loop runs, not what it optimises: a run may be resumed with or without it
        import dataclasses

        cfg = dataclasses.replace(cfg, pipeline=True)
    out = Path(args.out) if args.out else Path("runs") / f"mobo_{cfg.name}"
    for t in cfg.evaluation.tracks:  # before the run folder is written and the workers start
        checks.track(t, "tracks", **dict(cfg.track_options))
    res = run_mobo(cfg, out, resume=args.resume, workers=args.workers, executor=args.executor, address=args.address,
                   progress=not args.no_progress)
    t = res.timing
    print(f"{res.n_trials} trials in {res.run_dir}; hypervolume curve {res.hypervolume['curve']:.4f} "
          f"straight {res.hypervolume['straight']:.4f}; wall {t['wall']:.0f} s, optimiser {t['propose']:.0f} s "
          f"(fit {t['fit_objectives'] + t['fit_feasibility']:.0f} s, acquisition {t['acquisition']:.0f} s), "
          f"evaluations waited {t['wait']:.0f} s for it")
    return 0


def _plot(args: argparse.Namespace) -> int:
    require_extra("mobo", "wmpc mobo plot")
    from ..mobo.plots import plot_run

    for p in plot_run(args.run, args.output, catalog=args.catalog, baseline=args.baseline):
        print(f"wrote {p}")
    return 0


def _versus(args: argparse.Namespace) -> int:
    require_extra("mobo", "wmpc mobo versus")
    import json

    from ..mobo.config import load_config
    from ..mobo.run import load_trials, versus

    ref = load_config(args.config, smoke=False).optimizer.ref_point
    res = versus(load_trials(args.run), load_trials(args.baseline), ref, at=tuple(args.at), workers=args.workers,
                 same_load=not args.raw_times)
    res.update(run=str(args.run), baseline=str(args.baseline), ref_point={g: list(v) for g, v in ref.items()})
    for row in res["evaluations"]:
        print(f"{row['n']:5d} evaluations: " + ", ".join(
            f"{g} {row['run'][g]:.4f} vs {row['baseline'][g]:.4f}" for g in row["run"]))
    for row in res["wall"]:
        print(f"{row['t_s']:8.0f} s: run {row['n_run']} / baseline {row['n_baseline']} evaluations: " + ", ".join(
            f"{g} {row['run'][g]:.4f} vs {row['baseline'][g]:.4f}" for g in row["run"]))
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(res, indent=1))
        print(f"wrote {args.json}")
    return 0


def _recheck(args: argparse.Namespace) -> int:
    require_extra("mobo", "wmpc mobo recheck")
    import json

    from ..mobo.config import load_config
    from ..mobo.recheck import recheck

    res = recheck(args.run, load_config(args.config, smoke=False), n=args.n, feasible_only=not args.all,
                  tolerance=args.tolerance)
    for r in res["rows"]:
        print(f"trial {r['trial']:5d}: " + "; ".join(
            f"{g} J recorded ({r['recorded'][g][0]:.4f}, {r['recorded'][g][1]:.4f}) now "
            f"({r['now'][g][0]:.4f}, {r['now'][g][1]:.4f})" for g in r["recorded"])
            + ("" if r["feasible_recorded"] == r["feasible_now"] else
               f"; label {r['feasible_recorded']} -> {r['feasible_now']}"))
    print("median relative change: " + ", ".join(
        f"{g} J0 {d['J0']:+.1%} J1 {d['J1']:+.1%}" for g, d in res["drift"].items())
        + f"; labels changed: {res['labels_changed']} of {res['n']}")
    print(f"evaluation version today {res['evaluation_version']['id']}; trials by recorded version: "
          + ", ".join(f"{k}: {v}" for k, v in res["trial_eval_versions"].items())
          + "".join(f"\n  differs: {d}" for d in res["version_differences"]))
    print("consistent with today's evaluation" if res["consistent"] else
          f"NOT consistent with today's evaluation (tolerance {args.tolerance:.0%}): a resumed run would mix two")
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(res, indent=1))
        print(f"wrote {args.json}")
    return 0 if res["consistent"] else 1


def register(subparsers) -> None:
    """Add the ``mobo`` command and its sub-commands to the ``wmpc`` parser."""
    p = subparsers.add_parser("mobo", help="constrained multi-objective Bayesian optimisation of the NMPC weights",
                              description="MOBO of θ on per-group segment objectives (paper, section IV).")
    sub = p.add_subparsers(dest="mobo_command", required=True)
    run = sub.add_parser("run", help="run or resume an optimisation")
    run.add_argument("--config", required=True, type=yaml_file,
                     help="run configuration YAML, e.g. training/mobo_quick.yaml")
    run.add_argument("--out", type=checks.out_dir, help="run folder (default runs/mobo_<name>)")
    run.add_argument("--resume", action="store_true",
                     help="continue the run in --out (a folder without a run is an error)")
    run.add_argument("--workers", type=checks.workers, help="evaluation processes (default: config, else CPU cores)")
    run.add_argument("--executor", choices=("local", "ray"), default="local", help="where evaluations run")
    run.add_argument("--address", help="Ray cluster address (with --executor ray; 'local' for Ray's local mode)")
    run.add_argument("--strategy", choices=("mobo", "sobol"),
                     help="override the config's strategy (sobol: the random-search baseline of the same budget, "
                          "run name <name>_sobol)")
    run.add_argument("--pipeline", action="store_true",
                     help="propose batch b+1 while batch b is evaluated (or 'pipeline: true' in the config, as "
                          "training/mobo_paper.yaml has; a run resumes with or without it)")
    run.add_argument("--no-progress", action="store_true", help="no progress bar")
    run.set_defaults(func=_run)
    plot = sub.add_parser("plot", help="figures of a run: both fronts and the hypervolume history")
    plot.add_argument("run", type=run_folder, help="run folder")
    plot.add_argument("-o", "--output", required=True, type=checks.out_file(what="figure prefix"),
                      help="output prefix, e.g. docs/figures/mobo_quick")
    plot.add_argument("--catalog", type=checks.in_file(".json", ".csv", what="catalog"),
                      help="catalog JSON whose sets are marked on the fronts")
    plot.add_argument("--baseline", type=run_folder, help="a second run folder (e.g. the Sobol baseline) for the history plots")
    plot.set_defaults(func=_plot)
    vs = sub.add_parser("versus", help="hypervolume of a run against a baseline run at equal evaluations and wall time")
    vs.add_argument("run", type=run_folder, help="run folder")
    vs.add_argument("baseline", type=run_folder, help="baseline run folder (e.g. the Sobol run of the same config)")
    vs.add_argument("--config", required=True, type=yaml_file, help="the runs' configuration (its reference points are used)")
    vs.add_argument("--at", type=checks.count(hi=10**6), nargs="+", default=[50, 100, 250, 500, 1000, 1500, 2050],
                    help="evaluation counts to compare at (default: 50 100 250 500 1000 1500 2050)")
    vs.add_argument("--workers", type=checks.workers, default=2,
                    help="workers the baseline's evaluation time is spread over for the wall-time rows (default 2)")
    vs.add_argument("--raw-times", action="store_true",
                    help="take the baseline's evaluation times as recorded (default: scaled to the run's load by "
                         "the θ both runs evaluated)")
    vs.add_argument("--json", type=checks.out_file(".json", what="JSON file"), help="also write the table as JSON")
    vs.set_defaults(func=_versus)
    rc = sub.add_parser("recheck", help="evaluate a sample of a run's θ again: does the run hold under today's "
                                        "evaluation? (exit 1 if not)")
    rc.add_argument("run", type=run_folder, help="run folder")
    rc.add_argument("--config", required=True, type=yaml_file, help="the run's configuration (its evaluation is used)")
    rc.add_argument("-n", type=checks.count(hi=10**5), default=10, help="θ to evaluate, evenly spread over the run (default 10)")
    rc.add_argument("--all", action="store_true", help="draw from all trials, not only the feasible ones")
    rc.add_argument("--tolerance", type=checks.number(gt=0, le=10), default=0.01,
                    help="relative change of J counted as drift (default 0.01)")
    rc.add_argument("--json", type=checks.out_file(".json", what="JSON file"), help="also write the comparison as JSON")
    rc.set_defaults(func=_recheck)
