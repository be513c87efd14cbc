"""The fast NMPC: the RTI driver in C (``controller_export/driver``) loaded through ctypes.

Two layers: :class:`RtiLibrary` mirrors the C symbols of ``wmpc_rti.h`` one to one (see that header
for their documentation); :class:`RtiController` is the Pythonic controller on top.
"""

from __future__ import annotations

import ctypes as C
from pathlib import Path

import numpy as np

from ..common.clib import DoublePtr as _dp
from ..common.clib import as_ptr as _ptr
from ..common.clib import bind_library
from ..errors import ConfigError, ParameterError, SolverError
from .codegen import build
from .controller import Controller, StepRecord, StepStatus
from .ocp import NU, NX, OPTION_VALUES, THETA_EXPERT, OcpSpec


class WmpcInfo(C.Structure):
    _fields_ = [("status", C.c_int), ("qp_status", C.c_int), ("qp_iter", C.c_int), ("fallback_steps", C.c_int),
                ("solve_ms", C.c_double), ("qp_ms", C.c_double), ("s", C.c_double), ("lat_dev", C.c_double),
                ("vel_dev", C.c_double), ("v_ref", C.c_double), ("ref_index", C.c_long), ("ref_end", C.c_int),
                ("near_index", C.c_long)]


class WmpcOptions(C.Structure):
    """``wmpc_options`` of ``wmpc_rti.h`` (the controller's closed-loop conditions)."""

    _fields_ = [("window", C.c_int), ("command", C.c_int), ("yaw_mod_2pi", C.c_int), ("hessian", C.c_int),
                ("shift", C.c_int), ("hard_bounds", C.c_int)]

    @classmethod
    def from_spec(cls, spec: OcpSpec) -> WmpcOptions:
        idx = {k: OPTION_VALUES[k].index(getattr(spec, k)) for k in ("window", "command", "yaw_cost", "hessian")}
        return cls(idx["window"], idx["command"], idx["yaw_cost"], idx["hessian"], int(spec.shift),
                   int(spec.hard_bounds))


class RtiLibrary:
    """Bottom layer: the C API of ``wmpc_rti.h`` with argument types declared."""

    SIGNATURES = {
        "wmpc_create": (C.c_void_p, []),
        "wmpc_free": (None, [C.c_void_p]),
        "wmpc_set_theta": (C.c_int, [C.c_void_p, _dp]),
        "wmpc_get_theta": (None, [C.c_void_p, _dp]),
        "wmpc_set_reference": (C.c_int, [C.c_void_p, C.c_int, _dp, _dp, _dp, _dp, _dp, C.c_double, C.c_int]),
        "wmpc_reference_window": (C.c_int, [C.c_void_p, _dp, _dp, C.POINTER(WmpcInfo)]),
        "wmpc_set_window": (C.c_int, [C.c_void_p, _dp]),
        "wmpc_reset": (None, [C.c_void_p]),
        "wmpc_set_cold_start": (C.c_int, [C.c_void_p, C.c_int, C.c_int]),
        "wmpc_step": (C.c_int, [C.c_void_p, _dp, _dp, C.POINTER(WmpcInfo)]),
        "wmpc_get_plan": (None, [C.c_void_p, _dp, _dp]),
        "wmpc_set_options": (C.c_int, [C.c_void_p, C.POINTER(WmpcOptions)]),
        "wmpc_ocp_digest": (C.c_char_p, []),
        "wmpc_request_safe_stop": (None, [C.c_void_p, C.c_int]),
        "wmpc_inject_qp_failures": (C.c_int, [C.c_void_p, C.c_int]),
        "wmpc_get_options": (None, [C.c_void_p, C.POINTER(WmpcOptions)]),
        "wmpc_snapshot_size": (C.c_size_t, [C.c_void_p]),
        "wmpc_snapshot": (C.c_int, [C.c_void_p, C.c_void_p, C.c_size_t]),
        "wmpc_restore": (C.c_int, [C.c_void_p, C.c_void_p, C.c_size_t]),
    }

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self._lib = bind_library(self, self.path, self.SIGNATURES, "RTI solver")


