"""``make demo``: the project's main job on a fresh machine, end to end on the built-in tracks.

Steps (each prints one line and writes into ``--out``): plot the built-in tracks, build the plant FMU,
export the NMPC with the shipped catalog as a C package, drive a lap with the exported controller on
the FMU plant, drive the shipped policy against every set of its catalog (Monteblanco where the shared
data is there, else the built-in ``tech``) and name the best nominal set beside it, and (when the SIL part
is present) the software-in-the-loop run over CAN.
"""

from __future__ import annotations

import argparse
import json
import logging
import time
from pathlib import Path


def _catalog():
    from importlib import resources

    from .mpc.catalog import Catalog, expert_catalog

    f = resources.files("wmpc_fmi.data").joinpath("catalog_default.json")
    return Catalog.load(str(f)) if f.is_file() else expert_catalog()


def policy_versus_best_set(out: Path, track: str, duration: float, cat) -> tuple[str, str, Path]:
    """The shipped policy (``policy.onnx`` where it fits the catalog, else the group rule) and every catalog set
    as a nominal NMPC on ``track``: one demo row naming the policy's point and the best nominal set's (the
    highest lap reward among the sets that completed)."""
    from .can.policy import SHIPPED_POLICY, SHIPPED_RULE
    from .rl.evaluate import evaluate
    from .rl.observation import PolicyError
    from .rl.policy import load_policy

    path = SHIPPED_RULE
    if SHIPPED_POLICY.is_file():
        try:
            load_policy(SHIPPED_POLICY, cat)
            path = SHIPPED_POLICY
        except PolicyError:
            pass
    s = evaluate({"shipped": path}, catalog=cat, track=track, out_dir=out, duration=duration, figure_prefix="demo_")
    import csv

    with (out / "results.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    nominal = [r for r in rows if r["kind"] == "nominal" and r["completed"] == "True"]
    best = max(nominal, key=lambda r: float(r["lap_reward_mog"])) if nominal else None
    p = s["policies"]["shipped"]
    what = (f"{path.name} on {s['track']} {duration:.0f} s: rms lat {p['rms_lat_m']:.3f} m, rms vel "
            f"{p['rms_vel_mps']:.3f} m/s, {'dominated by ' + p['dominated_by'] if p['dominated'] else 'not dominated'}"
            f", exclusive HV {p['exclusive_hv_pct']:+.2f} %")
    if best is not None:
        what += (f"; best nominal set {best['name'][4:]}: rms lat {float(best['rms_lat_m']):.3f} m, rms vel "
                 f"{float(best['rms_vel_mps']):.3f} m/s")
    return ("policy", what, out / "demo_scatter.png")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("out/demo"))
    ap.add_argument("--track", default="tech")
    ap.add_argument("--duration", type=float, default=60.0)
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    t0 = time.perf_counter()

    from .track import list_builtin, load_track
    from .track.plot import plot_reference

    for name in list_builtin():
        plot_reference(load_track(name), out / f"track_{name}.png")
    rows.append(("tracks", f"{len(list_builtin())} built-in tracks plotted", out))

    from .export.fmu import build_fmu

    fmu = build_fmu(out / "fmu")
    rows.append(("plant FMU", "FMI 2.0 co-simulation", fmu))

    from .export.controller import ExportedController, build_package, export_controller

    cat = _catalog()
    pkg = export_controller(cat, out / "controller")
    build_package(pkg)
    rows.append(("controller", f"C package, {len(cat)} weight sets, hash {cat.content_hash[:12]}", pkg))

    from .sim import make_plant, run_lap
    from .sim.plot import plot_lap

    # the catalog is safe where it was certified: its speed-profile usage (0.85 for the shipped one)
    ref = load_track(args.track, **cat.track_options)
    plant = make_plant("fmu", fmu_path=fmu)
    with ExportedController.load(pkg) as ctrl:
        log = run_lap(ref, ctrl, plant, duration=args.duration)
    plant.close()
    s = log.summary()
    (out / "lap_summary.json").write_text(json.dumps(s, indent=1))
    plot_lap(log, ref, out / "lap.png", title=f"{ref.name}: exported NMPC on the plant FMU")
    rows.append(("lap", f"{ref.name} {args.duration:.0f} s: rms lat {s['rms_lat_m']:.3f} m, rms vel "
                 f"{s['rms_vel_mps']:.3f} m/s, max gg {s['max_gg_ratio']:.3f}, solve median "
                 f"{s['solve_ms']['median']:.2f} ms", out / "lap.png"))

    try:
        import stable_baselines3  # noqa: F401 - the evaluation's untrained row; the rl extra
    except ImportError:
        rows.append(("policy", "skipped: the rl extra is not installed (pip install wmpc-fmi[rl])", "-"))
    else:
        from .track import shared_data_dir

        real = "monteblanco" if shared_data_dir() is not None else args.track
        rows.append(policy_versus_best_set(out / "policy", real, args.duration, cat))

    try:
        from .can import demo as sil_demo
    except ImportError:
        sil_demo = None
    if sil_demo is not None:
        rows.extend(sil_demo.run(out / "sil", fmu=fmu, package=pkg, track=args.track))

    w = max(len(r[0]) for r in rows)
    print(f"\nwmpc-fmi demo ({time.perf_counter() - t0:.0f} s)")
    for name, what, where in rows:
        print(f"  {name:<{w}}  {what}\n  {'':<{w}}  -> {where}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
