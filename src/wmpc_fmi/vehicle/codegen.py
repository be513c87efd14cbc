"""Plain C of the plant step (CasADi's code generator), its compilation and a ctypes binding.

The C emitted here is the one source of the plant's numerics outside Python: the FMU wrapper in
``fmus/`` calls it, and the fast simulator can call it through :class:`CompiledPlantStep`.

Three separate calls, none of them hidden in a constructor (STYLE.md §2):

1. :func:`generate_plant_c` writes ``<name>.c`` and ``<name>.h`` into a folder;
2. :func:`build_plant_library` generates into the cache, compiles a shared library and reuses it
   when a library built from the same source hash already exists;
3. :meth:`CompiledPlantStep.load` binds a built library with ctypes.

Example:
    >>> lib = build_plant_library()                       # doctest: +SKIP
    >>> step = CompiledPlantStep.load(lib)                # doctest: +SKIP
    >>> x_next, derived = step(x7, [0.5, 0.0], param_vector(load_vehicle_params()))  # doctest: +SKIP
"""

from __future__ import annotations

import ctypes
import logging
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np

from ..common.build import DEFAULT_CFLAGS, cache_dir, compile_shared_library, source_hash
from ..errors import BuildError, ConfigError
from .model import (
    DERIVED_NAMES,
    PLANT_INPUT_NAMES,
    PLANT_PARAM_NAMES,
    PLANT_STATE_NAMES,
    SIM_DT,
    SIM_SUBSTEPS,
    derived_signals,
    plant_step_function,
)

logger = logging.getLogger(__name__)

def plant_derived_function(name: str = "plant_step_derived") -> ca.Function:
    """``D(x7, u, P) -> derived``: the derived signals at a given state (the FMU's outputs at t0)."""
    x = ca.SX.sym("x", len(PLANT_STATE_NAMES))
    u = ca.SX.sym("u", len(PLANT_INPUT_NAMES))
    P = ca.SX.sym("P", len(PLANT_PARAM_NAMES))
    return ca.Function(name, [x, u, P], [derived_signals(x, u, P)], ["x", "u", "P"], ["derived"])


def generate_plant_c(out_dir: str | Path, *, dt: float = SIM_DT, substeps: int = SIM_SUBSTEPS,
                     name: str = "plant_step") -> Path:
    """Write the plant step as plain C with a header.

    The file defines two CasADi functions with the usual generated C interface
    (``int name(const double** arg, double** res, long long* iw, double* w, int mem)`` and
    ``name_work``):

    - ``name(x7, u, P) -> (x7_next, derived)``: one step of ``dt`` (RK4, ``substeps`` sub-steps),
      see :func:`wmpc_fmi.vehicle.model.plant_step_function`;
    - ``name_derived(x7, u, P) -> derived``: :data:`DERIVED_NAMES` at the given state.

    Args:
        out_dir: folder to write ``<name>.c`` and ``<name>.h`` into (created if missing).
        dt: step length [s].
        substeps: RK4 sub-steps per step.
        name: C symbol of the step function (a C identifier).

    Returns:
        Path of the ``.c`` file.

    Raises:
        ConfigError: ``dt``/``substeps`` out of range or ``name`` not a C identifier.
    """
    if not (dt > 0 and np.isfinite(dt)):
        raise ConfigError(f"generate_plant_c: dt must be finite and > 0, got {dt!r}")
    if not (isinstance(substeps, int) and substeps >= 1):
        raise ConfigError(f"generate_plant_c: substeps must be an int >= 1, got {substeps!r}")
    if not (name.isidentifier() and name.isascii()):
        raise ConfigError(f"generate_plant_c: name must be a C identifier, got {name!r}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    cg = ca.CodeGenerator(f"{name}.c", {"with_header": True, "casadi_real": "double"})
    cg.add(plant_step_function(dt, substeps, name))
    cg.add(plant_derived_function(f"{name}_derived"))
    cg.generate(str(out) + os.sep)
    logger.debug("generated %s (dt=%g, substeps=%d)", out / f"{name}.c", dt, substeps)
    return out / f"{name}.c"


def build_plant_library(*, dt: float = SIM_DT, substeps: int = SIM_SUBSTEPS, name: str = "plant_step",
                        cache: str | Path | None = None, cc: str | None = None) -> Path:
    """Generate the plant C and compile it into the cache, reusing an identical earlier build.

    The library lands in ``<cache>/plant/<name>-<hash>.so`` where ``hash`` covers the generated
    source, compiler and flags; an existing file with that name is returned without compiling.

    Args:
        dt: step length [s].
        substeps: RK4 sub-steps per step.
        name: C symbol of the step function.
        cache: cache folder (default :func:`cache_dir`).
        cc: C compiler (default ``$CC`` or ``cc``).

    Returns:
        Path of the shared library.

    Raises:
        ConfigError: bad ``dt``/``substeps``/``name``.
        BuildError: compilation failed.
    """
    root = cache_dir(cache) / "plant"
    root.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=root) as tmp:
        src = generate_plant_c(tmp, dt=dt, substeps=substeps, name=name)
        digest = source_hash(src, src.with_suffix(".h"), extra=f"{cc or os.environ.get('CC', 'cc')}|{DEFAULT_CFLAGS}")
        lib = root / f"{name}-{digest[:16]}.so"
        if lib.exists():
            logger.debug("reusing %s", lib)
            return lib
        part = root / f".{lib.name}.{os.getpid()}.part"
        compile_shared_library([src], part, cc=cc)
        os.replace(part, lib)  # atomic: a concurrent builder never sees half a library
        logger.info("built %s", lib)
    return lib