class RtiController(Controller):
    """Real-time-iteration NMPC (generated C + HPIPM). Use :class:`~wmpc_fmi.mpc.reference.ReferenceController`
    (Ipopt, fully converged) to check it, not to drive laps fast.

    Args:
        spec: OCP options; the library is built (or reused from the cache) for them.
        theta: initial weight set ``(7,)``.
        library: an already built ``libwmpc_rti.so`` (e.g. from an exported package) instead of building.
        profile: loop profile (name or :class:`~wmpc_fmi.mpc.profile.LoopProfile`) whose controller
            conditions are applied to ``spec`` (default: :data:`~wmpc_fmi.mpc.profile.DEFAULT_PROFILE`);
            ``profile=None`` with an explicit ``spec`` takes the spec as it is.
    """

    def __init__(self, spec: OcpSpec | None = None, theta=THETA_EXPERT, library: str | Path | None = None,
                 profile=None):
        from .profile import resolve

        super().__init__(theta)
        self.profile, self.spec = resolve(spec, profile)
        self.lib = RtiLibrary(library or build(self.spec))
        built_for = self.lib.wmpc_ocp_digest().decode()
        if built_for != self.spec.digest():
            raise ConfigError(f"{self.lib.path}: library generated for OCP digest {built_for}, the controller's spec "
                              f"(profile '{self.profile.name}') has {self.spec.digest()}; build it with "
                              f"wmpc_fmi.mpc.codegen.build(spec)")
        self._ctx = self.lib.wmpc_create()
        if not self._ctx:
            raise SolverError("wmpc_create returned NULL (out of memory)")
        self._x = np.zeros(NX)
        self._cmd = np.zeros(2)
        self._info = WmpcInfo()
        self._xp, self._cp, self._ip = _ptr(self._x), _ptr(self._cmd), C.byref(self._info)
        self._reference = None
        self._set_theta(self._theta)
        # a library given from elsewhere may have other compiled-in defaults: the spec decides
        if self.lib.wmpc_set_options(self._ctx, C.byref(WmpcOptions.from_spec(self.spec))) != 0:
            raise SolverError(f"{self.lib.path}: options of {self.spec} rejected")

    # -- settings
    def set_reference(self, ref) -> None:
        """Give the path to follow (a :class:`wmpc_fmi.track.Reference`)."""
        arrays = [np.ascontiguousarray(a, dtype=float) for a in (ref.s, ref.x, ref.y, ref.psi, ref.v)]
        rc = self.lib.wmpc_set_reference(self._ctx, len(arrays[0]), *map(_ptr, arrays), float(ref.length),
                                         int(ref.closed))
        if rc != 0:
            raise ParameterError(f"reference '{ref.name}' rejected by the solver (non-finite values or s not increasing)")
        self._reference = ref
        self._ref_arrays = arrays  # keep alive

    def _set_theta(self, theta):
        th = np.ascontiguousarray(theta, dtype=float)
        if self.lib.wmpc_set_theta(self._ctx, _ptr(th)) != 0:
            raise ParameterError(f"theta {th} rejected by the solver")

    def _reset(self):
        self.lib.wmpc_reset(self._ctx)

    def _cold_start(self, mode, iterations):
        set_cold_start(self.lib, self._ctx, mode, iterations)

    # -- hot path
    def _step(self, x):
        self._x[:] = x
        st = self.lib.wmpc_step(self._ctx, self._xp, self._cp, self._ip)
        i = self._info
        return StepRecord(self._cmd.copy(), StepStatus(st), i.qp_iter, i.solve_ms, i.s, i.lat_dev, i.vel_dev,
                          i.v_ref, bool(i.ref_end), i.near_index)

    def request_safe_stop(self, pose_known: bool = True) -> None:
        """Latch the safe stop (see ``wmpc_request_safe_stop``): steering for the reference from the measured
        pose, or with ``pose_known=False`` along the last plan by distance; :meth:`reset` clears it."""
        self.lib.wmpc_request_safe_stop(self._ctx, int(pose_known))

    def inject_qp_failures(self, n: int) -> None:
        """Test hook: the next ``n`` steps take their QP as failed (``wmpc_inject_qp_failures``), so the command
        comes from the fallback exactly as after a real failure; ``n`` replaces an earlier injection, ``0``
        cancels it, :meth:`reset` clears it. It acts in the C context, so it holds for the C closed loop too.

        Raises:
            ParameterError: ``n`` is not an integer >= 0.
        """
        inject_qp_failures(self.lib, self._ctx, n)

    def reference_window(self, x) -> np.ndarray:
        """The ``(N+1, 4)`` window [x, y, psi, v] the solver would track from state ``x``."""
        yref = np.zeros((self.spec.N + 1, 4))
        xx = np.ascontiguousarray(x, dtype=float)
        self.lib.wmpc_reference_window(self._ctx, _ptr(xx), _ptr(yref), C.byref(WmpcInfo()))
        return yref

    def snapshot(self) -> bytes:
        """The solver's whole state (plan, fallback and safe-stop state, HPIPM's warm start, weights) as bytes,
        for :meth:`restore` on this controller while its reference is unchanged (``wmpc_snapshot``)."""
        n = int(self.lib.wmpc_snapshot_size(self._ctx))
        buf = C.create_string_buffer(n)
        if self.lib.wmpc_snapshot(self._ctx, buf, n) != 0:
            raise SolverError("wmpc_snapshot failed")
        return buf.raw

    def restore(self, snap: bytes) -> None:
        """Return to the state of :meth:`snapshot` (its weights included).

        Raises:
            SolverError: ``snap`` was taken from another controller, before the last :meth:`set_reference`,
                or is not a snapshot; nothing changed.
        """
        if self.lib.wmpc_restore(self._ctx, snap, len(snap)) != 0:
            raise SolverError("wmpc_restore: not a snapshot of this controller on its current reference")
        th = np.zeros(len(self._theta))
        self.lib.wmpc_get_theta(self._ctx, _ptr(th))
        self._theta = th

    def plan(self) -> tuple[np.ndarray, np.ndarray]:
        """Last plan: states ``(N+1, 8)`` and inputs ``(N, 2)``."""
        xs, us = np.zeros((self.spec.N + 1, NX)), np.zeros((self.spec.N, NU))
        self.lib.wmpc_get_plan(self._ctx, _ptr(xs), _ptr(us))
        return xs, us

    def close(self):
        if self._ctx:
            self.lib.wmpc_free(self._ctx)
            self._ctx = None


def inject_qp_failures(lib, ctx, n) -> None:
    """``wmpc_inject_qp_failures(ctx, n)`` of ``lib`` (a bound RTI driver: in-process or exported package).

    Raises:
        ParameterError: ``n`` is not an integer >= 0 (or above the C int range).
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 0 <= int(n) <= 2**31 - 1:
        raise ParameterError(f"inject_qp_failures: n={n!r}; valid: an integer 0..{2**31 - 1}")
    if lib.wmpc_inject_qp_failures(ctx, int(n)) != 0:
        raise ParameterError(f"inject_qp_failures({n}) rejected by the solver")


def set_cold_start(lib, ctx, mode: int, iterations: int | None) -> None:
    """``wmpc_set_cold_start(ctx, mode, iterations)`` of ``lib`` (a bound RTI driver; ``iterations`` None:
    the driver's ``WMPC_N_ITER_COLD``)."""
    if lib.wmpc_set_cold_start(ctx, int(mode), 0 if iterations is None else int(iterations)) != 0:
        raise ParameterError(f"wmpc_set_cold_start({mode}, {iterations}) rejected by the solver")
