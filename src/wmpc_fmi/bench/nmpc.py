"""NMPC benchmarks: speed on a Monteblanco lap (RTI vs the Ipopt reference, same lap), the BLASFEO
builds and RK4 substeps against each other, acados side by side, and quality of the authors' 26 weight
sets against their published per-set results.

Run ``python -m wmpc_fmi.bench.nmpc [speed|blasfeo|quality|all] --out docs/bench`` (``make bench``
runs all); acados side by side is ``python -m wmpc_fmi.bench.nmpc_acados --out docs/bench``.
Needs ``../shared/data`` (the authors' track, catalog and results).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from ..common.files import portable_path
from ..mpc.catalog import Catalog
from ..mpc.codegen import build
from ..mpc.ocp import OcpSpec
from ..mpc.reference import ReferenceController
from ..mpc.rti import RtiController
from ..sim import CasadiPlant, ClosedLoop, run_lap
from ..track import load_track, shared_data_dir


def _ref_files():
    d = shared_data_dir()
    if d is None:
        raise SystemExit("bench needs ../shared/data (the authors' Monteblanco reference and results)")
    return d / "reference" / "paper_catalog_F.csv", d / "reference" / "paper_baseline_monteblanco.csv"


def lap_theta(set_index: int = 0) -> np.ndarray:
    """Weight set ``set_index`` of the authors' catalog (the one every speed figure is measured with)."""
    return Catalog.load(_ref_files()[0])[set_index]


def cpu_timer(ctrl: RtiController) -> list[int]:
    """Thread CPU time [ns] of each C step of ``ctrl``, appended to the returned list.

    ``time.thread_time_ns`` (CLOCK_THREAD_CPUTIME_ID) around the ctypes call of ``wmpc_step``: the driver
    times wall clock only, so this includes the few microseconds of the ctypes call itself.
    """
    fn, cpu = ctrl.lib.wmpc_step, []

    def timed(*args):
        t = time.thread_time_ns()
        r = fn(*args)
        cpu.append(time.thread_time_ns() - t)
        return r

    ctrl.lib.wmpc_step = timed
    return cpu


METRICS = ("rms_lat_m", "rms_vel_mps", "max_abs_lat_m", "max_gg_ratio")


def python_lap(ref, ctrl, duration: float):
    """A lap in the Python step loop (``backend="python"``), so that :func:`cpu_timer` sees every C step;
    the C closed loop gives the same numbers (``tests/sim/test_cloop.py``) but calls the step from C."""
    from ..vehicle import SIM_DT

    loop = ClosedLoop(ref, ctrl, CasadiPlant(), backend="python")
    loop.reset(0)
    return loop.run(loop.profile.n_steps(duration, SIM_DT))


def lap_row(log, times_ms, cpu_ms, py_ms, load: tuple) -> dict:
    """One timed lap: its metrics, per-step times [ms] and the 1-min load average before and after."""
    s = log.summary()
    row = {k: s[k] for k in (*METRICS, "solver_failures", "steps")}
    row.update(solve_ms=np.asarray(times_ms).tolist(), cpu_ms=np.asarray(cpu_ms).tolist(), load=list(load))
    if py_ms is not None:
        row["python_step_ms"] = np.asarray(py_ms).tolist()
    return row


def pool_rounds(rows: list[dict]) -> dict:
    """Pool the rounds of one variant: step median/p99/max, CPU p99, per-round medians and loads, metrics.

    The laps of one variant are the same computation every round, so the per-step minimum over the rounds
    (``*_min_of_rounds``) is that step's cost with most of the machine's interference (other jobs, the
    scheduler tick, a preempted virtual CPU) taken out; its p99 is the tail of the work itself.
    """
    t = np.concatenate([r["solve_ms"] for r in rows])
    cpu = np.concatenate([r["cpu_ms"] for r in rows])
    n = min(len(r["solve_ms"]) for r in rows)
    t_min = np.min([r["solve_ms"][:n] for r in rows], axis=0)
    cpu_min = np.min([r["cpu_ms"][:n] for r in rows], axis=0)
    out = {"steps": int(t.size), "median_ms": float(np.median(t)), "p99_ms": float(np.percentile(t, 99)),
           "max_ms": float(t.max()), "cpu_median_ms": float(np.median(cpu)), "cpu_p99_ms": float(np.percentile(cpu, 99)),
           "median_min_of_rounds_ms": float(np.median(t_min)), "p99_min_of_rounds_ms": float(np.percentile(t_min, 99)),
           "cpu_p99_min_of_rounds_ms": float(np.percentile(cpu_min, 99)),
           "median_ms_per_round": [float(np.median(r["solve_ms"])) for r in rows],
           "load_per_round": [r["load"] for r in rows]}
    if "python_step_ms" in rows[0]:
        out["python_step_median_ms"] = float(np.median(np.concatenate([r["python_step_ms"] for r in rows])))
    for k in (*METRICS, "solver_failures"):
        out[k] = rows[0][k]
    return out


