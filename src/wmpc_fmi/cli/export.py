"""``wmpc export``: export deployable artefacts.

    wmpc export controller --catalog FILE -o DIR [--target aarch64-linux-gnu] [--track TRACK]
                           [--demo-seconds 10] [--build] [--model-delay S] [--model-mu-scale X]
    wmpc export controller-fmu [--catalog FILE] -o DIR [--track TRACK] [--profile P] [--no-binary]
                               [--model-delay S] [--model-mu-scale X]
    wmpc export policy [--policy FILE] [--catalog FILE] -o DIR [--track TRACK] [--no-demo] [--build]
    wmpc export policy-fmu [--policy FILE] [--catalog FILE] -o DIR [--track TRACK] [--sources-only]
                           [--target aarch64-linux-gnu]

``controller`` writes the NMPC as a C package with the catalog compiled in (see
``docs/controller_export.md``); ``--target`` makes its Makefile and CMake toolchain file cross-build for
the car's ECU (default: this machine); ``--track`` adds a demo reference and a short closed-loop run to
replay with ``make demo`` and ``make check`` (a cross target gets one by default); ``--build`` also
compiles the package's shared library for Python. ``policy`` compiles the policy ONNX to a C package with
its observation builder and reference, ``policy-fmu`` builds it as an FMI 3.0 FMU with an FMI-LS-BUS CAN
terminal (see ``docs/policy_c.md``).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from . import checks


def register(subparsers) -> None:
    p = subparsers.add_parser("export", help="export deployable artefacts (the NMPC and the policy as C packages)",
                              description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="export_command", required=True)
    c = sub.add_parser("controller", help="the NMPC as a C package with the catalog as a lookup table")
    c.add_argument("--catalog", type=Path, required=True,
                   help="catalog JSON or headerless 7-column CSV of θ rows; every set must be certified "
                        "(wmpc catalog certify) unless --allow-uncertified")
    c.add_argument("--allow-uncertified", action="store_true",
                   help="export a catalog with sets that are not certified (failed, never certified, or edited "
                        "after certification): UNSAFE, the controller may switch to a set no certification lap "
                        "has checked (it may leave the corridor or the g-g limits); for tests and research only")
    c.add_argument("-o", "--out", type=checks.out_dir, required=True, help="package folder to write")
    c.add_argument("--target", default="host",
                   help="build target: host (default) or a GNU triple, e.g. aarch64-linux-gnu (cross compiler, "
                        "HPIPM/BLASFEO for it from $HPIPM_DIR/$BLASFEO_DIR or fetched once)")
    c.add_argument("--track", default=None,
                   help="track for demo/ (built-in name, file or shared-data name); omitted: no demo, or for a "
                        "cross --target monteblanco (shared data) or tech")
    c.add_argument("--demo-seconds", type=checks.number(gt=0, le=600, unit="seconds"), default=10.0, help="length of the demo run [s] (default 10)")
    c.add_argument("--build", action="store_true", help="also compile the shared library for Python")
    _assumption_args(c)
    c.set_defaults(func=_controller)
    q = sub.add_parser("policy", help="the weight-selection policy (its ONNX compiled to C) as a C package")
    q.add_argument("--policy", type=checks.in_file(".onnx", what="policy"), default=None,
                   help="policy ONNX (PPO's or fitted Q's export; default: the shipped policy.onnx)")
    q.add_argument("--catalog", type=checks.in_file(".json", ".csv", what="catalog"), default=None,
                   help="catalog the policy must fit (size and hash); supplies a hash the file lacks")
    q.add_argument("-o", "--out", type=checks.out_dir, required=True, help="package folder to write")
    q.add_argument("--track", default=None,
                   help="the reference the policy previews (built-in name, file or shared-data name; default "
                        "monteblanco where the shared data has it, else tech)")
    q.add_argument("--no-demo", action="store_true", help="leave out demo/ (the recorded runs of make check)")
    q.add_argument("--build", action="store_true", help="also compile the shared library for Python")
    q.set_defaults(func=_policy)
    f = sub.add_parser("controller-fmu", help="the NMPC as a virtual ECU: FMI 3.0 FMU with an FMI-LS-BUS CAN terminal",
                       description="Build WmpcController.fmu: the controller package's C (same templates and "
                                   "driver as `export controller`, catalog as a const table) behind one CAN "
                                   "terminal of FMI-LS-BUS 1.0.0, the reference as a resource (docs/vecu.md).")
    f.add_argument("--catalog", type=checks.in_file(".json", ".csv", what="catalog"), default=None,
                   help="catalog JSON/CSV (default: the catalog the shipped policy was trained for)")
    f.add_argument("--allow-uncertified", action="store_true",
                   help="build with a catalog whose sets are not all certified (UNSAFE: see `wmpc export controller`)")
    f.add_argument("-o", "--out", type=checks.out_dir, required=True, help="folder for WmpcController.fmu")
    f.add_argument("--track", default="oval", help="track whose reference is the FMU's resource (default oval)")
    f.add_argument("--profile", default=None, help="loop profile (default: the catalog's)")
    f.add_argument("--no-binary", action="store_true", help="no binary for this machine (sources/ only, or --target's)")
    f.add_argument("--target", action="append", default=[], metavar="TRIPLE",
                   help="also cross-build binaries/ for this target, e.g. aarch64-linux-gnu (repeatable)")
    f.add_argument("--fmi-version", type=int, choices=(2, 3), default=3,
                   help="3 (default): the FMI-LS-BUS CAN node; 2: the same node at signal level (DBC signals as Reals)")
    _assumption_args(f)
    f.set_defaults(func=_controller_fmu)
    g = sub.add_parser("loop-ssp", help="the signal-level loop as an SSP 1.0: FMI 2.0 plant + FMI 2.0 NMPC vECU",
                       description="Write an SSP 1.0 package (SystemStructure.ssd, the FMUs under resources/, the "
                                   "start state as resources/start.ssv) that fmpy.ssp runs (docs/vecu.md).")
    g.add_argument("--catalog", type=checks.in_file(".json", ".csv", what="catalog"), default=None,
                   help="catalog (default: the catalog the shipped policy was trained for)")
    g.add_argument("--track", default="oval", help="track of the reference and the start state (default oval)")
    g.add_argument("--start-index", type=checks.count(lo=0), default=0, help="reference point to start on (default 0)")
    g.add_argument("-o", "--out", type=checks.out_file(".ssp", what="SSP"), required=True, help="the .ssp to write")
    g.add_argument("--ssp-version", type=int, choices=(1, 2), default=1,
                   help="1 (default): the signal-level loop above; 2: the bus loop of a SIL scenario (plant, policy "
                        "and NMPC vECUs, FMI 3.0 LS-BUS nodes, on the bus-simulation FMU), validated (docs/vecu.md)")
    g.add_argument("--scenario", type=checks.in_file(".yaml", ".yml", what="scenario"), default=None,
                   help="SSP 2.0: the SIL scenario whose track, start and policy the loop takes (default "
                        "hil_sim/nominal.yaml)")
    g.add_argument("--work", type=checks.out_dir, default=None,
                   help="SSP 2.0: folder for the FMUs built on the way (default out/loop_ssp)")
    g.add_argument("--container", type=checks.out_file(".fmu", what="container FMU"), default=None,
                   help="SSP 2.0: also assemble it as one container FMU with fmu-manipulation-toolbox")
    g.add_argument("--run", type=checks.number(gt=0, le=36000, unit="s"), default=None, metavar="SECONDS",
                   help="with --container: run it for SECONDS with fmpy.simulate_fmu and print the deviations")
    g.set_defaults(func=_loop_ssp)
    bf = sub.add_parser("bus-fmu", help="the CAN bus as an FMI 3.0 bus-simulation FMU (FMI-LS-BUS), a terminal per node",
                        description="Write WmpcCanBus.fmu: one CAN terminal per port; every frame a node sends goes "
                                    "to every other port, arbitrated by CAN ID (docs/vecu.md).")
    bf.add_argument("-o", "--out", type=checks.out_dir, required=True, help="folder for WmpcCanBus.fmu")
    bf.add_argument("--ports", default="Plant,Policy,Controller",
                    help="comma-separated port names, one per node (default Plant,Policy,Controller)")
    bf.set_defaults(func=_bus_fmu)
    pf = sub.add_parser("policy-fmu", help="the policy as a virtual ECU: FMI 3.0 co-simulation FMU, one FMI-LS-BUS "
                                          "CAN terminal")
    pf.add_argument("--policy", type=checks.in_file(".onnx", what="policy"), default=None, help="policy ONNX (default: the shipped policy.onnx)")
    pf.add_argument("--catalog", type=checks.in_file(".json", ".csv", what="catalog"), default=None, help="catalog the policy must fit (size and hash)")
    pf.add_argument("-o", "--out", type=checks.out_dir, required=True, help="folder for WmpcPolicy.fmu")
    pf.add_argument("--track", default=None, help="the policy's reference, resources/reference.csv (default as "
                                                 "`wmpc export policy`)")
    pf.add_argument("--sources-only", action="store_true", help="no binary (sources/ and buildDescription.xml only)")
    pf.add_argument("--target", action="append", default=[], metavar="TRIPLE",
                    help="also cross-build binaries/ for this target, e.g. aarch64-linux-gnu (repeatable)")
    pf.set_defaults(func=_policy_fmu)


def _assumption_args(p) -> None:
    p.add_argument("--model-delay", type=checks.number(ge=0, le=2.5, unit="seconds"), default=None, metavar="S",
                   help="actuator delay the controller compensates (default: the catalog's assumptions, else 0; "
                        "the package's runtime default, recorded in its manifest)")
    p.add_argument("--model-mu-scale", type=checks.number(gt=0, le=1.5), default=None, metavar="X",
                   help="friction the model and its g-g-v constraint are generated for (default: the catalog's, "
                        "else 1)")


def _assumed(catalog, args):
    """``catalog`` with the command line's assumptions over its own (docs/envelope.md)."""
    import dataclasses

    from ..mpc.assumptions import ControllerAssumptions

    a = catalog.assumptions
    if args.model_delay is None and args.model_mu_scale is None:
        return catalog
    given = ControllerAssumptions(  # a value out of range: ConfigError, exit 2
        model_delay_s=a.model_delay_s if args.model_delay is None else args.model_delay,
        model_mu_scale=a.model_mu_scale if args.model_mu_scale is None else args.model_mu_scale)
    return dataclasses.replace(catalog, assumptions=given)


