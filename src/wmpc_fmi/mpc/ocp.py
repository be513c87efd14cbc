"""The NMPC's optimal control problem (Problem 1 of the paper) — one definition for every solver.

Stage cost ``Ts/2 ||y - y_ref||_W^2`` on ``y = [x, y, psi, v_lon, jerk, delta_dot]`` with
``W = diag(q_xy, q_xy, q_psi, q_v, r_j, r_w)``; terminal cost ``1/2 ||y_e - y_e,ref||_We^2`` on
``[x, y, psi, v_lon]``. Soft constraints with slack penalties ``L1 s + L2/2 s^2`` (scaled like the stage
cost): the combined-acceleration circle ``(a/a_x,lim(v))^2 + (v r/a_y,max(v))^2 <= 1``, ``|delta| <=
delta_max`` and ``|delta_dot| <= delta_dot_max``. Hard bounds (optional): jerk and acceleration limits.

The options that make the closed loop the authors' or the ideal one (window, command timing, yaw cost,
Hessian, shifting, hard bounds, braking limit, RK4 steps) are fields of :class:`OcpSpec`, set from a
:class:`wmpc_fmi.mpc.profile.LoopProfile` (``profile.ocp_spec()``).

θ = [q_xy, q_psi, q_v, r_j, r_w, L1, L2] is a runtime parameter (the weights-varying hook).
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, field

import casadi as ca
import numpy as np

from ..errors import ParameterError
from ..vehicle import VehicleParams, gg_ratio_expr, load_vehicle_params, prediction_ode

THETA_NAMES = ("q_xy", "q_psi", "q_v", "r_j", "r_w", "L1", "L2")
#: MOBO search bounds of θ (DESIGN.md, the paper's section IV).
THETA_BOUNDS = np.array([[1, 30], [0, 5], [1, 30], [0, 6], [20, 400], [500, 2000], [500, 2000]], float)
#: a hand-tuned expert set inside the bounds (used as default and in the RL evaluation).
THETA_EXPERT = np.array([5.0, 1.0, 15.0, 4.0, 300.0, 1000.0, 1000.0])

NX, NU = 8, 2

#: valid values of the OcpSpec fields that are choices (the first is the C driver's value 0)
OPTION_VALUES = {
    "cost_scaling": ("integral", "none"),
    "window": ("time", "planner"),
    "command": ("integrate", "node1"),
    "yaw_cost": ("unwrapped", "mod2pi"),
    "hessian": ("ggn", "gn"),
    "shift": (True, False),
    "hard_bounds": (True, False),
    "integrator": ("rk4", "rk2"),
    "jacobians": ("sensitivity", "unrolled"),
    "qp_x0": ("eliminate", "bounds"),
    "qp_free_bounds": ("drop", "far"),
}

#: explicit Runge-Kutta methods of the prediction model: stage coefficients a_ij, and the weights b_i as
#: integers over a common denominator (x+ = x + h/den sum w_i k_i, the order of operations of the plant's
#: :func:`wmpc_fmi.vehicle.model.rk4`)
BUTCHER = {
    "rk4": (((), (0.5,), (0.0, 0.5), (0.0, 0.0, 1.0)), (1, 2, 2, 1), 6),
    "rk2": (((), (0.5,)), (0, 1), 1),  # explicit midpoint
}


def validate_theta(theta, *, bounds: np.ndarray = THETA_BOUNDS, where: str = "theta") -> np.ndarray:
    """Check a weight vector θ and return it as a float array ``(7,)``.

    Raises:
        ParameterError: wrong length, NaN/inf, or a value outside ``bounds`` (message lists each).
    """
    try:
        th = np.asarray(theta, dtype=float).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"{where}: cannot read {theta!r} as 7 numbers {THETA_NAMES}") from exc
    if th.shape != (7,):
        raise ParameterError(f"{where}: expected 7 values {THETA_NAMES}, got {th.size}")
    problems = theta_problems(th, bounds)
    if problems:
        raise ParameterError(f"{where}: " + "; ".join(problems))
    return th


def theta_problems(theta: np.ndarray, bounds: np.ndarray = THETA_BOUNDS) -> list[str]:
    """What is wrong with a weight vector ``(7,)``: one line per value that is not finite or out of bounds."""
    problems = []
    for name, value, (lo, hi) in zip(THETA_NAMES, theta, bounds):
        if not np.isfinite(value):
            problems.append(f"{name}={value} is not finite")
        elif value < lo - 1e-9 or value > hi + 1e-9:
            problems.append(f"{name}={value:g} outside [{lo:g}, {hi:g}]")
    return problems


def parse_theta(text: str) -> np.ndarray:
    """Parse ``"q_xy,q_psi,q_v,r_j,r_w,L1,L2"`` into a validated θ."""
    try:
        values = [float(t) for t in text.replace(" ", "").split(",") if t]
    except ValueError as exc:
        raise ParameterError(f"--theta {text!r}: {exc}; expected 7 comma-separated numbers {THETA_NAMES}") from exc
    return validate_theta(values, where=f"--theta {text!r}")


@dataclass(frozen=True)
class OcpSpec:
    """Options of the OCP, shared by the fast RTI solver and the reference solver.

    Attributes:
        N: shooting intervals. Ts: interval [s] (Tp = N Ts). substeps: integrator steps per interval.
        integrator: explicit Runge-Kutta method of the prediction, ``"rk4"`` or ``"rk2"`` (explicit midpoint).
        window: reference window, ``"time"`` (from the projection, resampled in time) or ``"planner"``
            (the authors' planner emulator, nodes uniform in point index).
        command: plant acceleration, ``"integrate"`` (a0 + sim_dt jerk_0) or ``"node1"`` (the plan at node 1).
        yaw_cost: ``"unwrapped"`` (continuous yaw against an aligned reference) or ``"mod2pi"`` (psi mod 2pi
            against a reference yaw in [0, 2pi), as the authors' cost).
        hessian: ``"ggn"`` (with the g-g curvature) or ``"gn"`` (plain Gauss-Newton).
        shift: shift the previous plan by one controller period before linearising (else reuse it).
        hard_bounds: jerk and acceleration bounds as hard constraints (else only the soft g-g circle).
        brake_limit: constant braking limit [m/s^2, > 0] of the g-g circle, or ``None`` for the g-g-v table's
            ``|a_x,min(v)|``.
        sim_dt: how often the controller is called [s]; the warm start is shifted by this.
        cost_scaling: ``"integral"`` multiplies stage cost and slack penalties by Ts (the integral of
            Problem 1, as acados does); ``"none"`` applies W per node.
        qp_*: HPIPM options of the fast solver (mode, iteration limit, tolerance, warm start, partial
            condensing horizon N2, initial barrier mu0, Riccati algorithm (-1: the mode's default), Mehrotra
            predictor-corrector). docs/nmpc.md lists what each measured.
        jacobians: ``"sensitivity"`` (propagated through the integrator's stages) or ``"unrolled"``
            (``ca.jacobian`` of the unrolled steps; the formulation before issue 29, same numbers to 1e-15).
        qp_x0: ``"eliminate"`` (x0 enters through stage 0's dynamics; stage 0 has no state) or ``"bounds"``
            (NX equality bounds on stage 0, the formulation before issue 29).
        qp_free_bounds: a disabled hard bound (``hard_bounds=False``) is ``"drop"``-ped from the QP or moved
            ``"far"`` (to +-1e6, the formulation before issue 29).
    """

    N: int = 38
    Ts: float = 0.08
    substeps: int = 2
    integrator: str = "rk4"
    sim_dt: float = 0.02
    cost_scaling: str = "integral"
    qp_iter_max: int = 50
    qp_tol: float = 1e-3
    qp_mode: str = "SPEED_ABS"
    qp_warm_start: int = 2
    qp_cond_n2: int = 6
    qp_mu0: float = 100.0
    qp_ric_alg: int = -1
    qp_pred_corr: int = 1
    qp_warm_min: float | None = None
    window: str = "time"
    command: str = "integrate"
    yaw_cost: str = "unwrapped"
    hessian: str = "ggn"
    shift: bool = True
    hard_bounds: bool = True
    brake_limit: float | None = None
    jacobians: str = "sensitivity"
    qp_x0: str = "eliminate"
    qp_free_bounds: str = "drop"
    vehicle: VehicleParams = field(default_factory=load_vehicle_params, compare=False, repr=False)

    def __post_init__(self):
        if self.N < 2 or self.Ts <= 0 or self.substeps < 1 or self.sim_dt <= 0:
            raise ParameterError(f"OcpSpec: need N >= 2, Ts > 0, substeps >= 1, sim_dt > 0; got {self}")
        for name, valid in OPTION_VALUES.items():
            if getattr(self, name) not in valid:
                raise ParameterError(f"OcpSpec.{name}={getattr(self, name)!r}; valid: {', '.join(map(repr, valid))}")
        if self.brake_limit is not None and not (isinstance(self.brake_limit, (int, float)) and self.brake_limit > 0):
            raise ParameterError(f"OcpSpec.brake_limit={self.brake_limit!r}; need a number > 0 or None (g-g-v table)")

    @property
    def stage_scale(self) -> float:
        return self.Ts if self.cost_scaling == "integral" else 1.0

    def digest(self) -> str:
        """Hash of everything that changes the generated code."""
        d = {k: v for k, v in asdict(self).items() if k != "vehicle"}
        d["vehicle"] = self.vehicle.to_dict()
        return hashlib.sha256(json.dumps(d, sort_keys=True, default=float).encode()).hexdigest()[:16]


def _combine(x, ks, w, den, h):
    """``x + h/den * sum w_i k_i`` (terms with w_i = 0 left out, w_i = 1 not multiplied)."""
    acc = None
    for wi, k in zip(w, ks):
        if wi:
            term = k if wi == 1 else wi * k
            acc = term if acc is None else acc + term
    return x + (h / den if den != 1 else h) * acc


def discrete_dynamics(spec: OcpSpec) -> ca.Function:
    """``disc(x, u) -> (x_next, A, B)``: ``spec.substeps`` steps of ``spec.integrator`` over Ts with the
    Jacobians (the RTI linearisation).

    With ``jacobians="sensitivity"`` the Jacobians are the integrator's own sensitivities, propagated stage
    by stage alongside the state (``dk_i = f_x(X_i) dX_i + f_u(X_i) [0 I]``, ``S+ = S + h/den sum w_i
    dk_i``): the exact derivative of the discrete map, equal to ``ca.jacobian`` of the unrolled steps
    (``"unrolled"``) to round-off (1e-15), with 0.69x its operations at RK4 x 3 (``tests/mpc/test_ocp.py``).
    """
    f = prediction_ode(spec.vehicle)
    x = ca.SX.sym("x", NX)
    u = ca.SX.sym("u", NU)
    a, w, den = BUTCHER[spec.integrator]
    h = spec.Ts / spec.substeps
    names = (["x", "u"], ["x_next", "A", "B"])
    if spec.jacobians == "unrolled":
        xk = x
        for _ in range(spec.substeps):
            ks = []
            for ai in a:
                xi = xk
                for j, aij in enumerate(ai):
                    if aij:
                        xi = xi + (h / 2 if aij == 0.5 else h * aij) * ks[j]
                ks.append(f(xi, u))
            xk = _combine(xk, ks, w, den, h)
        return ca.Function("wmpc_disc", [x, u], [xk, ca.jacobian(xk, x), ca.jacobian(xk, u)], *names)
    fx = f(x, u)
    f_jac = ca.Function("wmpc_ode_jac", [x, u], [fx, ca.jacobian(fx, x), ca.jacobian(fx, u)])
    eu = ca.SX.zeros(NX, NX)
    xk, sens = x, ca.horzcat(ca.SX.eye(NX), ca.SX.zeros(NX, NU))  # d x_k / d [x, u]
    for _ in range(spec.substeps):
        ks, dks = [], []
        for ai in a:
            xi, si = xk, sens
            for j, aij in enumerate(ai):
                if aij:
                    c = h / 2 if aij == 0.5 else h * aij
                    xi = xi + c * ks[j]
                    si = si + c * dks[j]
            fi, jx, ju = f_jac(xi, u)
            ks.append(fi)
            dks.append(ca.mtimes(jx, si) + ca.horzcat(eu, ju))
        xk = _combine(xk, ks, w, den, h)
        sens = _combine(sens, dks, w, den, h)
    return ca.Function("wmpc_disc", [x, u], [xk, sens[:, :NX], sens[:, NX:]], *names)


def gg_terms(spec: OcpSpec, x) -> tuple:
    """The two terms whose squares sum to the combined-acceleration ratio: ``(a/a_x,lim, v r/a_y)``
    (see :func:`wmpc_fmi.vehicle.model.gg_ratio_expr`)."""
    from ..vehicle.model import piecewise_linear

    p = spec.vehicle
    v, r, a = x[3], x[5], x[7]
    brake = (-piecewise_linear(v, p.ggv.v, p.ggv.ax_min) if spec.brake_limit is None else spec.brake_limit)
    ax = ca.if_else(a >= 0, piecewise_linear(v, p.ggv.v, p.ggv.ax_max), brake)
    return (a / ax, v * r / piecewise_linear(v, p.ggv.v, p.ggv.ay_max))


def gg_constraint(spec: OcpSpec) -> ca.Function:
    """``gg(x) -> (h, Jh, Jphi)``: ratio, its gradient ``(1, 8)`` and the Jacobian ``(2, 8)`` of its
    two square roots, from which the generalised Gauss–Newton curvature ``2 Jphi' Jphi`` is built."""
    x = ca.SX.sym("x", NX)
    phi = ca.vertcat(*gg_terms(spec, x))
    h = gg_ratio_expr(spec.vehicle, x[3], x[5], x[7], brake_limit=spec.brake_limit)  # == sumsqr(phi), as the metrics
    return ca.Function("wmpc_gg", [x], [h, ca.jacobian(h, x), ca.jacobian(phi, x)], ["x"], ["h", "Jh", "Jphi"])
