"""acados side by side with the project's RTI: the same OCP built with ``acados_template``, timed on the
same lap in the same run.

acados comes from the ``comma-deps-acados`` package that ``make`` installs in ``.deps/acados``
(:data:`wmpc_fmi.common.build.ACADOS_DEPS_DIR`). That package vendors its own casadi and ships
``libhpipm.so``/``libblasfeo.so`` under the same sonames as the casadi wheel's, so acados never enters
the main process: :func:`bench_acados` runs this module as a worker in a subprocess whose ``PYTHONPATH``
puts that folder first (its casadi, its ``acados_template`` and ``t_renderer``). In the worker, the
project's RTI library (built by the main process, HPIPM and BLASFEO under sonames of their own, see
:func:`wmpc_fmi.common.build.solver_libs`) is loaded before acados, and the laps alternate
RTI / acados partial condensing / acados full condensing.

The OCP (:func:`acados_ocp`) is :mod:`wmpc_fmi.mpc.ocp`'s for the controller that ships (the default loop
profile's, :func:`shipped_spec`): the same discrete dynamics (``DISCRETE`` integrator on
:func:`~wmpc_fmi.mpc.ocp.discrete_dynamics`: the profile's integrator), NLS cost on ``y = [x, y, psi, v,
jerk, delta_dot]`` with ``W`` from θ (acados scales stage cost and slack penalties by Ts, as the project's
``cost_scaling="integral"`` does), terminal cost on ``[x, y, psi, v]``, the soft g-g circle (``BGH``, its
curvature left out of the Gauss-Newton Hessian, as the driver's ``hessian="gn"``; under ``"ggn"`` a
convex-over-nonlinear ``BGP`` constraint that keeps ``2 mu J_phi' J_phi``), soft δ and δ̇ bounds, hard jerk
and acceleration bounds only where the profile has them; the yaw cost mod 2π as the driver's (the window's
yaw moved by the 2π multiple of each node's linearisation point), the plan reused or shifted and the
acceleration command from node 1 or integrated, as the profile says; SQP_RTI, HPIPM with the spec's mode,
tolerance, warm start and N2. The reference window is the project's (``wmpc_reference_window`` of the RTI
library), so both track the same targets.
"""

from __future__ import annotations

import argparse
import ctypes as C
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from ..common.build import ACADOS_DEPS_DIR, ACADOS_PACKAGE, cache_dir, digest, patchelf
from ..errors import ConfigError
from ..mpc.controller import Controller, StepRecord, StepStatus
from ..mpc.ocp import NU, NX, THETA_EXPERT, OcpSpec, discrete_dynamics, gg_terms
from .nmpc import cpu_timer, lap_row, lap_theta, pool_rounds, python_lap

#: acados variants timed: name -> QP solver (N2 of partial condensing = the project's qp_cond_n2)
VARIANTS = {"partial": "PARTIAL_CONDENSING_HPIPM", "full": "FULL_CONDENSING_HPIPM"}
ACADOS_INSTALL = ACADOS_DEPS_DIR / "acados" / "install"
#: the controller conditions the acados OCP and controller here implement: each of the ``ideal`` and the
#: ``paper`` loop profile's (the window is the project's, from the RTI library, either way)
CONDITIONS = {"command": ("integrate", "node1"), "yaw_cost": ("unwrapped", "mod2pi"), "hessian": ("ggn", "gn"),
              "shift": (True, False), "hard_bounds": (True, False)}
_SRC = Path(__file__).resolve().parents[2]


def shipped_spec() -> OcpSpec:
    """The OCP of the controller that ships: the default loop profile's."""
    from ..mpc.profile import get_profile

    return get_profile(None).ocp_spec()


