"""The NMPC as a virtual ECU: an FMI 3.0 co-simulation FMU with one FMI-LS-BUS CAN terminal.

:func:`build_controller_fmu` makes ``WmpcController.fmu`` from a catalog:

1. the controller package's C, by :func:`~wmpc_fmi.export.controller.export_controller` (the same RTI
   driver, CasADi model, ``wmpc_controller.c`` and catalog table as ``wmpc export controller``; nothing is
   copied by hand);
2. the frame codec from the DBC (:func:`~wmpc_fmi.export.frames_c.generate_frames_c`: cantools' C
   generator and the E2E checks), the LS-BUS layer (``fmus/lsbus``), the shared FMI 3.0 glue
   (``fmus/fmi3``) and the node's behaviour ``fmus/controller/src/App.c`` (the controller node of
   :mod:`wmpc_fmi.can.nodes` in C) with its ``config.h`` rendered here;
3. the description files (:mod:`wmpc_fmi.export.fmi3_node`) and the variable table
   ``fmus/controller/variables.yaml``; the reference trajectory as ``resources/reference.csv``;
4. one compile into ``binaries/x86_64-linux/``, next to the HPIPM and BLASFEO it links (CasADi's wheel's),
   and the zip; ``sources/`` and ``sources/buildDescription.xml`` let a user rebuild it.

See ``docs/vecu.md``.
"""

from __future__ import annotations

import hashlib
import json
import logging
import shutil
import tempfile
import uuid
from dataclasses import dataclass, fields
from pathlib import Path
from string import Template
from xml.sax.saxutils import quoteattr

from ..can.lsbus import CAN_MIME_TYPE
from ..common.build import CASADI_DIR, compile_shared_library, source_hash
from ..common.files import read_yaml_mapping
from ..common.resources import resource_dir
from ..errors import ConfigError
from ..mpc.catalog import Catalog
from ..vehicle import SIM_DT, load_vehicle_params
from .controller import LIB_SOURCES, MANIFEST, PY_CFLAGS, export_controller, write_reference_csv
from .fmi3_node import (
    build_description,
    copy_glue,
    model_description,
    platform_dir,
    units_xml,
    write_bus_descriptions,
    zip_fmu,
)

log = logging.getLogger(__name__)

MODEL_NAME = "WmpcController"
REFERENCE_FILE = "reference.csv"
FMI2_HEADERS = ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h")
#: the signal-level FMU's variables (fmus/fmi2/fmi2_signals.c): (vr, name, causality, description)
SIGNALS = (
    *((1 + i, n, "input", d) for i, (n, d) in enumerate((
        ("PosX", "VehPosition.PosX [m]"), ("PosY", "VehPosition.PosY [m]"),
        ("Yaw", "VehMotion.Yaw [rad] (wrapped to [-pi, pi) inside, as the frame carries it)"),
        ("VLon", "VehMotion.VLon [m/s]"), ("VLat", "VehMotion.VLat [m/s]"), ("YawRate", "VehDynamics.YawRate [rad/s]"),
        ("SteerAngle", "VehDynamics.SteerAngle [rad]"), ("AccLat", "VehDynamics.AccLat [m/s2]"),
        ("PolicyState", "WeightSelect.PolicyState: 0 a policy's selection (sent), 1 none (the start set drives)"),
        ("SetIndex", "WeightSelect.SetIndex"), ("CatalogHash", "WeightSelect.CatalogHash")))),
    *((20 + i, n, "output", d) for i, (n, d) in enumerate((
        ("CmdMode", "ActuatorCmd.CmdMode"), ("AccelReq", "ActuatorCmd.AccelReq [m/s2]"),
        ("SteerRateReq", "ActuatorCmd.SteerRateReq [rad/s]"), ("StepStatus", "NmpcStatus.StepStatus"),
        ("ActiveSet", "NmpcStatus.ActiveSet"), ("SolveTime", "NmpcStatus.SolveTime [ms]"),
        ("LatDev", "NmpcStatus.LatDev [m]"), ("VelDev", "NmpcStatus.VelDev [m/s]"),
        ("SelectState", "NmpcDiag.SelectState"), ("NodeState", "NmpcDiag.NodeState"),
        ("RejectedFrames", "NmpcDiag.RejectedFrames"), ("Fallbacks", "NmpcDiag.Fallbacks"),
        ("StaleCycles", "NmpcDiag.StaleCycles"), ("PathS", "NmpcDiag.PathS [m]")))),
)
#: C of the node besides the package's and the shared glue: the CAN terminal, its behaviour, the reference reader
NODE_SOURCES = ("lsbus_terminal.c", "App.c", "wmpc_csv.c")
#: flags: the package's Python build (identical numerics to the SIL's controller) + hidden symbols
FMU_CFLAGS = (*PY_CFLAGS, "-fvisibility=hidden", "-DFMI3_NODE_CONFIG=\"config.h\"")
RX_MAX_SIZE = 2048
SOLVER_LIBS = ("libhpipm.so", "libblasfeo.so.0")
TYPES = ("Float64", "Int32", "UInt32", "Boolean", "String", "Binary", "Clock")
#: unit -> (SI base-unit exponents, factor) for the UnitDefinitions
UNITS = {"s": {"s": 1}, "ms": {"s": 1, "factor": 1e-3}, "m": {"m": 1}, "m/s": {"m": 1, "s": -1},
         "m/s2": {"m": 1, "s": -2}, "rad": {"rad": 1}, "rad/s": {"rad": 1, "s": -1}}


