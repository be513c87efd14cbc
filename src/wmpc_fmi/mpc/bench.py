"""NMPC benchmarks: speed on a Monteblanco lap (RTI vs the Ipopt reference, same lap) and quality
of the authors' 26 weight sets against their published per-set results.

Run ``python -m wmpc_fmi.mpc.bench [speed|quality|all] --out docs/bench`` (``make bench`` runs all).
Needs ``../shared/data`` (the authors' track, catalog and results).
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from ..mpc.catalog import Catalog
from ..sim import CasadiPlant, run_lap
from ..track import load_track, shared_data_dir
from .ocp import OcpSpec
from .reference import ReferenceController
from .rti import RtiController


def _ref_files():
    d = shared_data_dir()
    if d is None:
        raise SystemExit("bench needs ../shared/data (the authors' Monteblanco reference and results)")
    return d / "reference" / "paper_catalog_F.csv", d / "reference" / "paper_baseline_monteblanco.csv"


def bench_speed(duration: float = 110.0, reference_duration: float | None = None, set_index: int = 0) -> dict:
    """One lap with the RTI solver and the same lap with the reference solver; timings and metrics."""
    cat_file, _ = _ref_files()
    theta = Catalog.load(cat_file)[set_index]
    ref = load_track("monteblanco")
    out = {"track": ref.name, "set": set_index, "duration_s": duration, "machine": platform.processor() or platform.machine()}
    with RtiController(OcpSpec(), theta=theta) as c:
        t0 = time.perf_counter()
        log = run_lap(ref, c, CasadiPlant(), duration=duration)
        out["rti"] = log.summary() | {"lap_wall_s": time.perf_counter() - t0}
    rd = duration if reference_duration is None else reference_duration
    with ReferenceController(OcpSpec(), theta=theta) as c:
        t0 = time.perf_counter()
        log_ref = run_lap(ref, c, CasadiPlant(), duration=rd)
        out["reference"] = log_ref.summary() | {"lap_wall_s": time.perf_counter() - t0, "duration_s": rd}
    out["speedup_median"] = out["reference"]["solve_ms"]["median"] / out["rti"]["solve_ms"]["median"]
    if rd == duration:
        out["metric_ratio_rti_over_reference"] = {
            k: out["rti"][k] / out["reference"][k] for k in ("rms_lat_m", "rms_vel_mps", "max_abs_lat_m")}
    return out


def bench_quality(duration: float = 110.0) -> dict:
    """All sets of the authors' catalog on Monteblanco; ratios to their per-set results, rank correlation."""
    from scipy.stats import spearmanr

    cat_file, base_file = _ref_files()
    cat = Catalog.load(cat_file)
    base = np.genfromtxt(base_file, delimiter=",", names=True, dtype=None, encoding=None)
    ref = load_track("monteblanco")
    rows = []
    with RtiController(OcpSpec()) as c:
        for k in tqdm(range(len(cat)), desc="26 sets on Monteblanco", unit="lap"):
            c.set_theta(cat[k])
            s = run_lap(ref, c, CasadiPlant(), duration=duration).summary()
            rows.append({"set": k, "rms_lat_m": s["rms_lat_m"], "rms_vel_mps": s["rms_vel_mps"],
                         "max_abs_lat_m": s["max_abs_lat_m"], "max_gg_ratio": s["max_gg_ratio"], "feasible": s["feasible"],
                         "solve_median_ms": s["solve_ms"]["median"],
                         "paper_rms_lat_m": float(base["rms_lat_m"][k]), "paper_rms_vel_mps": float(base["rms_vel_mps"][k])})
    lat = np.array([r["rms_lat_m"] for r in rows])
    vel = np.array([r["rms_vel_mps"] for r in rows])
    plat = np.array([r["paper_rms_lat_m"] for r in rows])
    pvel = np.array([r["paper_rms_vel_mps"] for r in rows])
    return {
        "rows": rows,
        "all_feasible": bool(all(r["feasible"] for r in rows)),
        "max_ratio_lat": float(np.max(lat / plat)),
        "max_ratio_vel": float(np.max(vel / pvel)),
        "spearman_lat": float(spearmanr(lat, plat).statistic),
        "spearman_vel": float(spearmanr(vel, pvel).statistic),
    }


