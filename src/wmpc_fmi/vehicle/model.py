"""The one CasADi definition of the dynamic single-track model with simplified Pacejka lateral tyres.

Everything that moves in wmpc-fmi is generated from :func:`single_track_ode`: the 8-state NMPC
prediction model (inputs jerk and steering rate), the 7-state plant (inputs acceleration and steering
rate, RK4 with sub-steps, stopping at standstill: :func:`plant_ode`), its C code for the FMU and the fast
simulator.

The physical parameters enter as a vector ``P`` (see :data:`PLANT_PARAM_NAMES`) so that generated C
can expose them as FMU parameters; the NMPC substitutes the numbers and CasADi folds them.

State conventions (SI, ENU, yaw in radians):
    plant state ``x7 = [x, y, psi, v_lon, v_lat, r, delta]``
    NMPC state  ``x8 = [x, y, psi, v_lon, v_lat, r, delta, a]``
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from .params import VehicleParams

PLANT_STATE_NAMES = ("x", "y", "psi", "v_lon", "v_lat", "r", "delta")
PLANT_INPUT_NAMES = ("a", "delta_dot")
NMPC_STATE_NAMES = PLANT_STATE_NAMES + ("a",)
NMPC_INPUT_NAMES = ("jerk", "delta_dot")
PLANT_PARAM_NAMES = ("m", "I_z", "l_f", "l_r", "rho", "S", "c_d", "c_roll", "g",
                     "B_f", "C_f", "mu_f", "E_f", "B_r", "C_r", "mu_r", "E_r", "v_slip_min")
DERIVED_NAMES = ("speed", "a_lat", "alpha_f", "alpha_r", "F_yf", "F_yr")

SIM_DT = 0.02
SIM_SUBSTEPS = 4


def param_vector(p: VehicleParams) -> np.ndarray:
    """Numeric ``P`` in the order of :data:`PLANT_PARAM_NAMES`."""
    src = {**p.chassis.__dict__, **p.tyre.__dict__}
    return np.array([float(src[n]) for n in PLANT_PARAM_NAMES])


def _unpack(P):
    return {n: P[i] for i, n in enumerate(PLANT_PARAM_NAMES)}


def _pacejka(alpha, B, C, D, E):
    Ba = B * alpha
    return D * ca.sin(C * ca.atan(Ba - E * (Ba - ca.atan(Ba))))


def tyre_forces(x7, P):
    """Slip angles and lateral forces ``(alpha_f, alpha_r, F_yf, F_yr)`` (DESIGN.md)."""
    q = _unpack(P)
    v_lon, v_lat, r, delta = x7[3], x7[4], x7[5], x7[6]
    l = q["l_f"] + q["l_r"]
    F_zf = q["m"] * q["g"] * q["l_r"] / l
    F_zr = q["m"] * q["g"] * q["l_f"] / l
    v_g = ca.fmax(v_lon, q["v_slip_min"])  # low-speed guard of the slip angles
    alpha_f = delta - ca.atan((v_lat + q["l_f"] * r) / v_g)
    alpha_r = ca.atan((q["l_r"] * r - v_lat) / v_g)
    F_yf = _pacejka(alpha_f, q["B_f"], q["C_f"], q["mu_f"] * F_zf, q["E_f"])
    F_yr = _pacejka(alpha_r, q["B_r"], q["C_r"], q["mu_r"] * F_zr, q["E_r"])
    return alpha_f, alpha_r, F_yf, F_yr


def single_track_ode(x7, a, delta_dot, P):
    """Time derivative of the plant state for acceleration command ``a`` and steering rate.

    Rear-wheel drive: the drive force ``m a`` acts at the rear axle; aerodynamic drag
    ``0.5 rho S c_d v^2`` and rolling resistance ``c_roll m g`` (static axle loads) oppose it.
    Works on SX, MX or DM arguments.
    """
    q = _unpack(P)
    psi, v_lon, v_lat, r, delta = x7[2], x7[3], x7[4], x7[5], x7[6]
    _, _, F_yf, F_yr = tyre_forces(x7, P)
    F_drag = 0.5 * q["rho"] * q["S"] * q["c_d"] * v_lon * v_lon
    F_roll = q["c_roll"] * q["m"] * q["g"] * ca.tanh(v_lon / 0.5)  # smooth sign(v)
    F_xr = q["m"] * a - F_drag - F_roll
    m = q["m"]
    return ca.vertcat(
        v_lon * ca.cos(psi) - v_lat * ca.sin(psi),
        v_lon * ca.sin(psi) + v_lat * ca.cos(psi),
        r,
        (F_xr - F_yf * ca.sin(delta) + m * v_lat * r) / m,
        (F_yr + F_yf * ca.cos(delta) - m * v_lon * r) / m,
        (q["l_f"] * F_yf * ca.cos(delta) - q["l_r"] * F_yr) / q["I_z"],
        delta_dot,
    )


def plant_ode(x7, a, delta_dot, P):
    """The plant's time derivative: :func:`single_track_ode` with the standstill stop.

    A car at or below standstill (``v_lon <= 0``) whose longitudinal forces push it backwards (braking,
    drag, a steering component) stays where it is: ``dv_lon/dt = 0``, as brakes hold a stopped car, and
    the rest of the derivative is that of the car at ``v_lon = 0`` (an RK4 stage that overshoots below
    zero does not roll the car back). A positive drive force moves it off. The NMPC's prediction model
    (:func:`prediction_ode`) does not have this switch: it never plans through standstill, and the switch
    has no useful derivative.
    """
    x7 = ca.vertcat(x7[:3], ca.fmax(x7[3], 0), x7[4:])
    xdot = single_track_ode(x7, a, delta_dot, P)
    held = ca.logic_and(x7[3] <= 0, xdot[3] < 0)
    return ca.vertcat(xdot[:3], ca.if_else(held, 0, xdot[3]), xdot[4:])


def plant_ode_function() -> ca.Function:
    """``f(x7, u=[a, delta_dot], P) -> xdot7`` of the plant (:func:`plant_ode`; parameters symbolic)."""
    x = ca.SX.sym("x", 7)
    u = ca.SX.sym("u", 2)
    P = ca.SX.sym("P", len(PLANT_PARAM_NAMES))
    return ca.Function("plant_ode", [x, u, P], [plant_ode(x, u[0], u[1], P)], ["x", "u", "P"], ["xdot"])


def rk4(f, x, u, P, dt, substeps):
    """Explicit RK4 with ``substeps`` equal steps over ``dt`` of ``f(x, u, P)``."""
    h = dt / substeps
    for _ in range(substeps):
        k1 = f(x, u, P)
        k2 = f(x + h / 2 * k1, u, P)
        k3 = f(x + h / 2 * k2, u, P)
        k4 = f(x + h * k3, u, P)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


def plant_step_function(dt: float = SIM_DT, substeps: int = SIM_SUBSTEPS, name: str = "plant_step") -> ca.Function:
    """``F(x7, u=[a, delta_dot], P) -> (x7_next, derived)``: one simulation step (RK4, sub-steps).

    The plant stops at standstill instead of reversing: the ODE holds a stopped car
    (:func:`plant_ode`), and each RK4 sub-step that would end below ``v_lon = 0`` (braking through
    zero within the sub-step) ends at ``v_lon = 0``. Above standstill both switches leave every bit of
    the step as it is. ``derived`` holds :data:`DERIVED_NAMES` at the *new* state (speed, lateral
    acceleration ``v_lon r + v̇_lat``, slip angles, lateral forces) for plotting and the FMU outputs.
    """
    f = plant_ode_function()
    x = ca.SX.sym("x", 7)
    u = ca.SX.sym("u", 2)
    P = ca.SX.sym("P", len(PLANT_PARAM_NAMES))
    xn = x
    for _ in range(substeps):
        xn = rk4(f, xn, u, P, dt / substeps, 1)
        xn = ca.vertcat(xn[:3], ca.fmax(xn[3], 0), xn[4:])
    return ca.Function(name, [x, u, P], [xn, derived_signals(xn, u, P)], ["x", "u", "P"], ["x_next", "derived"])


def derived_signals(x7, u, P):
    xdot = single_track_ode(x7, u[0], u[1], P)
    alpha_f, alpha_r, F_yf, F_yr = tyre_forces(x7, P)
    speed = ca.sqrt(x7[3] ** 2 + x7[4] ** 2)
    a_lat = x7[3] * x7[5] + xdot[4]
    return ca.vertcat(speed, a_lat, alpha_f, alpha_r, F_yf, F_yr)


def prediction_ode(p: VehicleParams):
    """NMPC model ``f(x8, u=[jerk, delta_dot]) -> xdot8`` with the vehicle's numbers folded in."""
    x = ca.SX.sym("x", 8)
    u = ca.SX.sym("u", 2)
    P = ca.DM(param_vector(p))
    xdot7 = single_track_ode(x[:7], x[7], u[1], P)
    return ca.Function("pred_ode", [x, u], [ca.vertcat(xdot7, u[0])], ["x", "u"], ["xdot"])


