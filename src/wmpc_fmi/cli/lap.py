"""``wmpc lap``: one closed-loop lap of the NMPC with a fixed weight set.

Exit codes: 0 the lap stayed on its path under NMPC control; 1 it did not (left the corridor
``--max-lat-dev``, ended in the safe stop or a solver failure, non-finite state), with where and why on stderr
and in ``summary.json`` (``findings``, ``failed``); 2 bad input (the message names the option or file and the
value). A g-g ratio above 1.02 or recovered solver failures make the lap infeasible by the paper's label
(``feasible``) and are reported as warnings with where, but do not fail it.
"""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

from ..errors import ConfigError
from . import checks
from .checks import start_index


def register(sub) -> None:
    p = sub.add_parser("lap", help="drive a closed-loop lap with a fixed weight set θ",
                       description="Drive a closed-loop lap with a fixed weight set θ. Exit code 0: the lap stayed "
                                   "in the corridor under NMPC control; 1: it left the corridor, ended in the safe "
                                   "stop or a solver failure, or its state became non-finite (where and why on "
                                   "stderr and in summary.json 'findings'); 2: bad input. A g-g ratio above 1.02 is "
                                   "reported as a warning.")
    p.add_argument("--track", required=True, help="built-in track name or file (see `wmpc track list`)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--theta", help='weights "q_xy,q_psi,q_v,r_j,r_w,L1,L2" (default: without --theta and '
                                   '--catalog, the expert set ' + _expert_text() + ')')
    g.add_argument("--catalog", type=checks.in_file(".json", ".csv", what="catalog"), help="catalog JSON or headerless 7-column CSV (default: none, the expert set)")
    p.add_argument("--set", type=checks.index, default=None, help="set index in --catalog (default: its default set)")
    p.add_argument("--duration", type=checks.duration, default=110.0,
                   help=f"simulated seconds [s], in [0.02, {checks.DURATION_MAX:g}] (one step at least)")
    p.add_argument("--start-index", type=checks.point_index, default=0, help="reference point to start from, 0..n_points-1")
    p.add_argument("--max-lat-dev", type=checks.number(gt=0, unit="metres"), default=2.0,
                   help="corridor [m]: a lap whose |lateral deviation| exceeds it exits 1 (default 2.0, the paper's)")
    p.add_argument("--solver", choices=("rti", "reference"), default="rti",
                   help="generated C RTI, or the converged CasADi/Ipopt reference")
    p.add_argument("--profile", choices=("paper", "ideal"), default=None,
                   help="closed-loop conditions (default: the one --catalog was made under, else paper, the "
                        "authors' loop; ideal: exact state, a + dt jerk, time-resampled window; docs/nmpc.md)")
    p.add_argument("--plant", choices=("casadi", "fmu"), default="casadi",
                   help="in-process plant or the project's plant FMU stepped by fmpy")
    p.add_argument("--plant-fmu", type=checks.in_file(".fmu", what="FMU"), help="your own FMI 2.0 co-simulation plant FMU (needs --plant-map)")
    p.add_argument("--plant-map", type=checks.in_file(".yaml", ".yml", what="mapping"), help="YAML mapping your FMU's variables to the controller's signals")
    p.add_argument("--perturb", metavar="FILE", type=checks.in_file(".yaml", ".yml", ".json", what="perturbation file"),
                   help="plant perturbation file (friction, mass, actuator delay/lag, sensor noise; docs/envelope.md)")
    p.add_argument("--model-delay", type=checks.number(ge=0, le=2.5, unit="seconds"), default=None, metavar="S",
                   help="actuator delay the controller knows and compensates (state predicted over it) [s] (default: "
                        "--catalog's assumptions, else 0)")
    p.add_argument("--model-mu-scale", type=checks.number(gt=0, le=1.5), default=None, metavar="X",
                   help="friction the controller is built for: its model's tyres, its g-g-v constraint and the "
                        "reference's speed profile scaled by X (a file's own speed recomputed) (default: --catalog's "
                        "assumptions, else 1)")
    p.add_argument("--estimate-friction", action="store_true",
                   help="estimate the friction online from the measured states and slow the reference to it")
    p.add_argument("--friction-prior", type=checks.number(ge=0.3, le=1.0), default=None, metavar="X",
                   help="with --estimate-friction: the friction assumed until the measured states show more grip "
                        "(default 0.6; 1: none)")
    p.add_argument("--usage-lat", type=checks.usage, default=None,
                   help="lateral g-g-v usage of computed speed profiles, (0, 1] (default: what --catalog was "
                        "certified with, else 0.9 under the paper loop - its lag needs the authors' margin below "
                        "the limits - and 1.0 under ideal; files with their own speed keep it)")
    p.add_argument("--usage-lon", type=checks.usage, default=None, help="longitudinal usage, as --usage-lat")
    p.add_argument("--out", type=checks.out_dir, default="out/lap", help="output folder")
    p.add_argument("--plot", action="store_true", help="write lap.png")
    p.set_defaults(func=run)


