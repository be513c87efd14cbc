"""``wmpc sil``: software-in-the-loop runs over CAN (see ``docs/sil.md``).

- ``wmpc sil run --scenario FILE [--out DIR]``: one scenario; exits 1 naming each failed criterion.
- ``wmpc sil test DIR [--junit FILE]``: every scenario of a folder, with a JUnit XML report; exits 1 if any fails.
- ``wmpc sil replay LOG [--out PNG]``: decode a ``.blf``/``.asc`` log with the DBC and plot it.
- ``wmpc sil dbc``: the DBC's messages and signals.
- ``wmpc sil keygen FILE``: a SecOC key file with random AES-128 keys for the secured messages (mode 0600).
"""

from __future__ import annotations

import json
from pathlib import Path

from . import checks


def register(sub) -> None:
    p = sub.add_parser("sil", help="software-in-the-loop over CAN: run scenarios, test folders, replay logs")
    s = p.add_subparsers(dest="sil_command", required=True)

    def common(q):
        q.add_argument("--fmu", type=checks.in_file(".fmu", what="FMU"),
                       help="plant FMU (default: the project's, built once and cached)")
        q.add_argument("--controller", help="built controller package (default: export --catalog into OUT/controller)")
        q.add_argument("--catalog", type=checks.in_file(".json", ".csv", what="catalog"),
                       help="catalog for the exported controller (default: the shipped one)")
        q.add_argument("--duration", type=checks.duration, help="override the scenarios' simulated time [s]")
        q.add_argument("--allow-unhashed-policy", action="store_true",
                       help="run an ONNX policy that carries no catalog hash (wmpc.catalog_hash): UNSAFE, nothing "
                            "checks that its actions index this controller's catalog; it may select other sets "
                            "than it was trained for")
        q.add_argument("--policy", help="override the scenarios' policy (auto, shipped, untrained, default, "
                                        "constant:K, FILE.onnx; a scenario without one: auto)")
        q.add_argument("--backend", choices=("python", "fmu"), default="python",
                       help="python (default): the controller package in process, the plant FMI 2.0 FMU behind the Python "
                            "plant node; fmu: the controller vECU FMU, the CAN plant FMU and, for an ONNX policy, the "
                            "policy vECU FMU (FMI 3.0, LS-BUS CAN terminals) on the co-simulation master's bus "
                            "(docs/vecu.md, docs/policy_c.md)")
        q.add_argument("--bus", metavar="INTERFACE[:CHANNEL]",
                       help="override the scenarios' bus, e.g. socketcan:vcan0 (python-can interface names)")
        q.add_argument("--secoc-keys", metavar="FILE",
                       help="SecOC key file (wmpc sil keygen FILE writes one; default: the scenario's secoc.keys, "
                            "else random keys for the run only)")

    r = s.add_parser("run", help="run one scenario file and check its criteria",
                     description="Run one scenario file and check its criteria. Defaults: the controller is "
                                 "exported with the shipped catalog (--catalog), the track's speed profile is the "
                                 "scenario's track_options (default 'catalog': the usage factors that catalog was "
                                 "certified with, 0.85 for the shipped one), the policy the scenario's (default "
                                 "'auto': the shipped policy.onnx where it fits). Exit code 0: every criterion "
                                 "passed; 1: some failed (each named); 2: bad input, checked before anything is "
                                 "built.")
    r.add_argument("--scenario", required=True, type=checks.in_file(".yaml", ".yml", what="scenario"),
                   help="scenario YAML (see hil_sim/)")
    r.add_argument("--out", type=checks.out_dir, help="output folder (default: out/sil/<scenario name>)")
    r.add_argument("--no-plot", action="store_true", help="skip the figures")
    common(r)
    r.set_defaults(func=run)

    t = s.add_parser("test", help="run every scenario of a folder and write a JUnit XML report",
                     description="Run every scenario of a folder (defaults as for `wmpc sil run`) and write a "
                                 "JUnit XML report. Exit code 0: all passed; 1: some failed; 2: bad input.")
    t.add_argument("folder", help="folder of scenario YAML files (e.g. hil_sim)")
    t.add_argument("--out", type=checks.out_dir, default="out/sil_test",
                   help="output folder (one subfolder per scenario)")
    t.add_argument("--junit", type=checks.out_file(".xml", what="JUnit file"),
                   help="JUnit XML file (default: OUT/junit.xml)")
    t.add_argument("--plot", action="store_true", help="write the figures of each scenario")
    common(t)
    t.set_defaults(func=test)

    y = s.add_parser("replay", help="decode a .blf/.asc log with the DBC and plot it")
    y.add_argument("log", type=checks.in_file(".blf", ".asc", what="CAN log"), help="CAN log (.blf, .asc)")
    y.add_argument("--out", type=checks.image_file, help="figure (default: LOG with suffix _replay.png)")
    y.set_defaults(func=replay)

    k = s.add_parser("keygen", help="write a SecOC key file with random AES-128 keys (format: docs/sil.md)")
    k.add_argument("file", help="key file to write (JSON, mode 0600; keep it out of the repository)")
    k.add_argument("--freshness-bits", type=int, default=64, help="full freshness value length (8..64, default 64)")
    k.add_argument("--force", action="store_true", help="overwrite an existing file")
    k.set_defaults(func=keygen)

    d = s.add_parser("dbc", help="list the DBC's messages and signals")
    d.add_argument("--dbc", type=checks.in_file(".dbc", what="DBC file"),
                   help="DBC file (default: the shipped wmpc_vehicle.dbc)")
    d.set_defaults(func=dbc)


