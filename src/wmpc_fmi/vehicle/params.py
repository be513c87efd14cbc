"""Vehicle parameters: one frozen dataclass tree loaded from one YAML file.

The default file ``wmpc_fmi/data/vehicle_edgar.yaml`` is the single source of vehicle facts; the NMPC
prediction model, the plant, the plant C code and the FMU are all generated from the object built here.

**The vehicle in use.** Everything that builds a controller, a plant or a reference without being handed a
vehicle asks :func:`load_vehicle_params` with no path: that is the file named by ``$WMPC_VEHICLE``
(:data:`VEHICLE_ENV`) when it is set, else the packaged one. :func:`use_vehicle` sets it for a block (the
pipeline's ``vehicle:``); worker processes started inside the block inherit it with the environment (local
pools, a Ray instance started there; a Ray cluster gets it through ``runtime_env``, so the file must be at
the same path on its machines).
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import math
import os
from collections.abc import Iterator
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np
import yaml

from ..errors import ConfigError

DEFAULT_VEHICLE_FILE = "vehicle_edgar.yaml"
#: environment variable naming the vehicle file used where no vehicle is passed (see the module docstring)
VEHICLE_ENV = "WMPC_VEHICLE"


def _check_positive(owner: str, **values: float) -> None:
    bad = [f"{owner}.{k}={v!r}" for k, v in values.items() if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0)]
    if bad:
        raise ConfigError(f"vehicle parameters must be finite and > 0: {', '.join(bad)}")


@dataclass(frozen=True)
class Chassis:
    m: float
    I_z: float
    l_f: float
    l_r: float
    rho: float
    S: float
    c_d: float
    c_roll: float
    g: float = 9.81
    width: float = 1.941
    length: float = 4.973

    def __post_init__(self):
        _check_positive("chassis", m=self.m, I_z=self.I_z, l_f=self.l_f, l_r=self.l_r, rho=self.rho, S=self.S, g=self.g)
        if self.c_d < 0 or self.c_roll < 0:
            raise ConfigError(f"chassis.c_d and chassis.c_roll must be >= 0, got {self.c_d}, {self.c_roll}")

    @property
    def wheelbase(self) -> float:
        return self.l_f + self.l_r

    @property
    def drag_per_mass(self) -> float:
        """Aerodynamic drag over mass, ``0.5 rho S c_d / m`` [1/m]: the deceleration ``drag_per_mass * v^2``."""
        return 0.5 * self.rho * self.S * self.c_d / self.m

    @property
    def roll_decel(self) -> float:
        """Rolling resistance as a deceleration, ``c_roll g`` [m/s^2] (while moving)."""
        return self.c_roll * self.g

    def resistance_decel(self, v: float) -> float:
        """Deceleration [m/s^2] of drag and rolling resistance at speed ``v`` (the terms of
        :func:`wmpc_fmi.vehicle.model.single_track_ode`; ``tanh(v / 0.5)`` for the sign of the rolling term)."""
        return self.drag_per_mass * v * v + self.roll_decel * math.tanh(v / 0.5)

    @property
    def F_zf(self) -> float:
        """Static front axle load [N]."""
        return self.m * self.g * self.l_r / self.wheelbase

    @property
    def F_zr(self) -> float:
        """Static rear axle load [N]."""
        return self.m * self.g * self.l_f / self.wheelbase


@dataclass(frozen=True)
class Tyre:
    B_f: float
    C_f: float
    mu_f: float
    E_f: float
    B_r: float
    C_r: float
    mu_r: float
    E_r: float
    v_slip_min: float = 1.0

    def __post_init__(self):
        _check_positive("tyre", B_f=self.B_f, C_f=self.C_f, mu_f=self.mu_f, B_r=self.B_r, C_r=self.C_r,
                        mu_r=self.mu_r, v_slip_min=self.v_slip_min)


@dataclass(frozen=True)
class Limits:
    delta_max: float
    delta_dot_max: float
    jerk_min: float
    jerk_max: float
    a_min: float
    a_max: float
    v_max: float

    def __post_init__(self):
        _check_positive("limits", delta_max=self.delta_max, delta_dot_max=self.delta_dot_max,
                        jerk_max=self.jerk_max, a_max=self.a_max, v_max=self.v_max)
        if not (self.jerk_min < 0 and self.a_min < 0):
            raise ConfigError(f"limits.jerk_min and limits.a_min must be < 0, got {self.jerk_min}, {self.a_min}")


@dataclass(frozen=True)
class GGV:
    """g-g-v limits, linear in speed between rows.

    Attributes:
        v: ``(n,)`` speeds [m/s], strictly increasing.
        ax_max: ``(n,)`` longitudinal acceleration limits [m/s^2] (> 0).
        ax_min: ``(n,)`` longitudinal deceleration limits [m/s^2] (< 0).
        ay_max: ``(n,)`` lateral acceleration limits [m/s^2] (> 0).
    """

    v: tuple
    ax_max: tuple
    ax_min: tuple
    ay_max: tuple

    def __post_init__(self):
        v = np.asarray(self.v, float)
        if v.ndim != 1 or len(v) < 2 or np.any(np.diff(v) <= 0):
            raise ConfigError(f"ggv: speeds must be >= 2 strictly increasing values, got {list(self.v)}")
        for name in ("ax_max", "ax_min", "ay_max"):
            arr = np.asarray(getattr(self, name), float)
            if arr.shape != v.shape or not np.all(np.isfinite(arr)):
                raise ConfigError(f"ggv: column {name} must have {len(v)} finite values, got {list(arr)}")
        if np.any(np.asarray(self.ax_max) <= 0) or np.any(np.asarray(self.ay_max) <= 0) or np.any(np.asarray(self.ax_min) >= 0):
            raise ConfigError("ggv: need ax_max > 0, ay_max > 0 and ax_min < 0 in every row")

    @classmethod
    def from_rows(cls, rows) -> GGV:
        arr = np.asarray(rows, float)
        if arr.ndim != 2 or arr.shape[1] != 4:
            raise ConfigError(f"ggv: expected rows of (v, ax_max, ax_min, ay_max), got shape {arr.shape}")
        return cls(*(tuple(arr[:, i]) for i in range(4)))

    @classmethod
    def from_csv(cls, path: str | Path) -> GGV:
        """Read a g-g-v CSV with header ``vel_max_mps,ax_max_mps2,ax_min_mps2,ay_max_mps2``."""
        try:
            arr = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
        except (OSError, ValueError) as exc:
            raise ConfigError(f"{path}: cannot read g-g-v table: {exc}") from exc
        return cls.from_rows(arr)

    def _interp(self, name: str, v):
        return np.interp(v, self.v, getattr(self, name))

    def ax_max_at(self, v):
        return self._interp("ax_max", v)

    def ax_min_at(self, v):
        return self._interp("ax_min", v)

    def ay_max_at(self, v):
        return self._interp("ay_max", v)


@dataclass(frozen=True)
class VehicleParams:
    """All vehicle facts. Build with :func:`load_vehicle_params`."""

    name: str
    chassis: Chassis
    tyre: Tyre
    limits: Limits
    ggv: GGV = field(repr=False)

    def replace(self, **chassis_or_tyre) -> VehicleParams:
        """Copy with some chassis or tyre fields changed, e.g. ``p.replace(m=2700.0)``."""
        ch = {k: v for k, v in chassis_or_tyre.items() if k in Chassis.__dataclass_fields__}
        ty = {k: v for k, v in chassis_or_tyre.items() if k in Tyre.__dataclass_fields__}
        unknown = set(chassis_or_tyre) - set(ch) - set(ty)
        if unknown:
            raise ConfigError(f"unknown vehicle parameter(s) {sorted(unknown)}; valid: "
                              f"{sorted(Chassis.__dataclass_fields__) + sorted(Tyre.__dataclass_fields__)}")
        return dataclasses.replace(self, chassis=dataclasses.replace(self.chassis, **ch),
                                   tyre=dataclasses.replace(self.tyre, **ty))

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["ggv"] = [list(r) for r in zip(self.ggv.v, self.ggv.ax_max, self.ggv.ax_min, self.ggv.ay_max)]
        return d


def _number(value, where: str) -> float:
    """``value`` as a finite float (YAML 1.1 reads ``1e3`` as a string: a numeric string is taken).

    Raises:
        ConfigError: ``where`` (file and field), the value and what is valid.
    """
    if isinstance(value, bool) or not isinstance(value, (int, float, str)):
        raise ConfigError(f"{where} = {value!r}: must be a number")
    try:
        v = float(value)
    except ValueError:
        raise ConfigError(f"{where} = {value!r}: must be a number") from None
    if not math.isfinite(v):
        raise ConfigError(f"{where} = {value!r}: must be a finite number")
    return v


def _section(raw: dict, key: str, cls, path) -> object:
    sec = raw.get(key)
    if not isinstance(sec, dict):
        raise ConfigError(f"{path}: missing section '{key}'" if sec is None else
                          f"{path}: section '{key}' = {str(sec)[:60]!r}: must be a mapping of parameters")
    valid = {f.name for f in dataclasses.fields(cls)}
    unknown = set(sec) - valid
    if unknown:
        raise ConfigError(f"{path}: unknown key(s) {sorted(unknown)} in '{key}'; valid: {sorted(valid)}")
    missing = {f.name for f in dataclasses.fields(cls) if f.default is dataclasses.MISSING
               and f.default_factory is dataclasses.MISSING} - set(sec)
    if missing:
        raise ConfigError(f"{path}: section '{key}' lacks {sorted(missing)}")
    values = {k: _number(v, f"{path}: {key}.{k}") for k, v in sec.items()}
    try:
        return cls(**values)
    except ConfigError as exc:
        raise ConfigError(f"{path}: {key}: {exc}") from exc


def _ggv_rows(rows, path) -> list:
    """The ``ggv`` rows as lists of 4 finite numbers (``v, ax_max, ax_min, ay_max``)."""
    if not isinstance(rows, list) or len(rows) < 2:
        raise ConfigError(f"{path}: ggv = {str(rows)[:60]}: must be a list of >= 2 rows [v, ax_max, ax_min, ay_max]")
    out = []
    for i, row in enumerate(rows):
        if not isinstance(row, list) or len(row) != 4:
            raise ConfigError(f"{path}: ggv[{i}] = {row!r}: must be 4 numbers [v, ax_max, ax_min, ay_max]")
        out.append([_number(v, f"{path}: ggv[{i}][{j}]") for j, v in enumerate(row)])
    return out


def load_vehicle_params(path: str | Path | None = None) -> VehicleParams:
    """Load vehicle parameters from YAML (default: ``$WMPC_VEHICLE``, else the packaged research car).

    Results are cached by the file's text, so the many callers that ask for the vehicle in use are cheap.

    Raises:
        ConfigError: the file cannot be read, or a section or key is missing, unknown, or out of range (the
            message names the file and the field).
    """
    if path is None and os.environ.get(VEHICLE_ENV):
        path = os.environ[VEHICLE_ENV]
    if path is None:
        text = resources.files("wmpc_fmi.data").joinpath(DEFAULT_VEHICLE_FILE).read_text()
        path = f"<package>/{DEFAULT_VEHICLE_FILE}"
    else:
        try:
            text = Path(path).read_text()
        except (OSError, UnicodeDecodeError) as exc:
            raise ConfigError(f"{path}: cannot read vehicle file: {exc}") from exc
    return _parse_vehicle(text, str(path))


def vehicle_in_use() -> str | None:
    """The vehicle file named by ``$WMPC_VEHICLE`` (``None``: the packaged vehicle)."""
    return os.environ.get(VEHICLE_ENV) or None


@contextlib.contextmanager
def use_vehicle(path: str | Path | None) -> Iterator[VehicleParams]:
    """Make ``path`` the vehicle in use for the block (``None``: the packaged vehicle), and its processes.

    The file is loaded (and so checked) first; ``$WMPC_VEHICLE`` is set to its absolute path and restored
    afterwards.

    Yields:
        The vehicle's parameters.

    Raises:
        ConfigError: the file is malformed (see :func:`load_vehicle_params`).
    """
    before = os.environ.get(VEHICLE_ENV)
    if path is None:
        os.environ.pop(VEHICLE_ENV, None)
    else:
        os.environ[VEHICLE_ENV] = str(Path(path).resolve())
    try:
        yield load_vehicle_params()
    finally:
        if before is None:
            os.environ.pop(VEHICLE_ENV, None)
        else:
            os.environ[VEHICLE_ENV] = before


@functools.lru_cache(maxsize=16)
def _parse_vehicle(text: str, path: str) -> VehicleParams:
    try:
        raw = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: the vehicle file is not valid YAML: {' '.join(str(exc).split())}") from exc
    except RecursionError:
        raise ConfigError(f"{path}: nested too deeply to be a vehicle file") from None
    if not isinstance(raw, dict):
        raise ConfigError(f"{path}: expected a mapping at top level, got {type(raw).__name__}")
    unknown = set(raw) - {"name", "chassis", "tyre", "limits", "ggv"}
    if unknown:
        raise ConfigError(f"{path}: unknown top-level key(s) {sorted(unknown)}; valid: chassis, ggv, limits, name, "
                          "tyre")
    sections = {key: _section(raw, key, cls, path) for key, cls in (("chassis", Chassis), ("tyre", Tyre),
                                                                   ("limits", Limits))}
    try:
        ggv = GGV.from_rows(_ggv_rows(raw.get("ggv"), path))
    except ConfigError as exc:
        raise ConfigError(exc if str(exc).startswith(str(path)) else f"{path}: {exc}") from exc
    return VehicleParams(name=str(raw.get("name", Path(str(path)).stem)), ggv=ggv, **sections)
