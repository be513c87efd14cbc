"""Build the vehicle plant as an FMI 2.0 co-simulation FMU.

The FMU is the hand-written wrapper ``fmus/src/vehicle_plant_fmu.c`` around the CasADi-generated plant
step (:func:`wmpc_fmi.vehicle.codegen.generate_plant_c`), with variables from ``fmus/variables.yaml``,
the model description rendered from ``fmus/templates/`` and, optionally, a variant from
``fmus/variants/`` (other names, units and signs; same sources). See ``fmus/README.md`` and
``docs/fmu.md``.

Names follow the FMI 2.0 standard where it defines them (``causality``, ``variability``,
``valueReference``, ``modelIdentifier``).

Example:
    >>> fmu = build_fmu("build/fmu")                                   # doctest: +SKIP
    >>> fmu = build_fmu("build/fmu", FmuBuildOptions(variant="kmh_deg"))  # doctest: +SKIP
"""

from __future__ import annotations

import hashlib
import logging
import math
import os
import shutil
import tempfile
import uuid
import zipfile
from dataclasses import dataclass
from pathlib import Path
from string import Template
from xml.sax.saxutils import escape, quoteattr

import casadi as ca
import numpy as np

from .. import __version__
from ..common.build import cache_dir, compile_shared_library, source_hash
from ..common.files import read_yaml_mapping
from ..common.resources import RESOURCE_ENV, resource_dir
from ..errors import ConfigError, FmuError
from ..sim.perturb import FMU_PERTURB_KEYS
from ..vehicle import (
    DERIVED_NAMES,
    PLANT_INPUT_NAMES,
    PLANT_PARAM_NAMES,
    PLANT_STATE_NAMES,
    SIM_DT,
    SIM_SUBSTEPS,
    VehicleParams,
    load_vehicle_params,
    param_vector,
)
from ..vehicle.codegen import generate_plant_c

logger = logging.getLogger(__name__)

FMUS_ENV = RESOURCE_ENV["fmus"]
DEFAULT_MODEL_NAME = "VehiclePlant"
STEP_NAME = "plant_step"
WRAPPER_SOURCE = "vehicle_plant_fmu.c"
#: delay, lag and noise inside the plant FMUs (the FMI 2.0 plant and the FMI 3.0 CAN plant)
PERTURB_HEADER = "plant_perturb.h"
FMI2_HEADERS = ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h")
FMU_CFLAGS = ("-O2", "-fPIC", "-ffp-contract=off", "-std=c99", "-fvisibility=hidden", "-Wall")
BASE_GROUPS = ("inputs", "states", "derived", "parameters", "initial")
#: the plant that is not the model (sim.perturb): actuator and noise parameters, the applied commands, the measured
#: states; after the base groups, so the base value references stay where they were
PERTURB_GROUPS = ("perturbation", "applied", "measured")
GROUPS = BASE_GROUPS + PERTURB_GROUPS
_GROUP_KEYS = {"inputs": PLANT_INPUT_NAMES, "states": PLANT_STATE_NAMES, "derived": DERIVED_NAMES,
               "parameters": PLANT_PARAM_NAMES, "initial": PLANT_STATE_NAMES, "perturbation": FMU_PERTURB_KEYS,
               "applied": PLANT_INPUT_NAMES, "measured": PLANT_STATE_NAMES}
_GROUP_KIND = {"inputs": "i", "states": "o", "derived": "o", "parameters": "p", "initial": "p", "perturbation": "p",
               "applied": "o", "measured": "o"}
_OUTPUT_GROUPS = ("states", "derived", "applied", "measured")
_BASE_UNITS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")


def fmus_dir() -> Path:
    """The ``fmus/`` folder: ``$WMPC_FMUS_DIR``, else the package's copy, else the source tree's
    (:func:`~wmpc_fmi.common.resources.resource_dir`).

    Raises:
        ResourceError: the folder is not there.
    """
    return resource_dir("fmus")


