"""Closed-loop laps: the NMPC drives the plant along a reference at 0.02 s steps.

How the loop is closed is a :class:`~wmpc_fmi.mpc.profile.LoopProfile` (default ``paper``, the authors'
conditions): the NMPC state is the plant state plus the applied acceleration, seen exactly or through the
profile's moving-average estimate; the plant takes the command's acceleration and steering rate; the
deviations are the profile's metric (the authors' nearest-point one, or the projection the C driver
reports).
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, field

import numpy as np

from ..errors import ConfigError
from ..mpc.controller import Controller
from ..mpc.profile import LoopProfile, get_profile
from ..vehicle import SIM_DT, gg_ratio
from .metrics import summarize
from .plant import Plant

#: environment variable with the default loop backend (``auto``, ``c``, ``python``)
LOOP_BACKEND_ENV = "WMPC_LOOP_BACKEND"


@dataclass(frozen=True)
class StopRule:
    """Stop a run early when a limit is crossed (the authors' MOBO does). ``None`` disables a check."""

    max_lat_dev: float | None = None
    max_gg_ratio: float | None = None


@dataclass
class LapLog:
    """Per-step arrays of a run (``n`` steps). States ``x`` are the plant's before each step, ``x_seen`` the
    NMPC states the controller was given (the estimate under a profile with state estimation). ``cmd`` is what the
    controller commanded, ``u_applied`` what the plant got (after a perturbation's actuator delay and lag; else
    the command), ``derived`` the plant's derived signals after each step (:data:`~wmpc_fmi.vehicle.DERIVED_NAMES`:
    speed, lateral acceleration from the tyre forces, slip angles, lateral tyre forces; NaN where the plant gives
    none), ``mu_scale`` the plant's friction factor (the smaller axle's)."""

    t: np.ndarray
    x: np.ndarray  # (n, 7)
    x_seen: np.ndarray  # (n, 8)
    cmd: np.ndarray  # (n, 2) [a, delta_dot]
    s: np.ndarray
    lat_dev: np.ndarray
    vel_dev: np.ndarray
    v_ref: np.ndarray
    gg_ratio: np.ndarray
    solve_ms: np.ndarray
    qp_iter: np.ndarray
    status: np.ndarray
    group: np.ndarray
    stopped_early: bool = False
    u_applied: np.ndarray | None = None  # (n, 2)
    derived: np.ndarray | None = None  # (n, 6)
    mu_scale: float = 1.0
    gg_applied: np.ndarray | None = None  # (n,) applied_gg_ratio
    tyre_usage: np.ndarray | None = None  # (n, 2) front, rear
    distance: float = 0.0
    wall_s: float = 0.0
    meta: dict = field(default_factory=dict)

    def summary(self, **limits) -> dict:
        d = summarize(self, **limits)
        d["wall_s"] = self.wall_s
        d.update(self.meta)
        return d

    def to_npz(self, path) -> None:
        np.savez_compressed(path, **{k: v for k, v in self.__dict__.items() if isinstance(v, np.ndarray)})


def state_on_reference(ref, index: int, *, speed_factor: float = 1.0) -> np.ndarray:
    """Plant state ``(7,)`` placed on reference point ``index`` at its reference speed (the ``ideal`` start)."""
    i = int(index) % ref.n_points
    return np.array([ref.x[i], ref.y[i], ref.psi[i], max(ref.v[i] * speed_factor, 1.0), 0.0,
                     ref.v[i] * ref.kappa[i] * speed_factor, 0.0])


def start_state(ref, index: int, mode: str = "paper", vehicle=None) -> np.ndarray:
    """NMPC state ``(8,)`` (plant state and acceleration) on reference point ``index``.

    ``mode`` is a profile's ``start``: ``"paper"`` (the authors' start: the point's position, yaw mod 2pi
    and reference speed; v_lat = yaw rate = delta = a = 0), ``"consistent"`` (the same point, yaw mod 2pi,
    with a = a_ref, delta = atan(wheelbase kappa) and yaw rate = v kappa: on the path's own motion, the
    start for mid-track starts; :meth:`ClosedLoop.reset` linearises the NMPC's first solve on that motion
    too) or ``"ideal"`` (:func:`state_on_reference`, a = 0). The standing ``paper`` start is the authors'
    from the start line; mid-curve it cannot be tracked (docs/nmpc.md, "Starts").

    Raises:
        ConfigError: ``index`` not a point of ``ref``, or an unknown mode.
    """
    n = ref.n_points
    if not (isinstance(index, (int, np.integer)) and -n <= int(index) < n):
        raise ConfigError(f"start index {index!r} is not a point of reference '{ref.name}' (valid: 0..{n - 1})")
    i = int(index) % n
    if mode == "ideal":
        return np.append(state_on_reference(ref, i), 0.0)
    v = float(ref.v[i])
    if mode == "paper":
        return np.array([ref.x[i], ref.y[i], float(ref.psi[i]) % (2 * np.pi), v, 0.0, 0.0, 0.0, 0.0])
    if mode == "consistent":
        from ..track.reference import default_vehicle

        wheelbase = (vehicle or default_vehicle()).chassis.wheelbase
        kappa = float(ref.kappa[i])
        return np.array([ref.x[i], ref.y[i], float(ref.psi[i]) % (2 * np.pi), v, 0.0, v * kappa, float(np.arctan(wheelbase * kappa)),
                         float(ref.a[i])])
    raise ConfigError(f"unknown start mode {mode!r}; valid: paper, consistent, ideal")



def run_in_start(ref, index: int, run_in_s: float) -> tuple[int, int]:
    """Where a lap from point ``index`` with an unlabelled run-in of ``run_in_s`` seconds begins:
    ``(point the car is placed on, closed-loop steps driven before the scoring starts)``.

    The car is placed ``run_in_s`` of reference time before ``index`` (:meth:`Reference.index_before`) and
    scored from step ``round(run_in_s / SIM_DT)`` on. The start line (``index`` 0) and ``run_in_s`` 0 have
    no run-in: ``(index, 0)``. Certification (:mod:`wmpc_fmi.mobo.certify`) and the spread-start RL evaluation
    (:mod:`wmpc_fmi.rl.spread`) place their cars with this.
    """
    k = int(round(float(run_in_s) / SIM_DT)) if run_in_s > 0 and int(index) > 0 else 0
    return (int(ref.index_before(int(index), float(run_in_s))), k) if k else (int(index), 0)

@dataclass(frozen=True)
class LoopSnapshot:
    """What :meth:`ClosedLoop.snapshot` copies (opaque to callers; valid for the loop it came from)."""

    controller: bytes
    x: np.ndarray
    a: float
    t: float
    xc: object
    estimator: object
    c: bytes | None
    counts: tuple
    perturb: object = None


class ClosedLoop:
    """A controller, a plant and a reference, run step by step or for a lap.

    Args:
        ref: the :class:`wmpc_fmi.track.Reference`.
        controller: a :class:`~wmpc_fmi.mpc.controller.Controller` (it is given ``ref``).
        plant: a :class:`~wmpc_fmi.sim.plant.Plant`.
        profile: the loop profile (name, mapping or :class:`LoopProfile`); default: the controller's.
        backend: ``"c"`` (the closed loop in C, :mod:`wmpc_fmi.sim.cloop`: an RtiController and the compiled
            in-process plant), ``"python"`` (the step loop here: any controller and plant) or ``"auto"``
            (C where it can drive them). Default: ``$WMPC_LOOP_BACKEND``, else ``"auto"`` (the variable is a
            switch for diagnostics and benchmarks: ``python`` puts every loop of a process on the step loop).

    Raises:
        ConfigError: the plant's step is not the simulation step, or the controller was built for other
            controller conditions than the profile's (both named).
    """

    def __init__(self, ref, controller: Controller, plant: Plant, profile: str | LoopProfile | None = None,
                 backend: str | None = None, assume=None):
        if abs(getattr(plant, "dt", SIM_DT) - SIM_DT) > 1e-12:
            raise ConfigError(f"plant step {plant.dt} s differs from the simulation step {SIM_DT} s")
        self.profile = get_profile(profile if profile is not None else getattr(controller, "profile", None))
        spec = getattr(controller, "spec", None)
        problems = self.profile.mismatch(spec) if spec is not None else []
        if problems:
            theirs = getattr(getattr(controller, "profile", None), "name", "?")
            raise ConfigError(f"loop profile '{self.profile.name}' but the controller was built for profile "
                              f"'{theirs}': " + "; ".join(problems))
        self.ref, self.controller, self.plant = ref, controller, plant
        controller.set_reference(ref)
        self.a = 0.0
        self.t = 0.0
        self._vehicle = getattr(plant, "vehicle", None) or controller.spec.vehicle
        from .perturb import PerturbedPlant

        self._perturbed = plant if isinstance(plant, PerturbedPlant) else None
        from ..mpc.assumptions import ControllerAssumptions, DelayPredictor

        #: what the controller assumes beyond its model (:class:`~wmpc_fmi.mpc.assumptions.ControllerAssumptions`;
        #: the loop does the delay compensation; a friction assumption is the controller's and the reference's,
        #: built by the caller with ``assume.spec`` and ``assume.reference_options``)
        self.assume = assume if assume is not None else ControllerAssumptions()
        self._predictor = (DelayPredictor(self.assume.delay_steps, controller.spec.vehicle)
                           if self.assume.delay_steps > 0 else None)
        from ..mpc.assumptions import FrictionEstimator

        self._friction = FrictionEstimator(controller.spec.vehicle) if self.assume.estimate_friction else None
        self._ref0, self._mu_assumed, self._mu_history = ref, 1.0, []
        self._estimator = self.profile.estimator()
        self._xc = None  # the state the controller sees next (estimator output)
        from . import cloop

        if backend is None:
            backend = os.environ.get(LOOP_BACKEND_ENV) or "auto"
        if backend not in ("auto", "c", "python"):
            raise ConfigError(f"backend={backend!r} (or ${LOOP_BACKEND_ENV}); valid: auto, c, python")
        fast = backend != "python" and cloop.available(controller, plant)
        if backend == "c" and not fast:
            raise ConfigError("backend='c' needs an RtiController and the compiled CasadiPlant")
        self._c = cloop.CLoop(ref, controller, plant, self.profile, self._predictor) if fast else None
        self.backend = "c" if fast else "python"

    def reset(self, index: int = 0, x0: np.ndarray | None = None, start: str | None = None,
              cold_plan: str | None = None, warm_up_iterations: int | None = None) -> np.ndarray:
        """Place the car on the reference at point ``index`` (start state ``start``, default the profile's:
        see :func:`start_state`) or at state ``x0`` (plant state ``(7,)``, or ``(8,)`` with the
        acceleration) and reset the NMPC and the estimator.

        ``cold_plan`` and ``warm_up_iterations`` say how the NMPC's first solve starts
        (:meth:`~wmpc_fmi.mpc.controller.Controller.reset`); default: the reference's motion (``"reference"``)
        for the ``consistent`` start, which puts the car on that motion, else ``"measured"`` (the paper
        start's, unchanged), and the driver's 5 SQP iterations.

        Returns:
            The plant state ``(7,)``.
        """
        if x0 is None:
            x8 = start_state(self._ref0 if self._friction is not None else self.ref, index, start or self.profile.start,
                             self._vehicle)
        else:
            x0 = np.asarray(x0, float).reshape(-1)
            if x0.shape not in ((7,), (8,)):
                raise ConfigError(f"start state must have 7 or 8 entries, got {x0.shape[0]}")
            x8 = x0 if x0.shape == (8,) else np.append(x0, 0.0)
        if cold_plan is None:
            cold_plan = "reference" if x0 is None and (start or self.profile.start) == "consistent" else "measured"
        if self._perturbed is not None:
            self.plant.reset(x8[:7], a0=float(x8[7]))
        else:
            self.plant.reset(x8[:7])
        self.t = 0.0
        if self._friction is not None:  # the start is the scenario's (the nominal reference), the prior the controller's
            self._friction.reset()
            self._mu_assumed, self._mu_history = 1.0, []
            if self.ref is not self._ref0 or self.assume.friction_prior < 1.0:
                i_car = int(index) if x0 is None else int(np.argmin(np.hypot(self._ref0.x - x8[0], self._ref0.y - x8[1])))
                self._set_friction(self.assume.friction_prior, (i_car, float(x8[3])))
        self.controller.reset(cold_plan=cold_plan, warm_up_iterations=warm_up_iterations)
        self.a = float(x8[7])
        self._xc = self._estimator.reset(x8) if self._estimator is not None else None
        if self._predictor is not None:
            self._predictor.reset(float(x8[7]))
        if self._c is not None:
            self._c.reset(x8)
        return x8[:7].copy()

    def snapshot(self) -> LoopSnapshot:
        """The loop's whole state (NMPC, plant, acceleration, estimator, time, counters), for :meth:`restore`:
        try several weight sets from one state and carry on from any of them.

        Raises:
            ConfigError: the controller or the plant cannot be snapshot (an :class:`RtiController` and a
                :class:`~wmpc_fmi.sim.plant.CasadiPlant` can; an FMU's state is not copied here).
        """
        from .cloop import _inner
        from .plant import CasadiPlant

        if not hasattr(self.controller, "snapshot") or not isinstance(_inner(self.plant), CasadiPlant):
            raise ConfigError(f"ClosedLoop.snapshot: needs an RtiController and a CasadiPlant, not "
                              f"{type(self.controller).__name__} and {type(self.plant).__name__}")
        import copy

        return LoopSnapshot(self.controller.snapshot(), self.plant.x.copy(), self.a, self.t,
                            copy.deepcopy(self._xc), copy.deepcopy(self._estimator),
                            self._c.snapshot() if self._c is not None else None,
                            (self.controller.n_steps, self.controller.n_failed), self._perturb_state())

    def _perturb_state(self):
        """The Python-side state of a perturbed plant (actuators, noise generator) and of the delay predictor."""
        import copy

        p, pred = self._perturbed, self._predictor
        return {"plant": (copy.deepcopy(p.actuator), copy.deepcopy(p.noise), p.applied.copy()) if p is not None else None,
                "predictor": (pred.buf.copy(), pred.head) if pred is not None else None}

    def restore(self, snap: LoopSnapshot) -> None:
        """Return to the state of :meth:`snapshot` (of this loop; a snapshot of another raises SolverError)."""
        import copy

        self.controller.restore(snap.controller)
        self.plant.x = snap.x.copy()
        self.a, self.t = snap.a, snap.t
        self._xc, self._estimator = copy.deepcopy(snap.xc), copy.deepcopy(snap.estimator)
        if self._c is not None:
            self._c.restore(snap.c)
        self.controller.n_steps, self.controller.n_failed = snap.counts
        saved = snap.perturb or {}
        if self._perturbed is not None and saved.get("plant") is not None:
            act, noise, applied = copy.deepcopy(saved["plant"])
            self._perturbed.actuator, self._perturbed.noise, self._perturbed.applied = act, noise, applied
            if self._c is not None:
                self._c._noise = noise
        if self._predictor is not None and saved.get("predictor") is not None:
            self._predictor.buf, self._predictor.head = saved["predictor"][0].copy(), saved["predictor"][1]

    def run(self, n_steps: int, stop: StopRule | None = None, theta=None) -> LapLog:
        """Advance ``n_steps`` simulation steps (optionally with a new weight set first).

        With ``assume.estimate_friction`` the steps run in stretches of :data:`ADAPT_STEPS`; after each, the
        friction estimate takes the stretch's measured states and the assumed friction follows it
        (:func:`~wmpc_fmi.mpc.assumptions.assumed_friction`: from ``assume.friction_prior``, down at once, up at
        ``assume.friction_rise_per_s``); where it has moved by 0.05 or more the controller gets the reference
        for it (:func:`~wmpc_fmi.mpc.assumptions.friction_reference`; the nominal one at 1)."""
        if self._friction is None:
            return self._run_once(n_steps, stop, theta)
        parts, left = [], int(n_steps)
        while left > 0:
            k = min(ADAPT_STEPS, left)
            log = self._run_once(k, stop, theta if not parts else None)
            parts.append(log)
            left -= len(log.t)
            self._adapt(log)
            if log.stopped_early or len(log.t) < k:
                break
        out = concat_logs(parts)
        out.meta["friction_estimates"] = list(self._mu_history)
        return out

    def _adapt(self, log) -> None:
        from ..mpc.assumptions import assumed_friction

        self._friction.update(log.x_seen, log.cmd)
        a = self.assume
        mu = assumed_friction(self._mu_assumed, self._friction.estimate(), a.friction_prior, a.friction_rise_per_s,
                              SIM_DT * len(log.t))
        if abs(mu - self._mu_assumed) >= 0.05 - 1e-9 and len(log.s):
            i_car = int(np.searchsorted(self._ref0.s, float(log.s[-1]), side="right") - 1) % self._ref0.n_points
            self._set_friction(mu, (i_car, float(self.plant.x[3])))

    def _set_friction(self, mu: float, car) -> None:
        """Give the controller the reference for assumed friction ``mu`` joined to the car's ``(index, speed)``
        (:func:`~wmpc_fmi.mpc.assumptions.friction_reference`; at 1 the nominal one, joined where the car is slower)."""
        from ..mpc.assumptions import friction_reference

        self._mu_assumed = float(mu)
        new = friction_reference(self._ref0, self.controller.spec.vehicle, mu, FRICTION_USAGE, start=car)
        self.controller.set_reference(new)
        self.ref = new
        if self._c is not None:
            self._c.set_ref_v(new.v)
        self._mu_history.append((float(self.t), float(mu)))

    def _run_once(self, n_steps: int, stop: StopRule | None = None, theta=None) -> LapLog:
        if theta is not None:
            self.controller.set_theta(theta)
        n = int(n_steps)
        lim_lat = stop.max_lat_dev if stop else None
        lim_gg = self.profile.gg_limit(stop.max_gg_ratio) if stop else None
        t0 = time.perf_counter()
        if self._c is not None:
            k, X, XS, U, UA, D, rec, status, stopped, _ = self._c.run(n, lim_lat, lim_gg)
            self.plant.x = self._c.x
            self.a = self._c.a
            self.controller.n_steps += k
            self.controller.n_failed += int(np.sum(status > 1))
        else:
            X, XS, U, UA, D, rec, status, stopped = self._run_python(n, lim_lat, lim_gg)
        wall = time.perf_counter() - t0
        t = self.t + SIM_DT * np.arange(len(X))
        self.t += SIM_DT * len(X)
        p = self._perturbed
        return lap_log(self.ref, t, X, XS, U, rec, status.astype(np.int8), self._vehicle, self.profile,
                       stopped=stopped, wall=wall, u_applied=UA, derived=D,
                       perturbation=p.perturbation if p is not None else None)

    def _run_python(self, n: int, lim_lat, lim_gg):
        """The step loop in Python (any controller and plant); the C loop mirrors it operation by operation."""
        X = np.empty((n, 7))
        XS = np.empty((n, 8))
        U = np.empty((n, 2))
        UA = np.empty((n, 2))
        D = np.full((n, 6), np.nan)
        rec = np.empty((n, 6))  # s, lat, vel, v_ref, solve_ms, qp_iter
        status = np.empty(n, dtype=np.int8)
        x = self.plant.x if hasattr(self.plant, "x") else None
        if x is None:
            raise ConfigError("plant has no state; call reset() first")
        stopped = False
        veh = self._vehicle
        brake = self.profile.brake_limit
        nearest = self.profile.metric == "nearest"
        est = self._estimator
        ref = self.ref
        pert = self._perturbed
        pred = self._predictor
        noise = pert.noise.draw(n) if pert is not None and pert.noise is not None else None
        measures = pert is not None and pert.measures  # the plant FMU measures with its own noise
        k = 0
        x8 = np.empty(8)
        for k in range(n):
            x8[:7] = x
            x8[7] = self.a
            if est is not None:
                xs = self._xc
            elif measures:
                xs = pert.seen(self.a)
            else:
                xs = x8 if noise is None else x8 + noise[k]
            if pred is not None:
                xs = pred.predict(xs)
            r = self.controller.step(xs)
            if pred is not None:
                pred.push(r.cmd)
            X[k] = x
            XS[k] = xs
            U[k] = r.cmd
            x = self.plant.step(r.cmd)
            UA[k] = pert.applied if pert is not None else r.cmd
            self.a = float(UA[k, 0])
            d = getattr(self.plant, "derived", None)
            if d is not None:
                D[k] = d
            if est is not None:
                x8[:7] = x
                x8[7] = self.a
                self._xc = est.update(pert.seen(self.a) if measures else x8 if noise is None else x8 + noise[k])
            if nearest:
                lat, vel = nearest_point_deviation(ref, r.near_index, x)
            else:
                lat, vel = r.lat_dev, r.vel_dev
            rec[k] = (r.s, lat, vel, r.v_ref, r.solve_ms, r.qp_iter)
            status[k] = int(r.status)
            if lim_lat is not None and abs(lat) > lim_lat:
                stopped = True
            elif lim_gg is not None and float(gg_ratio(veh, x[3], x[5], self.a, brake)) > lim_gg:
                stopped = True
            if stopped or r.ref_end:
                k += 1
                break
        else:
            k = n
        return X[:k], XS[:k], U[:k], UA[:k], D[:k], rec[:k], status[:k], stopped


#: steps between two friction estimates (0.2 s: a car placed at speed before a curve needs the first one early)
ADAPT_STEPS = 10
#: g-g-v usage of a reference slowed to an estimated friction (the paper loop's margin)
FRICTION_USAGE = 0.9


def concat_logs(parts: list) -> LapLog:
    """One :class:`LapLog` of consecutive runs of one loop (times continue; ``stopped_early`` if any was)."""
    import dataclasses

    arrays = {f.name: np.concatenate([getattr(p, f.name) for p in parts]) for f in dataclasses.fields(LapLog)
              if isinstance(getattr(parts[0], f.name), np.ndarray)}
    return LapLog(**arrays, stopped_early=any(p.stopped_early for p in parts), mu_scale=parts[0].mu_scale,
                  distance=float(sum(p.distance for p in parts)), wall_s=float(sum(p.wall_s for p in parts)),
                  meta=dict(parts[0].meta))


def lap_log(ref, t, X, XS, U, rec, status, vehicle, profile: LoopProfile, *, stopped: bool, wall: float,
            u_applied=None, derived=None, perturbation=None) -> LapLog:
    """A :class:`LapLog` from per-step arrays (``rec`` columns: s, lateral, velocity deviation, v_ref, solve_ms,
    qp_iter), with the g-g ratio (the profile's braking limit), segment group and distance derived.
    ``perturbation`` (a :class:`~wmpc_fmi.sim.perturb.Perturbation`) goes into the log's ``meta``."""
    k = len(t)
    from .metrics import applied_gg_ratio, tyre_usage

    gg = gg_ratio(vehicle, X[:, 3], X[:, 5], U[:, 0], profile.brake_limit) if k else np.zeros(0)
    UA = U.copy() if u_applied is None else u_applied
    D = np.full((k, 6), np.nan) if derived is None else derived
    mu = perturbation.mu_scale if perturbation is not None else 1.0
    idx = np.clip(np.searchsorted(ref.s, rec[:, 0], side="right") - 1, 0, ref.n_points - 1)
    dist = float(np.sum(np.hypot(np.diff(X[:, 0]), np.diff(X[:, 1])))) if k > 1 else 0.0
    return LapLog(t=t, x=X, x_seen=XS, cmd=U, s=rec[:, 0], lat_dev=rec[:, 1], vel_dev=rec[:, 2], v_ref=rec[:, 3],
                  gg_ratio=np.asarray(gg, float), solve_ms=rec[:, 4], qp_iter=rec[:, 5].astype(int), status=status,
                  group=ref.group[idx], stopped_early=stopped, distance=dist, wall_s=wall,
                  u_applied=UA, derived=D, mu_scale=mu,
                  gg_applied=applied_gg_ratio(vehicle, X, UA, D, mu, profile.brake_limit),
                  tyre_usage=tyre_usage(vehicle, D),
                  meta={"profile": profile.name, "profile_conditions": profile.to_dict(),
                        **({"perturbation": perturbation.to_dict()} if perturbation is not None else {})})


def nearest_point_deviation(ref, index: int, x) -> tuple[float, float]:
    """The authors' deviations of plant state ``x`` from reference point ``index``: the lateral component of
    the offset in the car's frame (rotation by -psi), and ``|v_lon - v_ref|``.

    Signed like the projection metric: positive when the car is left of the point (the authors' logs
    carry the offset of the point from the car, the opposite sign)."""
    dx, dy = float(x[0] - ref.x[index]), float(x[1] - ref.y[index])
    s, c = math.sin(-float(x[2])), math.cos(-float(x[2]))  # libm, as the C loop
    return s * dx + c * dy, abs(float(x[3] - ref.v[index]))


def run_lap(ref, controller: Controller, plant: Plant, *, duration: float = 110.0, start_index: int = 0,
            stop: StopRule | None = None, profile: str | LoopProfile | None = None, start: str | None = None) -> LapLog:
    """Drive ``duration`` seconds from reference point ``start_index`` under ``profile`` (default: the
    controller's), starting as ``start`` says (default: the profile's start)."""
    loop = ClosedLoop(ref, controller, plant, profile)
    loop.reset(start_index, start=start)
    return loop.run(loop.profile.n_steps(duration, SIM_DT), stop=stop)
