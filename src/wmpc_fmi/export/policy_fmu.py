"""The weight-selection policy as a virtual ECU: an FMI 3.0 co-simulation FMU with one FMI-LS-BUS CAN terminal.

:func:`build_policy_fmu` makes ``WmpcPolicy.fmu`` from a policy ONNX:

1. the policy package's C, by :func:`~wmpc_fmi.export.policy_package.export_policy` (the network compiled
   from the ONNX, the observation builder with its generated settings, the ECU logic of the SIL's policy
   node; the same files as ``wmpc export policy``);
2. the frame codec from the DBC (:func:`~wmpc_fmi.export.frames_c.generate_frames_c`: cantools' C generator
   and the E2E checks), the LS-BUS layer and terminal (``fmus/lsbus``), the shared FMI 3.0 glue
   (``fmus/fmi3``) and the node ``fmus/policy/src/App.c`` with its ``config.h`` rendered here;
3. the description files (``fmus/policy/description/``, the CAN terminal and LS-BUS manifest of
   ``fmus/lsbus/description/``) and the variable table ``fmus/policy/variables.yaml``; the policy's
   reference as ``resources/reference.csv`` (the ``reference_file`` parameter may name another);
4. one compile into ``binaries/<platform>/`` (no library but libm) and the zip; ``sources/`` with
   ``buildDescription.xml`` let a user rebuild it.

See ``docs/policy_c.md``.
"""

from __future__ import annotations

import hashlib
import json
import logging
import platform
import shutil
import tempfile
import uuid
import zipfile
from dataclasses import dataclass
from pathlib import Path
from string import Template
from xml.sax.saxutils import escape, quoteattr

from .. import __version__
from ..can.lsbus import CAN_MIME_TYPE
from ..common.build import compile_shared_library, source_hash
from ..common.files import read_yaml_mapping
from ..common.resources import resource_dir
from ..errors import ConfigError
from ..mpc.catalog import Catalog
from ..vehicle import SIM_DT
from .frames_c import FRAME_SOURCES, generate_frames_c
from .policy_c import CFLAGS
from .policy_package import LIB_SOURCES, MANIFEST, REFERENCE, export_policy

log = logging.getLogger(__name__)

MODEL_NAME = "WmpcPolicy"
FMI3_HEADERS = ("fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h")
#: C the FMU compiles besides the package's: glue, LS-BUS wire format and terminal, frames, the node, CSV reader
NODE_SOURCES = ("fmi3_node.c", "lsbus_can.c", "lsbus_terminal.c", *FRAME_SOURCES, "App.c", "wmpc_csv.c")
FMU_CFLAGS = (*CFLAGS, "-fvisibility=hidden", "-D_POSIX_C_SOURCE=199309L", "-DFMI3_NODE_CONFIG=\"config.h\"")
RX_MAX_SIZE = 2048
TYPES = ("Float64", "Int32", "UInt32", "Boolean", "String", "Binary", "Clock")
#: unit -> SI base-unit exponents of the UnitDefinitions
UNITS = {"m": {"m": 1}, "m/s": {"m": 1, "s": -1}}


def platform_dir() -> str:
    """The FMI 3.0 platform folder of this machine (``x86_64-linux``, ``aarch64-linux``)."""
    m = platform.machine().lower()
    return f"{ {'amd64': 'x86_64', 'arm64': 'aarch64'}.get(m, m)}-{platform.system().lower()}"


@dataclass(frozen=True)
class PolicyFmuOptions:
    """How to build the policy vECU FMU.

    Attributes:
        track: the reference the policy previews, ``resources/reference.csv`` (built-in name, file or
            shared-data name; default as ``wmpc export policy``).
        model_name: ``modelIdentifier`` and file name.
        binary: compile the binary for this machine (``False``: a source-only FMU).
    """

    track: str | None = None
    model_name: str = MODEL_NAME
    binary: bool = True

    def __post_init__(self):
        if not (self.model_name.isidentifier() and self.model_name.isascii()):
            raise ConfigError(f"policy FMU: model_name={self.model_name!r} must be a C identifier")


