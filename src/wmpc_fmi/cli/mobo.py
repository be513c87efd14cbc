"""``wmpc mobo``: run (or resume) a constrained multi-objective Bayesian optimisation of θ, plot a run."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..common.extras import require_extra


def _run(args: argparse.Namespace) -> int:
    require_extra("mobo", "wmpc mobo run")
    if args.executor == "ray":
        require_extra("ray", "wmpc mobo run --executor ray")
    from ..mobo.config import load_config, with_strategy
    from ..mobo.run import run_mobo

    cfg = load_config(args.config)
    if args.strategy:
        cfg = with_strategy(cfg, args.strategy)
    out = Path(args.out) if args.out else Path("runs") / f"mobo_{cfg.name}"
    res = run_mobo(cfg, out, resume=args.resume, workers=args.workers, executor=args.executor, address=args.address,
                   progress=not args.no_progress)
    t = res.timing
    print(f"{res.n_trials} trials in {res.run_dir}; hypervolume curve {res.hypervolume['curve']:.4f} "
          f"straight {res.hypervolume['straight']:.4f}; wall {t['wall']:.0f} s, optimiser {t['propose']:.0f} s "
          f"(fit {t['fit_objectives'] + t['fit_feasibility']:.0f} s, acquisition {t['acquisition']:.0f} s)")
    return 0


def _plot(args: argparse.Namespace) -> int:
    require_extra("mobo", "wmpc mobo plot")
    from ..mobo.plots import plot_run

    for p in plot_run(args.run, args.output, catalog=args.catalog, baseline=args.baseline):
        print(f"wrote {p}")
    return 0


def register(subparsers) -> None:
    """Add the ``mobo`` command and its sub-commands to the ``wmpc`` parser."""
    p = subparsers.add_parser("mobo", help="constrained multi-objective Bayesian optimisation of the NMPC weights",
                              description="MOBO of θ on per-group segment objectives (paper, section IV).")
    sub = p.add_subparsers(dest="mobo_command", required=True)
    run = sub.add_parser("run", help="run or resume an optimisation")
    run.add_argument("--config", required=True, help="run configuration YAML, e.g. training/mobo_quick.yaml")
    run.add_argument("--out", help="run folder (default runs/mobo_<name>)")
    run.add_argument("--resume", action="store_true", help="continue the run in --out")
    run.add_argument("--workers", type=int, help="evaluation processes (default: config, else CPU cores)")
    run.add_argument("--executor", choices=("local", "ray"), default="local", help="where evaluations run")
    run.add_argument("--address", help="Ray cluster address (with --executor ray; 'local' for Ray's local mode)")
    run.add_argument("--strategy", choices=("mobo", "sobol"),
                     help="override the config's strategy (sobol: the random-search baseline of the same budget, "
                          "run name <name>_sobol)")
    run.add_argument("--no-progress", action="store_true", help="no progress bar")
    run.set_defaults(func=_run)
    plot = sub.add_parser("plot", help="figures of a run: both fronts and the hypervolume history")
    plot.add_argument("run", help="run folder")
    plot.add_argument("-o", "--output", required=True, help="output prefix, e.g. docs/figures/mobo_quick")
    plot.add_argument("--catalog", help="catalog JSON whose sets are marked on the fronts")
    plot.add_argument("--baseline", help="a second run folder (e.g. the Sobol baseline) for the history plots")
    plot.set_defaults(func=_plot)