@dataclass(frozen=True)
class ControllerFmuOptions:
    """How to build the controller vECU FMU.

    Attributes:
        track: track whose reference becomes ``resources/reference.csv`` (built-in name or file);
            the ``reference_file`` parameter may name another at run time.
        track_options: ``usage_lat``/``usage_lon`` of its speed profile (default: the catalog's, else the track's).
        profile: loop profile (default: the catalog's, as ``wmpc export controller``).
        model_name: ``modelIdentifier`` and file name.
        binary: compile the binary for this machine (``False``: a source-only FMU).
        targets: cross targets to build binaries for as well (``"aarch64-linux-gnu"``: ``binaries/aarch64-linux``,
            with the cross compiler and the target's HPIPM/BLASFEO as ``wmpc export controller --target`` uses).
        fmi_version: 3 (the LS-BUS CAN node) or 2: the same node at signal level (``fmus/fmi2/fmi2_signals.c``:
            the DBC signals as Real inputs/outputs, packed into and out of the node's frames inside the FMU).
    """

    track: str = "oval"
    track_options: dict | None = None
    profile: str | None = None
    model_name: str = MODEL_NAME
    binary: bool = True
    targets: tuple[str, ...] = ()
    fmi_version: int = 3

    def __post_init__(self):
        if not (self.model_name.isidentifier() and self.model_name.isascii()):
            raise ConfigError(f"controller FMU: model_name={self.model_name!r} must be a C identifier")
        from .controller_target import TARGETS

        bad = [t for t in self.targets if t not in TARGETS]
        if bad:
            raise ConfigError(f"controller FMU: targets {bad} unknown; valid: {sorted(TARGETS)}")
        if self.fmi_version not in (2, 3):
            raise ConfigError(f"controller FMU: fmi_version={self.fmi_version!r}; valid: 2, 3")
        if self.fmi_version == 2 and self.targets:
            raise ConfigError("controller FMU: cross targets are built for the FMI 3.0 FMU only")


def load_variables(path: Path | None = None) -> list[dict]:
    """The variable table ``fmus/controller/variables.yaml`` with value references (from 1) and FMI names.

    Raises:
        ConfigError: a row without key/type/causality, an unknown type or a duplicate name.
    """
    path = path or resource_dir("fmus") / "controller" / "variables.yaml"
    rows = read_yaml_mapping(path, "controller FMU variables").get("variables") or []
    out, problems, seen = [], [], set()
    for i, r in enumerate(rows, start=1):
        if not isinstance(r, dict) or not {"key", "type", "causality", "variability"} <= set(r):
            problems.append(f"variables[{i - 1}]: needs key, type, causality, variability: {r!r}")
            continue
        if r["type"] not in TYPES:
            problems.append(f"variables[{i - 1}] {r['key']}: type {r['type']!r}; valid: {list(TYPES)}")
        name = r.get("name", r["key"])
        if name in seen:
            problems.append(f"variables[{i - 1}]: duplicate name {name!r}")
        seen.add(name)
        out.append({**r, "vr": i, "name": name})
    if problems:
        raise ConfigError(f"{path}:\n  " + "\n  ".join(problems))
    return out