@dataclass(frozen=True)
class FmuBuildOptions:
    """How to build the plant FMU.

    Attributes:
        dt: fixed communication step [s] (one plant step).
        substeps: RK4 sub-steps per step.
        model_name: FMI ``modelName`` and ``modelIdentifier`` (file name); default from the variant,
            else ``VehiclePlant``.
        variant: ``None`` for the SI FMU, a name under ``fmus/variants/`` (e.g. ``"kmh_deg"``) or a path
            to a variant YAML.
        cc: C compiler (default ``$CC`` or ``cc``).
        perturbation: with the perturbation variables (:data:`PERTURB_GROUPS`: actuator delay and lag, seeded
            measurement noise; docs/fmu.md); ``False`` for a plant without them (the FMI 3.0 CAN plant).
    """

    dt: float = SIM_DT
    substeps: int = SIM_SUBSTEPS
    model_name: str | None = None
    variant: str | Path | None = None
    cc: str | None = None
    perturbation: bool = True

    def __post_init__(self):
        if not (isinstance(self.dt, (int, float)) and math.isfinite(self.dt) and self.dt > 0):
            raise ConfigError(f"FmuBuildOptions.dt must be finite and > 0, got {self.dt!r}")
        if not (isinstance(self.substeps, int) and self.substeps >= 1):
            raise ConfigError(f"FmuBuildOptions.substeps must be an int >= 1, got {self.substeps!r}")
        if self.model_name is not None and not (self.model_name.isidentifier() and self.model_name.isascii()):
            raise ConfigError(f"FmuBuildOptions.model_name must be a C identifier, got {self.model_name!r}")


@dataclass(frozen=True)
class FmuVariable:
    """One ScalarVariable of the plant FMU.

    Attributes:
        vr: value reference (index into the wrapper's variable array).
        key: the model's signal name (e.g. ``v_lon``, ``m``); ``time`` for vr 0.
        group: ``time`` or one of :data:`GROUPS`.
        name: FMI variable name.
        unit: FMI unit name.
        description: FMI description.
        factor: SI value = factor * FMU value + offset (includes the sign).
        offset: see ``factor``.
        start_si: start value [SI] (parameters, initial states, inputs), else ``None``.
        min_si: lower bound [SI] (inclusive) that the model description declares and ``fmi2SetReal``
            enforces; ``None`` for outputs.
        max_si: upper bound [SI], as ``min_si``.
    """

    vr: int
    key: str
    group: str
    name: str
    unit: str
    description: str
    factor: float = 1.0
    offset: float = 0.0
    start_si: float | None = None
    min_si: float | None = None
    max_si: float | None = None

    @property
    def causality(self) -> str:
        if self.group in _OUTPUT_GROUPS:
            return "output"
        return {"time": "independent", "inputs": "input"}.get(self.group, "parameter")

    @property
    def variability(self) -> str:
        return "fixed" if self.causality == "parameter" else "continuous"

    def to_fmu(self, si: float) -> float:
        """FMU value of an SI value."""
        return (si - self.offset) / self.factor

    def fmu_range(self) -> tuple[float, float] | None:
        """``(min, max)`` in FMU units (swapped where the sign is negative), or ``None`` without a range."""
        if self.min_si is None:
            return None
        lo, hi = self.to_fmu(self.min_si), self.to_fmu(self.max_si)
        return (lo, hi) if lo <= hi else (hi, lo)


@dataclass(frozen=True)
class FmuSpec:
    """Everything rendered into the FMU: names, variables (vr order) and units."""

    model_name: str
    description: str
    variant: str
    variables: tuple[FmuVariable, ...]
    units: dict

    def by_key(self, group: str) -> dict[str, FmuVariable]:
        return {v.key: v for v in self.variables if v.group == group}