def run_variants(variants: dict, duration: float, rounds: int, theta) -> dict:
    """Laps of each ``name -> RtiController`` in turn, ``rounds`` times (order reversed every other round),
    all in this process; :func:`pool_rounds` of each."""
    ref = load_track("monteblanco")
    timers = {k: cpu_timer(c) for k, c in variants.items()}
    rows = {k: [] for k in variants}
    for r in range(rounds):
        for name in (list(variants) if r % 2 == 0 else list(variants)[::-1]):
            c, cpu = variants[name], timers[name]
            c.set_theta(theta)
            cpu.clear()
            load0 = os.getloadavg()[0]
            log = python_lap(ref, c, duration)
            rows[name].append(lap_row(log, log.solve_ms, np.array(cpu) * 1e-6, None, (load0, os.getloadavg()[0])))
    return {k: pool_rounds(v) for k, v in rows.items()}


def bench_blasfeo(duration: float = 110.0, rounds: int = 3, set_index: int = 0) -> dict:
    """The RTI on the casadi wheel's BLASFEO and on the AVX2 build, each with RK4 ``substeps`` 1 and 2:
    the same lap, alternating, in one process (both BLASFEOs loaded side by side).

    Keys ``<blasfeo>_s<substeps>`` hold each variant's pooled rounds (:func:`pool_rounds`); ``ratios`` the
    comparisons: AVX2 over wheel at each substeps, substeps 1 over 2 on each build, and the default spec
    on ``auto`` over the wheel build with 2 substeps (the build before the AVX2 BLASFEO).
    """
    from ..common.build import blasfeo_choice

    theta = lap_theta(set_index)
    fast = blasfeo_choice("auto")
    base = OcpSpec()
    out = {"track": "monteblanco", "set": set_index, "duration_s": duration, "rounds": rounds,
           "machine": platform.processor() or platform.machine(), "cpus": os.cpu_count(),
           "default_substeps": base.substeps,
           "auto": {"kind": fast.kind, "target": fast.target, "lib": portable_path(fast.lib), "reason": fast.reason}}
    builds = {"wheel": "wheel"}
    if fast.kind == "wheel":
        out["skipped_avx2"] = fast.reason
    else:
        builds["avx2"] = fast
    specs = {f"{b}_s{n}": (dataclasses.replace(base, substeps=n), choice)
             for b, choice in builds.items() for n in (1, 2)}
    ctrls = {k: RtiController(sp, theta=theta, library=build(sp, blasfeo=b)) for k, (sp, b) in specs.items()}
    try:
        res = run_variants(ctrls, duration, rounds, theta)
    finally:
        for c in ctrls.values():
            c.close()
    out.update(res)
    ratios = {}
    if "avx2" in builds:
        for n in (1, 2):
            a, w = res[f"avx2_s{n}"], res[f"wheel_s{n}"]
            ratios[f"avx2_over_wheel_s{n}"] = _ratios(a, w)
    for b in builds:
        ratios[f"s1_over_s2_{b}"] = _ratios(res[f"{b}_s1"], res[f"{b}_s2"])
    fast_name = "avx2" if "avx2" in builds else "wheel"
    ratios["default_over_wheel_s2"] = _ratios(res[f"{fast_name}_s{base.substeps}"], res["wheel_s2"])
    out["ratios"] = ratios
    return out