def unavailable() -> str | None:
    """Why acados cannot be set up here (None: it can)."""
    if not (ACADOS_INSTALL / "lib" / "libacados.so").is_file():
        return f"no acados in {ACADOS_DEPS_DIR} (`make` installs {ACADOS_PACKAGE} there)"
    if not os.access(ACADOS_INSTALL / "bin" / "t_renderer", os.X_OK):
        return f"{ACADOS_INSTALL / 'bin' / 't_renderer'} missing or not executable"
    if patchelf() is None:
        return "patchelf not found: the project's solver cannot be loaded beside acados without its own sonames"
    for tool in (os.environ.get("CC", "cc"), "make"):
        if shutil.which(tool) is None:
            return f"'{tool}' not found (acados builds its solver with make and the C compiler)"
    return None


def worker_env() -> dict:
    """Environment of the worker: acados' folder first on the path (its casadi), then the project's source."""
    path = [str(ACADOS_DEPS_DIR), str(ACADOS_DEPS_DIR / "acados"), str(_SRC)]
    ld = [str(ACADOS_INSTALL / "lib"), *filter(None, [os.environ.get("LD_LIBRARY_PATH")])]  # libacados has no rpath
    return dict(os.environ, PYTHONPATH=os.pathsep.join(path), LD_LIBRARY_PATH=os.pathsep.join(ld),
                ACADOS_SOURCE_DIR=str(ACADOS_INSTALL),
                TERA_PATH=str(ACADOS_INSTALL / "bin" / "t_renderer"),
                ACADOS_PYTHON_INTERFACE_PATH=str(ACADOS_DEPS_DIR / "acados" / "acados_template"))


# ---------------------------------------------------------------------------------------------- worker side


