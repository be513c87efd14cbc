"""What the controller assumes about the plant, apart from the plant itself: a known actuator delay, a given friction.

:class:`ControllerAssumptions` is given to the closed loop beside the controller (``ClosedLoop(...,
assume=...)``, ``wmpc lap --model-delay S --model-mu-scale X``).

With ``model_mu_scale`` < 1 the controller is built for that friction (:func:`assumed_vehicle`): the NMPC's model
tyres (Pacejka peak factors) and its g-g-v table (the combined-acceleration constraint) scaled by it, and the
reference's speed profile computed from the same scaled table (:func:`reference_options`; a file's own speed is
replaced by the computed one, at the loop profile's usage). With ``model_delay_s`` > 0 the controller compensates the delay as
automotive MPC does: before each solve, the measured (or estimated) state is predicted over the delay with the
commands the controller itself sent during it (the ones still in the actuators' pipe), through the vehicle
model's own plant step at the model's parameters, and the NMPC solves from that predicted state. The state's
acceleration becomes the last commanded one (the one in force when the new command arrives).

:class:`DelayPredictor` is the Python side; ``controller_export/driver/wmpc_delay.c`` does the same operations in C
with a fixed ring (no allocation in the step), for the C loop (``wmpc_loop.c``) and the exported controller
(``wmpc_controller_step``, its delay a runtime setting). :class:`FrictionEstimator`'s C counterpart is
``wmpc_friction.c`` (the package's ``wmpc_controller_set_friction_estimate``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError
from ..vehicle import SIM_DT, SIM_SUBSTEPS, VehicleParams, param_vector

#: longest delay the predictor buffers, in steps (C: WMPC_DELAY_CAP)
DELAY_CAP = 128


@dataclass(frozen=True)
class ControllerAssumptions:
    """What the controller is told about the plant that its model does not say.

    Attributes:
        model_delay_s: the actuators' pure delay the controller compensates [s], 0..2.5, rounded to whole 0.02 s
            steps (0: none).
        model_mu_scale: the friction factor the controller is built for (1: the model's own).
        estimate_friction: estimate the friction online from the measured states (:class:`FrictionEstimator`) and
            slow the reference down to it (:func:`friction_reference`), every 0.2 s of the loop (``lap.ADAPT_STEPS``).
        friction_prior: with ``estimate_friction``, the friction factor assumed while the measured states have not
            shown more grip (from the loop's start; 1: no prior, the nominal reference until the estimate drops).
        friction_rise_per_s: how fast the assumed friction may rise towards a higher estimate [1/s] (a drop
            follows the estimate at once); see :func:`assumed_friction`.

    Raises:
        ConfigError: a value that is negative, not finite or beyond the buffer.
    """

    model_delay_s: float = 0.0
    model_mu_scale: float = 1.0
    estimate_friction: bool = False
    friction_prior: float = None
    friction_rise_per_s: float = None

    def __post_init__(self):
        if not isinstance(self.estimate_friction, bool):
            raise ConfigError(f"estimate_friction={self.estimate_friction!r}: valid: true, false")
        for name, default, lo, hi in (("friction_prior", FRICTION_PRIOR, FRICTION_GRID[0], 1.0),
                                      ("friction_rise_per_s", FRICTION_RISE_PER_S, 1e-3, 100.0)):
            v = getattr(self, name)
            if v is None:
                object.__setattr__(self, name, default)
            elif not (isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and lo <= v <= hi):
                raise ConfigError(f"{name}={v!r}: valid: a number in [{lo:g}, {hi:g}]")
        m = self.model_mu_scale
        if not (isinstance(m, (int, float)) and not isinstance(m, bool) and math.isfinite(m) and 0 < m <= 1.5):
            raise ConfigError(f"--model-mu-scale {m!r}: valid: a factor in (0, 1.5]")
        d = self.model_delay_s
        if not (isinstance(d, (int, float)) and not isinstance(d, bool) and math.isfinite(d)
                and 0 <= d <= (DELAY_CAP - 3) * SIM_DT):
            raise ConfigError(f"--model-delay {d!r}: valid: seconds in [0, {(DELAY_CAP - 3) * SIM_DT:g}]")

    @property
    def delay_steps(self) -> int:
        return int(round(self.model_delay_s / SIM_DT))

    @property
    def is_nominal(self) -> bool:
        return self.delay_steps == 0 and self.model_mu_scale == 1.0 and not self.estimate_friction

    def to_dict(self) -> dict:
        out = {"model_delay_s": float(self.model_delay_s), "model_mu_scale": float(self.model_mu_scale),
               "estimate_friction": self.estimate_friction}
        if self.estimate_friction:  # the prior and its rate mean something only with the estimate
            out.update(friction_prior=float(self.friction_prior), friction_rise_per_s=float(self.friction_rise_per_s))
        return out

    def spec(self, base):
        """The :class:`~wmpc_fmi.mpc.ocp.OcpSpec` ``base`` with :func:`assumed_vehicle` (``base`` at friction 1)."""
        import dataclasses

        return base if self.model_mu_scale == 1.0 else dataclasses.replace(
            base, vehicle=assumed_vehicle(base.vehicle, self.model_mu_scale))

    def reference_options(self, vehicle: VehicleParams, usage: float) -> dict:
        """Keyword arguments of :func:`wmpc_fmi.track.load_track` for a reference at this friction: the scaled
        vehicle's g-g-v table at ``usage``, a file's own speed regenerated (nothing at friction 1)."""
        if self.model_mu_scale == 1.0:
            return {}
        return {"vehicle": reference_vehicle(vehicle, self.model_mu_scale, usage), "regenerate_speed": True,
                "usage_lat": usage, "usage_lon": usage}


def assumed_vehicle(vehicle: VehicleParams, mu_scale: float) -> VehicleParams:
    """``vehicle`` at friction ``mu_scale``: the tyres' peak factors and every g-g-v limit scaled."""
    import dataclasses

    from ..vehicle.params import GGV

    g = vehicle.ggv
    ggv = GGV(tuple(g.v), tuple(np.asarray(g.ax_max) * mu_scale), tuple(np.asarray(g.ax_min) * mu_scale),
              tuple(np.asarray(g.ay_max) * mu_scale))
    return dataclasses.replace(vehicle.replace(mu_f=vehicle.tyre.mu_f * mu_scale, mu_r=vehicle.tyre.mu_r * mu_scale),
                               ggv=ggv)


def reference_vehicle(vehicle: VehicleParams, mu_scale: float, usage: float) -> VehicleParams:
    """:func:`assumed_vehicle` for a reference's speed profile at ``usage``: its acceleration limit
    ``a_x,max(v)`` lowered by the driving resistance over ``usage``.

    The speed profile (:func:`wmpc_fmi.track.velocity.velocity_profile`) accelerates the car by ``usage a_x,max(v)``
    net (``v dv/ds``), while the NMPC's g-g constraint bounds the *commanded* acceleration, which must also
    overcome drag and rolling resistance (``WMPC_DRAG_PER_MASS v^2 + WMPC_ROLL_DECEL``, 0.2-0.45 m/s^2 at
    20-37 m/s). At the vehicle's own friction the 15 % left by usage 0.85 (0.375 m/s^2 of 2.5) covers it; scaled
    to friction x 0.5 it leaves 0.19 m/s^2, and a reference accelerating at the scaled limit asks for more than
    the constraint allows: the car falls behind, the longitudinal term holds the constraint at 1 and the curve
    after the straight finds no room for yaw rate (the friction-given check's departure from Norisring's
    start 7, docs/envelope.md). Here the limit at each table speed becomes ``mu a_x,max(v) - resistance(v) /
    usage`` (at least 10 % of ``mu a_x,max(v)``), so that the profile's acceleration plus the resistance stays
    within ``usage`` of the scaled constraint, as at the vehicle's own friction; braking is left alone (the
    resistance helps it)."""
    import dataclasses

    from ..vehicle.params import GGV

    veh = assumed_vehicle(vehicle, mu_scale)
    g, c = veh.ggv, veh.chassis
    v = np.asarray(g.v, float)
    ax = np.asarray(g.ax_max, float)
    ax_ref = np.maximum(ax - (c.drag_per_mass * v ** 2 + c.roll_decel) / usage, 0.1 * ax)
    return dataclasses.replace(veh, ggv=GGV(tuple(g.v), tuple(ax_ref), tuple(g.ax_min), tuple(g.ay_max)))


class DelayPredictor:
    """The state predicted over the known delay with the buffered commands (see the module docstring).

    Args:
        steps: the delay in simulation steps.
        vehicle: the controller's model parameters.
    """

    def __init__(self, steps: int, vehicle: VehicleParams, dt: float = SIM_DT, substeps: int = SIM_SUBSTEPS):
        from ..vehicle.codegen import CompiledPlantStep, build_plant_library

        self.steps = int(steps)
        self._f = CompiledPlantStep.load(build_plant_library(dt=dt, substeps=substeps))
        self.P = np.ascontiguousarray(param_vector(vehicle), dtype=float)
        self.buf = np.zeros((DELAY_CAP, 2))
        self.head = 0

    def reset(self, a0: float) -> None:
        self.buf[:, 0] = a0
        self.buf[:, 1] = 0.0
        self.head = 0

    def predict(self, x8) -> np.ndarray:
        """``(8,)`` the state ``steps`` steps ahead of ``x8`` under the commands sent during them."""
        x = np.array(x8[:7], dtype=float)
        for i in range(self.steps):
            u = self.buf[(self.head - self.steps + i + 2 * DELAY_CAP) % DELAY_CAP]
            x = np.array(self._f(x, u, self.P)[0], dtype=float)
        return np.append(x, self.buf[(self.head - 1 + DELAY_CAP) % DELAY_CAP, 0])

    def push(self, cmd) -> None:
        self.buf[self.head] = cmd
        self.head = (self.head + 1) % DELAY_CAP


def assumed_friction(assumed: float, estimate: float | None, prior: float, rise_per_s: float, dt: float) -> float:
    """The friction the controller assumes after a stretch of ``dt`` seconds (the online estimate's policy).

    Unknown friction is assumed low: before the estimate has its samples the controller keeps the ``prior``
    (where it starts, :meth:`ControllerAssumptions.friction_prior`). A lower estimate is taken at once; a higher
    one is approached at ``rise_per_s`` at most (a fit of a few samples may overrate the grip; the car has not
    yet used it), so from the prior 0.6 at the default 0.5/s the nominal reference is back 0.8 s after the
    first estimate of 1. The result is a multiple of 0.05 (the estimate's grid), rounded down."""
    if estimate is None:
        return assumed
    if estimate <= assumed:
        return float(estimate)
    up = round(math.floor((assumed + rise_per_s * dt) / 0.05 + 1e-9) * 0.05, 2)
    return float(min(estimate, max(assumed, up)))


#: friction factors the online estimate chooses from
FRICTION_GRID = tuple(round(0.3 + 0.05 * i, 2) for i in range(15))
#: the friction assumed before the estimate shows more grip (docs/envelope.md, "Online friction estimate")
FRICTION_PRIOR = 0.6
#: the fastest rise of the assumed friction towards a higher estimate [1/s]
FRICTION_RISE_PER_S = 0.5
#: a cornering sample of the estimate: |v_lon r| at least this [m/s^2] (C: wmpc_controller.c, the same)
FRICTION_MIN_AY = 1.0
#: cornering samples before the first estimate (C: wmpc_controller.c, the same)
FRICTION_MIN_SAMPLES = 10


#: version of the closed loop's friction estimate, bumped when the same run gives another estimate (an envelope
#: folder's cells driven with it on are resumed only under the same; rl.envelope). History: 1 - the stretches'
#: samples only; 2 - the pair across two stretches counts too (as the package's C estimator counts every step).
FRICTION_ESTIMATOR_VERSION = 2


class FrictionEstimator:
    """An online friction estimate from the measured states, for when the friction is not given.

    Each sample where the car corners (``|v_lon r|`` above ``min_ay``) is predicted one step ahead from the state
    the controller measured, with the acceleration and steering rate it applied, by the vehicle model at each
    friction factor of :data:`FRICTION_GRID`; the factor whose predicted change of lateral velocity and yaw rate
    best matches the measured change over all samples so far is the estimate. In this model friction scales the
    whole tyre curve (D = mu F_z), so the change shows at every slip angle, not only at the limit.

    In the closed loop between chunks (:class:`~wmpc_fmi.sim.lap.ClosedLoop` with ``estimate_friction``); the
    exported controller runs the same fit in C (``wmpc_friction.c``), an output there.
    """

    def __init__(self, vehicle: VehicleParams, min_ay: float = None, min_samples: int = None):
        min_ay = FRICTION_MIN_AY if min_ay is None else min_ay
        min_samples = FRICTION_MIN_SAMPLES if min_samples is None else min_samples
        from ..vehicle.codegen import CompiledPlantStep, build_plant_library

        self._f = CompiledPlantStep.load(build_plant_library())
        self._P = [np.ascontiguousarray(param_vector(vehicle.replace(mu_f=vehicle.tyre.mu_f * m,
                                                                       mu_r=vehicle.tyre.mu_r * m)))
                   for m in FRICTION_GRID]
        self.min_ay, self.min_samples = float(min_ay), int(min_samples)
        self.cost = np.zeros(len(FRICTION_GRID))
        self.samples = 0
        self._last = None  # the previous stretch's last measured state and command

    def reset(self) -> None:
        self.cost[:] = 0.0
        self.samples = 0
        self._last = None

    def update(self, x_seen, cmd) -> None:
        """Add the samples of a stretch: ``x_seen`` ``(n, 8)`` the states the controller measured, ``cmd`` ``(n, 2)``
        its commands (the steering rate; the acceleration is the measured state's). Consecutive stretches are one
        sequence: the pair from the last state of one to the first of the next counts too, so that stretches give
        the samples of the whole run at once, as the package's C estimator counts every step."""
        xs = np.asarray(x_seen, float)
        cmd = np.asarray(cmd, float)
        if not len(xs):
            return
        if self._last is not None:
            xs = np.vstack([self._last[0], xs])
            cmd = np.vstack([self._last[1], cmd])
        self._last = (xs[-1].copy(), cmd[-1].copy())
        for k in range(len(xs) - 1):
            x0, x1 = xs[k], xs[k + 1]
            if not (np.all(np.isfinite(x0)) and np.all(np.isfinite(x1))) or abs(x0[3] * x0[5]) < self.min_ay:
                continue
            u = np.array([x1[7], float(cmd[k][1])])
            d_meas = x1[4:6] - x0[4:6]
            for i, P in enumerate(self._P):
                xp = self._f(x0[:7], u, P)[0]
                d = (np.asarray(xp[4:6]) - x0[4:6]) - d_meas
                self.cost[i] += d[0] ** 2 + (3.0 * d[1]) ** 2
            self.samples += 1

    def estimate(self) -> float | None:
        """The friction factor of the best fit, or ``None`` before ``min_samples`` cornering samples."""
        if self.samples < self.min_samples:
            return None
        return float(FRICTION_GRID[int(np.argmin(self.cost))])


def friction_reference(ref, vehicle: VehicleParams, mu_scale: float, usage: float = 0.9, start=None):
    """``ref`` with its speeds no faster than the g-g-v profile of ``vehicle`` at friction ``mu_scale`` (``usage``
    of it): the path stays, the speed, acceleration and yaw-rate references are recomputed.

    ``start = (index, v)``: the car is at point ``index`` at speed ``v``. Where that differs from the new speed
    there, the new reference joins it from the car's speed instead of stepping: from ``index`` on, it brakes
    (or accelerates) at ``usage`` of ``vehicle``'s own longitudinal limits (the controller's constraint, shrunk on
    its friction circle by the reference's yaw rate, as :func:`~wmpc_fmi.track.velocity.velocity_profile` does)
    until it meets the new profile. A step of several m/s would make the NMPC brake (or accelerate) at its whole
    g-g limit and leave no lateral acceleration to follow the path: a nominal car, placed at the nominal speed
    with the reference slowed to the prior, leaves Norisring's corridor 1.7 s after its start 5."""
    import dataclasses

    from ..track.velocity import velocity_profile

    v_lim, _ = velocity_profile(ref.s, ref.kappa, assumed_vehicle(vehicle, mu_scale), closed=ref.closed,
                                usage_lat=usage, usage_lon=usage, length=ref.length if ref.closed else None)
    v = np.minimum(ref.v, v_lim)
    ds = np.diff(np.append(ref.s, ref.length)) if ref.closed else np.diff(ref.s)
    if start is not None:
        v = _join(v, ref, ds, vehicle, usage, int(start[0]) % ref.n_points, float(start[1]))
    vn = np.roll(v, -1) if ref.closed else v[1:]
    a = (vn ** 2 - v[:len(vn)] ** 2) / (2 * np.maximum(ds[:len(vn)], 1e-9))
    a = a if ref.closed else np.append(a, a[-1] if len(a) else 0.0)
    return dataclasses.replace(ref, v=v, a=a, yaw_rate=ref.kappa * v)


#: fraction of the braking usage a join accelerates at (back to a faster reference costs time only)
JOIN_ACCEL_USAGE = 0.5


def _join(v, ref, ds, vehicle: VehicleParams, usage: float, i0: int, v0: float):
    """``v`` from point ``i0`` on replaced by a ramp from ``v0`` (see :func:`friction_reference`), no faster than
    ``ref.v``; once round at most on a closed path."""
    g = vehicle.ggv
    out = v.copy()
    n = ref.n_points
    down = v0 > v[i0]
    vt, i = v0, i0
    for _ in range(n if ref.closed else n - i0):
        if (vt <= v[i]) if down else (vt >= v[i]):
            break
        out[i] = min(vt, ref.v[i])
        if i >= len(ds):
            break
        ay = vt * vt * abs(float(ref.kappa[i])) / (usage * float(g.ay_max_at(vt)))
        room = max(math.sqrt(max(0.0, 1.0 - ay * ay)), 0.1)
        lim = float(abs(g.ax_min_at(vt))) if down else JOIN_ACCEL_USAGE * float(g.ax_max_at(vt))
        vt = math.sqrt(max(vt * vt + (-2.0 if down else 2.0) * usage * lim * room * float(ds[i]), 0.0))
        i = (i + 1) % n
    return out
