"""``wmpc rl``: train a PPO weight-set policy, evaluate it the paper's way, export it to ONNX, and
benchmark the environment."""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import math
from pathlib import Path

from ..common.extras import require_extra
from ..errors import ConfigError
from . import checks
from .checks import start_index

yaml_file = checks.in_file(".yaml", ".yml", ".json", what="configuration")
catalog_file = checks.in_file(".json", ".csv", what="catalog")
#: the wall time of one closed-loop step here [s]: 2.1 ms (`wmpc lap --track oval --duration 20`: 999 steps in
#: 2.10 s, docs/input_contract.md); an env step is 80 of them
STEP_S = 2.1e-3
#: env steps a command may be asked for: 10^9 (about 5 years of PPO at 80 closed-loop steps per env step)
STEPS_MAX = 10**9
#: visited states of fitted Q: each tries every set for one switching interval (80 closed-loop steps)
STATES_MAX = 10**6


def _states_cost(n: int) -> str:
    return (f"{n:.3g} states x every catalog set x 80 closed-loop steps: about "
            f"{n * 22 * 80 * STEP_S / 86400:.3g} days of NMPC for a 22-set catalog")


def _check_env_tracks(env) -> None:
    """Every track of the RL environment loads, here, before any environment worker starts."""
    from ..rl.switching import load_references

    load_references(env)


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
        cfg = dataclasses.replace(cfg, catalog=str(args.catalog))
    from ..rl.switching import resolve_catalog

    resolve_catalog(cfg.catalog)
    _check_env_tracks(dataclasses.replace(cfg.env, tracks=tuple(args.tracks)) if args.tracks else cfg.env)
    res = train(cfg, args.out, resume=args.resume, tracks=args.tracks, progress_bar=not args.no_progress)
    print(f"trained {res.steps_this_run} steps ({res.num_timesteps} in all) in {res.wall_s:.0f} s: "
          f"{res.env_steps_per_s:.1f} env steps/s, {res.sim_steps_per_s:.0f} sim steps/s over {res.n_envs} env(s)")
    print(f"model: {res.model_path}")
    return 0


def _fqi(args: argparse.Namespace) -> int:
    require_extra("rl", "wmpc rl fqi")
    from ..rl.config import load_config
    from ..rl.fqi import FqiOptions, run
    from ..rl.switching import resolve_catalog

    cfg = load_config(args.config)
    if args.catalog:
        cfg = dataclasses.replace(cfg, catalog=str(args.catalog))
    if args.tracks:
        cfg = dataclasses.replace(cfg, env=dataclasses.replace(cfg.env, tracks=tuple(args.tracks)))
    _check_env_tracks(cfg.env)
    opts = FqiOptions(states=args.states, explore=args.explore, gamma=args.gamma if args.gamma is not None else
                      cfg.ppo.gamma, iterations=args.iterations, seed=args.seed if args.seed is not None else cfg.seed,
                      loss=args.loss, **{k: getattr(args, k) for k in ("epochs", "steps", "members", "head", "target", "reward", "reward_w")
                                         if getattr(args, k) is not None})
    out = args.out or str(Path("out") / "rl" / "fqi")
    data_cat = resolve_catalog(args.data_catalog) if args.data_catalog else None
    s = run(cfg, resolve_catalog(cfg.catalog), opts, out, resume=args.resume, progress=not args.no_progress,
            data_from=args.data, data_catalog=data_cat, executor=args.executor, workers=args.workers,
            address=args.address)
    print(f"fitted Q on {s['states']} states x {s['actions']} sets ({s['intervals_driven']} intervals): collection "
          f"{s['collect_wall_s']:.0f} s, fit {s['fit_wall_s']:.0f} s; greedy = one-step best on "
          f"{100 * s['history'][-1]['greedy_matches_one_step_best']:.0f}% of the states")
    print(f"policy: {s['policy']}")
    return 0