def _start_values(catalog: Catalog, model_delay_s: float | None = None) -> dict:
    from ..can.nodes import ControllerOptions

    opts = ControllerOptions()
    delay = model_delay_s if model_delay_s is not None else catalog.assumptions.delay_steps * SIM_DT
    return {**{f.name: getattr(opts, f.name) for f in fields(opts)}, "start_set": int(catalog.default),
            "model_delay_s": float(delay),
            "reference_file": REFERENCE_FILE, "n_sets": len(catalog), "catalog_hash32": catalog.hash32,
            "secoc_key_actuator_cmd": "", "secoc_key_weight_select": "",
            "catalog_hash": catalog.content_hash}


def _variable_xml(v: dict, starts: dict, by_key: dict) -> str:
    attrs = {"name": v["name"], "valueReference": str(v["vr"]), "causality": v["causality"],
             "variability": v["variability"]}
    if v.get("description"):
        attrs["description"] = v["description"]
    t = v["type"]
    if t == "Clock":
        attrs["intervalVariability"] = "triggered"
    if "clocks" in v:
        attrs["clocks"] = str(by_key[v["clocks"]]["vr"])
    if t == "Binary":
        attrs["mimeType"] = CAN_MIME_TYPE
        attrs["maxSize"] = str(RX_MAX_SIZE)
    if v.get("unit"):
        attrs["unit"] = v["unit"]
    for k in ("min", "max"):
        if k in v:
            attrs[k] = repr(v[k]) if t == "Float64" else str(int(v[k]))
    start = v.get("start")
    child = ""
    if start is not None:
        value = starts[v["key"]]
        if t == "String":
            child = f"<Start value={quoteattr(str(value))}/>"
        elif t == "Float64":
            attrs["start"] = repr(float(value))
        else:
            attrs["start"] = str(int(value))
    elif t == "Binary" and v["causality"] == "input":
        child = '<Start value=""/>'
    text = " ".join(f"{k}={quoteattr(str(val))}" for k, val in attrs.items())
    return f"    <{t} {text}/>" if not child else f"    <{t} {text}>{child}</{t}>"


def controller_model_description(variables: list[dict], catalog: Catalog, token: str, model_name: str,
                                 model_delay_s: float | None = None) -> str:
    """``modelDescription.xml`` (FMI 3.0); ``model_delay_s``: the package's delay compensation (default: the
    catalog's assumption)."""
    by_key = {v["key"]: v for v in variables}
    starts = _start_values(catalog, model_delay_s)
    rows = ['    <Float64 name="time" valueReference="0" causality="independent" variability="continuous" '
            'description="simulation time"/>']
    rows += [_variable_xml(v, starts, by_key) for v in variables]
    outputs = [v for v in variables if v["causality"] == "output"]
    structure = [f'    <Output valueReference="{v["vr"]}"/>' for v in outputs]
    structure += [f'    <InitialUnknown valueReference="{v["vr"]}"/>' for v in outputs
                  if v["variability"] != "constant" and v["type"] != "Binary"]
    used = sorted({v["unit"] for v in variables if v.get("unit")})
    bad = [u for u in used if u not in UNITS]
    if bad:
        raise ConfigError(f"controller FMU variables: units {bad} not defined; known: {sorted(UNITS)}")
    return model_description(model_name=model_name, token=token, dt=SIM_DT, variables=rows, structure=structure,
                             description=f"NMPC virtual ECU (catalog {catalog.content_hash[:12]}, {len(catalog)} "
                                         "sets) on an FMI-LS-BUS CAN terminal",
                             units=units_xml({u: UNITS[u] for u in used}))


