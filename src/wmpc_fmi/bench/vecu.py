"""The controller vECU FMU against today's in-process SIL, in one run.

Run: ``.venv/bin/python -m wmpc_fmi.bench.vecu [--out docs/bench] [--track monteblanco]`` (prints JSON and
writes ``vecu.json``). For each case, the same scenario runs on both backends of ``wmpc sil run``, the
in-process one (``python``: the controller package in this process behind the Python controller node, the
FMI 2.0 plant FMU behind the Python plant node) and the co-simulation master's (``fmu``: the controller vECU
FMU and the CAN plant FMU, FMI 3.0, through fmpy's ``FMU3Slave``; the policy node stays Python on both),
alternating ``--repeat`` times:

- the actuator commands and plant states of the two runs, element by element (the same C on the same
  frames: they should agree to 1e-9), and the RMS lateral and velocity deviations;
- cycles per second of the whole loop on each backend and their ratio (median over the repeats), also with
  the controller FMU alone (``fmu_controller``: the plant the FMI 2.0 FMU behind the Python node);
- the controller's ``fmi3DoStep`` median (the node's whole cycle inside the FMU, through fmpy) against the
  NMPC step of the C package in the in-process run (``solve_ms``, the wall time of ``wmpc_step``), and the
  NMPC step inside the FMU (the same ``solve_ms``).

Cases: the nominal lap of ``--track`` (Monteblanco where the shared data holds it, else tech) under the
catalog's loop profile (``paper`` for the shipped one), and ``hil_sim/frame_loss.yaml`` as it is.
"""

from __future__ import annotations

import argparse
import json
import platform
import tempfile
import time
from pathlib import Path

import numpy as np

from ..can.artifacts import prepare
from ..can.loop import run_sil
from ..can.scenario import load_scenario, scenario_from_dict
from ..common.resources import source_tree
from ..export.controller_fmu import cached_controller_fmu
from ..export.plant_fmu3 import cached_plant_fmu3
from ..track import shared_data_dir


def _case(name, cfg, fmu, pkg, fmus: dict, out: Path, repeat: int) -> dict:
    kw = {"python": {}, "fmu": fmus, "fmu_controller": {"controller_fmu": fmus["controller_fmu"]}}
    runs = {b: [] for b in kw}
    for i in range(repeat):
        for backend in list(kw) if i % 2 == 0 else list(kw)[::-1]:
            t0 = time.perf_counter()
            res = run_sil(cfg, fmu=fmu, package=pkg, out=out / f"{name}_{backend}_{i}", **kw[backend])
            res.summary["wall_total_s"] = time.perf_counter() - t0
            runs[backend].append(res)
    py, fm = runs["python"][0], runs["fmu"][0]
    n = min(len(py.log.cmd), len(fm.log.cmd))
    cmd_diff = float(np.max(np.abs(py.log.cmd[:n] - fm.log.cmd[:n]))) if n else float("nan")
    x_diff = float(np.max(np.abs(py.log.x[:n] - fm.log.x[:n]))) if n else float("nan")
    rate = {b: float(np.median([r.summary["step_rate_hz"] for r in rs])) for b, rs in runs.items()}
    out_case = {
        "scenario": name, "track": py.summary["track"], "sim_s": py.summary["sim_s"], "cycles": [py.summary["cycles"],
                                                                                                 fm.summary["cycles"]],
        "max_abs_cmd_diff": cmd_diff, "max_abs_state_diff": x_diff,
        "rms_lat_m": {"python": py.summary["rms_lat_m"], "fmu": fm.summary["rms_lat_m"]},
        "rms_vel_mps": {"python": py.summary["rms_vel_mps"], "fmu": fm.summary["rms_vel_mps"]},
        "max_abs_lat_m": {"python": py.summary["max_abs_lat_m"], "fmu": fm.summary["max_abs_lat_m"]},
        "rejected": {"python": py.summary["rejected"], "fmu": fm.summary["rejected"]},
        "cycles_per_s": rate, "fmu_over_python_rate": rate["fmu"] / rate["python"],
        "fmu_controller_over_python_rate": rate["fmu_controller"] / rate["python"],
        "repeat": repeat,
    }
    out_case["rms_lat_rel_diff"] = (fm.summary["rms_lat_m"] - py.summary["rms_lat_m"]) / py.summary["rms_lat_m"]
    out_case["rms_vel_rel_diff"] = (fm.summary["rms_vel_mps"] - py.summary["rms_vel_mps"]) / py.summary["rms_vel_mps"]
    # 3. step times: the package's C step in process, the FMU's doStep and the NMPC step inside it
    pkg_ms = float(np.median(np.concatenate([r.log.solve_ms for r in runs["python"]])))
    dostep = float(np.median([r.summary["controller_timing"]["dostep_median_ms"] for r in runs["fmu"]]))
    out_case.update({"package_step_median_ms": pkg_ms, "fmu_dostep_median_ms": dostep,
                     "fmu_nmpc_step_median_ms": float(np.median(np.concatenate([r.log.solve_ms for r in runs["fmu"]]))),
                     "dostep_over_package_step": dostep / pkg_ms})
    return out_case


