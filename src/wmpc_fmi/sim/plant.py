"""Plants the closed loop can drive. All offer ``reset(x0)`` / ``step(u)`` / ``close()``.

Backends are named in :data:`PLANT_BACKENDS` and imported only when asked for, so the in-process
plant works without FMI tooling.
"""

from __future__ import annotations

import importlib
from typing import Protocol

import numpy as np

from ..errors import ConfigError
from ..vehicle import SIM_DT, SIM_SUBSTEPS, VehicleParams, load_vehicle_params, param_vector, plant_step_function


class Plant(Protocol):
    """A fixed-step plant: state ``(7,)`` = [x, y, psi, v_lon, v_lat, r, delta], input ``(2,)`` = [a, delta_dot]."""

    dt: float

    def reset(self, x0: np.ndarray) -> None: ...

    def step(self, u: np.ndarray) -> np.ndarray: ...

    def close(self) -> None: ...


class CasadiPlant:
    """The vehicle model's plant step (RK4, 4 sub-steps over 0.02 s), run in process.

    By default the step is the CasADi-generated C that the FMU wraps too (compiled once, cached),
    called through ctypes: about 10 µs a step. ``compiled=False`` evaluates the CasADi function
    instead (no compiler needed, about 170 µs a step).
    """

    def __init__(self, vehicle: VehicleParams | None = None, dt: float = SIM_DT, substeps: int = SIM_SUBSTEPS,
                 compiled: bool = True):
        self.vehicle = vehicle or load_vehicle_params()
        self.dt = dt
        if compiled:
            from ..vehicle.codegen import CompiledPlantStep, build_plant_library

            self._f = CompiledPlantStep.load(build_plant_library(dt=dt, substeps=substeps))
        else:
            f = plant_step_function(dt, substeps)
            self._f = lambda x, u, P: tuple(np.asarray(v).ravel() for v in f(x, u, P))
        self._P = param_vector(self.vehicle)
        self.x = np.zeros(7)
        self.derived = np.zeros(6)

    def reset(self, x0) -> None:
        self.x = np.asarray(x0, float).reshape(7).copy()

    def step(self, u) -> np.ndarray:
        xn, d = self._f(self.x, u, self._P)
        self.x = np.array(xn, dtype=float)
        self.derived = np.array(d, dtype=float)
        return self.x

    def close(self) -> None:
        pass


# name -> (module, class); the FMU backend lives with the FMU code.
PLANT_BACKENDS = {
    "casadi": ("wmpc_fmi.sim.plant", "CasadiPlant"),
    "fmu": ("wmpc_fmi.sim.fmu_plant", "FmuPlant"),
}


def make_plant(name: str = "casadi", **kwargs) -> Plant:
    """Build a plant backend by name (``casadi`` or ``fmu``).

    Raises:
        ConfigError: unknown backend name.
    """
    try:
        module, cls = PLANT_BACKENDS[name]
    except KeyError:
        raise ConfigError(f"unknown plant '{name}'; valid: {sorted(PLANT_BACKENDS)}") from None
    return getattr(importlib.import_module(module), cls)(**kwargs)
