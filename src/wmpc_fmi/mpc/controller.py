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

    def reset(self, *, cold_plan: str = "measured", warm_up_iterations: int | None = None) -> None:
        """Forget the plan and the counters: the next step solves cold.

        Args:
            cold_plan: the first solve's linearisation point beyond node 0 (the measured state): the
                reference window's poses and speeds with ``"measured"`` (default) v_lat = yaw rate = 0 and the
                state's steering and acceleration, or ``"reference"`` the reference's own motion (yaw rate
                v kappa, steering atan(L kappa), acceleration v dv/ds) - for a car placed on that motion
                mid-track (:func:`wmpc_fmi.sim.lap.start_state` ``"consistent"``).
            warm_up_iterations: SQP iterations of that first solve (1..100; default the driver's 5).
                Controllers without a cold start (the fully converged reference solver) ignore both.

        Raises:
            ParameterError: an unknown ``cold_plan`` or ``warm_up_iterations`` out of range.
        """
        mode = cold_start_mode(cold_plan, warm_up_iterations)
        self.n_steps = self.n_failed = 0
        self._reset()
        if mode != (0, None):
            self._cold_start(*mode)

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

    def _cold_start(self, mode: int, iterations: int | None) -> None:
        """How the first solve after the reset starts (see :meth:`reset`); default: nothing to set."""


#: cold plans of :meth:`Controller.reset`, in the order of ``enum wmpc_cold_start`` (wmpc_rti.h)
COLD_PLANS = ("measured", "reference")
#: ``WMPC_COLD_ITER_MAX``: most SQP iterations of the first solve after a reset
COLD_ITER_MAX = 100


def cold_start_mode(cold_plan: str, warm_up_iterations: int | None) -> tuple[int, int | None]:
    """``(mode, iterations)`` of ``wmpc_set_cold_start`` for :meth:`Controller.reset`'s arguments.

    Raises:
        ParameterError: an unknown plan or an iteration count that is not an integer 1..100.
    """
    from ..errors import ParameterError

    if cold_plan not in COLD_PLANS:
        raise ParameterError(f"cold_plan={cold_plan!r}; valid: {', '.join(COLD_PLANS)}")
    n = warm_up_iterations
    if n is not None and (isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 1 <= n <= COLD_ITER_MAX):
        raise ParameterError(f"warm_up_iterations={n!r}; valid: an integer 1..{COLD_ITER_MAX}, or None (the "
                             f"driver's default)")
    return COLD_PLANS.index(cold_plan), None if n is None else int(n)
