"""``wmpc catalog``: reduce a MOBO run to a catalog, certify a catalog on full laps, show a catalog."""

from __future__ import annotations

import argparse
import json
import shlex

from ..common.extras import require_extra
from ..errors import ConfigError
from . import checks


def _command(args: argparse.Namespace) -> str:
    """The command line (``wmpc catalog ...``) rebuilt from the parsed options, for the catalog's provenance."""
    if args.catalog_command == "reduce":
        parts = ["reduce", args.run, "--per-group", str(args.per_group), "--seed", str(args.seed)]
    else:
        parts = ["certify", str(args.catalog)]
        for t in args.track:
            parts += ["--track", t]
        for flag, v in (("--duration", args.duration), ("--usage-lat", args.usage_lat),
                        ("--usage-lon", args.usage_lon), ("--starts", args.starts), ("--workers", args.workers),
                        ("--profile", args.profile), ("--start", args.start), ("--run-in", args.run_in or None),
                        ("--perturb", getattr(args, "perturb", None)), ("--report", args.report)):
            if v is not None:
                parts += [flag, str(v)]
    return "wmpc catalog " + " ".join(shlex.quote(p) for p in [*parts, "-o", str(args.output)])


def _reduce(args: argparse.Namespace) -> int:
    require_extra("mobo", "wmpc catalog reduce")
    from pathlib import Path

    from ..mobo.reduce import ReduceOptions, reduce_run

    if not (Path(args.run) / "trials.jsonl").is_file():
        raise ConfigError(f"{args.run}: no MOBO run here (no trials.jsonl)")
    cat, info = reduce_run(args.run, ReduceOptions(per_group=args.per_group, seed=args.seed),
                           provenance={"reduce_command": _command(args)})
    cat.save(args.output)
    fronts = ", ".join(f"{g} front {len(v['front'])} -> {len(v['chosen'])}" for g, v in info.items())
    print(f"wrote {args.output}: {len(cat)} sets ({fronts}), default {cat.default}, hash {cat.content_hash[:12]}")
    return 0


def _check_tracks(args: argparse.Namespace) -> None:
    """Every --track loads (with the usage factors given), before any lap is driven."""
    topt = {k: v for k, v in (("usage_lat", args.usage_lat), ("usage_lon", args.usage_lon)) if v is not None}
    for t in dict.fromkeys(args.track):
        checks.track(t, **topt)


def _certify(args: argparse.Namespace) -> int:
    from ..mobo.certify import CertificationError, CertifyOptions, certify_catalog
    from ..mpc.catalog import Catalog
    from ..mpc.profile import profile_for
    from ..sim.perturb import load_perturbation

    cat = Catalog.load(args.catalog)
    _check_tracks(args)
    topt = {k: v for k, v in (("usage_lat", args.usage_lat), ("usage_lon", args.usage_lon)) if v is not None}
    opts = CertifyOptions(tracks=tuple(args.track), duration=args.duration, track_options=topt, workers=args.workers,
                          starts=args.starts, profile=profile_for(cat, args.profile).name, start=args.start,
                          run_in_s=args.run_in, executor=args.executor, address=args.address,
                          perturb=load_perturbation(args.perturb) if args.perturb else None)
    try:
        full, safe = certify_catalog(cat, opts, command=_command(args))
    except CertificationError as exc:
        if args.report:
            exc.full.save(args.report)
            print(f"wrote {args.report}: every set's per-case results")
        raise
    safe.save(args.output)
    if args.report:
        full.save(args.report)
    n_bad = sum(1 for c in full.certified if not c)
    print(f"wrote {args.output}: {len(safe)} of {len(full)} sets certified on {', '.join(opts.tracks)} "
          f"({n_bad} failed), default {safe.default}, hash {safe.content_hash[:12]}")
    return 0


