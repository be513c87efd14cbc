"""What every controller offers: ``set_reference`` / ``set_theta`` / ``reset`` / ``step`` / ``close``.

``Controller.step`` validates the state and keeps the books (timing, counters); backends override the
private hook ``_step``. The fallback on a failed solve is the backend's (documented in
:class:`StepStatus`); ``step`` never raises for a bad state or a failed QP.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from .ocp import THETA_EXPERT, validate_theta


class StepStatus(IntEnum):
    """Status of one controller step (same values as ``enum wmpc_status`` in ``wmpc_rti.h``).

    On MAX_ITER the command comes from the last converged plan; on QP_FAILED, NAN_STATE and NAN_SOLUTION
    too, where that plan has got to in time, for up to half the horizon (``WMPC_MAX_FALLBACK`` periods).
    After that it is SAFE_STOP, latched until reset: deceleration ramps at the jerk limit to -3 m/s^2, to
    standstill, steering for the reference (pure pursuit) where the pose is known, else along the last
    plan. Without any converged plan the safe stop's command serves from the first failed period on.
    """

    OK = 0
    MAX_ITER = 1
    QP_FAILED = 2
    NAN_STATE = 3
    NAN_SOLUTION = 4
    NO_REFERENCE = 5
    SAFE_STOP = 6
    BAD_ARGUMENT = 7

    @property
    def ok(self) -> bool:
        return self <= StepStatus.MAX_ITER


@dataclass(frozen=True)
class StepRecord:
    """Result of one step. ``cmd`` = [a, delta_dot] for the plant; deviations at the projection (time
    window) or at the nearest point (planner window); ``near_index``: reference point nearest the pose."""

    cmd: np.ndarray
    status: StepStatus
    qp_iter: int
    solve_ms: float
    s: float
    lat_dev: float
    vel_dev: float
    v_ref: float
    ref_end: bool = False
    near_index: int = -1


class Controller:
    """Base class; see the module docstring."""

    def __init__(self, theta=THETA_EXPERT):
        self._theta = validate_theta(theta)
        self.n_steps = 0
        self.n_failed = 0

    @property
    def theta(self) -> np.ndarray:
        return self._theta.copy()

    def set_theta(self, theta) -> None:
        """Switch the weight set (any step, no rebuild). Raises ParameterError when out of bounds."""
        theta = validate_theta(theta)
        self._set_theta(theta)  # the backend may refuse it: keep the active set until it has accepted
        self._theta = theta

    def step(self, x: np.ndarray) -> StepRecord:
        """One controller period from the measured NMPC state ``(8,)`` to a command."""
        rec = self._step(np.asarray(x, dtype=float).reshape(8))
        self.n_steps += 1
        if not rec.status.ok:
            self.n_failed += 1
        return rec

    def reset(self) -> None:
        self.n_steps = self.n_failed = 0
        self._reset()

    def close(self) -> None:
        """Free what the backend holds; safe to call twice."""

    def __del__(self):
        try:
            self.close()
        except Exception:  # noqa: BLE001 - interpreter shutdown
            pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # hooks
    def _set_theta(self, theta: np.ndarray) -> None:
        raise NotImplementedError

    def _step(self, x: np.ndarray) -> StepRecord:
        raise NotImplementedError

    def _reset(self) -> None:
        raise NotImplementedError