def _controller_fmu(args: argparse.Namespace) -> int:
    from ..export.controller_fmu import ControllerFmuOptions, build_controller_fmu
    from ..mpc.catalog import Catalog
    from ..rl.switching import default_catalog

    catalog = _assumed(Catalog.load(args.catalog) if args.catalog is not None else default_catalog(), args)
    checks.certified_catalog(catalog, args.allow_uncertified, "the controller FMU")
    checks.track(args.track)
    from ..export.controller_target import find_compiler, resolve_target

    for t in args.target:
        find_compiler(resolve_target(t))  # an unknown target or a missing cross compiler fails before the build
    fmu = build_controller_fmu(catalog, args.out, ControllerFmuOptions(track=args.track, profile=args.profile,
                                                                       binary=not args.no_binary,
                                                                       targets=tuple(args.target),
                                                                       fmi_version=args.fmi_version,
                                                                       model_name="WmpcController" if
                                                                       args.fmi_version == 3 else
                                                                       "WmpcControllerSignals"))
    from fmpy.validation import validate_fmu

    problems = validate_fmu(str(fmu))
    print(json.dumps({"fmu": str(fmu), "sets": len(catalog), "catalog_hash": catalog.content_hash,
                      "track": args.track, "validate_fmu_problems": problems}, indent=2))
    return 1 if problems else 0