def _compare(args: argparse.Namespace) -> int:
    require_extra("mobo", "wmpc catalog compare")
    from ..mobo.compare import compare_catalogs
    from ..mpc.catalog import Catalog

    cats = {}
    for spec in args.catalogs:
        name, _, path = spec.rpartition("=")
        if (name or path) in cats:
            raise ConfigError(f"catalog {spec!r}: the name {name or path!r} is given twice; use NAME=PATH")
        cats[name or path] = Catalog.load(path)
    _check_tracks(args)
    topt = {k: v for k, v in (("usage_lat", args.usage_lat), ("usage_lon", args.usage_lon)) if v is not None}
    print(f"loop profile: {args.profile or 'paper'}")
    doc = {"duration_s": args.duration, "tracks": {}}
    for track in args.track:
        fronts, ref = compare_catalogs(cats, track, duration=args.duration, track_options=topt,
                                       ref_point=args.ref_point, workers=args.workers, profile=args.profile or "paper")
        print(f"{track}, {args.duration or 'one lap'} s per set, hypervolume of (RMS lat [m], RMS vel [m/s]) "
              f"up to ({ref[0]:.4f}, {ref[1]:.4f}):")
        for name, f in fronts.items():
            print(f"  {name}: {len(f.points)} of {len(f.laps)} sets feasible, hypervolume {f.hypervolume:.5f}")
        doc["tracks"][track] = {"ref_point": list(ref), "catalogs": {n: {"hypervolume": f.hypervolume,
                                                                          "laps": list(f.laps)}
                                                                      for n, f in fronts.items()}}
    if len(args.track) == 1:  # the one-track layout of earlier files
        doc = {"track": args.track[0], "duration_s": args.duration, **doc["tracks"][args.track[0]]}
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(doc, fh, indent=1)
        print(f"wrote {args.json}")
    return 0


def _envelope(args: argparse.Namespace) -> int:
    require_extra("rl", "wmpc catalog envelope")
    from pathlib import Path

    from ..errors import ConfigError
    from ..mpc.catalog import Catalog
    from ..rl.envelope import EnvelopeOptions, EnvelopeRun, store_in_catalog
    from ..sim.perturb import load_perturbation

    check = load_perturbation(args.check) if args.check else None  # before anything is driven
    cat = Catalog.load(args.catalog) if args.catalog else None
    if cat is None:
        from ..rl.switching import default_catalog

        cat = default_catalog()
    if args.policy is None:
        from .. import data

        args.policy = str(Path(data.__file__).parent / "policy.onnx")
    policy = None if args.policy == "none" else args.policy
    from ..rl.envelope import default_sets

    sets = default_sets(len(cat)) if args.sets is None else tuple(args.sets)
    opts = EnvelopeOptions(tracks=tuple(args.track or ("monteblanco", "modena")), sets=sets, policy=policy,
                           factors=tuple(args.factors) if args.factors else EnvelopeOptions.factors,
                           duration=args.duration, starts=args.starts, run_in_s=args.run_in, usage=args.usage,
                           model_delay_s=args.model_delay, model_mu_scale=args.model_mu_scale,
                           estimate_friction=args.estimate_friction, friction_prior=args.friction_prior)
    if args.combine:
        from ..rl.envelope import combine

        envs = {}
        for d in args.combine:
            f = Path(d) / "envelope.json"
            if not f.is_file():
                raise ConfigError(f"--combine {d}: no envelope.json (run the envelope there first)")
            e = json.loads(f.read_text())
            if e["catalog_hash"] != cat.content_hash:
                raise ConfigError(f"--combine {d}: envelope of catalog {e['catalog_hash'][:12]}, not of "
                                  f"{cat.content_hash[:12]}")
            envs[Path(d).name] = e
        env = combine(envs)
        for n, b in env["summary"].items():
            print(f"{n}: holds to {b['holds_to']:g}, fails at {b['fails_at']} ({', '.join(b['decided_by'])})")
        if not args.output:
            raise ConfigError("--combine needs -o/--output (the catalog to write)")
        store_in_catalog(cat, env).save(args.output)
        print(f"wrote {args.output}: the envelope in its certification record")
        return 0
    run = EnvelopeRun(cat, opts, args.out)
    import sys

    run.command = "wmpc " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    if check is not None:
        res = run.check(check)
        for lap in res["laps"]:
            print(f"{lap['track']:24s} {lap['controller']:8s} rms_lat {lap['rms_lat_m']:.3f} m (nominal "
                  f"{lap['nominal_rms_lat_m']:.3f} m, x {lap['rms_ratio']:.2f})")
        print(f"{res['describe']}, model delay {args.model_delay:g} s, model mu x {args.model_mu_scale:g}, friction "
              f"estimate {'on' if args.estimate_friction else 'off'}: every lap in the corridor: {res['holds']} "
              f"({len(res['departures'])} departures); worst lap rms ratio {res['max_rms_ratio_lap']:.2f} -> "
              f"{args.out}/check.json")
        return 0 if res["holds"] else 1
    env = run.run()
    for n, b in env["summary"].items():
        print(f"{n}: holds to {b['holds_to']:g}, fails at {b['fails_at']}")
    print(f"wrote {args.out}/envelope.json, envelope.md and figures")
    if args.output:
        store_in_catalog(cat, env).save(args.output)
        print(f"wrote {args.output}: the envelope in its certification record")
    return 0


