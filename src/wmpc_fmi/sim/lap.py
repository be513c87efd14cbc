"""Closed-loop laps: the NMPC drives the plant along a reference at 0.02 s steps.

How the loop is closed is a :class:`~wmpc_fmi.sim.profile.LoopProfile` (default ``paper``, the authors'
conditions): the NMPC state is the plant state plus the applied acceleration, seen exactly or through the
profile's moving-average estimate; the plant takes the command's acceleration and steering rate; the
deviations are the profile's metric (the authors' nearest-point one, or the projection the C driver
reports).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ..errors import ConfigError
from ..mpc.controller import Controller
from ..vehicle import SIM_DT, gg_ratio
from .metrics import summarize
from .plant import Plant
from .profile import LoopProfile, get_profile


@dataclass(frozen=True)
class StopRule:
    """Stop a run early when a limit is crossed (the authors' MOBO does). ``None`` disables a check."""

    max_lat_dev: float | None = None
    max_gg_ratio: float | None = None


@dataclass
class LapLog:
    """Per-step arrays of a run (``n`` steps). States ``x`` are the plant's before each step."""

    t: np.ndarray
    x: np.ndarray  # (n, 7)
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
    and reference speed; v_lat = yaw rate = delta = a = 0), ``"consistent"`` (the same point with
    a = a_ref, delta = atan(wheelbase kappa) and yaw rate = v kappa: on the path's own motion, for
    starts mid-track) or ``"ideal"`` (:func:`state_on_reference`, a = 0).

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
        return np.array([ref.x[i], ref.y[i], float(ref.psi[i]), v, 0.0, v * kappa, float(np.arctan(wheelbase * kappa)),
                         float(ref.a[i])])
    raise ConfigError(f"unknown start mode {mode!r}; valid: paper, consistent, ideal")


class ClosedLoop:
    """A controller, a plant and a reference, run step by step or for a lap.

    Args:
        ref: the :class:`wmpc_fmi.track.Reference`.
        controller: a :class:`~wmpc_fmi.mpc.controller.Controller` (it is given ``ref``).
        plant: a :class:`~wmpc_fmi.sim.plant.Plant`.
        profile: the loop profile (name, mapping or :class:`LoopProfile`); default: the controller's.

    Raises:
        ConfigError: the plant's step is not the simulation step, or the controller was built for other
            controller conditions than the profile's (both named).
    """

    def __init__(self, ref, controller: Controller, plant: Plant, profile: str | LoopProfile | None = None):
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
        self._estimator = self.profile.estimator()
        self._xc = None  # the state the controller sees next (estimator output)

    def reset(self, index: int = 0, x0: np.ndarray | None = None) -> np.ndarray:
        """Place the car on the reference at point ``index`` (start state of the profile) or at state ``x0``
        (plant state ``(7,)``, or ``(8,)`` with the acceleration) and reset the NMPC and the estimator.

        Returns:
            The plant state ``(7,)``.
        """
        if x0 is None:
            x8 = start_state(self.ref, index, self.profile.start, self._vehicle)
        else:
            x0 = np.asarray(x0, float).reshape(-1)
            if x0.shape not in ((7,), (8,)):
                raise ConfigError(f"start state must have 7 or 8 entries, got {x0.shape[0]}")
            x8 = x0 if x0.shape == (8,) else np.append(x0, 0.0)
        self.plant.reset(x8[:7])
        self.controller.reset()
        self.a = float(x8[7])
        self.t = 0.0
        self._xc = self._estimator.reset(x8) if self._estimator is not None else None
        return x8[:7].copy()

    def run(self, n_steps: int, stop: StopRule | None = None, theta=None) -> LapLog:
        """Advance ``n_steps`` simulation steps (optionally with a new weight set first)."""
        if theta is not None:
            self.controller.set_theta(theta)
        n = int(n_steps)
        X = np.empty((n, 7))
        U = np.empty((n, 2))
        rec = np.empty((n, 6))  # s, lat, vel, v_ref, solve_ms, qp_iter
        status = np.empty(n, dtype=np.int8)
        x = self.plant.x if hasattr(self.plant, "x") else None
        if x is None:
            raise ConfigError("plant has no state; call reset() first")
        stopped = False
        lim_lat = stop.max_lat_dev if stop else None
        lim_gg = stop.max_gg_ratio if stop else None
        veh = self._vehicle
        brake = self.profile.brake_limit
        nearest = self.profile.metric == "nearest"
        est = self._estimator
        ref = self.ref
        t0 = time.perf_counter()
        k = 0
        x8 = np.empty(8)
        for k in range(n):
            x8[:7] = x
            x8[7] = self.a
            r = self.controller.step(x8 if est is None else self._xc)
            X[k] = x
            U[k] = r.cmd
            self.a = float(r.cmd[0])
            x = self.plant.step(r.cmd)
            if est is not None:
                x8[:7] = x
                x8[7] = self.a
                self._xc = est.update(x8)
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
                stopped = stopped or False
                k += 1
                break
        else:
            k = n
        wall = time.perf_counter() - t0
        X, U, rec, status = X[:k], U[:k], rec[:k], status[:k]
        t = self.t + SIM_DT * np.arange(k)
        self.t += SIM_DT * k
        gg = gg_ratio(veh, X[:, 3], X[:, 5], U[:, 0], brake) if k else np.zeros(0)
        idx = np.clip(np.searchsorted(self.ref.s, rec[:, 0], side="right") - 1, 0, self.ref.n_points - 1)
        dist = float(np.sum(np.hypot(np.diff(X[:, 0]), np.diff(X[:, 1])))) if k > 1 else 0.0
        return LapLog(t=t, x=X, cmd=U, s=rec[:, 0], lat_dev=rec[:, 1], vel_dev=rec[:, 2], v_ref=rec[:, 3],
                      gg_ratio=gg, solve_ms=rec[:, 4], qp_iter=rec[:, 5].astype(int), status=status,
                      group=self.ref.group[idx], stopped_early=stopped, distance=dist, wall_s=wall,
                      meta={"profile": self.profile.name})


def nearest_point_deviation(ref, index: int, x) -> tuple[float, float]:
    """The authors' deviations of plant state ``x`` from reference point ``index``: the offset in the car's
    frame (rotation by -psi), lateral component, and ``|v_lon - v_ref|``."""
    dx, dy = ref.x[index] - x[0], ref.y[index] - x[1]
    s, c = np.sin(-x[2]), np.cos(-x[2])
    return float(s * dx + c * dy), float(abs(x[3] - ref.v[index]))


def run_lap(ref, controller: Controller, plant: Plant, *, duration: float = 110.0, start_index: int = 0,
            stop: StopRule | None = None, profile: str | LoopProfile | None = None) -> LapLog:
    """Drive ``duration`` seconds from reference point ``start_index`` under ``profile`` (default: the
    controller's)."""
    loop = ClosedLoop(ref, controller, plant, profile)
    loop.reset(start_index)
    return loop.run(loop.profile.n_steps(duration, SIM_DT), stop=stop)