def acados_ocp(spec: OcpSpec, qp_solver: str, theta=THETA_EXPERT):
    """The project's OCP as an ``AcadosOcp`` (needs ``acados_template``: only in the worker)."""
    import casadi as ca
    from acados_template import AcadosModel, AcadosOcp

    other = {k: getattr(spec, k) for k, v in CONDITIONS.items() if getattr(spec, k) not in v}
    if other:
        raise ConfigError(f"acados side by side implements {CONDITIONS}; this spec has {other}")
    lim = spec.vehicle.limits
    x, u = ca.SX.sym("x", NX), ca.SX.sym("u", NU)
    model = AcadosModel()
    model.name = f"wmpc_{qp_solver.split('_')[0].lower()}"
    model.x, model.u = x, u
    model.disc_dyn_expr = discrete_dynamics(spec)(x, u)[0]
    model.cost_y_expr = ca.vertcat(x[:4], u)
    model.cost_y_expr_e = x[:4]
    ggn = spec.hessian == "ggn"
    if ggn:
        # g-g circle h = phi(r(x)) = r1^2 + r2^2 <= 1: convex-over-nonlinear, Gauss-Newton keeps phi's curvature
        r = ca.SX.sym("r", 2)
        model.con_r_in_phi = r
        model.con_phi_expr = ca.sumsqr(r)
        model.con_r_expr = ca.vertcat(*gg_terms(spec, x))
        model.con_r_in_phi_e = r
        model.con_phi_expr_e = ca.sumsqr(r)
        model.con_r_expr_e = ca.vertcat(*gg_terms(spec, x))
    else:
        # plain Gauss-Newton: a nonlinear constraint whose curvature the Hessian leaves out, as the driver's "gn"
        model.con_h_expr = model.con_h_expr_e = ca.sumsqr(ca.vertcat(*gg_terms(spec, x)))

    ocp = AcadosOcp()
    ocp.model = model
    ocp.dims.N = spec.N
    ocp.solver_options.tf = spec.N * spec.Ts
    W, We = weights(theta)
    ocp.cost.cost_type = ocp.cost.cost_type_e = "NONLINEAR_LS"
    ocp.cost.W, ocp.cost.W_e = W, We
    ocp.cost.yref, ocp.cost.yref_e = np.zeros(6), np.zeros(4)
    c = ocp.constraints
    c.constr_type = c.constr_type_e = "BGP" if ggn else "BGH"
    c.x0 = np.zeros(NX)
    if spec.hard_bounds:
        c.idxbu = np.array([0, 1])
        c.lbu = np.array([lim.jerk_min, -lim.delta_dot_max])
        c.ubu = np.array([lim.jerk_max, lim.delta_dot_max])
        c.idxsbu = np.array([1])  # delta_dot soft
        c.idxbx = c.idxbx_e = np.array([6, 7])
        c.lbx = c.lbx_e = np.array([-lim.delta_max, lim.a_min])
        c.ubx = c.ubx_e = np.array([lim.delta_max, lim.a_max])
    else:  # only the soft steering bounds (and the soft g-g circle)
        c.idxbu = np.array([1])
        c.lbu, c.ubu = np.array([-lim.delta_dot_max]), np.array([lim.delta_dot_max])
        c.idxsbu = np.array([0])
        c.idxbx = c.idxbx_e = np.array([6])
        c.lbx = c.lbx_e = np.array([-lim.delta_max])
        c.ubx = c.ubx_e = np.array([lim.delta_max])
    c.idxsbx = c.idxsbx_e = np.array([0])  # delta soft (acceleration hard where bounded)
    if ggn:
        c.lphi, c.uphi = np.array([-1e9]), np.array([1.0])
        c.lphi_e, c.uphi_e = np.array([-1e9]), np.array([1.0])
        c.idxsphi = c.idxsphi_e = np.array([0])
    else:
        c.lh, c.uh = np.array([-1e9]), np.array([1.0])
        c.lh_e, c.uh_e = np.array([-1e9]), np.array([1.0])
        c.idxsh = c.idxsh_e = np.array([0])
    L1, L2 = float(theta[5]), float(theta[6])
    ns, ns_e = 3, 2
    ocp.cost.zl = ocp.cost.zu = np.full(ns, L1)
    ocp.cost.Zl = ocp.cost.Zu = np.full(ns, L2)
    ocp.cost.zl_e = ocp.cost.zu_e = np.full(ns_e, L1)
    ocp.cost.Zl_e = ocp.cost.Zu_e = np.full(ns_e, L2)
    o = ocp.solver_options
    o.integrator_type = "DISCRETE"
    o.nlp_solver_type = "SQP_RTI"
    o.hessian_approx = "GAUSS_NEWTON"
    o.qp_solver = qp_solver
    o.hpipm_mode = spec.qp_mode
    o.qp_solver_iter_max = spec.qp_iter_max
    o.qp_solver_warm_start = spec.qp_warm_start
    if qp_solver.startswith("PARTIAL"):
        o.qp_solver_cond_N = spec.qp_cond_n2
    for name in ("qp_solver_tol_stat", "qp_solver_tol_eq", "qp_solver_tol_ineq", "qp_solver_tol_comp"):
        setattr(o, name, spec.qp_tol)
    o.levenberg_marquardt = 1e-8  # the project's driver regularises its Hessian by the same
    o.print_level = 0
    o.ext_fun_compile_flags = "-O2"
    return ocp


def weights(theta) -> tuple[np.ndarray, np.ndarray]:
    """NLS weights ``W`` (6x6) and ``W_e`` (4x4) of θ = [q_xy, q_psi, q_v, r_j, r_w, L1, L2]."""
    q_xy, q_psi, q_v, r_j, r_w = (float(v) for v in theta[:5])
    return np.diag([q_xy, q_xy, q_psi, q_v, r_j, r_w]), np.diag([q_xy, q_xy, q_psi, q_v])


