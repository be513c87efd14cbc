"""A plant that is an FMI 2.0 co-simulation FMU, stepped through fmpy's low-level ``FMU2Slave`` API.

:class:`FmuPlant` runs the project's own ``VehiclePlant.fmu`` (built and cached on first use) or any
FMI 2.0 co-simulation FMU that a :class:`PlantMapping` (YAML, ``--plant-map MAP.yaml``) ties to the
controller's signals. Every FMI call goes through one checked choke point (:meth:`FmuPlant._call`)
that turns a failing status into :class:`~wmpc_fmi.errors.FmuError` with the FMU's own log message.

Use :class:`wmpc_fmi.sim.plant.CasadiPlant` where no FMU is involved: it is the same model in process.

Mapping file format (all values SI on the controller side)::

    fmu: MyPlant.fmu              # optional, relative to the mapping file
    inputs:                        # required: a [m/s^2], delta_dot [rad/s]
      a: {name: accel_cmd}
      delta_dot: {name: steer_rate_deg, scale: 0.0174532925199433}
    outputs:                       # required: x, y, psi, v_lon, v_lat, r, delta; optional: derived signals
      v_lat: {name: speed_right_kmh, scale: 0.277777777777778, sign: -1}
      ...
    initial:                       # state -> FMU parameter/input set at reset; x, y, psi, v_lon required
      x: {name: pos_east_0}
    parameters:                    # optional: vehicle parameter (PLANT_PARAM_NAMES) -> FMU parameter
      m: {name: vehicle_mass}

For every entry ``controller value = sign * scale * FMU value + offset`` (``scale > 0``, ``sign`` ±1,
defaults 1, 1, 0), in both directions.
"""

from __future__ import annotations

import ctypes
import itertools
import logging
import math
import shutil
import weakref
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..common.files import read_yaml_mapping
from ..errors import ConfigError, FmuError
from ..vehicle import (
    DERIVED_NAMES,
    PLANT_INPUT_NAMES,
    PLANT_PARAM_NAMES,
    PLANT_STATE_NAMES,
    VehicleParams,
    param_vector,
)

logger = logging.getLogger(__name__)

SECTIONS = ("inputs", "outputs", "initial", "parameters")
REQUIRED = {"inputs": PLANT_INPUT_NAMES, "outputs": PLANT_STATE_NAMES, "initial": ("x", "y", "psi", "v_lon"),
            "parameters": ()}
ALLOWED = {"inputs": PLANT_INPUT_NAMES, "outputs": PLANT_STATE_NAMES + DERIVED_NAMES, "initial": PLANT_STATE_NAMES,
           "parameters": PLANT_PARAM_NAMES}
_CAUSALITY = {"inputs": ("input",), "outputs": ("output", "local"), "initial": ("parameter", "input"),
              "parameters": ("parameter",)}
_STATUS = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")


@dataclass(frozen=True)
class SignalMap:
    """One controller signal ↔ one FMU variable: ``si = sign * scale * fmu + offset``."""

    name: str
    scale: float = 1.0
    offset: float = 0.0
    sign: int = 1

    @property
    def gain(self) -> float:
        return self.sign * self.scale

    def to_si(self, fmu_value: float) -> float:
        return self.gain * fmu_value + self.offset

    def to_fmu(self, si_value: float) -> float:
        return (si_value - self.offset) / self.gain