def bench_substeps(factors=(1.0, 0.7, 0.5, 0.35, 0.25), duration: float = 60.0, set_index: int = 0) -> dict:
    """RK4 ``substeps`` 1 against 2 away from racing speed: Monteblanco with its reference speed scaled by
    each factor (same path), and the RK4 stability margin ``max|eig(df/dx)| * Ts/substeps`` of the
    prediction model at rest-to-racing speeds (RK4 is stable on the negative real axis up to 2.785)."""
    import casadi as ca

    from ..vehicle import prediction_ode

    theta = lap_theta(set_index)
    base = OcpSpec()
    f = prediction_ode(base.vehicle)
    x, u = ca.SX.sym("x", 8), ca.SX.sym("u", 2)
    jac = ca.Function("pred_jac", [x, u], [ca.jacobian(f(x, u), x)])
    margin = []
    for v in (1.0, 2.5, 3.5, 5.0, 7.0, 10.0, 20.0, 37.5):
        xv = np.zeros(8)
        xv[3] = v
        lam = float(np.max(np.abs(np.linalg.eigvals(np.array(jac(xv, np.zeros(2)))))))
        margin.append({"v_mps": v, "max_abs_eig": lam, **{f"eig_h_s{n}": lam * base.Ts / n for n in (1, 2)}})
    ref0 = load_track("monteblanco")
    rows = []
    ctrls = {n: RtiController(dataclasses.replace(base, substeps=n), theta=theta) for n in (1, 2)}
    try:
        for fac in factors:
            ref = dataclasses.replace(ref0, v=ref0.v * fac)
            row = {"speed_factor": fac, "v_ref_min": float(ref.v.min()), "v_ref_max": float(ref.v.max())}
            for n, c in ctrls.items():
                s = run_lap(ref, c, CasadiPlant(), duration=duration).summary()
                row[f"s{n}"] = {k: s[k] for k in (*METRICS, "solver_failures")} | {"median_ms": s["solve_ms"]["median"]}
            rows.append(row)
    finally:
        for c in ctrls.values():
            c.close()
    from ..common.build import blasfeo_choice

    return {"duration_s": duration, "set": set_index, "default_substeps": base.substeps,
            "blasfeo": blasfeo_choice().target, "rk4_margin": margin,
            "laps": rows}


def _ratios(a: dict, b: dict) -> dict:
    return {"median": a["median_ms"] / b["median_ms"], "p99": a["p99_ms"] / b["p99_ms"],
            "median_min_of_rounds": a["median_min_of_rounds_ms"] / b["median_min_of_rounds_ms"],
            "cpu_median": a["cpu_median_ms"] / b["cpu_median_ms"], "cpu_p99": a["cpu_p99_ms"] / b["cpu_p99_ms"],
            "p99_min_of_rounds": a["p99_min_of_rounds_ms"] / b["p99_min_of_rounds_ms"],
            "cpu_p99_min_of_rounds": a["cpu_p99_min_of_rounds_ms"] / b["cpu_p99_min_of_rounds_ms"],
            "max_metric_rel_diff": _rel_diff(a, b)}


def _rel_diff(a: dict, b: dict) -> float:
    return max(abs(a[k] - b[k]) / abs(b[k]) for k in METRICS)


def bench_speed(duration: float = 110.0, reference_duration: float | None = None, set_index: int = 0) -> dict:
    """One lap with the RTI solver and the same lap with the reference solver; timings and metrics."""
    cat_file, _ = _ref_files()
    theta = Catalog.load(cat_file)[set_index]
    ref = load_track("monteblanco")
    out = {"track": ref.name, "set": set_index, "duration_s": duration, "machine": platform.processor() or platform.machine()}
    with RtiController(theta=theta) as c:  # the default profile's controller, the one that ships
        t0 = time.perf_counter()
        log = run_lap(ref, c, CasadiPlant(), duration=duration)
        out["rti"] = log.summary() | {"lap_wall_s": time.perf_counter() - t0}
    rd = duration if reference_duration is None else reference_duration
    with ReferenceController(theta=theta) as c:
        t0 = time.perf_counter()
        log_ref = run_lap(ref, c, CasadiPlant(), duration=rd)
        out["reference"] = log_ref.summary() | {"lap_wall_s": time.perf_counter() - t0, "duration_s": rd}
    out["speedup_median"] = out["reference"]["solve_ms"]["median"] / out["rti"]["solve_ms"]["median"]
    if rd == duration:
        out["metric_ratio_rti_over_reference"] = {
            k: out["rti"][k] / out["reference"][k] for k in ("rms_lat_m", "rms_vel_mps", "max_abs_lat_m")}
    return out


def bench_profile_speed(duration: float = 110.0, profiles=("paper", "ideal"), rounds: int = 2,
                        set_index: int = 0) -> dict:
    """Step time of the RTI under each loop profile on the same Monteblanco lap, laps alternating between
    the profiles (``rounds`` each) so that machine load hits them alike; ratios to the first profile."""
    from ..mpc.profile import get_profile

    cat_file, _ = _ref_files()
    theta = Catalog.load(cat_file)[set_index]
    ref = load_track("monteblanco")
    profs = [get_profile(p) for p in profiles]
    profiles = tuple(p.name for p in profs)
    ctrls = {p.name: RtiController(theta=theta, profile=p) for p in profs}
    ms = {name: [] for name in profiles}
    walls = {name: [] for name in profiles}
    try:
        for _ in range(rounds):
            for name, c in ctrls.items():
                log = run_lap(ref, c, CasadiPlant(), duration=duration)
                ms[name].append(log.solve_ms)
                walls[name].append(log.wall_s)
    finally:
        for c in ctrls.values():
            c.close()
    out = {"track": ref.name, "set": set_index, "duration_s": duration, "rounds": rounds, "profiles": {}}
    for name in profiles:
        a = np.concatenate(ms[name])
        out["profiles"][name] = {"median_ms": float(np.median(a)), "p99_ms": float(np.percentile(a, 99)),
                                 "lap_wall_s": float(np.median(walls[name]))}
    first = out["profiles"][profiles[0]]
    for name in profiles[1:]:
        out[f"median_ratio_{profiles[0]}_over_{name}"] = first["median_ms"] / out["profiles"][name]["median_ms"]
    out["load_avg"] = list(os.getloadavg())
    return out