def signals_model_description(catalog: Catalog, token: str, model_name: str, sources: list[str],
                              model_delay_s: float | None = None) -> str:
    """``modelDescription.xml`` (FMI 2.0 co-simulation) of the signal-level controller FMU; ``model_delay_s``: the
    package's delay compensation (default: the catalog's assumption)."""
    from .. import __version__

    starts = _start_values(catalog, model_delay_s)
    rows, idx = [], {}
    input_start = {"PolicyState": 1.0, "SetIndex": float(catalog.default), "CatalogHash": float(catalog.hash32)}
    for vr, name, caus, desc in SIGNALS:
        idx[name] = len(rows) + 1
        start = f' start="{input_start.get(name, 0.0)!r}"' if caus == "input" else ""
        var = "discrete" if caus == "output" else "continuous"
        rows.append(f'    <ScalarVariable name="{name}" valueReference="{vr}" causality="{caus}" variability="{var}" '
                    f'description={quoteattr(desc)}><Real{start}/></ScalarVariable>')
    for i, key in enumerate(("select_timeout_s", "select_overdue_s", "stale_max_s", "safe_stop_decel")):
        rows.append(f'    <ScalarVariable name="{key}" valueReference="{50 + i}" causality="parameter" variability="fixed" '
                    f'initial="exact"><Real start="{float(starts[key])!r}"/></ScalarVariable>')
    rows.append(f'    <ScalarVariable name="start_set" valueReference="54" causality="parameter" variability="fixed" '
                f'initial="exact"><Integer start="{int(catalog.default)}" min="0" max="{len(catalog) - 1}"/></ScalarVariable>')
    rows.append('    <ScalarVariable name="reference_file" valueReference="55" causality="parameter" variability="fixed" '
                f'initial="exact"><String start="{REFERENCE_FILE}"/></ScalarVariable>')
    rows.append('    <ScalarVariable name="model_delay_s" valueReference="56" causality="parameter" variability="fixed" '
                'initial="exact" description="actuator delay the controller compensates [s]">'
                f'<Real start="{float(starts["model_delay_s"])!r}" min="0" max="2.5"/></ScalarVariable>')
    outs = [idx[n] for _, n, c, _ in SIGNALS if c == "output"]
    return "\n".join([
        '<?xml version="1.0" encoding="UTF-8"?>',
        "<!-- Generated by wmpc_fmi.export.controller_fmu (fmi_version 2): the controller vECU at signal level. -->",
        f'<fmiModelDescription fmiVersion="2.0" modelName="{model_name}" guid="{token}" author="wmpc-fmi" '
        f'version="{__version__}" generationTool="wmpc-fmi {__version__}" variableNamingConvention="flat" '
        'numberOfEventIndicators="0" description='
        + quoteattr(f"NMPC virtual ECU at signal level (catalog {catalog.content_hash[:12]}, {len(catalog)} sets): "
                    "the DBC signals as Reals") + ">",
        f'  <CoSimulation modelIdentifier="{model_name}" canHandleVariableCommunicationStepSize="false" '
        'canBeInstantiatedOnlyOncePerProcess="false" canGetAndSetFMUstate="false" canSerializeFMUstate="false" '
        'providesDirectionalDerivative="false">',
        "    <SourceFiles>", *(f'      <File name="{x}"/>' for x in sources), "    </SourceFiles>", "  </CoSimulation>",
        '  <LogCategories><Category name="logStatusError"/><Category name="logAll"/></LogCategories>',
        f'  <DefaultExperiment startTime="0" stepSize="{SIM_DT!r}"/>',
        "  <ModelVariables>", *rows, "  </ModelVariables>",
        "  <ModelStructure>", "    <Outputs>", *(f'      <Unknown index="{i}" dependencies=""/>' for i in outs),
        "    </Outputs>", "    <InitialUnknowns>", *(f'      <Unknown index="{i}"/>' for i in outs),
        "    </InitialUnknowns>", "  </ModelStructure>", "</fmiModelDescription>", ""])


def _config_h(variables, catalog: Catalog, token: str, model_name: str, profile) -> str:
    veh = load_vehicle_params()
    starts = _start_values(catalog)
    w = profile.estimator_windows
    values = {"model_name": model_name, "token": token, "dt": repr(SIM_DT),
              **{k: repr(float(starts[k])) for k in ("select_timeout_s", "select_overdue_s", "stale_max_s",
                                                       "safe_stop_decel")},
              "reference_file": REFERENCE_FILE, "vehicle_source": "the packaged vehicle file",
              "default_set": int(catalog.default), "catalog_hash32": int(catalog.hash32),
              "delta_max": repr(float(veh.limits.delta_max)), "jerk_min": repr(float(veh.limits.jerk_min)),
              "drag_per_mass": repr(float(veh.chassis.drag_per_mass)),
              "roll_decel": repr(float(veh.chassis.roll_decel)), "profile": profile.name,
              "a_window": int(w[7]) if w is not None else 0,
              "vr_defines": "\n".join(f"#define VR_{v['key'].upper()} {v['vr']}" for v in variables)}
    text = Template((resource_dir("fmus") / "controller" / "src" / "config.h.in").read_text())
    return text.substitute(values)


