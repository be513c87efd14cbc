"""The closed loop in C (``wmpc_loop.c``, compiled into the RTI library): n steps in one ctypes call.

:class:`~wmpc_fmi.sim.lap.ClosedLoop` uses it when the controller is an
:class:`~wmpc_fmi.mpc.rti.RtiController` and the plant the compiled in-process
:class:`~wmpc_fmi.sim.plant.CasadiPlant`; FMUs and user plants keep the Python step loop. Both give the
same numbers (``tests/sim/test_cloop.py``).
"""

from __future__ import annotations

import ctypes as C

import numpy as np

from ..common.clib import DoublePtr, as_ptr
from ..errors import SolverError

EST_CAP = 16
DELAY_CAP = 128  # perturb.DELAY_CAP
_INT_P = C.POINTER(C.c_int)


class WmpcPlant(C.Structure):
    _fields_ = [("step", C.c_void_p), ("P", DoublePtr), ("iw", C.POINTER(C.c_longlong)), ("w", DoublePtr)]


class WmpcLoopOptions(C.Structure):
    _fields_ = [("use_estimator", C.c_int), ("windows", C.c_int * 8), ("metric_nearest", C.c_int),
                ("max_lat_dev", C.c_double), ("max_gg_ratio", C.c_double), ("n_ref", C.c_int),
                ("ref_x", DoublePtr), ("ref_y", DoublePtr), ("ref_v", DoublePtr),
                ("use_actuator", C.c_int), ("act_steps", C.c_int * 2), ("act_frac", C.c_double * 2),
                ("act_alpha", C.c_double * 2), ("comp_steps", C.c_int), ("P_model", DoublePtr)]


class WmpcLoopState(C.Structure):
    _fields_ = [("x", C.c_double * 7), ("a", C.c_double), ("xc", C.c_double * 8),
                ("buf", C.c_double * (EST_CAP * 8)), ("n_samples", C.c_long),
                ("act_buf", C.c_double * (DELAY_CAP * 2)), ("act_head", C.c_int), ("act_y", C.c_double * 2),
                ("comp_buf", C.c_double * (DELAY_CAP * 2)), ("comp_head", C.c_int)]


def _inner(plant):
    """The plant the C loop steps: a :class:`~wmpc_fmi.sim.perturb.PerturbedPlant`'s inner one, else ``plant``."""
    from .perturb import PerturbedPlant

    return plant.inner if isinstance(plant, PerturbedPlant) else plant


def available(controller, plant) -> bool:
    """Whether the C loop can drive this controller and plant (a compiled CasadiPlant, perturbed or not)."""
    from ..mpc.rti import RtiController
    from ..vehicle.codegen import CompiledPlantStep
    from .plant import CasadiPlant

    inner = _inner(plant)
    return (type(controller) is RtiController and type(inner) is CasadiPlant
            and isinstance(inner._f, CompiledPlantStep) and _symbols(controller.lib.path) is not None)


_BOUND: dict = {}


def _symbols(path):
    """``(reset, run)`` of the library at ``path``, or ``None`` (a library without the loop)."""
    key = str(path)
    if key not in _BOUND:
        try:
            lib = C.CDLL(key)
            reset, run = lib.wmpc_loop_reset, lib.wmpc_loop_run
        except (OSError, AttributeError):
            _BOUND[key] = None
        else:
            reset.restype, reset.argtypes = None, [C.POINTER(WmpcLoopState), DoublePtr]
            run.restype = C.c_int
            run.argtypes = [C.c_void_p, C.POINTER(WmpcPlant), C.POINTER(WmpcLoopOptions), C.POINTER(WmpcLoopState),
                            C.c_int, DoublePtr, DoublePtr, DoublePtr, DoublePtr, DoublePtr, DoublePtr, DoublePtr,
                            _INT_P, _INT_P, _INT_P]
            _BOUND[key] = (lib, reset, run)
    return _BOUND[key]


