"""What every FMI-LS-BUS node FMU of the project shares at build time: the C glue and bus layers copied
into ``sources/``, the description files, the platform folder and the zip.

The nodes (:mod:`wmpc_fmi.export.controller_fmu`, :mod:`wmpc_fmi.export.plant_fmu3`, and the policy vECU)
differ only in their ``App.c``, their variables and what they link. Shared C (``fmus/``):
``fmi3/fmi3_node.c`` (the FMI 3.0 state machine), ``lsbus/lsbus_can.c`` (the LS-BUS wire format) and the
frame codec generated from the DBC (:mod:`wmpc_fmi.export.frames_c`); shared descriptions:
``fmi3/modelDescription.xml.in``, ``fmi3/buildDescription.xml.in``, ``lsbus/terminalsAndIcons.xml`` and
``lsbus/fmi-ls-manifest.xml``.
"""

from __future__ import annotations

import platform
import shutil
import zipfile
from pathlib import Path
from string import Template
from xml.sax.saxutils import escape

from .. import __version__
from ..common.resources import resource_dir
from .frames_c import FRAME_SOURCES, generate_frames_c

FMI3_HEADERS = ("fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h")
#: C every node compiles besides its App.c
GLUE_SOURCES = ("fmi3_node.c", "lsbus_can.c", *FRAME_SOURCES)
TERMINALS = "terminalsAndIcons/terminalsAndIcons.xml"
LS_MANIFEST = "extra/org.fmi-standard.fmi-ls-bus/fmi-ls-manifest.xml"


def platform_dir() -> str:
    """The FMI 3.0 platform folder of this machine (``x86_64-linux``, ``aarch64-linux``)."""
    m = platform.machine().lower()
    return f"{ {'amd64': 'x86_64', 'arm64': 'aarch64'}.get(m, m)}-{platform.system().lower()}"


def copy_glue(src: Path, *, frames: bool = True) -> list[str]:
    """Copy the FMI 3.0 glue, the LS-BUS layer, fmpy's FMI 3.0 headers and (``frames``) the generated frame
    codec into ``src``; returns the C files to compile (the bus-simulation FMU reads no frame: no codec)."""
    import fmpy

    fm = resource_dir("fmus")
    src.mkdir(parents=True, exist_ok=True)
    if frames:
        generate_frames_c(src)
    for f in ("lsbus_can.c", "lsbus_can.h"):
        shutil.copyfile(fm / "lsbus" / f, src / f)
    for f in ("fmi3_node.c", "fmi3_node.h"):
        shutil.copyfile(fm / "fmi3" / f, src / f)
    for h in FMI3_HEADERS:
        shutil.copyfile(Path(fmpy.__file__).parent / "c-code" / h, src / h)
    return list(GLUE_SOURCES) if frames else ["fmi3_node.c", "lsbus_can.c"]


def units_xml(units: dict[str, dict]) -> str:
    """``<Unit>`` elements: name -> base-unit exponents plus optional ``factor``/``offset``."""
    rows = []
    for name, u in sorted(units.items()):
        attrs = " ".join(f'{k}="{v!r}"' if k in ("factor", "offset") else f'{k}="{int(v)}"' for k, v in u.items())
        rows.append(f'    <Unit name="{escape(name)}"><BaseUnit {attrs}/></Unit>')
    return "\n".join(rows)


def model_description(*, model_name: str, token: str, description: str, dt: float, variables: list[str],
                      structure: list[str], units: str) -> str:
    """``modelDescription.xml`` of a node from ``fmus/fmi3/modelDescription.xml.in``."""
    text = Template((resource_dir("fmus") / "fmi3" / "modelDescription.xml.in").read_text())
    return text.substitute(model_name=model_name, token=token, version=__version__, dt=repr(float(dt)),
                           description=escape(description), variables="\n".join(variables),
                           structure="\n".join(structure), units=units)


def build_description(model_name: str, sources: list[str], *, note: str, libraries: list[tuple[str, str]] = (),
                      definitions: dict[str, str] | None = None) -> str:
    """``sources/buildDescription.xml`` from ``fmus/fmi3/buildDescription.xml.in``."""
    text = Template((resource_dir("fmus") / "fmi3" / "buildDescription.xml.in").read_text())
    return text.substitute(
        model_name=model_name, build_note=escape(note),
        source_files="\n".join(f'      <SourceFile name="{s}"/>' for s in sources),
        definitions="\n".join(f'      <PreprocessorDefinition name="{k}" value="{escape(v)}"/>'
                              for k, v in (definitions or {}).items()),
        libraries="\n".join(f'    <Library name="{n}" external="true" description="{escape(d)}"/>' for n, d in libraries))


def write_bus_descriptions(root: Path) -> None:
    """``terminalsAndIcons.xml`` (one CAN terminal) and the LS-BUS manifest (version 1.0.0, a network FMU)."""
    fm = resource_dir("fmus") / "lsbus"
    for src, dst in (("terminalsAndIcons.xml", TERMINALS), ("fmi-ls-manifest.xml", LS_MANIFEST)):
        (root / dst).parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(fm / src, root / dst)


def zip_fmu(root: Path, fmu: Path) -> Path:
    """Zip the folder ``root`` into ``fmu`` (sorted, fixed timestamps: the same inputs give the same archive)."""
    fmu.parent.mkdir(parents=True, exist_ok=True)
    part = fmu.with_name(f".{fmu.name}.part")
    with zipfile.ZipFile(part, "w", zipfile.ZIP_DEFLATED) as z:
        for p in sorted(q for q in root.rglob("*") if q.is_file()):
            info = zipfile.ZipInfo(p.relative_to(root).as_posix(), date_time=(2020, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            z.writestr(info, p.read_bytes())
    part.replace(fmu)
    return fmu


def check_targets(targets, what: str) -> None:
    """Refuse cross targets this toolkit cannot build for (``controller_target.TARGETS``), naming the valid ones.

    Raises:
        ConfigError: an unknown target.
    """
    from ..errors import ConfigError
    from .controller_target import TARGETS

    bad = [t for t in targets if t not in TARGETS]
    if bad:
        raise ConfigError(f"{what}: targets {bad} unknown; valid: {sorted(TARGETS)}")


def cross_binary(triple: str, root: Path, name: str, compile_fn) -> Path:
    """``binaries/<arch>-linux/<name>.so`` of a node FMU built with the cross compiler of ``triple``, as the
    controller package is cross-built: ``compile_fn(output, cc)`` compiles it (the builder's own sources, flags and
    libraries).

    Raises:
        BuildError: the cross compiler is missing (the message names the Debian packages) or fails.
    """
    from .controller_target import find_compiler, resolve_target

    tgt = resolve_target(triple)
    find_compiler(tgt)
    bdir = root / "binaries" / f"{triple.split('-')[0]}-linux"
    bdir.mkdir(parents=True, exist_ok=True)
    return compile_fn(bdir / f"{name}.so", tgt.cc)