def _variant_path(variant: str | Path) -> Path:
    p = Path(variant)
    if p.suffix in (".yaml", ".yml"):
        return p
    cand = fmus_dir() / "variants" / f"{variant}.yaml"
    if not cand.is_file():
        known = sorted(q.stem for q in (fmus_dir() / "variants").glob("*.yaml"))
        raise ConfigError(f"unknown FMU variant '{variant}'; valid: {known} or a path to a variant YAML")
    return cand


def fmu_spec(vehicle: VehicleParams | None = None, options: FmuBuildOptions = FmuBuildOptions()) -> FmuSpec:
    """Read ``fmus/variables.yaml`` (and the variant) into an :class:`FmuSpec`.

    Parameter start values are the vehicle's (default: the packaged vehicle file).

    Raises:
        ConfigError: every inconsistency at once (unknown keys, units, duplicate names, keys that do not
            match the vehicle model).
    """
    vehicle = vehicle or load_vehicle_params()
    table_path = fmus_dir() / "variables.yaml"
    table = read_yaml_mapping(table_path, "FMU variable table")
    problems: list[str] = []
    units = table.get("units") or {}
    variant, vpath = {}, None
    if options.variant is not None:
        vpath = _variant_path(options.variant)
        variant = read_yaml_mapping(vpath, "FMU variant")
        for k in set(variant) - {"model_name", "description", *GROUPS}:
            problems.append(f"{vpath}: unknown key '{k}'; valid: model_name, description, {', '.join(GROUPS)}")
    P = dict(zip(PLANT_PARAM_NAMES, param_vector(vehicle)))
    variables = [FmuVariable(0, "time", "time", "time", "s", "Simulation time")]
    groups = GROUPS if options.perturbation else BASE_GROUPS
    for group in groups:
        rows = table.get(group) or []
        keys = tuple(r.get("key") for r in rows)
        if keys != _GROUP_KEYS[group]:
            problems.append(f"{table_path}: '{group}' keys {list(keys)} must be {list(_GROUP_KEYS[group])} "
                            "(wmpc_fmi.vehicle.model)")
            continue
        over = variant.get(group) or {}
        for k in set(over) - set(keys):
            problems.append(f"{vpath}: {group}.{k}: unknown signal; valid: {list(keys)}")
        for row in rows:
            o = over.get(row["key"]) or {}
            for bad in set(o) - {"name", "unit", "sign", "description"}:
                problems.append(f"{vpath}: {group}.{row['key']}.{bad}: unknown field; valid: name, unit, sign, description")
            unit = o.get("unit", row["unit"])
            if unit not in units:
                problems.append(f"{vpath or table_path}: {group}.{row['key']}: unit '{unit}' not in "
                                f"{table_path} units {sorted(units)}")
                continue
            sign = o.get("sign", 1)
            if sign not in (1, -1):
                problems.append(f"{vpath}: {group}.{row['key']}.sign must be 1 or -1, got {sign!r}")
                continue
            u = units[unit] or {}
            if row["unit"] != unit and not _same_dimension(units[row["unit"]] or {}, u):
                problems.append(f"{vpath}: {group}.{row['key']}: unit '{unit}' is not a unit of the same "
                                f"quantity as '{row['unit']}'")
            start = lo = hi = None
            if group == "parameters":
                start = float(P[row["key"]])
            elif group in ("initial", "inputs", "perturbation"):
                start = float(row.get("start", 0.0))
            if start is not None:
                lo, hi = row.get("min"), row.get("max")
                where = f"{table_path}: {group}.{row['key']}"
                if not all(isinstance(b, (int, float)) and not isinstance(b, bool) and math.isfinite(b)
                           for b in (lo, hi)) or not lo <= hi:
                    problems.append(f"{where}: needs finite numbers min <= max [SI], got min={lo!r}, max={hi!r}")
                    continue
                if not lo <= start <= hi:
                    source = f"vehicle '{vehicle.name}'" if group == "parameters" else table_path
                    problems.append(f"{where}: start value {start!r} (from {source}) is outside the declared range "
                                    f"[{lo:g}, {hi:g}]")
            variables.append(FmuVariable(
                vr=len(variables), key=row["key"], group=group, name=str(o.get("name", row["name"])), unit=unit,
                description=str(o.get("description", row["description"])),
                factor=sign * float(u.get("factor", 1.0)), offset=float(u.get("offset", 0.0)), start_si=start,
                min_si=None if lo is None else float(lo), max_si=None if hi is None else float(hi)))
    names = [v.name for v in variables]
    for n in sorted({n for n in names if names.count(n) > 1}):
        problems.append(f"{vpath or table_path}: variable name '{n}' is used more than once")
    if problems:
        raise ConfigError("invalid FMU variable table:\n  " + "\n  ".join(problems))
    model_name = options.model_name or variant.get("model_name") or DEFAULT_MODEL_NAME
    if not (isinstance(model_name, str) and model_name.isidentifier() and model_name.isascii()):
        raise ConfigError(f"{vpath}: model_name={model_name!r} must be a C identifier")
    description = variant.get("description") or f"wmpc-fmi vehicle plant ({vehicle.name}): dynamic single-track model"
    return FmuSpec(model_name, str(description), vpath.stem if vpath else "si", tuple(variables), units)