def _evaluate(args: argparse.Namespace) -> int:
    require_extra("rl", "wmpc rl evaluate")
    from ..rl.config import load_config
    from ..rl.evaluate import evaluate, evaluate_tracks
    from ..rl.observation import PolicyError
    from ..sim.perturb import load_perturbation

    opts = load_config(args.config, smoke=False).env if args.config else None
    if args.starts < 1:
        raise PolicyError(f"--starts {args.starts}: must be an integer >= 1")
    tracks = list(dict.fromkeys(args.track))
    for name in tracks:
        ref = checks.track(name)
        start_index(args.start_index, ref.n_points, ref.name)
    out = args.out or str(Path("out") / "rl" / "eval" / ("+".join(Path(t).stem for t in tracks)))
    policies = {}
    for item in args.policy:
        name, sep, path = item.partition("=")
        if not sep:
            name, path = ("trained" if len(args.policy) == 1 else Path(item).stem), item
        if name in policies:
            raise PolicyError(f"--policy: name {name!r} given twice; use NAME=PATH")
        if not Path(path).is_file():
            raise PolicyError(f"--policy {item!r}: no such policy file {path}")
        policies[name] = path
    reported = {}
    for item in args.reported or []:
        name, sep, vals = item.partition("=")
        try:
            lat, vel = (float(v) for v in vals.split(","))
        except ValueError:
            raise PolicyError(f"--reported {item!r}: expected NAME=RMS_LAT,RMS_VEL (m, m/s)") from None
        if not (math.isfinite(lat) and math.isfinite(vel) and lat > 0 and vel > 0):
            raise PolicyError(f"--reported {item!r}: RMS_LAT and RMS_VEL must be finite numbers > 0 (m, m/s)")
        if not sep or not name:
            raise PolicyError(f"--reported {item!r}: expected NAME=RMS_LAT,RMS_VEL (m, m/s)")
        reported[name] = (lat, vel)
    from ..rl.policy import load_policy
    from ..rl.switching import resolve_catalog

    cat = resolve_catalog(args.catalog and str(args.catalog))
    for path in policies.values():
        load_policy(path, cat)  # a file that is no policy, or one for another catalog, before any lap
    from ..rl.spread import DEFAULT_RUN_IN_S

    run_in = args.run_in if args.run_in is not None else (DEFAULT_RUN_IN_S if args.starts > 1 else 0.0)
    if args.start_set != "report" and args.starts == 1:
        raise PolicyError(f"--start-set {args.start_set}: needs --starts > 1 (one start is --start-index)")
    if args.starts == 1 and (args.executor != "local" or args.workers > 1 or args.address):
        raise PolicyError("--executor/--workers/--address: they distribute the starts of --starts > 1; one start "
                          "runs in this process")
    kw = dict(catalog=args.catalog and str(args.catalog), duration=args.duration, start_index=args.start_index, seed=args.seed,
                            env_options=opts, figure_prefix=args.prefix, reported=reported,
              perturb=load_perturbation(args.perturb) if args.perturb else None, run_in_s=run_in)
    if args.starts > 1:
        import dataclasses
        import json

        from ..rl.config import EnvOptions
        from ..rl.spread import evaluate_starts

        env = dataclasses.replace(opts or EnvOptions(), tracks=tuple(tracks))
        path = evaluate_starts(policies, cat, env, starts=args.starts, duration=args.duration, out_dir=out,
                               seed=args.seed, run_in_s=run_in, start_set=args.start_set, executor=args.executor,
                               workers=args.workers, address=args.address, perturb=kw["perturb"])
        res = json.loads(Path(path).read_text())
        for track, r in res["tracks"].items():
            print(f"{track}: exclusive HV over {res['starts']} {res['start_set']} starts ({res['run_in_s']:g} s "
                  "run-in), mean [95 % bootstrap interval]")
            for name, m in {**r["exclusive_hv_pct"], **r["paired_differences"]}.items():
                iv = "no interval (< 3 starts)" if m["low"] is None else f"[{m['low']:+.2f}, {m['high']:+.2f}]"
                print(f"  {name:22s} {m['mean']:+.2f} % {iv}")
        for a in (res.get("across_tracks") or {}).values():
            print(a["line"])
        print(f"wrote {path} and {Path(out) / 'evaluation_intervals.png'}")
        return 0
    if len(tracks) == 1:
        results = {tracks[0]: evaluate(policies, track=tracks[0], out_dir=out, **kw)}
    else:
        results = evaluate_tracks(policies, tracks, out_dir=out, **kw)["results"]
    for track, s in results.items():
        print(f"{track}: nominal front {s['front']}, reference point {s['ref_point']}, HV {s['hv_front']:.5f}")
        for name, p in s["policies"].items():
            print(f"  {name:10s} rms_lat {p['rms_lat_m']:.4f} m  rms_vel {p['rms_vel_mps']:.4f} m/s  "
                  f"completed {p['completed']}  dominated {p['dominated']}  exclusive HV {p['exclusive_hv_pct']:+.3f}%")
    print(f"wrote {out}/" + ("results.csv" if len(tracks) == 1 else "tracks_summary.md and one folder per track"))
    return 0