def _overrides(args) -> dict:
    out = {"duration": args.duration, "policy": args.policy}
    if args.bus:
        interface, _, channel = args.bus.partition(":")
        out["bus"] = {"interface": interface, **({"channel": channel} if channel else {})}
    if getattr(args, "secoc_keys", None):
        from ..can.secoc import load_keys

        load_keys(args.secoc_keys)  # a missing or malformed file fails here, before anything is built
        out["secoc"] = {"keys": args.secoc_keys}
    return out


def _check_inputs(scn, args) -> None:
    """Everything of a scenario that can be checked without the controller, before it is built: the track and
    start point, the policy spec and file (an ONNX policy must carry a catalog hash unless
    ``--allow-unhashed-policy``), the catalog."""
    from ..can.policy import check_policy_spec

    _check_track(scn)
    check_policy_spec(scn.config.policy, allow_unhashed=args.allow_unhashed_policy, where=scn.source,
                      catalog=_known_catalog(args))
    bus = scn.config.bus  # a bus that cannot be opened (no such device, no driver) fails here, not after the build
    if bus.interface != "virtual":
        bus.open().shutdown()


def _known_catalog(args):
    """The catalog the controller will be exported with (``None`` with a built ``--controller``: read from it
    after loading)."""
    if args.controller is not None:
        return None
    from ..mpc.catalog import Catalog
    from ..rl.switching import default_catalog

    return Catalog.load(args.catalog) if args.catalog is not None else default_catalog()


def _check_track(scn) -> None:
    """Load the scenario's track before anything is built, so a bad track or start point fails at once.

    Raises:
        ConfigError: the track cannot be loaded or ``start_index`` is beyond its points (file, field, value).
    """
    from ..can.loop import load_reference
    from ..errors import ConfigError, WmpcError

    cfg = scn.config
    opts = {} if cfg.track_options == "catalog" else dict(cfg.track_options)
    try:
        ref = load_reference(cfg.track, opts)
    except WmpcError as exc:
        raise ConfigError(f"{scn.source}: track {cfg.track!r}: {exc}") from exc
    if cfg.start_index >= ref.n_points:
        raise ConfigError(f"{scn.source}: start_index {cfg.start_index}: out of range for track {ref.name} "
                          f"({ref.n_points} points: 0..{ref.n_points - 1})")