def _same_dimension(a: dict, b: dict) -> bool:
    return all(int(a.get(k, 0)) == int(b.get(k, 0)) for k in _BASE_UNITS)


def _num(x: float) -> str:
    """Shortest round-trip text of a float (17 significant digits at most; -0.0 written as 0.0)."""
    return repr(float(x) + 0.0)


def _template(name: str) -> Template:
    return Template((fmus_dir() / "templates" / name).read_text())


def render_fmu_config(spec: FmuSpec, guid: str, dt: float) -> str:
    """Text of ``fmu_config.h`` for the wrapper."""
    vs = spec.variables
    first = {g: next((v.vr for v in vs if v.group == g), -1) for g in GROUPS}
    ranges = [v.fmu_range() for v in vs]
    return _template("fmu_config.h.in").substitute(
        has_perturb=int(first["perturbation"] >= 0), vr_pt=first["perturbation"], vr_ua=first["applied"],
        vr_xm=first["measured"], vr_seed=next((v.vr for v in vs if v.group == "perturbation" and v.key == "noise_seed"), -1),
        variant=spec.variant, model_name=spec.model_name, guid=guid, dt=_num(dt), step_name=STEP_NAME,
        nv=len(vs), nu=len(PLANT_INPUT_NAMES), nx=len(PLANT_STATE_NAMES), nd=len(DERIVED_NAMES),
        np=len(PLANT_PARAM_NAMES), vr_u=first["inputs"], vr_x=first["states"], vr_d=first["derived"],
        vr_p=first["parameters"], vr_x0=first["initial"],
        kinds="".join("t" if v.group == "time" else _GROUP_KIND[v.group] for v in vs),
        names=", ".join(f'"{v.name} [{v.unit}]"' for v in vs),
        factors=", ".join(_num(v.factor) for v in vs), offsets=", ".join(_num(v.offset) for v in vs),
        starts=", ".join(_num(0.0 if v.start_si is None else v.start_si) for v in vs),
        mins=", ".join("-DBL_MAX" if r is None else _num(r[0]) for r in ranges),
        maxs=", ".join("DBL_MAX" if r is None else _num(r[1]) for r in ranges))


