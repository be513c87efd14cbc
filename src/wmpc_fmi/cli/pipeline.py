"""``wmpc verify``: whether a catalog, its policies and packages belong together (exit 1 naming the first
mismatch); ``wmpc pipeline``: run a pipeline file, or verify its artefacts."""

from __future__ import annotations

import argparse
from pathlib import Path


def shipped_artefacts() -> tuple[Path, list[Path]]:
    """The shipped catalog and the policies shipped with it (``wmpc_fmi/data``)."""
    from importlib.resources import files

    data = Path(str(files("wmpc_fmi.data")))
    return data / "catalog_default.json", [p for p in (data / "policy.onnx", data / "rule_default.json") if p.is_file()]


def _print_checks(checks) -> None:
    for c in checks:
        mark = {True: "ok  ", False: "FAIL", None: "skip"}[c.ok]
        print(f"{mark} {c.name}: {c.detail}")


def _verify(args: argparse.Namespace) -> int:
    from ..pipeline.verify import VerifyError, verify

    catalog, policies = (args.catalog, args.policy) if args.catalog else shipped_artefacts()
    if args.catalog is None and args.policy:
        policies = args.policy
    try:
        checks = verify(catalog, policies=policies, packages=args.package or (), root=args.root,
                        recheck=args.recheck)
    except VerifyError as exc:
        _print_checks(exc.checks)
        print(f"verify: the artefacts do not belong together: {exc}")
        return 1
    _print_checks(checks)
    print(f"verify: {sum(c.ok is True for c in checks)} checks passed, {sum(c.ok is None for c in checks)} skipped")
    return 0


def add_verify_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--catalog", help="catalog file (default: the shipped catalog and its shipped policies)")
    p.add_argument("--policy", action="append", help="policy file that must index the catalog (repeatable)")
    p.add_argument("--package", action="append", help="exported controller package folder (repeatable)")
    p.add_argument("--root", default=".", help="folder the catalog's provenance paths are relative to")
    p.add_argument("--recheck", type=int, default=0,
                   help="θ of the catalog's MOBO run to evaluate again under today's evaluation (0: no laps)")


def register(subparsers) -> None:
    """Add ``wmpc verify``."""
    p = subparsers.add_parser("verify", help="check that a catalog, its policies and packages belong together",
                              description=__doc__.splitlines()[0])
    add_verify_arguments(p)
    p.set_defaults(func=_verify)