def _fmu_backend(args, out: Path, pkg: Path) -> dict:
    """``--backend fmu``: the controller FMU (from the package's catalog), the CAN plant FMU (for the package's
    loop profile) and, for a scenario whose policy is an ONNX file, the policy FMU, built once into OUT; else
    nothing."""
    if args.backend != "fmu":
        return {}
    from ..export.controller import MANIFEST
    from ..export.controller_fmu import cached_controller_fmu
    from ..export.plant_fmu3 import cached_plant_fmu3
    from ..export.policy_fmu import policy_fmu_for

    profile = json.loads((pkg / MANIFEST).read_text()).get("profile", "paper")
    return {"controller_fmu": cached_controller_fmu(out, pkg), "plant_fmu": cached_plant_fmu3(out, profile),
            "policy_fmu": policy_fmu_for(out)}  # an ONNX policy runs as its vECU FMU


def _check_catalog(args) -> None:
    """``--catalog`` loads (a bad file is refused before the export), a built ``--controller`` exists (and is not
    given beside ``--catalog``, which it would silently override), ``--fmu`` is an FMU."""
    from ..errors import ConfigError, FmuError

    if args.catalog is not None and args.controller is not None:
        raise ConfigError(f"--catalog {args.catalog} and --controller {args.controller}: a built controller carries "
                          "its own catalog; give one of them")
    if args.fmu is not None:
        from fmpy import read_model_description

        try:
            read_model_description(str(args.fmu))
        except Exception as exc:  # noqa: BLE001 - fmpy raises zipfile/XML/bare errors for a file that is no FMU
            raise FmuError(f"--fmu {args.fmu}: not a readable FMU ({type(exc).__name__}: {str(exc)[:200]})") from exc
    if args.catalog is not None:
        from ..mpc.catalog import Catalog

        cat = Catalog.load(args.catalog)
        if cat.uncertified():
            import logging

            logging.getLogger(__name__).warning("%s: %d of %d sets not certified; the SIL runs them anyway",
                                                args.catalog, len(cat.uncertified()), len(cat))
    if args.controller is not None and not (Path(args.controller) / "manifest.json").is_file():
        raise ConfigError(f"--controller {args.controller}: not a controller package (no manifest.json); "
                          "write one with wmpc export controller")


def run(args) -> int:
    from ..can.artifacts import prepare
    from ..can.scenario import load_scenario, run_scenario

    _check_catalog(args)
    scn = load_scenario(args.scenario, **_overrides(args))
    _check_inputs(scn, args)  # before the controller is exported and compiled
    out = Path(args.out) if args.out else Path("out/sil") / scn.name
    fmu, pkg = prepare(out, fmu=args.fmu, package=args.controller, catalog=args.catalog)
    res = run_scenario(scn, fmu=fmu, package=pkg, out=out, plot=not args.no_plot,
                       allow_unhashed_policy=args.allow_unhashed_policy, **_fmu_backend(args, out, pkg))
    s = res.summary
    print(f"{scn.name}: {s['track']} {s['sim_s']:.1f} s, policy: {s['policy']['label']}, backend: {s['backend']}")
    print(f"  rms lat {s['rms_lat_m']:.3f} m, max lat {s['max_abs_lat_m']:.3f} m, rms vel {s['rms_vel_mps']:.3f} m/s, "
          f"step rate {s['step_rate_hz']:.0f} Hz, bus load {100 * s['bus']['load']['total']:.1f} %")
    print(f"  rejected {({k: v for k, v in s['rejected'].items() if v}) or 0}, fallbacks {s['fallbacks']}, safe stop {s['safe_stop']}, "
          f"extrapolated cycles {s['extrapolated_cycles']}")
    if s["safe_stop"]:
        rest = s["rest_lat_m"]
        print(f"  safe stop at {s['safe_stop_t']:.2f} s: max lat {s['safe_stop_max_lat_m']:.2f} m until "
              + (f"standstill, at rest {rest:.2f} m from the path" if rest is not None else "the run's end (still moving)"))
    if "in_process" in s:
        print("  vs in-process: " + ", ".join(f"{k} {100 * v['rel_diff']:+.2f} %" for k, v in s["in_process"].items()))
    for c in res.checks:
        print(f"  [{'PASS' if c.passed else 'FAIL'}] {c.text}")
    print(f"  -> {out / 'summary.json'}")
    if not res.passed:
        print(f"wmpc sil run: {scn.name}: {len(res.failures)} criteria failed: " + "; ".join(res.failures))
        return 1
    return 0