def _expert_text() -> str:
    from ..mpc.ocp import THETA_EXPERT

    return ",".join(f"{v:g}" for v in THETA_EXPERT)


#: speed-profile usage of computed profiles where nothing else says: the paper loop lags (estimate, node-1
#: command, window), and like the authors' references (about 10 % slower than the g-g-v limits) it needs a
#: margin: the expert set leaves the built-in oval at 1.0 and tracks it at 0.95 and 0.9 (docs/nmpc.md)
DEFAULT_USAGE = {"paper": 0.9, "ideal": 1.0}


def _profile_text(track_opts: dict, from_catalog: bool, defaulted: bool = False) -> str:
    u = f"usage lat {track_opts.get('usage_lat', 1.0):g} / lon {track_opts.get('usage_lon', 1.0):g}"
    if from_catalog:
        return f"{u} (as the catalog was certified)"
    if defaulted:
        return u + " (default of the loop profile)"
    return u + ("" if track_opts else " (default: the full g-g-v limits)")


def _theta(args):
    from ..mpc.catalog import Catalog
    from ..mpc.ocp import THETA_EXPERT, parse_theta

    if args.theta:
        return parse_theta(args.theta), {"theta": args.theta}, {}
    if args.catalog:
        cat = Catalog.load(args.catalog)
        k = cat.default if args.set is None else args.set
        if not 0 <= k < len(cat):
            raise ConfigError(f"--set {k}: out of range for {args.catalog} ({len(cat)} sets: 0..{len(cat) - 1})")
        if args.profile is None:
            from ..mpc.profile import profile_for

            args.profile = profile_for(cat).name  # a catalog is safe under the loop it was made under
            args.profile_from_catalog = True
        return cat[k], {"catalog": str(args.catalog), "set": k, "catalog_hash": cat.content_hash}, cat.track_options
    if args.set is not None:
        raise ConfigError("--set needs --catalog")
    return THETA_EXPERT, {"theta": "expert"}, {}


