"""``wmpc rl``: train a PPO weight-set policy, evaluate it the paper's way, export it to ONNX, and
benchmark the environment."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from ..common.extras import require_extra
from .checks import positive_finite, start_index


def _train(args: argparse.Namespace) -> int:
    import dataclasses

    require_extra("rl", "wmpc rl train")

    from ..rl.config import load_config
    from ..rl.train import train

    cfg = load_config(args.config)
    if args.steps:
        cfg = dataclasses.replace(cfg, total_timesteps=int(args.steps))
    if args.n_envs:
        cfg = dataclasses.replace(cfg, n_envs=int(args.n_envs))
    if args.catalog:
        cfg = dataclasses.replace(cfg, catalog=args.catalog)
    res = train(cfg, args.out, resume=args.resume, tracks=args.tracks, progress_bar=not args.no_progress)
    print(f"trained {res.steps_this_run} steps ({res.num_timesteps} in all) in {res.wall_s:.0f} s: "
          f"{res.env_steps_per_s:.1f} env steps/s, {res.sim_steps_per_s:.0f} sim steps/s over {res.n_envs} env(s)")
    print(f"model: {res.model_path}")
    return 0


def _evaluate(args: argparse.Namespace) -> int:
    require_extra("rl", "wmpc rl evaluate")
    from ..rl.config import load_config
    from ..rl.evaluate import evaluate
    from ..rl.observation import PolicyError

    positive_finite(args.duration, "--duration", "seconds")
    start_index(args.start_index)
    opts = load_config(args.config, smoke=False).env if args.config else None
    out = args.out or str(Path("out") / "rl" / "eval" / Path(args.track).stem)
    policies = {}
    for item in args.policy:
        name, sep, path = item.partition("=")
        if not sep:
            name, path = ("trained" if len(args.policy) == 1 else Path(item).stem), item
        if name in policies:
            raise PolicyError(f"--policy: name {name!r} given twice; use NAME=PATH")
        policies[name] = path
    s = evaluate(policies, catalog=args.catalog, track=args.track, out_dir=out, duration=args.duration,
                 start_index=args.start_index, seed=args.seed, env_options=opts, figure_prefix=args.prefix)
    print(f"{s['track']}: nominal front {s['front']}, reference point {s['ref_point']}, HV {s['hv_front']:.5f}")
    for name, p in s["policies"].items():
        print(f"  {name:10s} rms_lat {p['rms_lat_m']:.4f} m  rms_vel {p['rms_vel_mps']:.4f} m/s  "
              f"completed {p['completed']}  dominated {p['dominated']}  exclusive HV {p['exclusive_hv_pct']:+.3f}%")
    print(f"wrote {out}/results.csv")
    return 0


def _export(args: argparse.Namespace) -> int:
    require_extra("rl", "wmpc rl export-onnx")
    from ..mpc.catalog import Catalog
    from ..rl.config import load_config
    from ..rl.onnx_export import export_onnx

    cat = Catalog.load(args.catalog) if args.catalog else None
    opts = load_config(args.config, smoke=False).env if args.config else None
    path = export_onnx(args.policy, args.output, catalog=cat, env_options=opts, opset=args.opset)
    print(f"wrote {path}")
    return 0


def _bench(args: argparse.Namespace) -> int:
    """Env throughput in this process (one core): env steps/s and closed-loop sim steps/s."""
    require_extra("rl", "wmpc rl bench")
    from ..rl.bench import env_throughput

    print(json.dumps(env_throughput(args.steps, tracks=tuple(args.tracks), catalog=args.catalog), indent=1))
    return 0


def register(subparsers) -> None:
    """Add the ``rl`` command and its sub-commands to the ``wmpc`` parser."""
    p = subparsers.add_parser("rl", help="RL weight-set policy: train, evaluate, export-onnx, bench",
                              description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="rl_command", required=True)

    t = sub.add_parser("train", help="train a PPO policy (SMOKE_TEST=1 for a tiny budget)")
    t.add_argument("--config", required=True, help="training/rl_*.yaml")
    t.add_argument("--out", help="output folder (default: the config's out_dir or out/rl/<name>)")
    t.add_argument("--resume", action="store_true", help="continue from the latest checkpoint in --out")
    t.add_argument("--tracks", nargs="+", help="replace the training tracks (e.g. fine-tuning on another track)")
    t.add_argument("--steps", type=int, help="total env steps to reach (replaces total_timesteps)")
    t.add_argument("--n-envs", type=int, help="parallel environments (replaces n_envs)")
    t.add_argument("--catalog", help="catalog file (default: the config's, else the shipped one)")
    t.add_argument("--no-progress", action="store_true", help="no progress bar")
    t.set_defaults(func=_train)

    e = sub.add_parser("evaluate", help="110 s laps: trained, untrained, every catalog set, expert; figures",
                       description="110 s laps of the policies, an untrained one, every set of the catalog "
                                   "(default: the shipped one) and the expert set, on one track with the speed "
                                   "profile of the training config; Pareto figures.")
    e.add_argument("--policy", required=True, nargs="+", metavar="[NAME=]PATH",
                   help="policy .zip or .onnx; several (NAME=PATH) share one set of nominal runs; the "
                        "untrained run copies the first .zip's architecture")
    e.add_argument("--catalog", help="catalog file (default: the shipped one)")
    e.add_argument("--track", required=True, help="built-in name, file or shared-data name")
    e.add_argument("--out", help="output folder (default out/rl/eval/<track>)")
    e.add_argument("--duration", type=float, default=110.0, help="lap duration [s] (default 110)")
    e.add_argument("--start-index", type=int, default=0, help="reference point to start on (default 0)")
    e.add_argument("--seed", type=int, default=0, help="seed of the untrained policy")
    e.add_argument("--config", help="training config whose env options to use (speed profile, limits); "
                   "default: the run's config.yaml next to the first policy, else the defaults (speed profile "
                   "usage lat/lon 0.85)")
    e.add_argument("--prefix", default="rl_", help="figure file prefix (default rl_)")
    e.set_defaults(func=_evaluate)

    x = sub.add_parser("export-onnx", help="export a PPO .zip to ONNX (SI observation in, normalised inside; "
                       "action int64 + logits out; opset >= 17)")
    x.add_argument("policy", help="PPO .zip")
    x.add_argument("-o", "--output", required=True, help="the .onnx file")
    x.add_argument("--catalog", help="check the action count against this catalog and store its hash")
    x.add_argument("--config", help="training config whose observation options to use "
                   "(default: the run's config.yaml next to the policy)")
    x.add_argument("--opset", type=int, default=17, help="ONNX opset, >= 17")
    x.set_defaults(func=_export)

    b = sub.add_parser("bench", help="env throughput on one core (env steps/s, closed-loop sim steps/s)")
    b.add_argument("--steps", type=int, default=100, help="env steps to time (default 100)")
    b.add_argument("--tracks", nargs="+", default=["tech", "flow"], help="tracks of the environment")
    b.add_argument("--catalog", help="catalog file (default: the shipped one)")
    b.set_defaults(func=_bench)