def build_controller_fmu(catalog: Catalog | str | Path, out_dir: str | Path,
                         options: ControllerFmuOptions = ControllerFmuOptions(), *,
                         package: str | Path | None = None) -> Path:
    """Build ``<out_dir>/<model_name>.fmu``.

    Args:
        catalog: the catalog (or its file) compiled in as the table.
        out_dir: output folder (created).
        options: see :class:`ControllerFmuOptions`.
        package: a controller package already exported with ``catalog`` (``wmpc export controller``) whose C to
            use; default: exported here.

    Returns:
        the FMU's path.

    Raises:
        ParameterError: invalid catalog. ConfigError: bad options, track or variable table.
        BuildError: the C does not compile (the compiler's message).
    """
    from ..can.loop import load_reference
    from ..mpc.profile import profile_for

    if not isinstance(catalog, Catalog):
        catalog = Catalog.load(catalog)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    name = options.model_name
    variables = load_variables()
    ref = load_reference(options.track, options.track_options if options.track_options is not None
                         else catalog.track_options)
    with tempfile.TemporaryDirectory(prefix="wmpc_vecu_") as tmp:
        tmp = Path(tmp)
        if package is None:
            pkg = export_controller(catalog, tmp / "package", profile=options.profile or profile_for(catalog).name)
        else:
            pkg = Path(package)
        manifest = json.loads((pkg / MANIFEST).read_text())
        if manifest.get("catalog_hash") != catalog.content_hash:
            raise ConfigError(f"{pkg}: exported with catalog {manifest.get('catalog_hash')}, not "
                              f"{catalog.content_hash}")
        from ..mpc.profile import LoopProfile

        profile = LoopProfile.from_dict(manifest["profile_conditions"])
        root = tmp / "fmu"
        src = root / "sources"
        src.mkdir(parents=True)
        # 1. the package's C (same files as `wmpc export controller`)
        for f in [*LIB_SOURCES, "wmpc_csv.c", *(p.name for p in pkg.glob("*.h") if p.name != "alloc_hooks.h")]:
            shutil.copyfile(pkg / f, src / f)
        # 2. frames, LS-BUS, FMI glue, the node
        glue = copy_glue(src)
        fm = resource_dir("fmus")
        for f in ("lsbus_terminal.c", "lsbus_terminal.h"):
            shutil.copyfile(fm / "lsbus" / f, src / f)
        shutil.copyfile(fm / "controller" / "src" / "App.c", src / "App.c")
        digest = source_hash(*sorted(src.iterdir()), extra=json.dumps(catalog.content_hash))
        token = "{" + str(uuid.UUID(hashlib.md5(digest.encode()).hexdigest())) + "}"
        (src / "config.h").write_text(_config_h(variables, catalog, token, name, profile))
        sources = [*LIB_SOURCES, *glue, *NODE_SOURCES, "wmpc_secoc.c"]  # SecOC: OpenSSL libcrypto
        if options.fmi_version == 2:  # the signal-level wrapper in the place of the FMI 3.0 glue
            import fmpy

            shutil.copyfile(fm / "fmi2" / "fmi2_signals.c", src / "fmi2_signals.c")
            for h in FMI2_HEADERS:
                shutil.copyfile(Path(fmpy.__file__).parent / "c-code" / h, src / h)
            sources = [x for x in sources if x != "fmi3_node.c"] + ["fmi2_signals.c"]
        (src / "buildDescription.xml").write_text(build_description(
            name, sources, note="C99; HPIPM and BLASFEO from CasADi's wheel (or your own builds of them)",
            libraries=[("hpipm", "HPIPM (BSD-2), the QP solver"),
                       ("blasfeo", "BLASFEO (BSD-2), HPIPM's linear algebra"),
                       ("crypto", "OpenSSL libcrypto (Apache-2.0), the SecOC CMAC")]))
        # 3. description and resources
        if options.fmi_version == 2:
            (root / "modelDescription.xml").write_text(signals_model_description(
                catalog, token, name, sources, (manifest.get("assumptions") or {}).get("model_delay_s", 0.0)))
        else:
            (root / "modelDescription.xml").write_text(controller_model_description(
                variables, catalog, token, name, (manifest.get("assumptions") or {}).get("model_delay_s", 0.0)))
            write_bus_descriptions(root)
        res = root / "resources"
        res.mkdir()
        write_reference_csv(res / REFERENCE_FILE, ref)
        catalog.save(res / "catalog.json")
        (res / "package_manifest.json").write_text(json.dumps(
            {k: manifest[k] for k in ("format", "wmpc_fmi_version", "casadi_version", "catalog_hash",
                                      "catalog_hash32", "n_sets", "default_set", "ocp_digest", "profile",
                                      *(("assumptions",) if "assumptions" in manifest else ()),
                                      "profile_conditions", "sources")}, indent=1))
        # 4. binaries: this machine's, and each cross target's
        if options.binary:
            from fmpy import platform as fmi2_platform  # FMI 2.0 names it linux64, FMI 3.0 x86_64-linux

            plat = platform_dir() if options.fmi_version == 3 else fmi2_platform
            _compile(src, sources, root / "binaries" / plat, name, CASADI_DIR, CASADI_DIR / "include")
        for triple in options.targets:
            from .controller_target import find_compiler, resolve_target, target_libraries

            tgt = resolve_target(triple)
            find_compiler(tgt)  # a clear error naming the Debian packages when it is missing
            libs = target_libraries(tgt)
            lib_dir = libs.hpipm_dir / "lib" if (libs.hpipm_dir / "lib").is_dir() else libs.hpipm_dir
            _compile(src, sources, root / "binaries" / f"{triple.split('-')[0]}-linux", name, lib_dir,
                     libs.hpipm_dir / "include", cc=tgt.cc)
        fmu = zip_fmu(root, out / f"{name}.fmu")
    log.info("built %s (catalog %s, %d sets, reference %s)", fmu, catalog.content_hash[:12], len(catalog), ref.name)
    return fmu