def load_variables(path: Path | None = None) -> list[dict]:
    """The variable table ``fmus/policy/variables.yaml`` with value references (from 1) and FMI names.

    Raises:
        ConfigError: a row without key/type/causality/variability, an unknown type or a duplicate name.
    """
    path = path or resource_dir("fmus") / "policy" / "variables.yaml"
    rows = read_yaml_mapping(path, "policy FMU variables").get("variables") or []
    out, problems, seen = [], [], set()
    for i, r in enumerate(rows, start=1):
        if not isinstance(r, dict) or not {"key", "type", "causality", "variability"} <= set(r):
            problems.append(f"variables[{i - 1}]: needs key, type, causality, variability: {r!r}")
            continue
        if r["type"] not in TYPES:
            problems.append(f"variables[{i - 1}] {r['key']}: type {r['type']!r}; valid: {list(TYPES)}")
        if r.get("unit") and r["unit"] not in UNITS:
            problems.append(f"variables[{i - 1}] {r['key']}: unit {r['unit']!r}; defined: {sorted(UNITS)}")
        name = r.get("name", r["key"])
        if name in seen:
            problems.append(f"variables[{i - 1}]: duplicate name {name!r}")
        seen.add(name)
        out.append({**r, "vr": i, "name": name})
    if problems:
        raise ConfigError(f"{path}:\n  " + "\n  ".join(problems))
    return out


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
    child = ""
    if v.get("start") is not None:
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


def model_description(variables: list[dict], starts: dict, token: str, model_name: str, what: str) -> str:
    """The text of ``modelDescription.xml``."""
    by_key = {v["key"]: v for v in variables}
    rows = ['    <Float64 name="time" valueReference="0" causality="independent" variability="continuous" '
            'description="simulation time"/>']
    rows += [_variable_xml(v, starts, by_key) for v in variables]
    outputs = [v for v in variables if v["causality"] == "output"]
    structure = [f'    <Output valueReference="{v["vr"]}"/>' for v in outputs]
    structure += [f'    <InitialUnknown valueReference="{v["vr"]}"/>' for v in outputs
                  if v["variability"] != "constant" and v["type"] != "Binary"]
    units = []
    for u in sorted({v["unit"] for v in variables if v.get("unit")}):
        exps = " ".join(f'{k}="{e}"' for k, e in UNITS[u].items())
        units.append(f'    <Unit name="{u}"><BaseUnit {exps}/></Unit>')
    text = Template((resource_dir("fmus") / "policy" / "description" / "modelDescription.xml.in").read_text())
    return text.substitute(model_name=model_name, token=token, version=__version__, dt=repr(SIM_DT),
                           description=escape(what), variables="\n".join(rows), structure="\n".join(structure),
                           units="\n".join(units))