@dataclass(frozen=True)
class PlantMapping:
    """How an FMU's variables stand for the plant's signals. Load with :meth:`load` or :meth:`from_dict`.

    Attributes:
        inputs: ``{"a" | "delta_dot": SignalMap}``.
        outputs: ``{state or derived name: SignalMap}``.
        initial: ``{state name: SignalMap}`` set before initialisation at every reset.
        parameters: ``{PLANT_PARAM_NAMES entry: SignalMap}`` set from the vehicle at every reset.
        fmu: the FMU file named in the mapping, if any.
        source: where the mapping came from (for messages).
    """

    inputs: Mapping[str, SignalMap]
    outputs: Mapping[str, SignalMap]
    initial: Mapping[str, SignalMap]
    parameters: Mapping[str, SignalMap] = field(default_factory=dict)
    fmu: Path | None = None
    source: str = "<mapping>"

    @classmethod
    def load(cls, path: str | Path) -> PlantMapping:
        """Read a mapping YAML (see the module docstring).

        Raises:
            ConfigError: unreadable file, or every problem of its structure at once.
        """
        path = Path(path)
        return cls.from_dict(read_yaml_mapping(path, "plant mapping"), source=str(path), base=path.parent)

    @classmethod
    def from_dict(cls, raw, source: str = "<mapping>", base: Path | None = None) -> PlantMapping:
        """Build from a parsed mapping; checks structure (not the FMU — see :meth:`validate`).

        Raises:
            ConfigError: listing every problem (unknown section/signal/field, bad scale or sign,
                missing required signal).
        """
        problems: list[str] = []
        if not isinstance(raw, dict):
            raise ConfigError(f"{source}: plant mapping must be a mapping with sections {list(SECTIONS)}")
        for k in set(raw) - {*SECTIONS, "fmu"}:
            problems.append(f"unknown section '{k}' (valid: fmu, {', '.join(SECTIONS)})")
        out: dict[str, dict[str, SignalMap]] = {}
        for sec in SECTIONS:
            entries = raw.get(sec) or {}
            if not isinstance(entries, dict):
                problems.append(f"{sec}: must be a mapping of signal -> {{name, scale, offset, sign}}")
                entries = {}
            out[sec] = {}
            for sig, spec in entries.items():
                where = f"{sec}.{sig}"
                if sig not in ALLOWED[sec]:
                    problems.append(f"{where}: unknown signal (valid: {', '.join(ALLOWED[sec])})")
                    continue
                if isinstance(spec, str):
                    spec = {"name": spec}
                if not isinstance(spec, dict) or not isinstance(spec.get("name"), str):
                    problems.append(f"{where}: needs 'name' (the FMU variable)")
                    continue
                for f in set(spec) - {"name", "scale", "offset", "sign"}:
                    problems.append(f"{where}.{f}: unknown field (valid: name, scale, offset, sign)")
                try:
                    scale, offset = float(spec.get("scale", 1.0)), float(spec.get("offset", 0.0))
                except (TypeError, ValueError):
                    problems.append(f"{where}: scale and offset must be numbers, got {spec}")
                    continue
                sign = spec.get("sign", 1)
                if not (math.isfinite(scale) and scale > 0):
                    problems.append(f"{where}.scale = {scale!r} must be finite and > 0 (use sign for -1)")
                if not math.isfinite(offset):
                    problems.append(f"{where}.offset = {offset!r} must be finite")
                if sign not in (1, -1):
                    problems.append(f"{where}.sign = {sign!r} must be 1 or -1")
                out[sec][sig] = SignalMap(spec["name"], scale, offset, int(sign) if sign in (1, -1) else 1)
            for sig in REQUIRED[sec]:
                if sig not in entries:
                    problems.append(f"{sec}.{sig}: required signal is not mapped")
        if problems:
            raise ConfigError(f"{source}: invalid plant mapping ({len(problems)} problems):\n  - " + "\n  - ".join(problems))
        fmu = raw.get("fmu")
        fmu_path = None if fmu is None else (Path(base or ".") / str(fmu))
        return cls(out["inputs"], out["outputs"], out["initial"], out["parameters"], fmu_path, source)

    def validate(self, model_description, fmu_name: str = "FMU") -> None:
        """Check the mapping against an FMU's model description (``fmpy.read_model_description``).

        Raises:
            ConfigError: listing every problem (not an FMI 2.0 co-simulation FMU, missing variable,
                not a Real, wrong causality).
        """
        md = model_description
        problems: list[str] = []
        if not str(md.fmiVersion).startswith("2."):
            problems.append(f"{fmu_name} is FMI {md.fmiVersion}; only FMI 2.0 is supported")
        if md.coSimulation is None:
            problems.append(f"{fmu_name} has no CoSimulation interface")
        by_name = {v.name: v for v in md.modelVariables}
        for sec in SECTIONS:
            for sig, m in getattr(self, sec).items():
                v = by_name.get(m.name)
                if v is None:
                    problems.append(f"{sec}.{sig}: variable '{m.name}' is not in {fmu_name}")
                    continue
                if v.type != "Real":
                    problems.append(f"{sec}.{sig}: variable '{m.name}' is {v.type}, expected Real")
                if v.causality not in _CAUSALITY[sec]:
                    problems.append(f"{sec}.{sig}: variable '{m.name}' has causality '{v.causality}', "
                                    f"expected {' or '.join(_CAUSALITY[sec])}")
        if problems:
            raise ConfigError(f"{self.source}: plant mapping does not fit {fmu_name} ({len(problems)} problems):\n  - "
                              + "\n  - ".join(problems))


