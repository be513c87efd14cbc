"""``wmpc verify``: whether a catalog, its policies and packages belong together (exit 1 naming the first
mismatch); ``wmpc pipeline``: run a pipeline file, or verify its artefacts."""

from __future__ import annotations

import argparse
from pathlib import Path

from . import checks


def shipped_artefacts() -> tuple[Path, list[Path]]:
    """The shipped catalog and the policies shipped with it (``wmpc_fmi/data``)."""
    from importlib.resources import files

    data = Path(str(files("wmpc_fmi.data")))
    return data / "catalog_default.json", [p for p in (data / "policy.onnx", data / "rule_default.json") if p.is_file()]


def _print_checks(checks) -> None:
    for c in checks:
        mark = {True: "ok  ", False: "FAIL", None: "skip"}[c.ok]
        print(f"{mark} {c.name}: {c.detail}")


def _extras(feature: str) -> None:
    from ..common.extras import require_extra

    for extra in ("mobo", "rl"):  # MOBO run files and configs; the policies (onnxruntime, torch)
        require_extra(extra, feature)


def _verify(args: argparse.Namespace) -> int:
    _extras("wmpc verify")
    from ..pipeline.verify import VerifyError, verify

    catalog, policies = (args.catalog, args.policy) if args.catalog else shipped_artefacts()
    if args.catalog is None and args.policy:
        policies = args.policy
    try:
        checks = verify(catalog, policies=policies or (), packages=args.package or (), fmus=args.fmu or (),
                        root=args.root, recheck=args.recheck, require_envelope=args.require_envelope)
    except VerifyError as exc:
        _print_checks(exc.checks)
        print(f"verify: the artefacts do not belong together: {exc}")
        return 1
    _print_checks(checks)
    print(f"verify: {sum(c.ok is True for c in checks)} checks passed, {sum(c.ok is None for c in checks)} skipped")
    return 0


def add_verify_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--catalog", type=checks.in_file(".json", ".csv", what="catalog"), help="catalog file (default: the shipped catalog and its shipped policies)")
    p.add_argument("--policy", action="append", type=checks.in_file(".onnx", ".json", ".zip", ".pt", what="policy"),
                   help="policy file that must index the catalog (repeatable)")
    p.add_argument("--package", action="append", help="exported controller package folder (repeatable)")
    p.add_argument("--fmu", action="append", type=checks.in_file(".fmu", what="FMU"),
                   help="exported FMU whose provenance record must carry the hashes of this catalog, of one of the "
                        "policies and of the vehicle in use ($WMPC_VEHICLE) (repeatable)")
    p.add_argument("--root", default=".", help="folder the catalog's provenance paths are relative to")
    p.add_argument("--recheck", type=checks.count(lo=0, hi=10**4), default=0,
                   help="θ of the catalog's MOBO run to evaluate again under today's evaluation (0: no laps)")
    p.add_argument("--require-envelope", action="store_true",
                   help="fail unless the catalog's certification record holds an envelope that can be checked")


def _run(args: argparse.Namespace) -> int:
    _extras("wmpc pipeline run")
    import time

    from ..pipeline.runner import run_pipeline
    from ..pipeline.stages import build_stages

    stages, out, _ = build_stages(args.file)
    t0 = time.perf_counter()
    outcome = run_pipeline(stages, out, only=args.only, progress=print)
    ran = [o.name for o in outcome if o.status != "skipped"]
    print(f"pipeline {args.file}: {len(outcome)} stages in {time.perf_counter() - t0:.1f} s; ran: "
          f"{', '.join(ran) or 'none (all current)'}; report: {out / 'report' / 'report.md'}")
    return 0


def _pipeline_verify(args: argparse.Namespace) -> int:
    _extras("wmpc pipeline verify")
    from ..pipeline.runner import read_lock
    from ..pipeline.stages import build_stages, pipeline_vehicle
    from ..pipeline.verify import VerifyError, pipeline_artefacts, verify
    from ..vehicle import use_vehicle

    _, out, raw = build_stages(args.file)
    st = read_lock(out)["stages"]
    try:
        arts = pipeline_artefacts(out, st)
    except KeyError as exc:
        print(f"verify: {out}: stage output {exc} not recorded; run the pipeline first")
        return 1
    for p in arts["absent"]:
        print(f"skip {p}: recorded in {out / 'pipeline.lock.json'} but not in the folder")
    try:
        with use_vehicle(pipeline_vehicle(args.file, raw)):  # today's evaluation is that of the pipeline's vehicle
            checks = verify(arts["catalog"], policies=arts["policies"], packages=arts["packages"], fmus=arts["fmus"],
                            root=out, recheck=args.recheck, require_envelope=args.require_envelope)
    except VerifyError as exc:
        _print_checks(exc.checks)
        print(f"verify: the artefacts do not belong together: {exc}")
        return 1
    _print_checks(checks)
    return 0


def register(subparsers) -> None:
    """Add ``wmpc pipeline`` and ``wmpc verify``."""
    pp = subparsers.add_parser("pipeline", help="from a pipeline file to catalog, policy, exports and a report",
                               description="Run a pipeline file (training/pipeline_*.yaml): each stage is keyed by "
                                           "the hashes of its inputs and skipped while current.")
    sub = pp.add_subparsers(dest="pipeline_command", required=True)
    r = sub.add_parser("run", help="run the stages that are not current")
    r.add_argument("file", type=checks.in_file(".yaml", ".yml", what="pipeline file"),
                   help="pipeline file, e.g. training/pipeline_quick.yaml")
    r.add_argument("--only", action="append", help="run this stage and what it needs, nothing after (repeatable)")
    r.set_defaults(func=_run)
    v = sub.add_parser("verify", help="check that the pipeline's artefacts belong together")
    v.add_argument("file", type=checks.in_file(".yaml", ".yml", what="pipeline file"), help="pipeline file")
    v.add_argument("--recheck", type=checks.count(lo=0, hi=10**4), default=0, help="θ of the MOBO run to evaluate again (0: no laps)")
    v.add_argument("--require-envelope", action="store_true",
                   help="fail unless the certified catalog's record holds an envelope that can be checked")
    v.set_defaults(func=_pipeline_verify)
    p = subparsers.add_parser("verify", help="check that a catalog, its policies and packages belong together",
                              description=__doc__.splitlines()[0])
    add_verify_arguments(p)
    p.set_defaults(func=_verify)