class CLoop:
    """One closed loop's C side: options, plant binding and the loop state (copyable: :meth:`snapshot`).

    Args:
        ref: the reference (its points for the nearest-point metric).
        controller: an :class:`~wmpc_fmi.mpc.rti.RtiController` (its C context is driven directly).
        plant: a compiled :class:`~wmpc_fmi.sim.plant.CasadiPlant`, or a
            :class:`~wmpc_fmi.sim.perturb.PerturbedPlant` around one (its actuator constants go into the options,
            its noise is drawn per run).
        profile: the loop profile.
    """

    def __init__(self, ref, controller, plant, profile, predictor=None):
        from .perturb import PerturbedPlant

        self._lib, self._reset, self._run = _symbols(controller.lib.path)
        self.controller, self.plant, self.profile = controller, plant, profile
        inner = _inner(plant)
        f = inner._f
        b = f._bufs
        self._P = np.ascontiguousarray(inner._P, dtype=float)
        self._plant = WmpcPlant(C.cast(f._fn, C.c_void_p).value, as_ptr(self._P), b["iw"], b["w_p"])
        self._ref_xyv = [np.array(a, dtype=float) for a in (ref.x, ref.y, ref.v)]  # copies: set_ref_v writes
        w = profile.estimator_windows
        if w is not None and max(w) > EST_CAP:
            raise SolverError(f"loop profile '{profile.name}': estimator window {max(w)} > {EST_CAP} (C loop)")
        self.opt = WmpcLoopOptions(int(w is not None), (C.c_int * 8)(*(w or (1,) * 8)),
                                   int(profile.metric == "nearest"), 0.0, 0.0, ref.n_points,
                                   *(as_ptr(a) for a in self._ref_xyv))
        self._noise = None
        if isinstance(plant, PerturbedPlant):
            steps, frac, alpha = plant.perturbation.actuator_constants(plant.dt)
            self.opt.use_actuator = int(plant.perturbation.acts_on_commands)
            self.opt.act_steps[:] = steps
            self.opt.act_frac[:] = frac
            self.opt.act_alpha[:] = alpha
            self._noise = plant.noise
        if predictor is not None and predictor.steps > 0:
            self._P_model = predictor.P
            self.opt.comp_steps = predictor.steps
            self.opt.P_model = as_ptr(self._P_model)
        self.state = WmpcLoopState()

    def set_ref_v(self, v) -> None:
        """New reference speeds for the nearest-point metric (same points; in place)."""
        self._ref_xyv[2][:] = np.asarray(v, dtype=float)

    def reset(self, x8: np.ndarray) -> None:
        x8 = np.ascontiguousarray(x8, dtype=float)
        self._reset(C.byref(self.state), as_ptr(x8))

    def run(self, n: int, max_lat_dev: float | None, max_gg_ratio: float | None):
        """``n`` steps; returns ``(k, X, XS, U, UA, DER, REC, STATUS, stopped, ref_end)`` with arrays of ``k`` rows
        (``UA`` the applied commands, ``DER`` the plant's derived signals after each step)."""
        self.opt.max_lat_dev = float(max_lat_dev) if max_lat_dev is not None else 0.0
        self.opt.max_gg_ratio = float(max_gg_ratio) if max_gg_ratio is not None else 0.0
        X, XS, U, REC = np.empty((n, 7)), np.empty((n, 8)), np.empty((n, 2)), np.empty((n, 6))
        UA, DER = np.empty((n, 2)), np.empty((n, 6))
        noise = np.ascontiguousarray(self._noise.draw(n)) if self._noise is not None else None
        status = np.empty(n, dtype=np.int32)
        stopped, ref_end = C.c_int(0), C.c_int(0)
        k = self._run(self.controller._ctx, C.byref(self._plant), C.byref(self.opt), C.byref(self.state), int(n),
                      as_ptr(noise) if noise is not None else None, as_ptr(X), as_ptr(XS), as_ptr(U), as_ptr(UA),
                      as_ptr(DER), as_ptr(REC), status.ctypes.data_as(_INT_P), C.byref(stopped), C.byref(ref_end))
        if k < 0:
            raise SolverError("the C loop's plant step returned an error")
        return (k, X[:k], XS[:k], U[:k], UA[:k], DER[:k], REC[:k], status[:k], bool(stopped.value),
                bool(ref_end.value))

    @property
    def x(self) -> np.ndarray:
        return np.array(self.state.x[:])

    @property
    def a(self) -> float:
        return float(self.state.a)

    def snapshot(self) -> bytes:
        """The loop state (plant, acceleration, estimator) as bytes, for :meth:`restore`."""
        return bytes(self.state)

    def restore(self, snap: bytes) -> None:
        C.memmove(C.byref(self.state), snap, C.sizeof(WmpcLoopState))