def own_fmu_mapping(spec=None) -> PlantMapping:
    """The mapping of the project's own FMU (from ``fmus/variables.yaml``, any variant)."""
    from ..export.fmu import fmu_spec  # the FMU layout is defined with the FMU build

    spec = spec or fmu_spec()

    def sm(v):
        return SignalMap(v.name, abs(v.factor), v.offset, 1 if v.factor > 0 else -1)

    g = {grp: {v.key: sm(v) for v in spec.variables if v.group == grp} for grp in
         ("inputs", "states", "derived", "parameters", "initial")}
    return PlantMapping(g["inputs"], {**g["states"], **g["derived"]}, g["initial"], g["parameters"],
                        source=f"<{spec.model_name} variables>")


def _perturbation_variables(md):
    """``{group: {key: SignalMap}}`` of the own FMU's perturbation groups (``perturbation``, ``applied``,
    ``measured``), or ``None`` where the FMU lacks any of them (an FMU built before them, or another plant)."""
    from ..export.fmu import PERTURB_GROUPS, fmu_spec

    spec = fmu_spec()
    by_name = {v.name: v for v in md.modelVariables}
    out = {}
    for grp in PERTURB_GROUPS:
        vs = [v for v in spec.variables if v.group == grp]
        if not vs or any(v.name not in by_name for v in vs):
            return None
        out[grp] = {v.key: SignalMap(v.name, abs(v.factor), v.offset, 1 if v.factor > 0 else -1) for v in vs}
    return out


# fmpy's logger proxy (``fmpy.logging.addLoggerProxy``) formats an FMU's printf-style message in C and then calls
# ONE process-wide Python function: each call re-points it, for fmpy's own default callbacks too. A callback per
# plant would leave the proxy pointing at freed memory once that plant is collected, and the next FMU that logs
# through the proxy (any fmpy user in the process) crashes. So there is one module-level callback, made once and
# never freed, and each plant registers under the componentEnvironment it passes to the FMU.
_LOG_ROUTES: dict[int, weakref.ref] = {}
_LOG_ENV = itertools.count(1)
_LOG_CALLBACK = None


def _route_fmu_log(env, instance_name, status, category, message):
    ref = _LOG_ROUTES.get(int(env or 0))
    plant = ref() if ref is not None else None
    if plant is not None:
        plant._on_log(env, instance_name, status, category, message)
        return
    level = logging.ERROR if status >= 3 else logging.WARNING if status >= 1 else logging.DEBUG
    logger.log(level, "[%s] %s", instance_name.decode() if instance_name else "?",
               message.decode("utf-8", "replace") if message else "")


def _log_callback():
    global _LOG_CALLBACK
    if _LOG_CALLBACK is None:
        from fmpy.fmi2 import fmi2CallbackLoggerTYPE

        _LOG_CALLBACK = fmi2CallbackLoggerTYPE(_route_fmu_log)
    return _LOG_CALLBACK


