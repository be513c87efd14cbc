"""The vehicle plant as an FMI 3.0 network FMU with one FMI-LS-BUS CAN terminal (``VehiclePlantCan.fmu``).

The same model as the FMI 2.0 plant FMU (:mod:`wmpc_fmi.export.fmu`, which stays as it is): the
CasADi-generated plant step and the ``fmu_config.h`` variable table rendered from ``fmus/variables.yaml``,
behind ``fmus/plant3/src/App.c`` (the plant node of :mod:`wmpc_fmi.can.nodes` in C: it sends the state
frames and applies the newest valid actuator command) and the shared FMI 3.0 / LS-BUS glue
(:mod:`wmpc_fmi.export.fmi3_node`). The FMI 2.0 inputs ``a``/``delta_dot`` become outputs here (the
command received, taken from the bus); parameters and initial states are parameters as in the FMI 2.0 FMU, and so
are the perturbation parameters (actuator delay and lag, seeded measurement noise: the same C,
``fmus/src/plant_perturb.h``, docs/fmu.md): the plant gets ``a_applied``/``delta_dot_applied`` and the node sends
the measured states ``*_meas`` (through its state estimate).
"""

from __future__ import annotations

import hashlib
import logging
import shutil
import tempfile
import uuid
from dataclasses import dataclass
from pathlib import Path
from string import Template
from xml.sax.saxutils import quoteattr

from ..can.lsbus import CAN_MIME_TYPE
from ..common.build import compile_shared_library, source_hash
from ..common.resources import resource_dir
from ..errors import ConfigError
from ..vehicle import SIM_DT, SIM_SUBSTEPS
from ..vehicle.codegen import generate_plant_c
from .fmi3_node import (
    build_description,
    check_targets,
    copy_glue,
    cross_binary,
    model_description,
    platform_dir,
    units_xml,
    write_bus_descriptions,
    zip_fmu,
)
from .fmu import FMU_CFLAGS, PERTURB_HEADER, STEP_NAME, FmuBuildOptions, fmu_spec, render_fmu_config

log = logging.getLogger(__name__)

MODEL_NAME = "VehiclePlantCan"
DIAGNOSTICS = (("cmd_missing", "cycles without a valid ActuatorCmd (the last command held)"),
               ("rejected_crc", "ActuatorCmd rejected: E2E CRC"),
               ("rejected_counter", "ActuatorCmd rejected: E2E counter"),
               ("rejected_length", "ActuatorCmd rejected: frame length"),
               ("format_errors", "malformed LS-BUS operations received (each answered with a Format Error)"),
               ("frames_dropped", "frames that found no room in the node's fixed buffers"),
               ("saturated_signals", "signals clipped to their DBC range when sent"),
               ("rejected_secoc_mac", "ActuatorCmd rejected: SecOC MAC does not verify"),
               ("rejected_secoc_freshness", "ActuatorCmd rejected: SecOC authentic but not fresh (replayed)"))


@dataclass(frozen=True)
class PlantFmu3Options:
    """How to build the CAN plant FMU.

    Attributes:
        profile: loop profile whose state estimate the node sends (``paper``: the moving average of the
            authors' closed loop; ``ideal``: the state itself), as the SIL's plant node does.
        model_name: ``modelIdentifier`` and file name.
        targets: cross targets to build binaries for as well (``"aarch64-linux-gnu"``: ``binaries/aarch64-linux``).
    """

    profile: str = "paper"
    model_name: str = MODEL_NAME
    targets: tuple[str, ...] = ()

    def __post_init__(self):
        if not (self.model_name.isidentifier() and self.model_name.isascii()):
            raise ConfigError(f"plant FMU: model_name={self.model_name!r} must be a C identifier")
        check_targets(self.targets, "plant FMU")