def _authors_max_gg(k: int, vehicle, brake_limit) -> float | None:
    """Max combined-acceleration ratio of the authors' own lap of set ``k`` (from their per-step log)."""
    from ..vehicle import gg_ratio

    d = shared_data_dir()
    f = d / "reference" / "authors_logs_monteblanco" / f"set_{k:02d}.npz" if d else None
    if f is None or not f.is_file():
        return None
    log = np.load(f)
    x, a = log["plant_x"], log["mpc_x"][:, 7]
    return float(np.max(gg_ratio(vehicle, x[:, 3], x[:, 5], a, brake_limit)))


def bench_quality(duration: float = 110.0, profile: str = "paper", max_lat_dev: float = 2.0) -> dict:
    """All sets of the authors' catalog on Monteblanco under ``profile``: per set RMS lateral, max |lateral|
    and RMS velocity deviation with their ratios to the authors' published results, Spearman rank
    correlations, and whether each lap completed (no solver failure, |lateral| <= ``max_lat_dev``).

    The g-g ratio is reported beside the authors' own lap's (from their logs): their soft g-g circle lets
    their laps reach 1.015-1.034, so the MOBO label (1.02) is not a lap criterion here.
    """
    from scipy.stats import spearmanr

    from ..mpc.profile import get_profile

    prof = get_profile(profile)
    cat_file, base_file = _ref_files()
    cat = Catalog.load(cat_file)
    base = np.genfromtxt(base_file, delimiter=",", names=True, dtype=None, encoding=None)
    ref = load_track("monteblanco")
    keys = ("rms_lat_m", "max_abs_lat_m", "rms_vel_mps")
    rows = []
    with RtiController(theta=cat[0], profile=prof) as c:
        for k in tqdm(range(len(cat)), desc=f"26 sets on Monteblanco ({prof.name})", unit="lap"):
            c.set_theta(cat[k])
            s = run_lap(ref, c, CasadiPlant(), duration=duration).summary(max_lat_dev=max_lat_dev)
            row = {"set": k, **{key: s[key] for key in keys}, "max_gg_ratio": s["max_gg_ratio"],
                   "authors_max_gg_ratio": _authors_max_gg(k, c.spec.vehicle, prof.brake_limit),
                   "solver_failures": s["solver_failures"], "steps": s["steps"],
                   "completed": bool(s["solver_failures"] == 0 and s["max_abs_lat_m"] <= max_lat_dev
                                     and not s["stopped_early"]),
                   "solve_median_ms": s["solve_ms"]["median"]}
            for key in keys:
                row["paper_" + key] = float(base[key][k])
                row["ratio_" + key] = row[key] / row["paper_" + key]
            rows.append(row)
    out = {"profile": prof.to_dict(), "track": ref.name, "duration_s": duration, "rows": rows,
           "all_completed": bool(all(r["completed"] for r in rows))}
    for key in keys:
        ours = np.array([r[key] for r in rows])
        theirs = np.array([r["paper_" + key] for r in rows])
        out["ratio_" + key] = {"min": float(np.min(ours / theirs)), "max": float(np.max(ours / theirs))}
        out["spearman_" + key] = float(spearmanr(ours, theirs).statistic)
    out["within_5pct"] = bool(all(abs(r["ratio_" + key] - 1) <= 0.05 for r in rows for key in keys))
    return out