def _compile(src: Path, sources: list[str], bdir: Path, name: str, lib_dir: Path, include: Path,
             cc: str | None = None) -> Path:
    """``bdir/<name>.so`` beside the HPIPM and BLASFEO it links (found through ``$ORIGIN``)."""
    bdir.mkdir(parents=True, exist_ok=True)
    for lib in SOLVER_LIBS:
        shutil.copyfile(lib_dir / lib, bdir / lib)
    return compile_shared_library([src / s for s in sources], bdir / f"{name}.so", include_dirs=[src, include],
                                  cflags=(*FMU_CFLAGS, "-Wl,-rpath,$ORIGIN", f"-L{bdir}"),
                                  libs=["hpipm", ":libblasfeo.so.0", "crypto"], cc=cc)


def cached_controller_fmu(out: str | Path, package: str | Path) -> Path:
    """The controller vECU FMU of ``package``'s catalog in ``out/controller_fmu`` (built once; rebuilt when the
    catalog, the FMU's C or its variable table change: a stamp of their hashes decides).

    Raises:
        BuildError, ConfigError, ParameterError: the FMU cannot be built.
    """
    folder = Path(out) / "controller_fmu"
    fmu = folder / f"{MODEL_NAME}.fmu"
    fm = resource_dir("fmus")
    parts = sorted(p for d in ("controller", "lsbus", "fmi3", "can") for p in (fm / d).rglob("*") if p.is_file())
    parts += sorted((resource_dir("controller_export") / "templates").glob("wmpc_secoc.*"))
    cat = Path(package) / "catalog.json"
    stamp = source_hash(cat, Path(package) / MANIFEST, *parts)
    mark = folder / "stamp.sha256"
    if fmu.is_file() and mark.is_file() and mark.read_text() == stamp:
        return fmu
    build_controller_fmu(Catalog.load(cat), folder, package=package)
    mark.write_text(stamp)
    log.info("controller FMU built into %s", fmu)
    return fmu