def _variables(spec) -> tuple[list[str], list[str], list[dict]]:
    rows = ['    <Float64 name="time" valueReference="0" causality="independent" variability="continuous" '
            'description="simulation time"/>']
    outputs = []
    for v in spec.variables:
        if v.group == "time":
            continue
        out = v.group in ("inputs", "states", "derived", "applied", "measured")
        attrs = {"name": v.name, "valueReference": v.vr, "causality": "output" if out else "parameter",
                 "variability": "discrete" if out else "fixed", "unit": v.unit,
                 "description": ("received command (the newest valid ActuatorCmd; the plant gets a_applied, "
                                 "delta_dot_applied): " if v.group == "inputs" else "")
                 + v.description}
        if not out:
            attrs["start"] = repr(float(v.start_si))
            if (r := v.fmu_range()) is not None:
                attrs["min"], attrs["max"] = repr(float(r[0])), repr(float(r[1]))
        else:
            outputs.append(v.vr)
        rows.append("    <Float64 " + " ".join(f"{k}={quoteattr(str(x))}" for k, x in attrs.items()) + "/>")
    n = len(spec.variables)
    rx, rxc, tx, txc = n, n + 1, n + 2, n + 3
    rows += [f'    <Binary name="CAN.Rx_Data" valueReference="{rx}" causality="input" variability="discrete" '
             f'clocks="{rxc}" mimeType={quoteattr(CAN_MIME_TYPE)} maxSize="2048" description="LS-BUS operations '
             'the bus delivers (ActuatorCmd)"><Start value=""/></Binary>',
             f'    <Clock name="CAN.Rx_Clock" valueReference="{rxc}" causality="input" variability="discrete" '
             'intervalVariability="triggered" description="ticks when CAN.Rx_Data holds operations"/>',
             f'    <Binary name="CAN.Tx_Data" valueReference="{tx}" causality="output" variability="discrete" '
             f'clocks="{txc}" mimeType={quoteattr(CAN_MIME_TYPE)} maxSize="2048" description="LS-BUS operations '
             'of this node (the state frames; Format Error)"/>',
             f'    <Clock name="CAN.Tx_Clock" valueReference="{txc}" causality="output" variability="discrete" '
             'intervalVariability="triggered" description="ticks at the initial event and at the end of each step"/>']
    for i, (key, desc) in enumerate(DIAGNOSTICS):
        rows.append(f'    <Int32 name="{key}" valueReference="{n + 4 + i}" causality="output" variability="discrete" '
                    f'description={quoteattr(desc)}/>')
        outputs.append(n + 4 + i)
    rows.append(f'    <String name="secoc_key_actuator_cmd" valueReference="{n + 4 + len(DIAGNOSTICS)}" causality="parameter" '
                'variability="fixed" description="SecOC AES-128 key of ActuatorCmd (32 hex digits; empty: not '
                'verified, unsafe)"><Start value=""/></String>')
    structure = [f'    <Output valueReference="{vr}"/>' for vr in sorted([*outputs, tx, txc])]
    structure += [f'    <InitialUnknown valueReference="{vr}"/>' for vr in sorted([*outputs, txc])]
    return rows, structure, [{"vr": rx}]