class FmuPlant:
    """The plant as an FMI 2.0 co-simulation FMU (Plant protocol: ``reset`` / ``step`` / ``close``).

    Per step: one ``fmi2SetReal`` of the two inputs, one ``fmi2DoStep``, one ``fmi2GetReal`` of the
    mapped outputs, on preallocated ctypes buffers.

    Args:
        fmu_path: an FMI 2.0 co-simulation FMU; ``None`` uses the mapping's ``fmu`` entry, else builds
            (once, cached — see :func:`wmpc_fmi.export.fmu.cached_fmu`) the project's ``VehiclePlant.fmu``.
        mapping: a :class:`PlantMapping`, a path to a mapping YAML, or ``None`` for the project's own FMU.
        vehicle: vehicle whose parameters are set into the FMU at every reset (mapped parameters only);
            ``None`` keeps the FMU's start values.
        dt: communication step [s].
        instance_name: FMI instance name.
        perturbation: a :class:`~wmpc_fmi.sim.perturb.Perturbation` whose delay, lag and noise the FMU applies
            itself, set into its perturbation parameters at every reset (only the project's own FMU has them:
            :attr:`supports_perturbation`); friction and mass come with ``vehicle``. Usually made by
            :func:`~wmpc_fmi.sim.perturb.perturbed_plant`.

    Attributes:
        x: ``(7,)`` last state [SI].
        derived: ``(6,)`` last :data:`DERIVED_NAMES` [SI], NaN where unmapped.
        applied: ``(2,)`` the command the plant got in the last step (after the FMU's delay and lag; the input
            itself where the FMU has no perturbation parameters).
        measured: ``(7,)`` the measured state (the FMU's ``*_meas``: state plus its seeded noise; ``x`` without).
        time: FMU time [s].

    Raises:
        ConfigError: the mapping is invalid or does not fit the FMU (all problems listed).
        FmuError: the FMU cannot be read, loaded or instantiated.
    """

    def __init__(self, fmu_path: str | Path | None = None, mapping: PlantMapping | str | Path | None = None,
                 vehicle: VehicleParams | None = None, dt: float = 0.02, *, instance_name: str = "plant",
                 perturbation=None):
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions

        if not (math.isfinite(dt) and dt > 0):
            raise ConfigError(f"FmuPlant: dt must be finite and > 0, got {dt!r}")
        self.dt = float(dt)
        if mapping is not None and not isinstance(mapping, PlantMapping):
            mapping = PlantMapping.load(mapping)
        if fmu_path is None:
            fmu_path = mapping.fmu if mapping is not None else None
        if fmu_path is None:
            if mapping is not None:
                raise ConfigError(f"{mapping.source}: no FMU given (pass fmu_path or add 'fmu:' to the mapping)")
            from ..export.fmu import cached_fmu

            fmu_path = cached_fmu()
        self.fmu_path = Path(fmu_path)
        if not self.fmu_path.is_file():
            raise FmuError(f"FMU file not found: {self.fmu_path}")
        try:
            md = read_model_description(str(self.fmu_path))
        except Exception as exc:  # fmpy raises bare Exception for a broken archive or XML
            raise FmuError(f"{self.fmu_path}: cannot read modelDescription.xml: {exc}") from exc
        self.model_description = md
        own = mapping is None
        if mapping is None:
            mapping = own_fmu_mapping()
        mapping.validate(md, fmu_name=self.fmu_path.name)
        self.mapping = mapping
        self.vehicle = vehicle
        pert = _perturbation_variables(md) if own else None
        self.supports_perturbation = pert is not None
        step = md.defaultExperiment.stepSize if md.defaultExperiment else None
        if step and abs(float(step) - self.dt) > 1e-12 and abs(self.dt / float(step) - round(self.dt / float(step))) > 1e-9:
            logger.warning("%s: dt=%g is not a multiple of the FMU's default step %s", self.fmu_path.name, self.dt, step)

        # 1. value references and conversion vectors, in the mapping's order
        vr_of = {v.name: v.valueReference for v in md.modelVariables}
        ins = [mapping.inputs[k] for k in PLANT_INPUT_NAMES]
        outs = list(mapping.outputs.items())
        if pert is not None:  # the applied commands and the measured states, read with the outputs
            outs += [(f"applied.{k}", m) for k, m in pert["applied"].items()]
            outs += [(f"measured.{k}", m) for k, m in pert["measured"].items()]
            self._pt_params = pert["perturbation"]
        self._out_keys = [k for k, _ in outs]
        self._in_vr = (ctypes.c_uint * 2)(*(vr_of[m.name] for m in ins))
        self._in_gain = np.array([m.gain for m in ins])
        self._in_off = np.array([m.offset for m in ins])
        self._out_vr = (ctypes.c_uint * len(outs))(*(vr_of[m.name] for _, m in outs))
        self._out_gain = np.array([m.gain for _, m in outs])
        self._out_off = np.array([m.offset for _, m in outs])
        self._in_buf = (ctypes.c_double * 2)()
        self._in_np = np.frombuffer(self._in_buf, dtype=np.float64)
        self._out_buf = (ctypes.c_double * len(outs))()
        self._out_np = np.frombuffer(self._out_buf, dtype=np.float64)
        self._state_idx = np.array([self._out_keys.index(k) for k in PLANT_STATE_NAMES])
        self._derived_idx = [(i, self._out_keys.index(k)) for i, k in enumerate(DERIVED_NAMES) if k in self._out_keys]
        self._applied_idx = (np.array([self._out_keys.index(f"applied.{k}") for k in PLANT_INPUT_NAMES])
                             if pert is not None else None)
        self._measured_idx = (np.array([self._out_keys.index(f"measured.{k}") for k in PLANT_STATE_NAMES])
                              if pert is not None else None)
        self._vr_of = vr_of
        if perturbation is not None and pert is None:
            raise ConfigError(f"{self.fmu_path.name}: perturbation= needs the project's plant FMU without a mapping "
                              "(this one has no perturbation parameters delay_accel, ..., noise_seed)")
        self.perturbation = perturbation
        self.applied = np.zeros(len(PLANT_INPUT_NAMES))
        self.measured = np.zeros(len(PLANT_STATE_NAMES))

        # 2. load and instantiate, with the FMU's log going to Python logging
        self._unzip = extract(str(self.fmu_path))
        self.log: list[tuple[int, str]] = []
        self._callbacks = fmi2CallbackFunctions()
        self._log_env = next(_LOG_ENV)
        _LOG_ROUTES[self._log_env] = weakref.ref(self)
        self._callbacks.componentEnvironment = self._log_env
        self._callbacks.logger = _log_callback()  # one for the process (see _LOG_ROUTES)
        from fmpy import calloc, free
        from fmpy.fmi2 import fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE

        self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        try:
            from fmpy.logging import addLoggerProxy

            addLoggerProxy(ctypes.byref(self._callbacks))  # formats the printf-style message in C
        except Exception as exc:  # optional native helper of fmpy
            logger.debug("fmpy logger proxy unavailable (%s); FMU messages are unformatted", exc)
        try:
            self._slave = FMU2Slave(guid=md.guid, unzipDirectory=self._unzip,
                                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName=instance_name)
            self._slave.instantiate(callbacks=self._callbacks)
        except Exception as exc:  # fmpy raises bare Exception for load/instantiate failures
            shutil.rmtree(self._unzip, ignore_errors=True)
            raise FmuError(f"{self.fmu_path}: cannot load/instantiate: {exc} {self._last_log()}") from exc
        self._c = self._slave.component
        s = self._slave
        self._set_real, self._do_step, self._get_real = s.fmi2SetReal, s.fmi2DoStep, s.fmi2GetReal
        self._k = 0
        self._stepping = False
        self.x = np.zeros(len(PLANT_STATE_NAMES))
        self.derived = np.full(len(DERIVED_NAMES), np.nan)
        self.reset(np.zeros(len(PLANT_STATE_NAMES)))

    # -- the choke point for every FMI call
    def _on_log(self, env, instance_name, status, category, message):
        text = message.decode("utf-8", "replace") if message else ""
        self.log.append((int(status), text))
        del self.log[:-50]
        level = logging.ERROR if status >= 3 else logging.WARNING if status >= 1 else logging.DEBUG
        logger.log(level, "[%s] %s", instance_name.decode() if instance_name else "?", text)

    def _last_log(self) -> str:
        return f"(FMU says: {self.log[-1][1]})" if self.log else ""

    def _call(self, fn, *args) -> int:
        """Call an fmpy ``fmi2*`` function; raise :class:`FmuError` for a status above warning."""
        from fmpy.fmi1 import FMICallException

        try:
            status = fn(*args)
        except FMICallException as exc:
            name = _STATUS[exc.status] if 0 <= exc.status < len(_STATUS) else str(exc.status)
            raise FmuError(f"{self.fmu_path.name}: {exc.function} returned fmi2{name} {self._last_log()}") from None
        if status == 1:
            logger.warning("%s: %s returned fmi2Warning %s", self.fmu_path.name, getattr(fn, "__name__", fn),
                           self._last_log())
        return status

    def _set_named(self, values: dict[str, float]) -> None:
        names = list(values)
        vr = (ctypes.c_uint * len(names))(*(self._vr_of[n] for n in names))
        val = (ctypes.c_double * len(names))(*(values[n] for n in names))
        self._call(self._slave.fmi2SetReal, self._c, vr, len(names), val)

    def _read(self) -> np.ndarray:
        self._call(self._get_real, self._c, self._out_vr, len(self._out_vr), self._out_buf)
        y = self._out_np * self._out_gain + self._out_off
        self.x = y[self._state_idx]
        for i, j in self._derived_idx:
            self.derived[i] = y[j]
        if self._applied_idx is not None:
            self.applied = y[self._applied_idx]
            self.measured = y[self._measured_idx]
        else:
            self.measured = self.x
        return self.x

    def reset(self, x0, a0: float = 0.0) -> None:
        """Restart at state ``x0`` and time 0 (``fmi2Reset``, parameters, initial states, initialisation).

        Args:
            x0: ``(7,)`` state [SI] = [x, y, psi, v_lon, v_lat, r, delta].
            a0: the acceleration the FMU's actuators hold before the first command (with :attr:`perturbation`).

        Raises:
            ConfigError: ``x0`` has a non-zero entry whose initial value the mapping cannot set.
            FmuError: an FMI call failed (e.g. a parameter the FMU refuses).
        """
        x0 = np.asarray(x0, float).reshape(len(PLANT_STATE_NAMES))
        if not np.all(np.isfinite(x0)):
            raise FmuError(f"{self.fmu_path.name}: reset: x0 must be finite, got {x0.tolist()}")
        unset = [k for k, v in zip(PLANT_STATE_NAMES, x0) if v != 0.0 and k not in self.mapping.initial]
        if unset:
            raise ConfigError(f"{self.mapping.source}: reset to x0 needs 'initial' entries for {unset}")
        s = self._slave
        if self._stepping:
            self._call(s.fmi2Reset, self._c)
        self._stepping = False
        self._call(s.fmi2SetupExperiment, self._c, 0, 0.0, 0.0, 0, 0.0)
        values = {}
        if self.vehicle is not None:
            P = dict(zip(PLANT_PARAM_NAMES, param_vector(self.vehicle)))
            values.update({m.name: m.to_fmu(P[k]) for k, m in self.mapping.parameters.items()})
        values.update({m.name: m.to_fmu(v) for k, v in zip(PLANT_STATE_NAMES, x0)
                       if (m := self.mapping.initial.get(k)) is not None})
        values.update({m.name: m.to_fmu(0.0) for m in self.mapping.inputs.values()})
        if self.supports_perturbation:  # always set: a plant reused without a perturbation is the plain one again
            from .perturb import Perturbation

            pv = (self.perturbation or Perturbation()).fmu_parameters(a0 if self.perturbation is not None else 0.0)
            values.update({m.name: m.to_fmu(pv[k]) for k, m in self._pt_params.items()})
        self._set_named(values)
        self._call(s.fmi2EnterInitializationMode, self._c)
        self._call(s.fmi2ExitInitializationMode, self._c)
        self._stepping = True
        self._k = 0
        self.time = 0.0
        self._read()

    def step(self, u) -> np.ndarray:
        """Advance one ``dt`` with input ``u`` held.

        Args:
            u: ``(2,)`` = [a m/s^2, delta_dot rad/s].

        Returns:
            ``(7,)`` state [SI] after the step.

        Raises:
            FmuError: the FMU refused the input (e.g. NaN) or the step.
        """
        self._in_np[:] = u
        self._in_np -= self._in_off
        self._in_np /= self._in_gain
        self._call(self._set_real, self._c, self._in_vr, 2, self._in_buf)
        self._call(self._do_step, self._c, self._k * self.dt, self.dt, 1)
        self._k += 1
        self.time = self._k * self.dt
        x = self._read().copy()
        if self._applied_idx is None:
            self.applied = np.array(u, float)
        return x

    def get_state(self):
        """An opaque FMU state (``fmi2GetFMUstate``) to return to with :meth:`set_state`."""
        return self._slave.getFMUstate(), self._k, self.x.copy(), self.derived.copy()

    def set_state(self, state) -> None:
        """Return to a state taken with :meth:`get_state` (``fmi2SetFMUstate``)."""
        fmu_state, k, x, d = state
        self._call(self._slave.fmi2SetFMUstate, self._c, fmu_state)
        self._k, self.time = k, k * self.dt
        self.x, self.derived = x.copy(), d.copy()

    def free_state(self, state) -> None:
        """Release a state taken with :meth:`get_state` (``fmi2FreeFMUstate``)."""
        self._slave.freeFMUstate(state[0])

    def close(self) -> None:
        """Terminate, free the instance and delete the extracted files (idempotent)."""
        if getattr(self, "_slave", None) is None:
            return
        try:
            if self._stepping:
                self._call(self._slave.fmi2Terminate, self._c)
        except FmuError as exc:
            logger.warning("%s", exc)
        finally:
            self._slave.freeInstance()
            self._slave = None
            _LOG_ROUTES.pop(self._log_env, None)
            shutil.rmtree(self._unzip, ignore_errors=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __del__(self):
        try:
            self.close()
        except Exception:  # interpreter shutdown
            pass
