"""``wmpc fmu``: build the vehicle plant FMU (FMI 2.0 co-simulation) and check FMUs.

    wmpc fmu build [-o DIR] [--dt 0.02] [--substeps 4] [--name VehiclePlant] [--variant si kmh_deg]
    wmpc fmu check FILE.fmu [--plant-map MAP.yaml]

``check`` exits 0 for a valid FMU (and mapping) and 2, as for any bad input, when the file is not an FMU,
fmpy's validation finds problems or the mapping does not fit; every problem is listed with the file.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from ..errors import ConfigError
from . import checks

#: bytes of generated C per RK4 sub-step (the plant's step is unrolled: 22 kB at 1, 84 kB at 8 sub-steps)
C_BYTES_PER_SUBSTEP = 8.8e3
SUBSTEPS_MAX = 100


def register(subparsers) -> None:
    p = subparsers.add_parser("fmu", help="build the vehicle plant FMU (FMI 2.0 co-simulation)",
                              description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="fmu_command", required=True)

    b = sub.add_parser("build", help="generate, compile and zip VehiclePlant.fmu")
    b.add_argument("-o", "--out", type=checks.out_dir, default=Path("build/fmu"), help="output folder (default build/fmu)")
    b.add_argument("--dt", type=checks.number(gt=0, le=1.0, unit="seconds"), default=0.02,
                   help="fixed communication step [s], in (0, 1] (default 0.02)")
    b.add_argument("--substeps", default=4, help=f"RK4 sub-steps per step, 1..{SUBSTEPS_MAX} (default 4)",
                   type=checks.count(hi=SUBSTEPS_MAX, cost=lambda n: f"about {checks.size_text(n * C_BYTES_PER_SUBSTEP)} "
                                     "of generated C to compile: each sub-step is unrolled"))
    b.add_argument("--name", default=None, help="modelName/modelIdentifier (one variant only; default from variant)")
    b.add_argument("--variant", nargs="+", default=["si"], metavar="VARIANT",
                   help="'si' (SI units), a name under fmus/variants/ (e.g. kmh_deg) or a variant YAML; several allowed")
    b.add_argument("--vehicle", type=checks.in_file(".yaml", ".yml", what="vehicle YAML"), default=None,
                   help="vehicle YAML for the parameter start values (default: the packaged research car, "
                        "wmpc_fmi/data/vehicle_edgar.yaml)")
    b.set_defaults(func=_build)

    c = sub.add_parser("check", help="validate an FMU with fmpy (and a plant mapping against it)",
                       description="Validate an FMU with fmpy (and a plant mapping against it). Exit code 0: valid; "
                                   "2: not an FMU, validation problems or a mapping that does not fit (each listed).")
    c.add_argument("fmu", type=Path, help="the .fmu file")
    c.add_argument("--plant-map", type=checks.in_file(".yaml", ".yml", what="mapping"), default=None,
                   help="mapping YAML to check against the FMU (default: none, the FMU alone)")
    c.set_defaults(func=_check)


def _build(args: argparse.Namespace) -> int:
    from ..export.fmu import FmuBuildOptions, build_fmu
    from ..vehicle import load_vehicle_params

    if args.name and len(args.variant) > 1:
        raise ConfigError(f"--name needs a single --variant, got {args.variant}")
    vehicle = load_vehicle_params(args.vehicle)
    # every variant's options before the first build
    options = [FmuBuildOptions(dt=args.dt, substeps=args.substeps, model_name=args.name,
                               variant=None if v == "si" else v) for v in args.variant]
    from ..export.fmu import fmu_spec

    for o in options:
        fmu_spec(vehicle, o)  # the variant file and its mapping onto the model
    built = [str(build_fmu(args.out, o, vehicle)) for o in options]
    print(json.dumps({"fmus": built}, indent=2))
    return 0


def _check(args: argparse.Namespace) -> int:
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu

    from ..errors import FmuError
    from ..sim.fmu_plant import PlantMapping

    if not args.fmu.is_file():
        raise ConfigError(f"{args.fmu}: no such FMU")
    try:
        problems = validate_fmu(str(args.fmu))
    except Exception as exc:  # noqa: BLE001 - fmpy raises zipfile/XML/bare errors for a file that is no FMU
        raise FmuError(f"{args.fmu}: not a readable FMU: {type(exc).__name__}: {exc}") from exc
    if args.plant_map is not None and not problems:
        try:
            PlantMapping.load(args.plant_map).validate(read_model_description(str(args.fmu)), args.fmu.name)
        except ConfigError as exc:
            problems.append(str(exc))
    if problems:
        raise FmuError(f"{args.fmu}: {len(problems)} problem(s):\n  " + "\n  ".join(problems))
    print(f"{args.fmu}: OK")
    return 0