def build_plant_fmu3(out_dir: str | Path, options: PlantFmu3Options = PlantFmu3Options()) -> Path:
    """Build ``<out_dir>/<model_name>.fmu``.

    Raises:
        ConfigError: unknown profile or bad variable table. BuildError: the C does not compile.
    """
    from ..mpc.profile import get_profile

    prof = get_profile(options.profile)
    spec = fmu_spec(None, FmuBuildOptions(model_name=options.model_name))
    name = options.model_name
    with tempfile.TemporaryDirectory(prefix="wmpc_plant3_") as tmp:
        root = Path(tmp)
        src = root / "sources"
        generate_plant_c(src, dt=SIM_DT, substeps=SIM_SUBSTEPS, name=STEP_NAME)
        glue = copy_glue(src)
        for f in ("lsbus_terminal.c", "lsbus_terminal.h"):
            shutil.copyfile(resource_dir("fmus") / "lsbus" / f, src / f)
        shutil.copyfile(resource_dir("fmus") / "plant3" / "src" / "App.c", src / "App.c")
        shutil.copyfile(resource_dir("fmus") / "src" / PERTURB_HEADER, src / PERTURB_HEADER)
        sources = [f"{STEP_NAME}.c", *glue, "lsbus_terminal.c", "App.c", "wmpc_secoc.c"]  # SecOC: OpenSSL libcrypto
        digest = source_hash(*sorted(src.iterdir()), extra=repr((prof.name, name)))
        token = "{" + str(uuid.UUID(hashlib.md5(digest.encode()).hexdigest())) + "}"
        (src / "fmu_config.h").write_text(render_fmu_config(spec, token, SIM_DT))
        w = prof.estimator_windows
        (src / "config.h").write_text(Template(
            (resource_dir("fmus") / "plant3" / "src" / "config.h.in").read_text()).substitute(
            model_name=name, token=token, dt=repr(SIM_DT), profile=prof.name, estimator=int(w is not None),
            windows=", ".join(str(int(x)) for x in (w[:7] if w is not None else (1,) * 7))))
        (src / "buildDescription.xml").write_text(build_description(
            name, sources, note="C99; the plant step is CasADi-generated C (no library)",
            definitions={"CASADI_SYMBOL_EXPORT": ""}))
        rows, structure, _ = _variables(spec)
        used = sorted({v.unit for v in spec.variables if v.group != "time"})
        (root / "modelDescription.xml").write_text(model_description(
            model_name=name, token=token, dt=SIM_DT, variables=rows, structure=structure,
            description=f"Vehicle plant (single-track model, RK4) on an FMI-LS-BUS CAN terminal; state estimate "
                        f"of loop profile {prof.name}",
            units=units_xml({u: dict(spec.units[u] or {}) for u in used})))
        write_bus_descriptions(root)
        def build(output: Path, cc: str | None = None) -> Path:
            return compile_shared_library([src / s for s in sources], output, include_dirs=[src],
                                          defines=["CASADI_SYMBOL_EXPORT=", 'FMI3_NODE_CONFIG="config.h"'],
                                          cflags=(*FMU_CFLAGS, "-Werror", "-Wno-unused-parameter"), libs=["crypto"],
                                          cc=cc)

        (root / "binaries" / platform_dir()).mkdir(parents=True, exist_ok=True)
        build(root / "binaries" / platform_dir() / f"{name}.so")
        for triple in options.targets:
            cross_binary(triple, root, name, build)
        fmu = zip_fmu(root, Path(out_dir) / f"{name}.fmu")
    log.info("built %s (loop profile %s)", fmu, prof.name)
    return fmu


def cached_plant_fmu3(out: str | Path, profile: str = "paper") -> Path:
    """The CAN plant FMU for ``profile`` in ``out/plant_fmu3`` (built once; rebuilt when its C, templates,
    variable table or the profile change: a stamp of their hashes decides).

    Raises:
        ConfigError, BuildError: see :func:`build_plant_fmu3`.
    """
    folder = Path(out) / "plant_fmu3"
    fmu = folder / f"{MODEL_NAME}.fmu"
    fm = resource_dir("fmus")
    parts = sorted(p for d in ("plant3", "lsbus", "fmi3", "can", "templates") for p in (fm / d).rglob("*")
                   if p.is_file()) + [fm / "src" / PERTURB_HEADER]
    parts += sorted((resource_dir("controller_export") / "templates").glob("wmpc_secoc.*"))
    stamp = source_hash(fm / "variables.yaml", *parts, extra=profile)
    mark = folder / "stamp.sha256"
    if fmu.is_file() and mark.is_file() and mark.read_text() == stamp:
        return fmu
    build_plant_fmu3(folder, PlantFmu3Options(profile=profile))
    mark.write_text(stamp)
    return fmu