def compare_folders(python_dir: Path, fmu_dir: Path) -> list[dict]:
    """Per scenario of two ``wmpc sil test`` output folders (``--backend python`` and ``--backend fmu``): passed,
    RMS and max lateral deviation, rejected frames, fallbacks and safe stop on each backend."""
    rows = []
    for sp in sorted(Path(python_dir).glob("*/summary.json")):
        sf = Path(fmu_dir) / sp.parent.name / "summary.json"
        if not sf.is_file():
            continue
        a, b = json.loads(sp.read_text()), json.loads(sf.read_text())
        rows.append({"scenario": sp.parent.name, **{f"{k}_{tag}": s.get(k) for tag, s in (("python", a), ("fmu", b))
                                                     for k in ("passed", "rms_lat_m", "max_abs_lat_m",
                                                               "rejected_total", "fallbacks", "safe_stop")},
                     "backend_fmu": (b.get("backend"), b.get("plant_backend")),
                     "same_rms_lat": a.get("rms_lat_m") == b.get("rms_lat_m")})
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--compare", nargs=2, type=Path, metavar=("PYTHON_OUT", "FMU_OUT"),
                    help="only compare two `wmpc sil test` output folders (python and fmu backends) and print a table")
    ap.add_argument("--out", type=Path, default=None, help="write vecu.json here (e.g. docs/bench)")
    ap.add_argument("--track", default=None, help="track of the nominal case (default monteblanco, else tech)")
    ap.add_argument("--repeat", type=int, default=2, help="runs per backend, alternating (default 2)")
    args = ap.parse_args(argv)
    if args.compare:
        rows = compare_folders(*args.compare)
        for r in rows:
            print(json.dumps(r))
        if args.out is not None:
            args.out.mkdir(parents=True, exist_ok=True)
            (args.out / "vecu_scenarios.json").write_text(json.dumps(rows, indent=1))
        return 0 if rows and all(r["passed_fmu"] for r in rows) else 1
    track = args.track or ("monteblanco" if shared_data_dir() is not None else "tech")
    work = Path(tempfile.mkdtemp(prefix="wmpc_bench_vecu_"))
    fmu, pkg = prepare(work)
    profile = json.loads((pkg / "manifest.json").read_text()).get("profile", "paper")
    fmus = {"controller_fmu": cached_controller_fmu(work, pkg), "plant_fmu": cached_plant_fmu3(work, profile)}
    root = source_tree() or Path.cwd()
    cases = [("nominal_" + track, scenario_from_dict({"name": f"nominal_{track}", "track": track, "laps": 1,
                                                       "policy": "auto", "logs": []}).config),
             ("frame_loss", load_scenario(root / "hil_sim" / "frame_loss.yaml", logs=[]).config)]
    result = {"machine": platform.machine(), "python": platform.python_version(), "cases": []}
    for name, cfg in cases:
        c = _case(name, cfg, fmu, pkg, fmus, work, args.repeat)
        result["cases"].append(c)
        print(json.dumps(c), flush=True)
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "vecu.json").write_text(json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