def _export(args: argparse.Namespace) -> int:
    require_extra("rl", "wmpc rl export-onnx")
    from ..mpc.catalog import Catalog
    from ..rl.config import load_config, run_config
    from ..rl.onnx_export import export_onnx
    from ..rl.policy import load_policy

    cat = Catalog.load(args.catalog) if args.catalog else None
    opts = load_config(args.config, smoke=False).env if args.config else None
    load_policy(args.policy, cat)  # a file that is no policy, or one for another catalog, before torch exports
    if cat is None and run_config(args.policy)[1] is None:
        if not args.allow_unhashed_policy:
            raise ConfigError(f"{args.policy}: no catalog to bind the policy to (no --catalog, and no training "
                              "config.yaml with a catalog_hash beside it): the ONNX file would carry no catalog "
                              "hash, so a controller with another catalog would run it unchecked, its actions "
                              "naming other sets; give --catalog, or pass --allow-unhashed-policy")
        logging.getLogger(__name__).warning("%s: exported without a catalog hash (--allow-unhashed-policy)",
                                            args.policy)
    path = export_onnx(args.policy, args.output, catalog=cat, env_options=opts, opset=args.opset)
    print(f"wrote {path}")
    return 0


def _bench(args: argparse.Namespace) -> int:
    """Env throughput in this process (one core): env steps/s and closed-loop sim steps/s."""
    require_extra("rl", "wmpc rl bench")
    from ..bench.rl_env import env_throughput

    for name in args.tracks:
        checks.track(name, "--tracks")
    print(json.dumps(env_throughput(args.steps, tracks=tuple(args.tracks), catalog=args.catalog and str(args.catalog)),
                     indent=1))
    return 0


def _rule_inputs(args: argparse.Namespace):
    """The catalog and checked options of ``wmpc rl rule``: bad values exit 2 before any lap is driven."""
    from ..mpc.profile import get_profile
    from ..rl.rule import check_weight
    from ..rl.switching import resolve_catalog

    for w in (args.w if isinstance(args.w, list) else [args.w]):
        check_weight(w, "--w")
    if args.profile is not None:
        get_profile(args.profile)
    for name in [*args.track, *([args.eval_track] if getattr(args, "eval_track", None) else [])]:
        ref = checks.track(name)
        start_index(args.start_index, ref.n_points, ref.name)
    return resolve_catalog(args.catalog and str(args.catalog))


def _rule_fit(args: argparse.Namespace) -> int:
    from ..rl.rule_fit import fit_rule

    cat = _rule_inputs(args)
    rule = fit_rule(cat, args.track, args.w, profile=args.profile, duration=args.duration,
                    start_index=args.start_index, lookahead=args.lookahead)
    path = rule.save(args.output)
    cost = rule.cost()
    print(f"group rule on {', '.join(rule.tracks)} ({rule.profile} profile, w {rule.w:g}): curve -> set "
          f"{rule.picks['curve']} (cost {cost['curve'][rule.picks['curve']]:.4f}), straight -> set "
          f"{rule.picks['straight']} (cost {cost['straight'][rule.picks['straight']]:.4f})")
    print(f"wrote {path}")
    return 0


def _rule_sweep(args: argparse.Namespace) -> int:
    require_extra("rl", "wmpc rl rule sweep")
    from ..rl.rule_fit import sweep

    cat = _rule_inputs(args)
    out = args.out or str(Path("out") / "rl" / "rule_sweep" / Path(args.eval_track).stem)
    s = sweep(cat, args.track, args.eval_track, args.w, out_dir=out, profile=args.profile, duration=args.duration,
              start_index=args.start_index, lookaheads=args.lookahead)
    print(f"{s['eval_track']}: nominal front {s['front']}, reference point {s['ref_point']}, HV {s['hv_front']:.5f}")
    for r in s["rules"]:
        print(f"  w {r['w']:<5g} lookahead {r['lookahead_s']:g} s  curve {r['curve']:2d} straight {r['straight']:2d}  rms_lat {r['rms_lat_m']:.4f} m  "
              f"rms_vel {r['rms_vel_mps']:.4f} m/s  completed {r['completed']}  exclusive HV {r['exclusive_hv_pct']:+.3f}%")
    print(f"wrote {out}/sweep.csv")
    return 0