def _bus_fmu(args: argparse.Namespace) -> int:
    from fmpy.validation import validate_fmu

    from ..export.bus_fmu import build_bus_fmu, check_ports

    ports = check_ports([p.strip() for p in args.ports.split(",")])  # before anything is compiled
    fmu = build_bus_fmu(args.out, ports)
    problems = validate_fmu(str(fmu))
    print(json.dumps({"fmu": str(fmu), "ports": list(ports), "validate_fmu_problems": problems}, indent=2))
    return 1 if problems else 0


def _loop_ssp2(args: argparse.Namespace) -> int:
    """``loop-ssp --ssp-version 2``: the scenario's bus loop as an SSP 2.0 (and a container FMU, and a run)."""
    import shutil

    from ..errors import ConfigError
    from ..export.loop_container import build_container, run_container, scenario_loop, write_scenario_ssp
    from ..export.ssp import check_ssp2

    if args.run is not None and args.container is None:
        raise ConfigError("--run needs --container (the container FMU to run)")
    scenario = args.scenario or Path("hil_sim/nominal.yaml")
    if not Path(scenario).is_file():
        raise ConfigError(f"--scenario {scenario}: no such file")
    setup = scenario_loop(scenario, args.work or Path("out/loop_ssp"))
    ssp = write_scenario_ssp(setup, args.out, stop_time=args.run or 60.0)
    problems = check_ssp2(ssp)
    report = {"ssp": str(ssp), "scenario": setup.scenario, "x0": setup.x0, "check_problems": problems}
    if args.container is not None and not problems:
        import tempfile

        with tempfile.TemporaryDirectory(prefix="wmpc_container_") as tmp:
            fmu = build_container(ssp, tmp, setup.x0, setup.secoc)
            Path(args.container).parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(fmu, args.container)
        report["container"] = str(args.container)
        if args.run is not None:
            report["run"] = run_container(args.container, args.run, setup)
    print(json.dumps(report, indent=2))
    return 1 if problems else 0