def build_solver(spec: OcpSpec, qp_solver: str):
    """Generate and compile the acados solver (cached under ``acados_<hash>`` by the OCP and the options)."""
    from acados_template import AcadosOcpSolver

    ocp = acados_ocp(spec, qp_solver)
    folder = cache_dir() / f"acados_{digest(spec.digest(), qp_solver, ACADOS_PACKAGE, Path(__file__).read_bytes())}"
    ocp.code_export_directory = str(folder / "c_generated_code")
    json_file = str(folder / f"{ocp.model.name}.json")
    lib = folder / "c_generated_code" / f"libacados_ocp_solver_{ocp.model.name}.so"
    reuse = lib.is_file()
    folder.mkdir(parents=True, exist_ok=True)
    cwd = os.getcwd()
    os.chdir(folder)  # acados_template writes next to the current directory
    try:
        return AcadosOcpSolver(ocp, json_file=json_file, generate=not reuse, build=not reuse, verbose=False)
    finally:
        os.chdir(cwd)


class AcadosController(Controller):
    """The acados solver as a :class:`~wmpc_fmi.mpc.controller.Controller`, driven like the project's RTI:
    the reference window from the RTI library, the plan shifted by one controller period (interpolated on
    the Ts grid) before each RTI step, five iterations on the first step, the command ``a0 + dt jerk``.

    Attributes:
        times: per step ``(time_tot [ms], python step [ms], thread CPU of the solve [ms])``.
    """

    def __init__(self, solver, window_lib, spec: OcpSpec, theta=THETA_EXPERT):
        from ..mpc.profile import profile_of_spec

        super().__init__(theta)
        self.solver, self.spec, self.lib = solver, spec, window_lib
        self.profile = profile_of_spec(spec)
        self._ctx = window_lib.wmpc_create()
        self.times: list[tuple[float, float, float]] = []
        self._set_theta(self._theta)
        self._reset()

    def set_reference(self, ref) -> None:
        from ..mpc.rti import _ptr

        arrays = [np.ascontiguousarray(a, dtype=float) for a in (ref.s, ref.x, ref.y, ref.psi, ref.v)]
        self.lib.wmpc_set_reference(self._ctx, len(arrays[0]), *map(_ptr, arrays), float(ref.length), int(ref.closed))
        self._ref_arrays = arrays

    def _set_theta(self, theta):
        W, We = weights(theta)
        N = self.spec.N
        for k in range(N + 1):
            self.solver.cost_set(k, "W", We if k == N else W)
            ns = len(self.solver.get(k, "sl"))  # stage 0 has the g-g and delta_dot slacks, 1..N-1 three, N two
            for name, v in (("zl", theta[5]), ("zu", theta[5]), ("Zl", theta[6]), ("Zu", theta[6])):
                self.solver.cost_set(k, name, np.full(ns, float(v)))

    def _reset(self):
        self.lib.wmpc_reset(self._ctx)
        self._have_plan = False
        self._a_prev = 0.0

    def _step(self, x):
        from ..mpc.rti import WmpcInfo, _ptr

        t_py = time.perf_counter_ns()
        sp, s, N = self.spec, self.solver, self.spec.N
        info = WmpcInfo()
        yref = np.zeros((N + 1, 4))
        xx = np.ascontiguousarray(x)
        if self.lib.wmpc_reference_window(self._ctx, _ptr(xx), _ptr(yref), C.byref(info)) != 0:
            return StepRecord(np.array([0.0, 0.0]), StepStatus.NO_REFERENCE, 0, 0.0, np.nan, np.nan, np.nan, np.nan)
        if sp.yaw_cost == "mod2pi" and self._have_plan:
            # the driver's yaw cost: psi against the window's yaw in [0, 2pi) moved by the 2pi multiple of the
            # node's linearisation point (the plan as it stands)
            for k in range(N + 1):
                yref[k, 2] += 2 * np.pi * np.floor(float(s.get(k, "x")[2]) / (2 * np.pi))
        for k in range(N):
            s.set(k, "yref", np.concatenate([yref[k], (0.0, 0.0)]))
        s.set(N, "yref", yref[N])
        s.set(0, "lbx", xx)
        s.set(0, "ubx", xx)
        iters = 1
        if not self._have_plan:
            for k in range(N + 1):
                xk = xx.copy()
                if k:
                    xk[:4], xk[4], xk[5] = yref[k], 0.0, 0.0
                s.set(k, "x", xk)
                if k < N:
                    s.set(k, "u", np.zeros(NU))
            iters = 5
        elif sp.shift:
            frac = sp.sim_dt / sp.Ts
            X = np.array([s.get(k, "x") for k in range(N + 1)])
            U = np.array([s.get(k, "u") for k in range(N)])
            X[:-1] += frac * (X[1:] - X[:-1])
            U[:-1] += frac * (U[1:] - U[:-1])
            X[0] = xx
            for k in range(N + 1):
                s.set(k, "x", X[k])
                if k < N:
                    s.set(k, "u", U[k])
        t_tot = cpu = 0.0
        qp_iter = 0
        status = 0
        for _ in range(iters):
            c0 = time.thread_time_ns()
            status = s.solve()
            cpu += (time.thread_time_ns() - c0) * 1e-6
            t_tot += float(np.ravel(s.get_stats("time_tot"))[0]) * 1e3
            qp_iter += int(np.sum(s.get_stats("qp_iter")))
        u0 = s.get(0, "u")
        st = StepStatus.OK if status == 0 else (StepStatus.MAX_ITER if status == 2 else StepStatus.QP_FAILED)
        if not np.all(np.isfinite(u0)):
            st, u0 = StepStatus.NAN_SOLUTION, np.zeros(NU)
        self._have_plan = True
        lim = sp.vehicle.limits
        a0 = float(x[7])
        a_cmd = float(s.get(1, "x")[7]) if sp.command == "node1" else a0 + sp.sim_dt * u0[0]
        cmd = np.array([np.clip(a_cmd, lim.a_min, lim.a_max),
                        np.clip(u0[1], -lim.delta_dot_max, lim.delta_dot_max)])
        self.times.append((t_tot, (time.perf_counter_ns() - t_py) * 1e-6, cpu))
        return StepRecord(cmd, st, qp_iter, t_tot, info.s, info.lat_dev, info.vel_dev, info.v_ref, bool(info.ref_end),
                          info.near_index)

    def close(self):
        if self._ctx:
            self.lib.wmpc_free(self._ctx)
            self._ctx = None