_REAL_P = ctypes.POINTER(ctypes.c_double)
_INT = ctypes.c_longlong  # casadi_int default


@dataclass
class CompiledPlantStep:
    """ctypes binding of a compiled plant step; ``step(x, u, P) -> (x_next, derived)``.

    Build with :meth:`load`. The returned arrays are views of internal buffers that the next call
    overwrites; copy them to keep them. Use :class:`wmpc_fmi.sim.plant.CasadiPlant` where speed does
    not matter, and this where many steps run from Python or C (about 1 µs a step plus ctypes).

    Attributes:
        path: the shared library.
        name: the C symbol of the step function.
    """

    path: Path
    name: str
    _lib: ctypes.CDLL = field(repr=False)
    _fn: object = field(repr=False)
    _fn_derived: object = field(repr=False)
    _bufs: dict = field(repr=False)

    @classmethod
    def load(cls, path: str | Path, name: str = "plant_step") -> CompiledPlantStep:
        """Bind the library built by :func:`build_plant_library`.

        Raises:
            BuildError: the file is missing or does not export ``name`` / ``name_derived``.
        """
        path = Path(path)
        try:
            lib = ctypes.CDLL(str(path))
            fn = getattr(lib, name)
            fn_d = getattr(lib, f"{name}_derived")
            work = getattr(lib, f"{name}_work")
            work_d = getattr(lib, f"{name}_derived_work")
        except (OSError, AttributeError) as exc:
            raise BuildError(f"{path}: not a plant step library with symbol '{name}': {exc}") from exc
        sizes = []
        for w in (work, work_d):
            sz = [_INT() for _ in range(4)]
            w.restype = ctypes.c_int
            w(*(ctypes.byref(s) for s in sz))
            sizes.append([int(s.value) for s in sz])
        n_arg, n_res, n_iw, n_w = (max(a, b) for a, b in zip(*sizes))
        for f in (fn, fn_d):
            f.restype = ctypes.c_int
            f.argtypes = [ctypes.POINTER(_REAL_P), ctypes.POINTER(_REAL_P), ctypes.POINTER(_INT), _REAL_P, ctypes.c_int]
        bufs = {"x": np.zeros(len(PLANT_STATE_NAMES)), "u": np.zeros(len(PLANT_INPUT_NAMES)),
                "P": np.zeros(len(PLANT_PARAM_NAMES)), "xn": np.zeros(len(PLANT_STATE_NAMES)),
                "d": np.zeros(len(DERIVED_NAMES)), "w": np.zeros(max(n_w, 1)),
                "iw": (_INT * max(n_iw, 1))()}
        arg = (_REAL_P * max(n_arg, 3))(*(bufs[k].ctypes.data_as(_REAL_P) for k in ("x", "u", "P")))
        res = (_REAL_P * max(n_res, 2))(bufs["xn"].ctypes.data_as(_REAL_P), bufs["d"].ctypes.data_as(_REAL_P))
        res_d = (_REAL_P * max(n_res, 1))(bufs["d"].ctypes.data_as(_REAL_P))
        bufs.update(arg=arg, res=res, res_d=res_d, w_p=bufs["w"].ctypes.data_as(_REAL_P))
        return cls(path, name, lib, fn, fn_d, bufs)

    def step(self, x, u, P) -> tuple[np.ndarray, np.ndarray]:
        """One plant step.

        Args:
            x: ``(7,)`` state [SI] in :data:`PLANT_STATE_NAMES` order.
            u: ``(2,)`` input ``[a m/s^2, delta_dot rad/s]``.
            P: ``(18,)`` parameters in :data:`PLANT_PARAM_NAMES` order.

        Returns:
            ``(x_next (7,), derived (6,))`` — views of internal buffers.

        Raises:
            BuildError: the C function returned non-zero.
        """
        b = self._bufs
        b["x"][:] = x
        b["u"][:] = u
        b["P"][:] = P
        if self._fn(b["arg"], b["res"], b["iw"], b["w_p"], 0):
            raise BuildError(f"{self.name}() returned an error")
        return b["xn"], b["d"]

    __call__ = step

    def derived(self, x, u, P) -> np.ndarray:
        """:data:`DERIVED_NAMES` at state ``x`` (view of an internal buffer)."""
        b = self._bufs
        b["x"][:] = x
        b["u"][:] = u
        b["P"][:] = P
        if self._fn_derived(b["arg"], b["res_d"], b["iw"], b["w_p"], 0):
            raise BuildError(f"{self.name}_derived() returned an error")
        return b["d"]
