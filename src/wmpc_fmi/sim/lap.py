"""Closed-loop laps: the NMPC drives the plant along a reference at 0.02 s steps.

The NMPC state is the plant state plus the last commanded acceleration (the plant takes the
acceleration from the NMPC's plan and the steering rate from its first input, as the authors' plant
does). Deviations are measured at the projection of the car on the reference (in the C driver, so the
controller, the metrics and the CAN status all use the same numbers).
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
    """Plant state ``(7,)`` placed on reference point ``index`` at its reference speed."""
    i = int(index) % ref.n_points
    return np.array([ref.x[i], ref.y[i], ref.psi[i], max(ref.v[i] * speed_factor, 1.0), 0.0,
                     ref.v[i] * ref.kappa[i] * speed_factor, 0.0])


class ClosedLoop:
    """A controller, a plant and a reference, run step by step or for a lap.

    Args:
        ref: the :class:`wmpc_fmi.track.Reference`.
        controller: a :class:`~wmpc_fmi.mpc.controller.Controller` (it is given ``ref``).
        plant: a :class:`~wmpc_fmi.sim.plant.Plant`.
    """

    def __init__(self, ref, controller: Controller, plant: Plant):
        if abs(getattr(plant, "dt", SIM_DT) - SIM_DT) > 1e-12:
            raise ConfigError(f"plant step {plant.dt} s differs from the simulation step {SIM_DT} s")
        self.ref, self.controller, self.plant = ref, controller, plant
        controller.set_reference(ref)
        self.a = 0.0
        self.t = 0.0
        self._vehicle = getattr(plant, "vehicle", None) or controller.spec.vehicle

    def reset(self, index: int = 0, x0: np.ndarray | None = None) -> np.ndarray:
        """Place the car on the reference at point ``index`` (or at plant state ``x0``) and reset the NMPC."""
        x0 = state_on_reference(self.ref, index) if x0 is None else np.asarray(x0, float)
        self.plant.reset(x0)
        self.controller.reset()
        self.a = 0.0
        self.t = 0.0
        return x0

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
        t0 = time.perf_counter()
        k = 0
        x8 = np.empty(8)
        for k in range(n):
            x8[:7] = x
            x8[7] = self.a
            r = self.controller.step(x8)
            X[k] = x
            U[k] = r.cmd
            rec[k] = (r.s, r.lat_dev, r.vel_dev, r.v_ref, r.solve_ms, r.qp_iter)
            status[k] = int(r.status)
            self.a = float(r.cmd[0])
            x = self.plant.step(r.cmd)
            if lim_lat is not None and abs(r.lat_dev) > lim_lat:
                stopped = True
            elif lim_gg is not None and float(gg_ratio(veh, x[3], x[5], self.a)) > lim_gg:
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
        gg = gg_ratio(veh, X[:, 3], X[:, 5], U[:, 0]) if k else np.zeros(0)
        idx = np.clip(np.searchsorted(self.ref.s, rec[:, 0], side="right") - 1, 0, self.ref.n_points - 1)
        dist = float(np.sum(np.hypot(np.diff(X[:, 0]), np.diff(X[:, 1])))) if k > 1 else 0.0
        return LapLog(t=t, x=X, cmd=U, s=rec[:, 0], lat_dev=rec[:, 1], vel_dev=rec[:, 2], v_ref=rec[:, 3],
                      gg_ratio=gg, solve_ms=rec[:, 4], qp_iter=rec[:, 5].astype(int), status=status,
                      group=self.ref.group[idx], stopped_early=stopped, distance=dist, wall_s=wall)


def run_lap(ref, controller: Controller, plant: Plant, *, duration: float = 110.0, start_index: int = 0,
            stop: StopRule | None = None) -> LapLog:
    """Drive ``duration`` seconds from reference point ``start_index``."""
    loop = ClosedLoop(ref, controller, plant)
    loop.reset(start_index)
    return loop.run(int(round(duration / SIM_DT)), stop=stop)