def piecewise_linear(v, xs, ys):
    """CasADi expression of the linear interpolation ``np.interp(v, xs, ys)`` (clamped ends).

    Written as a sum of ramps so that generated C needs no lookup code and CasADi can differentiate it.
    """
    xs = np.asarray(xs, float)
    ys = np.asarray(ys, float)
    slopes = np.diff(ys) / np.diff(xs)
    vc = ca.fmin(ca.fmax(v, xs[0]), xs[-1])
    expr = ys[0] + slopes[0] * (vc - xs[0])
    for i in range(1, len(slopes)):
        expr = expr + (slopes[i] - slopes[i - 1]) * ca.fmax(vc - xs[i], 0)
    return expr


def gg_ratio_expr(p: VehicleParams, v_lon, r, a, brake_limit: float | None = None):
    """Combined-acceleration ratio ``(a/a_x,lim(v))^2 + (v r / a_y,max(v))^2`` (DESIGN.md); ≤ 1 is allowed.

    ``a_x,lim`` is the g-g-v table's ``a_x,max(v)`` when accelerating and ``|a_x,min(v)|`` when braking,
    the same limits the reference velocity profile uses (with ``a_x,max`` on both sides the NMPC could
    not brake as hard as its reference asks and overshot corners). The ratio stays C1 at ``a = 0``.
    ``brake_limit`` replaces ``|a_x,min(v)|`` by a constant (the authors' 3.5 m/s^2).
    """
    ax_acc = piecewise_linear(v_lon, p.ggv.v, p.ggv.ax_max)
    ax_brk = -piecewise_linear(v_lon, p.ggv.v, p.ggv.ax_min) if brake_limit is None else brake_limit
    ay = piecewise_linear(v_lon, p.ggv.v, p.ggv.ay_max)
    return (a / ca.if_else(a >= 0, ax_acc, ax_brk)) ** 2 + (v_lon * r / ay) ** 2


def gg_ratio(p: VehicleParams, v_lon, r, a, brake_limit: float | None = None):
    """Numeric combined-acceleration ratio for arrays (same formula as :func:`gg_ratio_expr`)."""
    v_lon = np.asarray(v_lon, float)
    a = np.asarray(a, float)
    brake = -p.ggv.ax_min_at(v_lon) if brake_limit is None else brake_limit
    ax = np.where(a >= 0, p.ggv.ax_max_at(v_lon), brake)
    return (a / ax) ** 2 + (v_lon * np.asarray(r) / p.ggv.ay_max_at(v_lon)) ** 2