#: functions whose inclusive instruction counts make the profile (callgrind symbol -> label)
PROFILE_PARTS = {"ffi_call": "step (all)", "d_ocp_qp_ipm_solve": "QP interior point (HPIPM)",
                 "d_part_cond_qp_cond": "partial condensing",
                 "wmpc_disc": "model + Jacobians (CasADi C)"}


def bench_profile(seconds: float = 3.0, options: dict | None = None) -> dict:
    """Instructions per NMPC step, split by part, counted by valgrind's callgrind.

    Instruction counts do not depend on what else the machine is doing, so this is the figure to compare
    solver options by on a loaded machine (time follows roughly, but SIMD and cache effects are not seen).
    """
    import re
    import shutil
    import subprocess
    import sys
    import tempfile

    if not (shutil.which("valgrind") and shutil.which("callgrind_annotate")):
        raise SystemExit("profile needs valgrind (Debian package valgrind)")
    opts = options or {}
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "cg.out"
        code = ("from wmpc_fmi.mpc.bench import _profile_target; "
                f"_profile_target({seconds!r}, {opts!r})")
        subprocess.run(["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}", sys.executable, "-c", code],
                       check=True, capture_output=True)
        text = subprocess.run(["callgrind_annotate", "--inclusive=yes", str(out)], check=True, capture_output=True,
                              text=True).stdout
    steps = int(round(seconds / OcpSpec().sim_dt))
    parts = {}
    for line in text.splitlines():
        m = re.match(r"\s*([\d,]+)\s.*?:(\w+)(?:\.\w+)?\s", line)
        if m and m.group(2) in PROFILE_PARTS and PROFILE_PARTS[m.group(2)] not in parts:
            parts[PROFILE_PARTS[m.group(2)]] = int(m.group(1).replace(",", "")) / steps
    total = parts.get("step (all)", float("nan"))
    return {"steps": steps, "options": opts, "instructions_per_step": parts,
            "share": {k: v / total for k, v in parts.items()}}


def _profile_target(seconds: float, options: dict) -> None:
    import dataclasses

    ref = load_track("monteblanco")
    with RtiController(dataclasses.replace(OcpSpec(), **options)) as c:
        run_lap(ref, c, CasadiPlant(), duration=seconds)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("what", nargs="?", default="all", choices=("speed", "quality", "profile", "all"))
    ap.add_argument("--option", action="append", default=[], metavar="NAME=VALUE",
                    help="OcpSpec option for 'profile', e.g. qp_cond_n2=19 (repeatable)")
    ap.add_argument("--out", type=Path, default=Path("docs/bench"))
    ap.add_argument("--duration", type=float, default=110.0)
    ap.add_argument("--reference-duration", type=float, default=None,
                    help="shorter reference-solver run (default: the whole lap)")
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    if args.what in ("speed", "all"):
        r = bench_speed(args.duration, args.reference_duration)
        (args.out / "nmpc_speed.json").write_text(json.dumps(r, indent=1))
        print(f"RTI: median {r['rti']['solve_ms']['median']:.3f} ms, p99 {r['rti']['solve_ms']['p99']:.3f} ms, "
              f"lap wall {r['rti']['lap_wall_s']:.2f} s; reference median {r['reference']['solve_ms']['median']:.1f} ms "
              f"-> {r['speedup_median']:.0f}x")
    if args.what == "profile":
        opts = {}
        for kv in args.option:
            k, _, v = kv.partition("=")
            opts[k] = type(getattr(OcpSpec(), k))(v)
        p = bench_profile(options=opts)
        tag = "_".join(f"{k}-{v}" for k, v in opts.items())
        (args.out / f"nmpc_profile{'_' + tag if tag else ''}.json").write_text(json.dumps(p, indent=1))
        for k, v in p["instructions_per_step"].items():
            print(f"{k:<40} {v / 1e6:7.3f} M instructions/step  {100 * p['share'][k]:5.1f} %")
    if args.what in ("quality", "all"):
        q = bench_quality(args.duration)
        (args.out / "nmpc_quality.json").write_text(json.dumps(q, indent=1))
        print(f"26 sets: all feasible {q['all_feasible']}, worst ratio to paper lat {q['max_ratio_lat']:.2f} "
              f"vel {q['max_ratio_vel']:.2f}, Spearman lat {q['spearman_lat']:.2f} vel {q['spearman_vel']:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