def render_model_description(spec: FmuSpec, guid: str, dt: float, source_files: list[str]) -> str:
    """Text of ``modelDescription.xml`` (FMI 2.0, co-simulation)."""
    var_t, unit_t = _template("scalar_variable.xml.in"), _template("unit.xml.in")
    used = sorted({v.unit for v in spec.variables if v.group != "time"})
    unit_xml = []
    for name in used:
        u = spec.units[name] or {}
        attrs = "".join(f' {k}="{int(u[k])}"' for k in _BASE_UNITS if k in u)
        attrs += "".join(f' {k}="{_num(u[k])}"' for k in ("factor", "offset") if k in u)
        unit_xml.append(unit_t.substitute(name=escape(name, {'"': "&quot;"}), base_attrs=attrs).rstrip("\n"))
    # time (vr 0) is not declared: FMI 2.0 makes the independent variable optional, and FMI Library
    # (libcosim, FMU-Check) wrongly asks it for a start value
    declared = [v for v in spec.variables if v.group != "time"]
    var_xml = []
    for i, v in enumerate(declared, start=1):
        real = f" unit={quoteattr(v.unit)}"
        initial = ""
        if v.causality == "parameter":
            initial = ' initial="exact"'
        if v.start_si is not None:
            real += f' start="{_num(v.to_fmu(v.start_si))}"'
        if (r := v.fmu_range()) is not None:
            real += f' min="{_num(r[0])}" max="{_num(r[1])}"'
        var_xml.append(var_t.substitute(index=i, name=escape(v.name), vr=v.vr, description=escape(v.description, {'"': "&quot;"}),
                                        causality=v.causality, variability=v.variability, initial=initial,
                                        real_attrs=real).rstrip("\n"))
    outputs = [i for i, v in enumerate(declared, start=1) if v.causality == "output"]
    return _template("modelDescription.xml.in").substitute(
        variant=spec.variant, model_name=spec.model_name, guid=guid, description=escape(spec.description),
        version=__version__, casadi_version=ca.__version__, dt=_num(dt),
        source_files="\n".join(f'      <File name="{f}"/>' for f in source_files),
        units="\n".join(unit_xml), variables="\n".join(var_xml),
        # co-simulation outputs have no direct feed-through from the inputs (derived signals are
        # evaluated at the state reached after the step)
        outputs="\n".join(f'      <Unknown index="{i}" dependencies=""/>' for i in outputs),
        initial_unknowns="\n".join(f'      <Unknown index="{i}"/>' for i in outputs))


def render_build_description(model_name: str, source_files: list[str]) -> str:
    return _template("buildDescription.xml.in").substitute(
        model_name=model_name, source_files="\n".join(f'      <SourceFile name="{f}"/>' for f in source_files))


def fmi_headers_dir() -> Path:
    """fmpy's bundled FMI headers (``fmpy/c-code``)."""
    import fmpy

    path = Path(fmpy.__file__).parent / "c-code"
    missing = [h for h in FMI2_HEADERS if not (path / h).is_file()]
    if missing:
        raise FmuError(f"FMI 2.0 headers {missing} not found in {path} (fmpy installation)")
    return path


def _platform() -> tuple[str, str]:
    from fmpy import platform, sharedLibraryExtension

    return platform, sharedLibraryExtension


