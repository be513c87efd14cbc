"""The reference NMPC: the same OCP solved to convergence by Ipopt (through CasADi) every step.

Slow (tens of ms a step) and meant only to check the fast RTI solver: same dynamics, cost, soft
constraints and reference window (the window comes from the C driver's ``wmpc_reference_window``, so
both solvers track exactly the same targets).
"""

from __future__ import annotations

import ctypes as C
import time

import casadi as ca
import numpy as np

from .codegen import build
from .controller import Controller, StepRecord, StepStatus
from .ocp import NU, NX, THETA_EXPERT, OcpSpec, discrete_dynamics, gg_constraint
from .rti import RtiLibrary, WmpcInfo, _ptr


class ReferenceController(Controller):
    """Fully converged multiple-shooting NMPC with Ipopt (or Fatrop with ``solver="fatrop"``).

    Args:
        spec: OCP options (shared with the RTI solver).
        theta: initial weights ``(7,)``.
        solver: CasADi nlpsol plugin name.
        tol: convergence tolerance.
        profile: loop profile, as for :class:`~wmpc_fmi.mpc.rti.RtiController`. Of its controller
            conditions the window, command timing, hard bounds, braking limit and RK4 steps apply; the yaw
            cost mod 2pi is applied with the 2pi multiple of the warm start's yaw at each node; Hessian and
            shifting are RTI matters (Ipopt converges).
    """

    def __init__(self, spec: OcpSpec | None = None, theta=THETA_EXPERT, solver: str = "ipopt", tol: float = 1e-8,
                 profile=None):
        from .profile import resolve

        super().__init__(theta)
        self.profile, self.spec = resolve(spec, profile)
        self._lib = RtiLibrary(build(self.spec))  # for the reference window only
        self._ctx = self._lib.wmpc_create()
        self._solver, self._lbg, self._ubg, self._lbx, self._ubx = self._build(solver, tol)
        self._w0 = None
        self._lam = None

    # -- problem
    def _build(self, solver, tol):
        sp, lim = self.spec, self.spec.vehicle.limits
        N = sp.N
        F = discrete_dynamics(sp)
        G = gg_constraint(sp)
        X = ca.MX.sym("X", NX, N + 1)
        U = ca.MX.sym("U", NU, N)
        S_gg = ca.MX.sym("S_gg", N)  # k = 1..N
        S_d = ca.MX.sym("S_d", 2, N)  # delta lower/upper, k = 1..N
        S_dd = ca.MX.sym("S_dd", 2, N)  # delta_dot lower/upper, k = 0..N-1
        x0 = ca.MX.sym("x0", NX)
        yref = ca.MX.sym("yref", 4, N + 1)
        th = ca.MX.sym("theta", 7)
        wx = ca.vertcat(th[0], th[0], th[1], th[2])
        sc = sp.stage_scale
        J = 0
        g, lbg, ubg = [X[:, 0] - x0], [0] * NX, [0] * NX
        for k in range(N):
            e = X[:4, k] - yref[:, k]
            J += sc * 0.5 * (ca.sumsqr(ca.sqrt(wx) * e) + th[3] * U[0, k] ** 2 + th[4] * U[1, k] ** 2)
            g.append(F(X[:, k], U[:, k])[0] - X[:, k + 1])
            lbg += [0] * NX
            ubg += [0] * NX
            # soft delta_dot bound
            g += [U[1, k] + S_dd[0, k], U[1, k] - S_dd[1, k]]
            lbg += [-lim.delta_dot_max, -ca.inf]
            ubg += [ca.inf, lim.delta_dot_max]
            J += sc * (th[5] * ca.sum1(S_dd[:, k]) + 0.5 * th[6] * ca.sumsqr(S_dd[:, k]))
        for k in range(1, N + 1):
            s_k = 1.0 if k == N else sc
            g += [G(X[:, k])[0] - S_gg[k - 1], X[6, k] + S_d[0, k - 1], X[6, k] - S_d[1, k - 1]]
            lbg += [-ca.inf, -lim.delta_max, -ca.inf]
            ubg += [1.0, ca.inf, lim.delta_max]
            J += s_k * (th[5] * (S_gg[k - 1] + ca.sum1(S_d[:, k - 1]))
                        + 0.5 * th[6] * (S_gg[k - 1] ** 2 + ca.sumsqr(S_d[:, k - 1])))
        e = X[:4, N] - yref[:, N]
        J += 0.5 * ca.sumsqr(ca.sqrt(wx) * e)
        w = ca.vertcat(ca.vec(X), ca.vec(U), S_gg, ca.vec(S_d), ca.vec(S_dd))
        p = ca.vertcat(x0, ca.vec(yref), th)
        opts = {"print_time": False, "expand": True}
        if solver == "ipopt":
            opts["ipopt"] = {"print_level": 0, "tol": tol, "acceptable_tol": tol, "max_iter": 200,
                             "warm_start_init_point": "yes", "sb": "yes"}
        nlp = ca.nlpsol("wmpc_reference", solver, {"x": w, "f": J, "g": ca.vertcat(*g), "p": p}, opts)
        # variable bounds: jerk and acceleration hard, slacks >= 0
        lbx = np.full(w.shape[0], -np.inf)
        ubx = np.full(w.shape[0], np.inf)
        nX = NX * (N + 1)
        if sp.hard_bounds:
            lbx[7:nX:NX], ubx[7:nX:NX] = lim.a_min, lim.a_max
            lbx[7], ubx[7] = -np.inf, np.inf  # x0's acceleration is given
            lbx[nX:nX + NU * N:NU], ubx[nX:nX + NU * N:NU] = lim.jerk_min, lim.jerk_max
        lbx[nX + NU * N:] = 0.0
        return nlp, np.array(lbg, float), np.array(ubg, float), lbx, ubx

    # -- Controller hooks
    def set_reference(self, ref) -> None:
        arrays = [np.ascontiguousarray(a, dtype=float) for a in (ref.s, ref.x, ref.y, ref.psi, ref.v)]
        self._lib.wmpc_set_reference(self._ctx, len(arrays[0]), *map(_ptr, arrays), float(ref.length), int(ref.closed))
        self._ref_arrays = arrays

    def _set_theta(self, theta):
        pass  # θ is a parameter of every solve

    def _reset(self):
        self._lib.wmpc_reset(self._ctx)
        self._w0 = None
        self._lam = None

    def _step(self, x):
        t0 = time.perf_counter()
        N = self.spec.N
        info = WmpcInfo()
        yref = np.zeros((N + 1, 4))
        if not np.all(np.isfinite(x)):
            return StepRecord(np.array([x[7] if np.isfinite(x[7]) else 0.0, 0.0]), StepStatus.NAN_STATE, 0, 0.0,
                              np.nan, np.nan, np.nan, np.nan)
        xx = np.ascontiguousarray(x)
        if self._lib.wmpc_reference_window(self._ctx, _ptr(xx), _ptr(yref), C.byref(info)) != 0:
            return StepRecord(np.array([0.0, 0.0]), StepStatus.NO_REFERENCE, 0, 0.0, np.nan, np.nan, np.nan, np.nan)
        if self._w0 is None:
            if self.spec.yaw_cost == "mod2pi":  # the window's yaw is in [0, 2pi): start the guess at the car's
                yref[:, 2] += 2 * np.pi * np.round((x[2] - yref[0, 2]) / (2 * np.pi))
            X0 = np.tile(x, (N + 1, 1))
            X0[:, :4] = yref
            X0[0] = x
            w0 = np.concatenate([X0.ravel(), np.zeros(NU * N), np.zeros(N + 4 * N)])
        else:
            w0 = self._w0
            if self.spec.yaw_cost == "mod2pi":
                yref[:, 2] += 2 * np.pi * np.floor(w0[2:NX * (N + 1):NX] / (2 * np.pi))
        p = np.concatenate([x, yref.ravel(), self._theta])  # vec() of the 4 x (N+1) window
        args = {"x0": w0, "p": p, "lbg": self._lbg, "ubg": self._ubg, "lbx": self._lbx, "ubx": self._ubx}
        if self._lam is not None:
            args["lam_g0"], args["lam_x0"] = self._lam
        sol = self._solver(**args)
        stats = self._solver.stats()
        ok = stats.get("success", False)
        w = np.asarray(sol["x"]).ravel()
        status = StepStatus.OK if ok else StepStatus.MAX_ITER
        if not np.all(np.isfinite(w)):
            status = StepStatus.NAN_SOLUTION
        else:
            self._w0, self._lam = w, (np.asarray(sol["lam_g"]).ravel(), np.asarray(sol["lam_x"]).ravel())
        nX = NX * (N + 1)
        u0 = w[nX:nX + NU] if status != StepStatus.NAN_SOLUTION else np.zeros(NU)
        lim = self.spec.vehicle.limits
        # the command as the C driver forms it: acceleration integrated over one controller period
        if self.spec.command == "node1":
            a = w[NX + 7] if status != StepStatus.NAN_SOLUTION else x[7]
            a = np.clip(a, lim.a_min, lim.a_max) if self.spec.hard_bounds else a
        else:
            a = np.clip(x[7] + self.spec.sim_dt * u0[0], lim.a_min, lim.a_max)
        cmd = np.array([a, np.clip(u0[1], -lim.delta_dot_max, lim.delta_dot_max)])
        return StepRecord(cmd, status, int(stats.get("iter_count", 0)), 1e3 * (time.perf_counter() - t0),
                          info.s, info.lat_dev, info.vel_dev, info.v_ref, bool(info.ref_end), info.near_index)

    def close(self):
        if self._ctx:
            self._lib.wmpc_free(self._ctx)
            self._ctx = None