def run(args) -> int:
    from ..mpc.assumptions import ControllerAssumptions
    from ..sim import ClosedLoop
    from ..sim.metrics import describe_where, lap_findings
    from ..sim.perturb import load_perturbation, perturbed_plant
    from ..sim.plot import plot_lap
    from ..vehicle import SIM_DT

    perturbation = load_perturbation(args.perturb) if getattr(args, "perturb", None) else None
    given = ControllerAssumptions()
    if args.catalog and not args.theta:  # the catalog's assumptions, under what the command line gives
        from ..mpc.catalog import Catalog

        given = Catalog.load(args.catalog).assumptions
    assume = ControllerAssumptions(
        model_delay_s=given.model_delay_s if args.model_delay is None else args.model_delay,
        model_mu_scale=given.model_mu_scale if args.model_mu_scale is None else args.model_mu_scale,
        estimate_friction=args.estimate_friction or given.estimate_friction,
        friction_prior=given.friction_prior if args.friction_prior is None else args.friction_prior)
    theta, origin, track_opts = _theta(args)
    if args.profile is None:
        args.profile = "paper"
    from_catalog = bool(track_opts) and all(getattr(args, k) is None for k in track_opts)
    for key in ("usage_lat", "usage_lon"):
        if getattr(args, key) is not None:
            track_opts[key] = getattr(args, key)
    defaulted = not track_opts
    if defaulted:
        track_opts = dict.fromkeys(("usage_lat", "usage_lon"), DEFAULT_USAGE[args.profile])
    from ..vehicle import load_vehicle_params

    ref = checks.track(args.track, **{**track_opts, **assume.reference_options(load_vehicle_params(),
                                                                               track_opts.get("usage_lat", 0.9))})
    start_index(args.start_index, ref.n_points, ref.name)
    if (args.plant_fmu is None) != (args.plant_map is None):
        raise ConfigError("--plant-fmu and --plant-map go together")
    if args.plant_map is not None:
        from ..sim.fmu_plant import PlantMapping

        PlantMapping.load(args.plant_map)  # the mapping file before the FMU is loaded
    if args.solver == "rti":
        from ..mpc.rti import RtiController as Ctrl
    else:
        from ..mpc.reference import ReferenceController as Ctrl
    if args.plant_fmu or args.plant_map:
        if not (args.plant_fmu and args.plant_map):
            raise ConfigError("--plant-fmu and --plant-map go together")
        plant = perturbed_plant(perturbation, "fmu", fmu_path=args.plant_fmu, mapping=args.plant_map)
        plant_name = f"fmu:{args.plant_fmu}"
    else:
        plant = perturbed_plant(perturbation, args.plant)
        plant_name = args.plant
    if perturbation is not None:
        where = " in the FMU" if getattr(plant, "in_plant", False) else ""  # its delay, lag, noise parameters
        plant_name += f" perturbed{where} ({perturbation.describe()})"
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    spec = None
    if assume.model_mu_scale != 1.0:
        from ..mpc.ocp import OcpSpec

        spec = assume.spec(OcpSpec())
    with Ctrl(spec, theta=theta, profile=args.profile) as ctrl:
        loop = ClosedLoop(ref, ctrl, plant, args.profile, assume=assume)
        loop.reset(args.start_index)
        log = loop.run(loop.profile.n_steps(args.duration, SIM_DT))
    plant.close()
    summary = log.summary(max_lat_dev=args.max_lat_dev)
    findings = lap_findings(log, ref, max_lat_dev=args.max_lat_dev)
    summary["findings"] = findings
    summary["failed"] = any(f["fails"] for f in findings)
    summary.update({"track": ref.name, "solver": args.solver, "plant": plant_name, "theta": [float(v) for v in theta],
                    "duration_s": args.duration, "track_options": track_opts, "assumptions": assume.to_dict(), "total_wall_s": time.perf_counter() - t0, **origin})
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    log.to_npz(out / "log.npz")
    where = (f"set {origin['set']} of {Path(origin['catalog']).name}" if "catalog" in origin
             else "θ = " + ", ".join(f"{v:g}" for v in theta))
    if args.plot:
        plot_lap(log, ref, out / "lap.png", title=f"{ref.name}: {args.solver} NMPC ({args.profile} loop), {where}")
    weights = "expert set (default) " + _expert_text() if origin.get("theta") == "expert" else where
    loop = f"{args.profile} loop" + (" (as the catalog was made)" if getattr(args, "profile_from_catalog", False)
                                     else " (default)" if args.profile == "paper" else "")
    print(f"{ref.name}: {weights}; {loop}; speed profile {_profile_text(track_opts, from_catalog, defaulted)}; start point "
          f"{args.start_index}, {args.duration:g} s, {args.solver}, plant {plant_name}")
    print(f"{ref.name} ({args.profile} loop): rms_lat {summary['rms_lat_m']:.3f} m, max |lat| {summary['max_abs_lat_m']:.3f} m, "
          f"rms_vel {summary['rms_vel_mps']:.3f} m/s, max gg {summary['max_gg_ratio']:.3f}, "
          f"feasible {summary['feasible']}, solve median {summary['solve_ms'].get('median', math.nan):.3f} ms "
          f"(p99 {summary['solve_ms'].get('p99', math.nan):.3f}), wall {summary['wall_s']:.2f} s -> "
          f"{out / 'summary.json'}")
    for f in findings:
        tag = "" if f["fails"] else "warning: "
        print(f"wmpc lap: {ref.name}: {tag}{f['why']}; at {describe_where(f['where'])}", file=sys.stderr)
    return 1 if summary["failed"] else 0