def register(subparsers) -> None:
    """Add the ``rl`` command and its sub-commands to the ``wmpc`` parser."""
    p = subparsers.add_parser("rl", help="RL weight-set policy: train, evaluate, export-onnx, rule, bench",
                              description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="rl_command", required=True)

    t = sub.add_parser("train", help="train a PPO policy (SMOKE_TEST=1 for a tiny budget)")
    t.add_argument("--config", required=True, type=yaml_file, help="training/rl_*.yaml")
    t.add_argument("--out", type=checks.out_dir, help="output folder (default: the config's out_dir or out/rl/<name>)")
    t.add_argument("--resume", action="store_true", help="continue from the latest checkpoint in --out")
    t.add_argument("--tracks", nargs="+", help="replace the training tracks (e.g. fine-tuning on another track)")
    t.add_argument("--steps", type=checks.count(hi=STEPS_MAX), help="total env steps to reach (replaces total_timesteps)")
    t.add_argument("--n-envs", type=checks.workers, help="parallel environments (replaces n_envs)")
    t.add_argument("--catalog", type=catalog_file, help="catalog file (default: the config's, else the shipped one)")
    t.add_argument("--no-progress", action="store_true", help="no progress bar")
    t.set_defaults(func=_train)

    f = sub.add_parser("fqi", help="fitted Q-iteration: every catalog set tried from each visited state "
                       "(snapshot and restore), a Q network fitted to all of them",
                       description="Collect states in the training config's environment, trying every set of the "
                                   "catalog from each, then fit a Q network by fitted Q-iteration; writes "
                                   "q_policy.pt (for rl evaluate and export-onnx), transitions.npz, fqi.json.")
    f.add_argument("--config", required=True, type=yaml_file, help="training/rl_*.yaml whose env (tracks, starts, profile) to use")
    f.add_argument("--catalog", type=catalog_file, help="catalog file (default: the config's, else the shipped one)")
    f.add_argument("--tracks", nargs="+", help="replace the training tracks")
    f.add_argument("--out", type=checks.out_dir, help="output folder (default out/rl/fqi)")
    f.add_argument("--states", type=checks.count(hi=STATES_MAX, cost=_states_cost), default=2000,
                   help=f"visited states to collect, 1..{STATES_MAX:.0e} (default 2000)")
    f.add_argument("--explore", type=checks.number(ge=0, le=1), default=0.3,
                   help="probability of carrying on along a random branch, else the one-step best (default 0.3)")
    f.add_argument("--gamma", type=checks.number(ge=0, lt=1), help="discount per interval (default: the config's PPO gamma)")
    f.add_argument("--iterations", type=checks.count(hi=10000), default=25, help="fitted-Q iterations (default 25)")
    f.add_argument("--seed", type=checks.seed, help="seed (default: the config's)")
    f.add_argument("--loss", choices=("mse", "balanced"), default="mse",
                   help="regression loss: 'mse' plain (default), 'balanced' weighs the differences between sets as "
                        "much as the state's value")
    f.add_argument("--epochs", type=checks.count(hi=10000), help="passes over the data per iteration (default: FqiOptions')")
    f.add_argument("--steps", type=checks.count(lo=0, hi=10**6),
                   help="minibatch steps per iteration instead of --epochs passes (0: the passes; default: FqiOptions')")
    f.add_argument("--members", type=checks.count(hi=64),
                   help="networks of the ensemble, each on a bootstrap resample of the states (default: FqiOptions')")
    f.add_argument("--head", choices=("q", "advantage"),
                   help="'q': one network Q(s, .); 'advantage': V(s) and A(s, .) apart (default: FqiOptions')")
    f.add_argument("--reward", choices=("env", "quadratic"),
                   help="what the fit regresses: 'env' the collected reward, 'quadratic' the group rule's cost of each "
                        "interval's RMS deviations (default: FqiOptions')")
    f.add_argument("--reward-w", type=checks.number(ge=0, le=1), help="w of --reward quadratic (default 0.35)")
    f.add_argument("--target", choices=("max", "double"),
                   help="bootstrap target: 'max' of the ensemble mean, 'double' (default: FqiOptions')")
    f.add_argument("--resume", action="store_true", help="continue collecting from --out's transitions.npz")
    f.add_argument("--data", nargs="+", type=checks.in_file(".npz", what="transitions file"),
                   help="fit on the first --states states of this transitions.npz, or of several one after the other "
                        "(no collection)")
    f.add_argument("--data-catalog", type=catalog_file, help="the catalog --data was collected with, where it is a superset of --catalog "
                   "(each set found by its weights)")
    f.add_argument("--workers", type=checks.workers, default=1,
                   help="processes collecting episodes (default 1; the same data as one)")
    f.add_argument("--executor", choices=("local", "ray"), default="local",
                   help="where the collection's episodes run: local processes (default) or Ray")
    f.add_argument("--address", help="Ray cluster address (with --executor ray; default: a Ray on this machine)")
    f.add_argument("--no-progress", action="store_true", help="no progress bar")
    f.set_defaults(func=_fqi)

    e = sub.add_parser("evaluate", help="110 s laps: trained, untrained, every catalog set, expert; figures",
                       description="110 s laps of the policies, an untrained one, every set of the catalog "
                                   "(default: the shipped one) and the expert set, on one track with the speed "
                                   "profile of the training config; Pareto figures.")
    e.add_argument("--policy", required=True, nargs="+", metavar="[NAME=]PATH",
                   help="policy .zip, .onnx, fitted-Q .pt or group rule .json; several (NAME=PATH) share one set of nominal runs; the "
                        "untrained run copies the first .zip's architecture")
    e.add_argument("--catalog", type=catalog_file, help="catalog file (default: the shipped one)")
    e.add_argument("--track", required=True, action="extend", nargs="+",
                   help="built-in name, file or shared-data name; several (repeat it or list them): one folder "
                        "each and tracks_summary.md across them (the paper's section VI on several circuits)")
    e.add_argument("--out", type=checks.out_dir, help="output folder (default out/rl/eval/<track>[+<track>...])")
    e.add_argument("--duration", type=checks.duration, default=110.0, help="lap duration [s] (default 110)")
    e.add_argument("--start-index", type=checks.point_index, default=0, help="reference point to start on (default 0)")
    e.add_argument("--starts", type=checks.count(hi=1000), default=1,
                   help="laps from this many spread starts per track (as certification places them), with the mean "
                        "and bootstrap 95 %% interval of each policy's exclusive hypervolume and of the paired "
                        "differences to a policy named 'rule' and to the untrained net; tracks at the catalog's certified "
                        "usage where its certification records one (default 1: --start-index)")
    e.add_argument("--run-in", type=checks.number(ge=0, lt=60, unit="seconds"), metavar="S",
                   help="place every run S s of reference time before its start point (off the start line) and "
                        "score it from the point on, as certification does (default 2 with --starts > 1, else 0)")
    e.add_argument("--start-set", choices=("report", "validation"), default="report",
                   help="with --starts: 'report' = certification's spread points (default), 'validation' = the "
                        "points half a spacing after them, never a reported one (to choose a policy on)")
    e.add_argument("--executor", choices=("local", "ray"), default="local",
                   help="with --starts: where the starts run, one task per track and start: local processes "
                        "(default) or a Ray cluster (the same results)")
    e.add_argument("--workers", type=checks.workers, default=1, help="with --starts: processes, or Ray CPUs of a "
                   "Ray started here (default 1: in this process)")
    e.add_argument("--address", help="Ray cluster address (with --executor ray; default: a Ray on this machine)")
    e.add_argument("--seed", type=checks.seed, default=0, help="seed of the untrained policy")
    e.add_argument("--config", type=yaml_file, help="training config whose env options to use (speed profile, limits); "
                   "default: the run's config.yaml next to the first policy, else the defaults (speed profile "
                   "usage lat/lon 0.85)")
    e.add_argument("--prefix", default="rl_", help="figure file prefix (default rl_)")
    e.add_argument("--perturb", metavar="FILE", type=checks.in_file(".yaml", ".yml", ".json", what="perturbation file"),
                   help="plant perturbation file for every run (docs/envelope.md)")
    e.add_argument("--reported", action="append", metavar="NAME=RMS_LAT,RMS_VEL",
                   help="a published point not driven here (e.g. authors=0.155,0.641 for the paper's agent): its "
                        "exclusive hypervolume against this run's nominal front (repeatable)")
    e.set_defaults(func=_evaluate)

    x = sub.add_parser("export-onnx", help="export a PPO .zip or fitted-Q .pt to ONNX (SI observation in, normalised "
                       "inside; action int64 + logits (or Q-values) out; opset >= 17)")
    x.add_argument("policy", type=checks.in_file(".zip", ".pt", what="policy"), help="PPO .zip or fitted-Q q_policy.pt")
    x.add_argument("-o", "--output", required=True, type=checks.out_file(".onnx", what="ONNX file"), help="the .onnx file")
    x.add_argument("--catalog", type=catalog_file, help="check the action count against this catalog and store its hash")
    x.add_argument("--config", type=yaml_file, help="training config whose observation options to use "
                   "(default: the run's config.yaml next to the policy)")
    x.add_argument("--opset", type=checks.count(lo=17, hi=20), default=17, help="ONNX opset, 17..20")
    x.add_argument("--allow-unhashed-policy", action="store_true",
                   help="export without a catalog to bind the policy to: UNSAFE, the ONNX file carries no catalog "
                        "hash, so the SIL and a controller with another catalog run it unchecked (its actions may "
                        "name other sets, or none)")
    x.set_defaults(func=_export)

    r = sub.add_parser("rule", help="the group rule: one set for curves, one for straights, by the road 1 s ahead",
                       description="The group rule (docs/rl.md, 'The group rule'): per segment group, the catalog "
                                   "set of least weighted cost w lat^2/0.2^2 + (1-w) vel^2/0.6^2 in fixed-set laps "
                                   "on the training tracks.")
    rsub = r.add_subparsers(dest="rule_command", required=True)
    for name, func, helptext in (("fit", _rule_fit, "drive the fixed-set laps and write the rule file (.json)"),
                                 ("sweep", _rule_sweep, "fit for several w and measure each on one track "
                                                        "(exclusive hypervolume over the nominal front)")):
        q = rsub.add_parser(name, help=helptext, description=helptext)
        q.add_argument("--catalog", type=catalog_file, help="catalog file (default: the shipped one)")
        q.add_argument("--track", required=True, action="extend", nargs="+",
                       help="training track(s); repeat or list several")
        if name == "fit":
            q.add_argument("--w", type=checks.number(ge=0, le=1), required=True, help="weight of the lateral term, in [0, 1]")
            q.add_argument("-o", "--output", required=True, type=checks.out_file(".json", what="rule file"),
                           help="the rule file (.json)")
            q.add_argument("--lookahead", type=checks.number(ge=0, le=10, unit="seconds"), default=1.0, help="seconds ahead of the car [s] (default 1)")
        else:
            q.add_argument("--w", type=checks.number(ge=0, le=1), nargs="+", default=[0.2, 0.35, 0.5, 0.65, 0.8],
                           help="weights of the lateral term, each in [0, 1]")
            q.add_argument("--eval-track", required=True, help="track the rules are measured on")
            q.add_argument("--out", type=checks.out_dir, help="output folder (default out/rl/rule_sweep/<eval track>)")
            q.add_argument("--lookahead", type=checks.number(ge=0, le=10, unit="seconds"), nargs="+", default=[1.0],
                           help="seconds ahead of the car [s]; several: one rule per (lookahead, w) (default 1)")
        q.add_argument("--profile", help="loop profile (default: the catalog's, else paper)")
        q.add_argument("--duration", type=checks.duration, default=110.0, help="lap duration [s] (default 110)")
        q.add_argument("--start-index", type=checks.point_index, default=0, help="reference point the laps start on (default 0)")
        q.set_defaults(func=func)

    b = sub.add_parser("bench", help="env throughput on one core (env steps/s, closed-loop sim steps/s)")
    b.add_argument("--steps", type=checks.count(hi=10**6), default=100, help="env steps to time (default 100)")
    b.add_argument("--tracks", nargs="+", default=["tech", "flow"], help="tracks of the environment")
    b.add_argument("--catalog", type=catalog_file, help="catalog file (default: the shipped one)")
    b.set_defaults(func=_bench)
