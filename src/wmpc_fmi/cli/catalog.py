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
                        ("--report", args.report)):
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

    cat = Catalog.load(args.catalog)
    _check_tracks(args)
    topt = {k: v for k, v in (("usage_lat", args.usage_lat), ("usage_lon", args.usage_lon)) if v is not None}
    opts = CertifyOptions(tracks=tuple(args.track), duration=args.duration, track_options=topt, workers=args.workers,
                          starts=args.starts, profile=profile_for(cat, args.profile).name, start=args.start,
                          run_in_s=args.run_in, executor=args.executor, address=args.address)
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


def _show(args: argparse.Namespace) -> int:
    from ..mpc.catalog import Catalog
    from ..mpc.ocp import THETA_NAMES

    cat = Catalog.load(args.catalog)
    if args.json:
        print(json.dumps(cat.to_dict(), indent=1))
        return 0
    print(f"{args.catalog}: {len(cat)} sets, default {cat.default}, hash {cat.content_hash[:16]}")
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
    show = sub.add_parser("show", help="print a catalog")
    show.add_argument("catalog", type=checks.in_file(".json", ".csv", what="catalog"), help="catalog JSON or CSV")
    show.add_argument("--json", action="store_true", help="print the JSON")
    show.set_defaults(func=_show)