def _worker(library: Path, duration: float, rounds: int, set_index: int) -> dict:
    """Runs in the subprocess: RTI and the acados variants alternating on the same lap."""
    from ..mpc.rti import RtiController, RtiLibrary
    from ..sim import CasadiPlant, run_lap
    from ..track import load_track
    from .nmpc import _shipped_theta

    spec = shipped_spec()
    theta = _shipped_theta() if set_index < 0 else lap_theta(set_index)
    rti = RtiController(spec, theta=theta, library=library)  # before acados: its own HPIPM/BLASFEO sonames
    rti_cpu = cpu_timer(rti)
    window = RtiLibrary(library)
    import acados_template  # noqa: F401  (fails here, not half-way, where acados is broken)

    ctrls = {"rti": rti}
    for name, qp in VARIANTS.items():
        t0 = time.perf_counter()
        solver = build_solver(spec, qp)
        print(f"[acados] {name}: solver ready in {time.perf_counter() - t0:.1f} s", flush=True)
        ctrls[f"acados_{name}"] = AcadosController(solver, window, spec, theta)
    ref = load_track("monteblanco")
    rows: dict[str, list] = {k: [] for k in ctrls}
    for r in range(rounds):
        order = list(ctrls) if r % 2 == 0 else list(ctrls)[::-1]
        for name in order:
            c = ctrls[name]
            load0 = os.getloadavg()[0]
            if name == "rti":
                rti_cpu.clear()
                log = python_lap(ref, c, duration)
                row = lap_row(log, log.solve_ms, np.array(rti_cpu) * 1e-6, None, (load0, os.getloadavg()[0]))
            else:
                c.times.clear()
                log = run_lap(ref, c, CasadiPlant(), duration=duration)
                t = np.array(c.times)
                row = lap_row(log, t[:, 0], t[:, 2], t[:, 1], (load0, os.getloadavg()[0]))
            rows[name].append(row)
            print(f"[acados] round {r} {name}: median {np.median(row['solve_ms']):.3f} ms", flush=True)
    return {"rounds": rows, "dims": {"ns": int(ctrls["acados_partial"].solver.acados_ocp.dims.ns)}}