def test(args) -> int:
    from ..can.artifacts import prepare
    from ..can.scenario import junit_xml, load_scenario, run_folder, scenario_files
    from ..errors import ConfigError, WmpcError

    out = Path(args.out)
    files = scenario_files(args.folder)
    _check_catalog(args)
    if args.policy:
        from ..can.policy import check_policy_spec

        check_policy_spec(args.policy, allow_unhashed=args.allow_unhashed_policy, where="--policy",
                          catalog=_known_catalog(args))
    bad = []
    for f in files:  # every scenario, before the build: a bad file is bad input (exit 2), not a failed test
        try:
            _check_inputs(load_scenario(f, **_overrides(args)), args)
        except WmpcError as exc:
            bad.append(str(exc) if str(f) in str(exc) else f"{f}: {exc}")
    if bad:
        raise ConfigError(f"{args.folder}: {len(bad)} of {len(files)} scenarios invalid: " + "; ".join(bad))
    fmu, pkg = prepare(out, fmu=args.fmu, package=args.controller, catalog=args.catalog)
    results = run_folder(args.folder, fmu=fmu, package=pkg, out=out, overrides=_overrides(args), plot=args.plot,
                         allow_unhashed_policy=args.allow_unhashed_policy, **_fmu_backend(args, out, pkg))
    path = junit_xml(results, args.junit or out / "junit.xml")
    n_fail = sum(not r.passed for r in results)
    for r in results:
        print(f"  [{'PASS' if r.passed else 'FAIL'}] {r.scenario.name}" + ("" if r.passed else ": " + "; ".join(r.failures)))
    print(f"{len(results) - n_fail}/{len(results)} scenarios passed -> {path}")
    return 1 if n_fail else 0


def replay(args) -> int:
    from ..can.plot import plot_replay
    from ..can.replay import read_log

    d = read_log(args.log)
    out = Path(args.out) if args.out else Path(args.log).with_name(Path(args.log).stem + "_replay.png")
    plot_replay(d, out, title=f"replay of {Path(args.log).name}")
    print(json.dumps({"frames": d["frames"], "crc_errors": d["crc_errors"], "unknown": d["unknown"],
                      "duration_s": round(d["duration_s"], 3)}, indent=1))
    print(f"-> {out}")
    return 0


def keygen(args) -> int:
    from ..can.codec import Codec
    from ..can.secoc import SecocKeys
    from ..errors import ConfigError

    path = Path(args.file)
    if path.exists() and not args.force:
        raise ConfigError(f"{path}: exists; pass --force to overwrite it")
    fb = args.freshness_bits
    if not (8 <= fb <= 64 and fb % 8 == 0):
        raise ConfigError(f"--freshness-bits {fb}: must be 8, 16, ..., 64")
    names = sorted(Codec().secured)
    SecocKeys.random(names, fb).save(path)
    print(f"SecOC keys for {', '.join(names)} -> {path} (mode 0600; give it with --secoc-keys {path})")
    return 0


def dbc(args) -> int:
    from ..can.dbc import load_dbc

    v = load_dbc(args.dbc)
    for m in v.db.messages:
        print(f"0x{m.frame_id:03x} {m.name} ({m.length} B, {m.cycle_time} ms, {m.senders[0]} -> "
              f"{', '.join(sorted({r for s in m.signals for r in s.receivers}))})")
        for s in m.signals:
            print(f"    {s.name:<15} {s.start:>2}|{s.length:<2} {'signed' if s.is_signed else 'unsigned':<8} "
                  f"x{s.scale:g} [{s.minimum:g}, {s.maximum:g}] {s.unit or ''}")
    return 0