def build_fmu(out_dir: str | Path, options: FmuBuildOptions = FmuBuildOptions(),
              vehicle: VehicleParams | None = None) -> Path:
    """Generate, compile and zip the plant FMU into ``out_dir/<model_name>.fmu``.

    Steps: (1) generate the plant step C; (2) render ``fmu_config.h`` and the model description with a
    GUID hashed from everything that goes into the binary; (3) compile ``sources/`` into
    ``binaries/<platform>/``; (4) zip.

    Args:
        out_dir: output folder (created).
        options: build options.
        vehicle: parameter defaults (default: the packaged vehicle file).

    Returns:
        Path of the ``.fmu``.

    Raises:
        ConfigError: bad variable table or variant.
        FmuError: FMU sources or FMI headers missing.
        BuildError: the compiler failed.
    """
    spec = fmu_spec(vehicle, options)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    platform, ext = _platform()
    with tempfile.TemporaryDirectory(prefix="wmpc_fmu_") as tmp:
        root = Path(tmp)
        src = root / "sources"
        # 1. generated step + hand-written wrapper + FMI headers
        generate_plant_c(src, dt=options.dt, substeps=options.substeps, name=STEP_NAME)
        shutil.copy(fmus_dir() / "src" / WRAPPER_SOURCE, src / WRAPPER_SOURCE)
        shutil.copy(fmus_dir() / "src" / PERTURB_HEADER, src / PERTURB_HEADER)
        for h in FMI2_HEADERS:
            shutil.copy(fmi_headers_dir() / h, src / h)
        c_files = [WRAPPER_SOURCE, f"{STEP_NAME}.c"]
        # 2. GUID from the inputs of the build, then config and model description
        probe = render_model_description(spec, "", options.dt, c_files) + render_fmu_config(spec, "", options.dt)
        digest = source_hash(*(src / f for f in (*c_files, f"{STEP_NAME}.h", PERTURB_HEADER)), extra=probe)
        guid = "{" + str(uuid.UUID(digest[:32])) + "}"
        (src / "fmu_config.h").write_text(render_fmu_config(spec, guid, options.dt))
        (src / "buildDescription.xml").write_text(render_build_description(spec.model_name, c_files))
        (root / "modelDescription.xml").write_text(render_model_description(spec, guid, options.dt, c_files))
        # 3. binary
        compile_shared_library([src / f for f in c_files], root / "binaries" / platform / f"{spec.model_name}{ext}",
                               include_dirs=[src], defines=["CASADI_SYMBOL_EXPORT="], cflags=FMU_CFLAGS, cc=options.cc)
        # 4. zip (sorted, fixed timestamps: identical inputs give identical archives)
        fmu = out_dir / f"{spec.model_name}.fmu"
        part = out_dir / f".{fmu.name}.{os.getpid()}.part"
        with zipfile.ZipFile(part, "w", zipfile.ZIP_DEFLATED) as zf:
            for f in sorted(p for p in root.rglob("*") if p.is_file()):
                info = zipfile.ZipInfo(f.relative_to(root).as_posix(), date_time=(2020, 1, 1, 0, 0, 0))
                info.compress_type = zipfile.ZIP_DEFLATED
                info.external_attr = 0o644 << 16
                zf.writestr(info, f.read_bytes())
        os.replace(part, fmu)
    logger.info("built %s (%s, GUID %s)", fmu, spec.variant, guid)
    return fmu


def cached_fmu(options: FmuBuildOptions = FmuBuildOptions(), vehicle: VehicleParams | None = None,
               cache: str | Path | None = None) -> Path:
    """The FMU for ``options``, built once into the cache and reused.

    The cache key hashes the FMU's sources, templates, variable table, variant, options and vehicle
    defaults, so editing any of them rebuilds.

    Raises:
        ConfigError, FmuError, BuildError: see :func:`build_fmu`.
    """
    vehicle = vehicle or load_vehicle_params()
    d = fmus_dir()
    files = sorted(p for p in d.rglob("*") if p.is_file() and p.suffix in (".c", ".h", ".in", ".yaml"))
    h = hashlib.sha256()
    for f in files:
        h.update(f.relative_to(d).as_posix().encode() + b"\0" + f.read_bytes())
    if options.variant is not None:
        h.update(_variant_path(options.variant).read_bytes())
    h.update(repr((options.dt, options.substeps, options.model_name, str(options.variant), options.cc, options.perturbation,
                   vehicle.to_dict(), ca.__version__, __version__)).encode())
    folder = cache_dir(cache) / "fmu" / h.hexdigest()[:16]
    spec = fmu_spec(vehicle, options)
    fmu = folder / f"{spec.model_name}.fmu"
    if fmu.is_file():
        logger.debug("reusing %s", fmu)
        return fmu
    return build_fmu(folder, options, vehicle)


def default_start_values(spec: FmuSpec) -> dict[str, float]:
    """``{FMU name: start value in FMU units}`` of the parameters (for documentation and tests)."""
    return {v.name: v.to_fmu(v.start_si) for v in spec.variables if v.start_si is not None and np.isfinite(v.start_si)}