def _assume(args: argparse.Namespace) -> int:
    import dataclasses

    from ..mpc.assumptions import ControllerAssumptions
    from ..mpc.catalog import Catalog

    cat = Catalog.load(args.catalog)
    a = ControllerAssumptions(model_delay_s=args.model_delay, model_mu_scale=args.model_mu_scale)
    out = dataclasses.replace(cat, assumptions=a).save(args.output)
    print(json.dumps({"catalog": str(out), "catalog_hash": cat.content_hash, "assumptions": a.to_dict()}, indent=1))
    return 0


def _show(args: argparse.Namespace) -> int:
    from ..mpc.catalog import Catalog
    from ..mpc.ocp import THETA_NAMES

    cat = Catalog.load(args.catalog)
    if args.json:
        print(json.dumps(cat.to_dict(), indent=1))
        return 0
    print(f"{args.catalog}: {len(cat)} sets, default {cat.default}, hash {cat.content_hash[:16]}"
          + ("" if cat.assumptions.is_nominal else f", assumes {cat.assumptions.to_dict()}"))
    head = " ".join(f"{n:>7s}" for n in THETA_NAMES)
    print(f"  #  {head}  origin            certified  J curve (max lat, rms vel)  J straight")
    for i, row in enumerate(cat.theta):
        obj = cat.objectives[i] or {}
        jc = obj.get("curve", {})
        js = obj.get("straight", {})

        def fmt(d):
            if not isinstance(d, dict) or not d:
                return "-"
            vals = [d.get("J0_max_lat_m"), d.get("J1_rms_vel_mps")]
            return "/".join(f"{v:.3f}" if isinstance(v, (int, float)) else "?" for v in vals)

        mark = "*" if i == cat.default else " "
        vals = " ".join(f"{v:7.1f}" for v in row)
        print(f"{mark}{i:2d}  {vals}  {cat.origin[i]:16s}  {str(cat.certified[i]):9s}  {fmt(jc):27s} {fmt(js)}")
    return 0