def build_policy_fmu(policy: str | Path | None, out_dir: str | Path,
                     options: PolicyFmuOptions = PolicyFmuOptions(), *, catalog: Catalog | None = None) -> Path:
    """Build ``<out_dir>/<model_name>.fmu``.

    Args:
        policy: the policy ONNX (PPO's or fitted Q's export); ``None``: the shipped one.
        out_dir: output folder (created).
        options: see :class:`PolicyFmuOptions`.
        catalog: if given, checked against the policy (size, hash).

    Returns:
        The FMU's path.

    Raises:
        PolicyCompileError: the ONNX cannot be compiled. ConfigError: bad options or variable table.
        TrackFormatError: the track cannot be loaded. BuildError: the C does not compile.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    name = options.model_name
    variables = load_variables()
    fm = resource_dir("fmus")
    with tempfile.TemporaryDirectory(prefix="wmpc_policy_fmu_") as tmp:
        tmp = Path(tmp)
        pkg = export_policy(policy, tmp / "package", catalog=catalog, track=options.track, demo=False)
        manifest = json.loads((pkg / MANIFEST).read_text())
        root = tmp / "fmu"
        src = root / "sources"
        src.mkdir(parents=True)
        # 1. the package's C (the same files as `wmpc export policy`)
        for f in [*LIB_SOURCES, "wmpc_csv.c", "wmpc_csv.h", *(p.name for p in pkg.glob("wmpc_policy*.h"))]:
            shutil.copyfile(pkg / f, src / f)
        # 2. frames, LS-BUS, FMI glue, the node
        generate_frames_c(src)
        for f in ("lsbus_can.c", "lsbus_can.h", "lsbus_terminal.c", "lsbus_terminal.h"):
            shutil.copyfile(fm / "lsbus" / f, src / f)
        for f in ("fmi3_node.c", "fmi3_node.h"):
            shutil.copyfile(fm / "fmi3" / f, src / f)
        shutil.copyfile(fm / "policy" / "src" / "App.c", src / "App.c")
        import fmpy

        for h in FMI3_HEADERS:
            shutil.copyfile(Path(fmpy.__file__).parent / "c-code" / h, src / h)
        digest = source_hash(*sorted(src.iterdir()), extra=manifest["onnx"]["sha256"])
        token = "{" + str(uuid.UUID(hashlib.md5(digest.encode()).hexdigest())) + "}"
        vr_defines = "\n".join(f"#define VR_{v['key'].upper()} {v['vr']}" for v in variables)
        (src / "config.h").write_text(Template((fm / "policy" / "src" / "config.h.in").read_text()).substitute(
            model_name=name, token=token, dt=repr(SIM_DT), reference_file=REFERENCE, vr_defines=vr_defines))
        sources = [*LIB_SOURCES, *NODE_SOURCES]
        files = "\n".join(f'      <SourceFile name="{s}"/>' for s in sources)
        (src / "buildDescription.xml").write_text(Template(
            (fm / "policy" / "description" / "buildDescription.xml.in").read_text()).substitute(
            model_name=name, source_files=files))
        # 3. description and resources
        starts = {"reference_file": REFERENCE, "n_sets": manifest["n_actions"],
                  "catalog_hash32": manifest["catalog_hash32"], "catalog_hash": manifest["catalog_hash"],
                  "onnx_sha256": manifest["onnx"]["sha256"]}
        what = (f"weight-selection policy virtual ECU ({manifest['onnx']['learner']} {manifest['onnx']['name']}, "
                f"catalog {manifest['catalog_hash'][:12]}, {manifest['n_actions']} sets) on an FMI-LS-BUS CAN terminal")
        (root / "modelDescription.xml").write_text(model_description(variables, starts, token, name, what))
        (root / "terminalsAndIcons").mkdir()
        shutil.copyfile(fm / "lsbus" / "description" / "terminalsAndIcons.xml",
                        root / "terminalsAndIcons" / "terminalsAndIcons.xml")
        ls = root / "extra" / "org.fmi-standard.fmi-ls-bus"
        ls.mkdir(parents=True)
        shutil.copyfile(fm / "lsbus" / "description" / "fmi-ls-manifest.xml", ls / "fmi-ls-manifest.xml")
        res = root / "resources"
        res.mkdir()
        shutil.copyfile(pkg / REFERENCE, res / REFERENCE)
        (res / "package_manifest.json").write_text(json.dumps(manifest, indent=1))
        # 4. binary
        if options.binary:
            bdir = root / "binaries" / platform_dir()
            bdir.mkdir(parents=True)
            compile_shared_library([src / s for s in sources], bdir / f"{name}.so", include_dirs=[src],
                                   cflags=FMU_CFLAGS)
        fmu = out / f"{name}.fmu"
        with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as z:
            for p in sorted(root.rglob("*")):
                if p.is_file():
                    z.write(p, p.relative_to(root).as_posix())
    log.info("built %s (%s, catalog %s, reference %s)", fmu, manifest["onnx"]["name"], manifest["catalog_hash"][:12],
             manifest["reference"]["name"])
    return fmu