def plot_quality(results: dict, path: Path) -> Path:
    """Ours against the authors' per-set figures, one panel per metric, one colour per profile."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..common.figures import save_figure

    keys = (("rms_lat_m", "RMS lateral [m]"), ("max_abs_lat_m", "max |lateral| [m]"), ("rms_vel_mps", "RMS velocity [m/s]"))
    fig, axes = plt.subplots(1, 3, figsize=(13, 4.2))
    for ax, (key, label) in zip(axes, keys):
        lo, hi = np.inf, 0.0
        for name, q in results.items():
            theirs = np.array([r["paper_" + key] for r in q["rows"]])
            ours = np.array([r[key] for r in q["rows"]])
            ax.scatter(theirs, ours, s=14, label=f"{name}: Spearman {q['spearman_' + key]:.2f}", zorder=2)
            lo, hi = min(lo, theirs.min(), ours.min()), max(hi, theirs.max(), ours.max())
        ax.plot([lo, hi], [lo, hi], "k--", lw=0.8, zorder=1)
        ax.fill_between([lo, hi], [0.95 * lo, 0.95 * hi], [1.05 * lo, 1.05 * hi], color="0.85", label="±5 %",
                        zorder=0)
        ax.set_xlabel(f"authors' {label}")
        ax.set_ylabel(f"this project's {label}")
        ax.legend(fontsize=8)
    fig.suptitle("The authors' 26 weight sets on Monteblanco, 110 s: this project's loop profiles against the paper")
    return save_figure(fig, path)


#: functions whose inclusive instruction counts make the profile (callgrind symbol -> label)
PROFILE_PARTS = {"wmpc_step": "step (all)", "d_ocp_qp_ipm_solve": "QP interior point (HPIPM)",
                 "d_part_cond_qp_cond": "partial condensing",
                 "wmpc_disc": "model + Jacobians (CasADi C)"}


def bench_profile(seconds: float = 3.0, options: dict | None = None, which: str = "shipped") -> dict:
    """Instructions per NMPC step, split by part, counted by valgrind's callgrind: the controller that ships
    (``which="shipped"``: default profile, the shipped catalog's default set) or a919305's (``"baseline"``),
    with ``options`` (OcpSpec fields) changed. "rest" is the step less the parts (reference window, cost and
    g-g, bookkeeping). Each lap's first (cold) step is in the count: 1 of ``seconds / 0.02``.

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
        code = ("from wmpc_fmi.bench.nmpc import _profile_target; "
                f"_profile_target({seconds!r}, {opts!r}, {which!r})")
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
    parts["rest"] = total - sum(v for k, v in parts.items() if k != "step (all)")
    return {"steps": steps, "controller": which, "options": opts, "instructions_per_step": parts,
            "share": {k: v / total for k, v in parts.items()}}


def _profile_target(seconds: float, options: dict, which: str = "shipped") -> None:
    ref = load_track("monteblanco")
    if which == "baseline":
        c = baseline_controller()
    else:
        c = RtiController(theta=_shipped_theta())
    if options:
        prof = c.profile
        c.close()
        c = RtiController(dataclasses.replace(c.spec, **options), theta=_shipped_theta(), profile=None)
        c.profile = prof
    with c:
        run_lap(ref, c, CasadiPlant(), duration=seconds)


#: the controller this project shipped before issue 29 (commit a919305): RK4 x 3, Jacobians of the unrolled
#: steps, x0 as equality bounds, disabled hard bounds moved to +-1e6, warm start 1, tolerance 1e-4, N2 = 10.
#: Built from these options it drives bit for bit as that commit's library (docs/nmpc.md).
BASELINE_A919305 = {"integrator": "rk4", "substeps": 3, "jacobians": "unrolled", "qp_x0": "bounds",
                    "qp_free_bounds": "far", "qp_warm_start": 1, "qp_tol": 1e-4, "qp_cond_n2": 10}


def baseline_controller(theta=None) -> RtiController:
    """The paper-profile controller of commit a919305 (:data:`BASELINE_A919305`), under the default profile's
    loop conditions with its own integrator."""
    from ..mpc.profile import get_profile

    b = dict(BASELINE_A919305)
    prof = get_profile(None).with_(name="paper-a919305", integrator=b.pop("integrator"),
                                   integrator_steps=b.pop("substeps"))
    c = RtiController(dataclasses.replace(prof.ocp_spec(), **b), theta=_shipped_theta() if theta is None else theta,
                      profile=None)
    c.profile = prof
    return c


def _shipped_theta():
    """The default set of the shipped catalog (``wmpc_fmi/data/catalog_default.json``)."""
    from importlib import resources

    cat = Catalog.load(str(resources.files("wmpc_fmi.data").joinpath("catalog_default.json")))
    return cat[cat.default]


def _stats(a) -> dict:
    a = np.asarray(a, float)
    return {"median": float(np.median(a)), "p99": float(np.percentile(a, 99)), "max": float(a.max())}


def bench_shipped(tracks=("monteblanco", "modena"), rounds: int = 3, duration: float | None = None,
                  quality: bool = True, low_speed: float = 0.35) -> dict:
    """The controller that ships (default profile, the shipped catalog's default set) against the one of
    commit a919305 (:func:`baseline_controller`), all in this process.

    - speed: a full lap of each track per round, the two controllers alternating (order reversed every other
      round); each lap's first (cold, several SQP iterations) step is left out; median, p99 and max of the
      driver's step time with QP iterations, and the per-step minimum over the rounds (the step's cost with
      the machine's interference taken out);
    - quality: the authors' 26 sets on Monteblanco with both (ratios new/old per set and against the
      authors' published results);
    - low speed: Monteblanco with its reference at ``low_speed`` x, 60 s, set 0: solver failures of both.
    """
    from ..mpc.profile import get_profile

    prof = get_profile(None)
    theta = _shipped_theta()
    ctrls = {"shipped": RtiController(theta=theta, profile=prof), "baseline": baseline_controller(theta)}
    from ..sim.version import profile_digest

    out = {"profile": prof.to_dict(), "profile_digest": profile_digest(prof), "spec_digest": ctrls["shipped"].spec.digest(),
           "baseline": BASELINE_A919305, "theta": list(map(float, theta)), "rounds": rounds,
           "machine": platform.processor() or platform.machine(), "cpus": os.cpu_count(), "speed": {}}
    try:
        for track in tracks:
            ref = load_track(track)
            lap_s = float(np.sum(np.diff(np.r_[ref.s, ref.length if ref.closed else ref.s[-1]])
                                 / np.maximum(ref.v, 0.5)))
            dur = duration or lap_s
            rows = {k: [] for k in ctrls}
            for r in tqdm(range(rounds), desc=f"{track} laps", unit="round"):
                for name in (list(ctrls) if r % 2 == 0 else list(ctrls)[::-1]):
                    c = ctrls[name]
                    c.set_theta(theta)
                    load0 = os.getloadavg()[0]
                    loop = ClosedLoop(ref, c, CasadiPlant())
                    loop.reset(0)
                    log = loop.run(loop.profile.n_steps(dur, c.spec.sim_dt))
                    rows[name].append({"t": np.asarray(log.solve_ms)[1:], "it": np.asarray(log.qp_iter)[1:],
                                       "summary": {k: log.summary()[k] for k in (*METRICS, "solver_failures", "steps")},
                                       "load": [load0, os.getloadavg()[0]]})
            res = {"duration_s": dur}
            for name, rr in rows.items():
                n = min(len(x["t"]) for x in rr)
                res[name] = {"step_ms": _stats(np.concatenate([x["t"] for x in rr])),
                             "step_ms_min_of_rounds": _stats(np.min([x["t"][:n] for x in rr], axis=0)),
                             "qp_iter": _stats(np.concatenate([x["it"] for x in rr])),
                             "lap": rr[0]["summary"], "load": [x["load"] for x in rr]}
            a, b = res["shipped"], res["baseline"]
            res["ratio"] = {f"{k}_{q}": a[k][q] / b[k][q] for k in ("step_ms", "step_ms_min_of_rounds")
                            for q in ("median", "p99", "max")}
            out["speed"][track] = res
        if quality:
            out["quality"] = _quality_pair(ctrls)
        if low_speed:
            ref0 = load_track("monteblanco")
            ref = dataclasses.replace(ref0, v=ref0.v * low_speed)
            out["low_speed"] = {"factor": low_speed, "duration_s": 60.0}
            for name, c in ctrls.items():
                c.set_theta(lap_theta(0))
                s = run_lap(ref, c, CasadiPlant(), duration=60.0).summary()
                out["low_speed"][name] = {k: s[k] for k in (*METRICS, "solver_failures")}
    finally:
        for c in ctrls.values():
            c.close()
    return out


def _quality_pair(ctrls: dict) -> dict:
    """The authors' 26 sets on Monteblanco (110 s) with each controller: per set metrics, new/old ratios, and
    the shipped one's ratios and rank correlations against the authors' published results."""
    from scipy.stats import spearmanr

    cat_file, base_file = _ref_files()
    cat = Catalog.load(cat_file)
    paper = np.genfromtxt(base_file, delimiter=",", names=True, dtype=None, encoding=None)
    ref = load_track("monteblanco")
    keys = ("rms_lat_m", "max_abs_lat_m", "rms_vel_mps")
    rows = []
    for k in tqdm(range(len(cat)), desc="26 sets, both controllers", unit="set"):
        row = {"set": k}
        for name, c in ctrls.items():
            c.set_theta(cat[k])
            s = run_lap(ref, c, CasadiPlant(), duration=110.0).summary()
            row[name] = {key: s[key] for key in (*keys, "solver_failures")}
        row["ratio_new_over_old"] = {key: row["shipped"][key] / row["baseline"][key] for key in keys}
        row["ratio_to_paper"] = {key: row["shipped"][key] / float(paper[key][k]) for key in keys}
        rows.append(row)
    out = {"rows": rows}
    for key in keys:
        r = np.array([x["ratio_new_over_old"][key] for x in rows])
        p = np.array([x["ratio_to_paper"][key] for x in rows])
        out[key] = {"new_over_old_min": float(r.min()), "new_over_old_max": float(r.max()),
                    "to_paper_min": float(p.min()), "to_paper_max": float(p.max()),
                    "spearman_to_paper": float(spearmanr([x["shipped"][key] for x in rows], paper[key]).statistic)}
    out["failures"] = {name: int(sum(x[name]["solver_failures"] for x in rows)) for name in ctrls}
    return out


def _print_shipped(r: dict) -> None:
    for track, t in r["speed"].items():
        for name in ("shipped", "baseline"):
            v = t[name]
            print(f"{track:<12} {name:<9} step median {v['step_ms']['median']:.3f} p99 {v['step_ms']['p99']:.3f} "
                  f"max {v['step_ms']['max']:.3f} ms (min of rounds: median {v['step_ms_min_of_rounds']['median']:.3f} "
                  f"p99 {v['step_ms_min_of_rounds']['p99']:.3f}); QP iterations median {v['qp_iter']['median']:.0f} "
                  f"p99 {v['qp_iter']['p99']:.0f} max {v['qp_iter']['max']:.0f}; rms lat {v['lap']['rms_lat_m']:.4f} m")
        q = t["ratio"]
        print(f"{track:<12} shipped/baseline: median {q['step_ms_median']:.3f}x p99 {q['step_ms_p99']:.3f}x "
              f"(min of rounds: median {q['step_ms_min_of_rounds_median']:.3f}x p99 {q['step_ms_min_of_rounds_p99']:.3f}x)")
    if "quality" in r:
        q = r["quality"]
        for key in ("rms_lat_m", "max_abs_lat_m", "rms_vel_mps"):
            v = q[key]
            print(f"26 sets {key:<14} new/old {v['new_over_old_min']:.4f}..{v['new_over_old_max']:.4f}; to the paper "
                  f"{v['to_paper_min']:.3f}..{v['to_paper_max']:.3f} (Spearman {v['spearman_to_paper']:.3f})")
        print(f"26 sets solver failures: {q['failures']}")
    if "low_speed" in r:
        ls = r["low_speed"]
        print(f"reference x{ls['factor']}: solver failures shipped {ls['shipped']['solver_failures']}, baseline "
              f"{ls['baseline']['solver_failures']}; rms lat {ls['shipped']['rms_lat_m']:.4f} / {ls['baseline']['rms_lat_m']:.4f} m")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("what", nargs="?", default="all",
                    choices=("shipped", "speed", "blasfeo", "substeps", "quality", "profile", "all"))
    ap.add_argument("--option", action="append", default=[], metavar="NAME=VALUE",
                    help="OcpSpec option for 'profile', e.g. qp_cond_n2=19 (repeatable)")
    ap.add_argument("--out", type=Path, default=Path("docs/bench"))
    ap.add_argument("--figures", type=Path, default=Path("docs/figures"))
    ap.add_argument("--profile", action="append", choices=("paper", "ideal"),
                    help="loop profile(s) for 'quality' and 'speed' (repeatable; default: paper and ideal)")
    ap.add_argument("--duration", type=float, default=110.0)
    ap.add_argument("--reference-duration", type=float, default=None,
                    help="shorter reference-solver run (default: the whole lap)")
    ap.add_argument("--rounds", type=int, default=3, help="laps of each variant for 'blasfeo' and 'shipped'")
    ap.add_argument("--speed-only", action="store_true",
                    help="'shipped': only the timed laps (not the 26 sets and the low-speed lap)")
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    if args.what in ("shipped", "all"):
        r = bench_shipped(rounds=args.rounds, quality=not args.speed_only, low_speed=0 if args.speed_only else 0.35)
        name = "nmpc_shipped_speed.json" if args.speed_only else "nmpc_shipped.json"
        (args.out / name).write_text(json.dumps(r, indent=1))
        _print_shipped(r)
    if args.what in ("speed", "all"):
        names = tuple(args.profile or ("paper", "ideal"))
        if len(names) > 1:
            ps = bench_profile_speed(args.duration, names)
            (args.out / "nmpc_speed_profiles.json").write_text(json.dumps(ps, indent=1))
            print("step median by loop profile (alternating laps): " + ", ".join(
                f"{k} {v['median_ms']:.3f} ms (p99 {v['p99_ms']:.3f})" for k, v in ps["profiles"].items())
                + "; " + ", ".join(f"{k} {v:.3f}" for k, v in ps.items() if k.startswith("median_ratio")))
        r = bench_speed(args.duration, args.reference_duration)
        (args.out / "nmpc_speed.json").write_text(json.dumps(r, indent=1))
        print(f"RTI: median {r['rti']['solve_ms']['median']:.3f} ms, p99 {r['rti']['solve_ms']['p99']:.3f} ms, "
              f"lap wall {r['rti']['lap_wall_s']:.2f} s; reference median {r['reference']['solve_ms']['median']:.1f} ms "
              f"-> {r['speedup_median']:.0f}x")
    if args.what in ("blasfeo", "all"):
        r = bench_blasfeo(args.duration, args.rounds)
        (args.out / "nmpc_blasfeo.json").write_text(json.dumps(r, indent=1))
        for k, v in r.items():
            if isinstance(v, dict) and "median_ms" in v:
                print(f"{k:<10} median {v['median_ms']:.3f} ms  p99 {v['p99_ms']:.3f} ms  "
                      f"CPU p99 {v['cpu_p99_ms']:.3f} ms  rms lat {v['rms_lat_m']:.6f} m  vel {v['rms_vel_mps']:.6f} m/s")
        if "skipped_avx2" in r:
            print(f"AVX2 build skipped: {r['skipped_avx2']}")
        for k, q in r["ratios"].items():
            print(f"{k:<24} median {q['median']:.3f}x  p99 {q['p99']:.3f}x  CPU p99 {q['cpu_p99']:.3f}x  "
                  f"(min of rounds: p99 {q['p99_min_of_rounds']:.3f}x, CPU p99 {q['cpu_p99_min_of_rounds']:.3f}x)  "
                  f"metrics differ by {q['max_metric_rel_diff']:.1e}")
    if args.what in ("substeps", "all"):
        r = bench_substeps()
        (args.out / "nmpc_substeps.json").write_text(json.dumps(r, indent=1))
        for m in r["rk4_margin"]:
            print(f"v {m['v_mps']:5.1f} m/s: max|eig| h = {m['eig_h_s1']:.2f} (1 step), {m['eig_h_s2']:.2f} (2 steps)")
        for row in r["laps"]:
            print(f"speed x{row['speed_factor']:.2f} (v_ref {row['v_ref_min']:.1f}..{row['v_ref_max']:.1f} m/s): " + "; ".join(
                f"substeps {n}: rms lat {row[f's{n}']['rms_lat_m']:.4f} m, failures {row[f's{n}']['solver_failures']}"
                for n in (1, 2)))
    if args.what == "profile":
        opts = {}
        for kv in args.option:
            k, _, v = kv.partition("=")
            opts[k] = type(getattr(OcpSpec(), k))(v)
        p = {w: bench_profile(seconds=6.0, options=opts if w == "shipped" else None, which=w)
             for w in ("shipped", "baseline")}
        p["ratio_shipped_over_baseline"] = {k: v / p["baseline"]["instructions_per_step"][k]
                                            for k, v in p["shipped"]["instructions_per_step"].items()}
        tag = "_".join(f"{k}-{v}" for k, v in opts.items())
        (args.out / f"nmpc_profile{'_' + tag if tag else ''}.json").write_text(json.dumps(p, indent=1))
        for w in ("shipped", "baseline"):
            for k, v in p[w]["instructions_per_step"].items():
                print(f"{w:<9} {k:<32} {v / 1e6:7.3f} M instructions/step  {100 * p[w]['share'][k]:5.1f} %")
    if args.what in ("quality", "all"):
        results = {}
        for name in args.profile or ["paper", "ideal"]:
            q = results[name] = bench_quality(args.duration, name)
            print(f"{name}: 26 sets, all completed {q['all_completed']}, within 5 % {q['within_5pct']}; ratio to the "
                  "paper " + ", ".join(f"{k} {q['ratio_' + k]['min']:.3f}..{q['ratio_' + k]['max']:.3f} "
                                        f"(Spearman {q['spearman_' + k]:.3f})"
                                        for k in ("rms_lat_m", "max_abs_lat_m", "rms_vel_mps")))
        (args.out / "nmpc_quality.json").write_text(json.dumps(results, indent=1))
        plot_quality(results, args.figures / "nmpc_quality_26_sets.png")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