def _loop_ssp(args: argparse.Namespace) -> int:
    import tempfile

    if args.ssp_version == 2:
        return _loop_ssp2(args)
    given = [f for f, v in (("--scenario", args.scenario), ("--work", args.work), ("--container", args.container),
                            ("--run", args.run)) if v is not None]
    if given:
        from ..errors import ConfigError

        raise ConfigError(f"{', '.join(given)}: options of --ssp-version 2 (the bus loop)")

    from ..export.controller_fmu import ControllerFmuOptions, build_controller_fmu
    from ..export.fmu import cached_fmu
    from ..export.ssp import write_signal_loop_ssp
    from ..mpc.catalog import Catalog
    from ..mpc.profile import profile_for
    from ..rl.switching import default_catalog
    from ..sim.lap import start_state
    from ..vehicle import load_vehicle_params

    catalog = Catalog.load(args.catalog) if args.catalog is not None else default_catalog()
    ref = checks.track(args.track, **catalog.track_options)
    checks.start_index(args.start_index, ref.n_points, args.track)
    x = start_state(ref, args.start_index, profile_for(catalog).start, load_vehicle_params())[:7]
    x0 = dict(zip(("x0", "y0", "psi0", "v0", "v_lat0", "r0", "delta0"), map(float, x)))
    with tempfile.TemporaryDirectory(prefix="wmpc_loop_ssp_") as tmp:
        ctrl = build_controller_fmu(catalog, tmp, ControllerFmuOptions(
            track=args.track, fmi_version=2, model_name="WmpcControllerSignals"))
        ssp = write_signal_loop_ssp(args.out, cached_fmu(), ctrl, x0)
    print(json.dumps({"ssp": str(ssp), "track": args.track, "start_index": args.start_index, "x0": x0,
                      "run": "python -c \"from fmpy.ssp.simulation import simulate_ssp; from fmpy.ssp.ssd import "
                             "read_ssv; simulate_ssp(SSP, stop_time=20, step_size=0.02, parameter_set=read_ssv(SSP, "
                             "resource='resources/start.ssv'))\""}, indent=2))
    return 0


def _controller(args: argparse.Namespace) -> int:
    from ..export.controller import build_package, default_check_track, demo_run, export_controller
    from ..export.controller_target import find_compiler, resolve_target
    from ..mpc.catalog import Catalog

    target = resolve_target(args.target)
    if target is not None:
        find_compiler(target)  # before the demo run: a missing cross compiler fails at once
    catalog = _assumed(Catalog.load(args.catalog), args)
    checks.certified_catalog(catalog, args.allow_uncertified, "the exported controller")
    track = args.track or (default_check_track() if target is not None else None)
    demo = None
    if track:
        demo = demo_run(checks.track(track), catalog, duration=args.demo_seconds)
    pkg = export_controller(catalog, args.out, demo=demo, target=args.target)
    result = {"package": str(pkg), "target": args.target, "sets": len(catalog),
              "catalog_hash": catalog.content_hash, "demo": track, "assumptions": catalog.assumptions.to_dict()}
    if args.build:
        result["library"] = str(build_package(pkg))
    print(json.dumps(result, indent=2))
    return 0


def _policy(args: argparse.Namespace) -> int:
    from ..export.policy_package import build_package, export_policy
    from ..mpc.catalog import Catalog

    catalog = Catalog.load(args.catalog) if args.catalog is not None else None
    if args.track is not None:
        checks.track(args.track)
    pkg = export_policy(args.policy, args.out, catalog=catalog, track=args.track, demo=not args.no_demo)
    manifest = json.loads((pkg / "manifest.json").read_text())
    result = {"package": str(pkg), "onnx": manifest["onnx"]["name"], "learner": manifest["onnx"]["learner"],
              "sets": manifest["n_actions"], "catalog_hash": manifest["catalog_hash"],
              "reference": manifest["reference"]["name"], "demo": manifest["demo"]}
    if args.build:
        result["library"] = str(build_package(pkg))
    print(json.dumps(result, indent=2))
    return 0


def _policy_fmu(args: argparse.Namespace) -> int:
    from ..export.controller_target import find_compiler, resolve_target
    from ..export.policy_fmu import PolicyFmuOptions, build_policy_fmu
    from ..mpc.catalog import Catalog

    for t in args.target:
        find_compiler(resolve_target(t))  # an unknown target or a missing cross compiler fails before the build
    catalog = Catalog.load(args.catalog) if args.catalog is not None else None
    if args.track is not None:
        checks.track(args.track)
    fmu = build_policy_fmu(args.policy, args.out, PolicyFmuOptions(track=args.track, binary=not args.sources_only,
                                                                   targets=tuple(args.target)),
                           catalog=catalog)
    print(json.dumps({"fmu": str(fmu)}, indent=2))
    return 0