def register(subparsers) -> None:
    """Add the ``catalog`` command and its sub-commands to the ``wmpc`` parser."""
    p = subparsers.add_parser("catalog", help="reduce, certify and show weight-set catalogs",
                              description="The catalog A of safe weight sets (paper, Algorithm 2).")
    sub = p.add_subparsers(dest="catalog_command", required=True)
    red = sub.add_parser("reduce", help="Pareto fronts of a MOBO run -> catalog (Algorithm 2)")
    red.add_argument("run", help="MOBO run folder (with trials.jsonl)")
    red.add_argument("--per-group", type=checks.count(hi=1000), default=15, help="sets per segment group (default 15)")
    red.add_argument("--seed", type=checks.seed, default=0, help="k-means seed, 0..2**32-1 (default 0)")
    red.add_argument("-o", "--output", required=True, type=checks.out_file(".json", what="catalog"),
                     help="catalog JSON to write")
    red.set_defaults(func=_reduce)
    cer = sub.add_parser("certify", help="drive every set for a lap on each track; keep the sets that pass")
    cer.add_argument("catalog", type=checks.in_file(".json", ".csv", what="catalog"), help="catalog JSON or CSV")
    cer.add_argument("--track", action="append", required=True, help="certification track (repeat)")
    cer.add_argument("--duration", type=checks.duration, help="seconds per lap (default: one lap at reference speed + 2%%)")
    cer.add_argument("--usage-lat", type=checks.usage, help="lateral g-g usage of computed speed profiles (0, 1] "
                       "(default 1.0, the full limits; tracks with their own speed keep it)")
    cer.add_argument("--usage-lon", type=checks.usage, help="longitudinal g-g usage of computed speed profiles (0, 1] "
                       "(default 1.0)")
    cer.add_argument("--starts", type=checks.count(hi=1000), default=1,
                     help="laps per track from this many evenly spaced points (default 1: the lap start)")
    cer.add_argument("--workers", type=checks.workers, default=1, help="processes (default 1)")
    cer.add_argument("--executor", choices=("local", "ray"), default="local",
                     help="where the laps run: local processes or a Ray cluster (the same results)")
    cer.add_argument("--address", help="Ray cluster address (with --executor ray; default: a Ray on this machine)")
    cer.add_argument("--profile", choices=("paper", "ideal"),
                     help="loop profile of the laps (default: the one the catalog was made under, else paper)")
    cer.add_argument("--start", choices=("paper", "consistent", "ideal"),
                     help="how the car is placed at each start (default: the profile's; 'consistent' on the "
                          "reference's own motion for mid-track starts)")
    cer.add_argument("--run-in", type=checks.number(ge=0, lt=60, unit="seconds"), default=0.0, metavar="S",
                     help="a mid-lap start places the car S s of reference time earlier and checks the g-g limit "
                          "from its start point on (the corridor from the first step), like MOBO's run_in_s "
                          "(default 0)")
    cer.add_argument("--perturb", type=checks.in_file(".yaml", ".yml", ".json", what="perturbation file"),
                     metavar="FILE", help="plant perturbation file (friction, mass, actuator delay/lag, "
                     "sensor noise) of every lap, recorded in the certification (docs/envelope.md)")
    cer.add_argument("--report", type=checks.out_file(".json", what="catalog"),
                     help="also write the full catalog with every set's flags and metrics")
    cer.add_argument("-o", "--output", required=True, type=checks.out_file(".json", what="catalog"),
                     help="safe catalog JSON to write")
    cer.set_defaults(func=_certify)
    cmp_ = sub.add_parser("compare", help="run each catalog's sets as nominal NMPCs; hypervolume of each front")
    cmp_.add_argument("catalogs", nargs="+", help="catalogs as [NAME=]PATH (JSON or 7-column CSV)")
    cmp_.add_argument("--track", action="append", required=True,
                      help="track of the laps, e.g. monteblanco (repeat: each track is compared on its own)")
    cmp_.add_argument("--duration", type=checks.duration, default=110.0, help="seconds per lap (default 110, the paper's)")
    cmp_.add_argument("--usage-lat", type=checks.usage, help="lateral g-g usage of computed speed profiles (0, 1] "
                       "(default 1.0, the full limits; tracks with their own speed keep it)")
    cmp_.add_argument("--usage-lon", type=checks.usage, help="longitudinal g-g usage of computed speed profiles (0, 1] "
                       "(default 1.0)")
    cmp_.add_argument("--ref-point", type=checks.number(gt=0), nargs=2, metavar=("LAT", "VEL"),
                      help="hypervolume reference point (default 1.2 x the worst feasible set)")
    cmp_.add_argument("--workers", type=checks.workers, default=1, help="processes (default 1)")
    cmp_.add_argument("--profile", choices=("paper", "ideal"), help="loop profile of every lap (default: paper)")
    cmp_.add_argument("--json", type=checks.out_file(".json", what="JSON file"),
                      help="write every lap's metrics and the hypervolumes to this file")
    cmp_.set_defaults(func=_compare)
    env = sub.add_parser("envelope", help="how far the plant may differ from the model (friction, delay, lag, mass, "
                         "noise): bisected boundaries, report and plots (docs/envelope.md)")
    env.add_argument("catalog", nargs="?", type=checks.in_file(".json", ".csv", what="catalog"),
                     help="catalog JSON (default: the shipped one)")
    env.add_argument("--track", action="append", help="track (repeat; default monteblanco and modena)")
    env.add_argument("--sets", type=int, nargs="*", default=None,
                     help="fixed sets to drive (default: the catalog's first, middle and last; none given: the "
                          "policy only)")
    env.add_argument("--policy",
                     help="policy file that switches sets, or 'none' (default: the shipped policy.onnx)")
    env.add_argument("--factors", nargs="+", help="factors to bisect (default: mu_scale delay_s lag_s mass_scale "
                     "noise_scale)")
    env.add_argument("--duration", type=checks.duration, default=110.0, help="seconds of a lap, split over the starts (110)")
    env.add_argument("--starts", type=checks.count(lo=1, hi=64, what="starts"), default=4, help="spread starts per lap (default 4)")
    env.add_argument("--run-in", type=checks.number(ge=0, lt=30, unit="seconds"), default=2.0, help="run-in before a mid-lap start [s] (default 2)")
    env.add_argument("--usage", type=checks.usage, default=0.85, help="g-g usage of computed speed profiles (0.85)")
    env.add_argument("--out", type=checks.out_dir, default="out/envelope", help="output folder (resumes from its cells.jsonl)")
    env.add_argument("--model-delay", type=checks.number(ge=0, le=2.5, unit="seconds"), default=0.0, metavar="S",
                     help="actuator delay the controller knows and compensates on the perturbed laps [s] (default 0)")
    env.add_argument("--model-mu-scale", type=checks.number(gt=0, le=1.5), default=1.0, metavar="X",
                     help="friction the controller is built for on the perturbed laps (model, g-g-v, reference) (1)")
    env.add_argument("--estimate-friction", action="store_true",
                     help="the controller estimates the friction online on the perturbed laps and slows its reference")
    env.add_argument("--friction-prior", type=checks.number(ge=0.3, le=1.0), default=None, metavar="X",
                     help="with --estimate-friction: the friction assumed until the measured states show more grip "
                          "(default 0.6; 1: none)")
    env.add_argument("--combine", nargs="+", metavar="DIR", help="combine finished envelope folders (one per "
                     "track) into one envelope and store it in the catalog (-o); drives nothing")
    env.add_argument("--check", metavar="FILE", type=checks.in_file(".yaml", ".yml", ".json", what="perturbation file"), help="drive only this perturbation file (and the nominal) and compare "
                     "each lap's rms lateral deviation with the nominal's; exit 1 if a lap leaves the corridor")
    env.add_argument("-o", "--output", type=checks.out_file(".json", what="catalog"), help="write the catalog with the envelope in its certification record")
    env.set_defaults(func=_envelope)
    asm = sub.add_parser("assume", help="record what a controller built from the catalog assumes (the delay it "
                         "compensates, the friction it is built for); exported packages and FMUs follow it")
    asm.add_argument("catalog", type=checks.in_file(".json", ".csv", what="catalog"), help="catalog JSON or CSV")
    asm.add_argument("--model-delay", type=checks.number(ge=0, le=2.5, unit="seconds"), default=0.0, metavar="S",
                     help="actuator delay compensated [s] (default 0)")
    asm.add_argument("--model-mu-scale", type=checks.number(gt=0, le=1.5), default=1.0, metavar="X",
                     help="friction factor the model and its g-g-v constraint are built for (default 1)")
    asm.add_argument("-o", "--output", type=checks.out_file(".json", what="catalog"), required=True,
                     help="catalog to write (the sets, their certification and hash unchanged)")
    asm.set_defaults(func=_assume)
    show = sub.add_parser("show", help="print a catalog")
    show.add_argument("catalog", type=checks.in_file(".json", ".csv", what="catalog"), help="catalog JSON or CSV")
    show.add_argument("--json", action="store_true", help="print the JSON")
    show.set_defaults(func=_show)