def bench_acados(duration: float = 110.0, rounds: int = 3, set_index: int = -1, library: Path | None = None) -> dict:
    """The project's RTI and acados (partial and full condensing HPIPM) on the same Monteblanco lap, one run.

    Returns a dict with ``skipped`` (the reason) where acados cannot be set up here.
    """
    why = unavailable()
    if why:
        return {"skipped": why}
    from ..mpc.codegen import build

    lib = library or build(shipped_spec())
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "acados.json"
        cmd = [sys.executable, "-m", "wmpc_fmi.bench.nmpc_acados", "--worker", "--library", str(lib), "--duration", str(duration),
               "--rounds", str(rounds), "--set", str(set_index), "--json", str(out)]
        proc = subprocess.run(cmd, env=worker_env(), capture_output=True, text=True)
        if proc.returncode != 0 or not out.is_file():
            return {"skipped": f"acados worker failed (exit {proc.returncode}): {proc.stderr.strip()[-1500:]}"}
        raw = json.loads(out.read_text())
    res = {"duration_s": duration, "rounds": rounds, "set": set_index, "rti_library": f"{lib.parent.name}/{lib.name}",
           "blasfeo": (lib.parent / "blasfeo.txt").read_text().split("\n")[:2] if (lib.parent / "blasfeo.txt").exists()
           else None, "acados_package": ACADOS_PACKAGE}
    res.update({name: pool_rounds(rows) for name, rows in raw["rounds"].items()})
    rti = res["rti"]
    for name in VARIANTS:
        a = res[f"acados_{name}"]
        a["acados_over_rti_median"] = a["median_ms"] / rti["median_ms"]
        a["acados_over_rti_median_min_of_rounds"] = a["median_min_of_rounds_ms"] / rti["median_min_of_rounds_ms"]
        a["acados_over_rti_cpu_median"] = a["cpu_median_ms"] / rti["cpu_median_ms"]
        a["metric_ratio_over_rti"] = {k: a[k] / rti[k] for k in ("rms_lat_m", "rms_vel_mps", "max_abs_lat_m")}
    return res


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--library", type=Path, help=argparse.SUPPRESS)
    ap.add_argument("--json", type=Path, help=argparse.SUPPRESS)
    ap.add_argument("--duration", type=float, default=110.0)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--set", type=int, default=-1, help="set of the authors' catalog (default -1: the shipped catalog's default set)")
    ap.add_argument("--out", type=Path, default=Path("docs/bench"))
    args = ap.parse_args(argv)
    if args.worker:
        args.json.write_text(json.dumps(_worker(args.library, args.duration, args.rounds, args.set)))
        return 0
    r = bench_acados(args.duration, args.rounds, args.set)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "nmpc_acados.json").write_text(json.dumps(r, indent=1))
    print(summary_line(r))
    return 0


def summary_line(r: dict) -> str:
    if "skipped" in r:
        return f"acados: skipped: {r['skipped']}"
    return "; ".join(
        [f"RTI median {r['rti']['median_ms']:.3f} ms"]
        + [f"acados {n} median {r[f'acados_{n}']['median_ms']:.3f} ms "
           f"({r[f'acados_{n}']['acados_over_rti_median']:.2f}x the RTI's; per-step min over rounds "
           f"{r[f'acados_{n}']['acados_over_rti_median_min_of_rounds']:.2f}x), python step "
           f"{r[f'acados_{n}']['python_step_median_ms']:.3f} ms" for n in VARIANTS])


if __name__ == "__main__":
    raise SystemExit(main())
