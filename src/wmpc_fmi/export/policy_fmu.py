"""The weight-selection policy as a virtual ECU: an FMI 3.0 co-simulation FMU with one FMI-LS-BUS CAN terminal.

:func:`build_policy_fmu` makes ``WmpcPolicy.fmu`` from a policy ONNX:

1. the policy package's C, by :func:`~wmpc_fmi.export.policy_package.export_policy` (the network compiled
   from the ONNX, the observation builder with its generated settings, the ECU logic of the SIL's policy
   node; the same files as ``wmpc export policy``);
2. the frame codec from the DBC (:func:`~wmpc_fmi.export.frames_c.generate_frames_c`: cantools' C generator
   and the E2E checks), the LS-BUS layer and terminal (``fmus/lsbus``), the shared FMI 3.0 glue
   (``fmus/fmi3``) and the node ``fmus/policy/src/App.c`` with its ``config.h`` rendered here;
3. the description files shared by the node FMUs (:mod:`wmpc_fmi.export.fmi3_node`) and the variable table
   ``fmus/policy/variables.yaml``; the policy's reference as ``resources/reference.csv`` (the
   ``reference_file`` parameter may name another);
4. one compile into ``binaries/<platform>/`` (no library but libm) and the zip; ``sources/`` with
   ``buildDescription.xml`` let a user rebuild it.

See ``docs/policy_c.md``.
"""

from __future__ import annotations

import hashlib
import json
import logging
import shutil
import tempfile
import uuid
from dataclasses import dataclass
from pathlib import Path
from string import Template

from ..common.build import compile_shared_library, source_hash
from ..common.resources import resource_dir
from ..errors import ConfigError
from ..mpc.catalog import Catalog
from ..vehicle import SIM_DT
from .controller_fmu import UNITS
from .controller_fmu import _variable_xml as variable_xml  # the same YAML rows as the controller vECU's
from .controller_fmu import load_variables as _load_variables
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
from .policy_c import CFLAGS
from .policy_package import LIB_SOURCES, MANIFEST, REFERENCE, export_policy

log = logging.getLogger(__name__)

MODEL_NAME = "WmpcPolicy"
#: C of the node besides the package's and the shared glue: the CAN terminal, its behaviour, the CSV reader
NODE_SOURCES = ("lsbus_terminal.c", "App.c", "wmpc_csv.c")
FMU_CFLAGS = (*CFLAGS, "-fvisibility=hidden", "-D_POSIX_C_SOURCE=199309L", "-DFMI3_NODE_CONFIG=\"config.h\"")


@dataclass(frozen=True)
class PolicyFmuOptions:
    """How to build the policy vECU FMU.

    Attributes:
        track: the reference the policy previews, ``resources/reference.csv`` (built-in name, file or
            shared-data name; default as ``wmpc export policy``).
        model_name: ``modelIdentifier`` and file name.
        binary: compile the binary for this machine (``False``: a source-only FMU).
        targets: cross targets to build binaries for as well (``"aarch64-linux-gnu"``: ``binaries/aarch64-linux``).
    """

    track: str | None = None
    model_name: str = MODEL_NAME
    binary: bool = True
    targets: tuple[str, ...] = ()

    def __post_init__(self):
        if not (self.model_name.isidentifier() and self.model_name.isascii()):
            raise ConfigError(f"policy FMU: model_name={self.model_name!r} must be a C identifier")
        check_targets(self.targets, "policy FMU")


def load_variables(path: Path | None = None) -> list[dict]:
    """The variable table ``fmus/policy/variables.yaml`` with value references (from 1) and FMI names.

    Raises:
        ConfigError: a row without key/type/causality/variability, an unknown type or unit, a duplicate name.
    """
    path = path or resource_dir("fmus") / "policy" / "variables.yaml"
    rows = _load_variables(path)
    bad = sorted({v["unit"] for v in rows if v.get("unit") and v["unit"] not in UNITS})
    if bad:
        raise ConfigError(f"{path}: units {bad} not defined; known: {sorted(UNITS)}")
    return rows


def policy_model_description(variables: list[dict], starts: dict, token: str, model_name: str, what: str) -> str:
    """The text of ``modelDescription.xml`` (the shared ``fmus/fmi3/modelDescription.xml.in``)."""
    by_key = {v["key"]: v for v in variables}
    rows = ['    <Float64 name="time" valueReference="0" causality="independent" variability="continuous" '
            'description="simulation time"/>']
    rows += [variable_xml(v, starts, by_key) for v in variables]
    outputs = [v for v in variables if v["causality"] == "output"]
    structure = [f'    <Output valueReference="{v["vr"]}"/>' for v in outputs]
    structure += [f'    <InitialUnknown valueReference="{v["vr"]}"/>' for v in outputs
                  if v["variability"] != "constant" and v["type"] != "Binary"]
    used = {v["unit"] for v in variables if v.get("unit")}
    return model_description(model_name=model_name, token=token, description=what, dt=SIM_DT, variables=rows,
                             structure=structure, units=units_xml({u: UNITS[u] for u in used}))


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
        # 2. frames, LS-BUS, FMI glue (shared), the CAN terminal and the node
        glue = copy_glue(src)
        for f in ("lsbus_terminal.c", "lsbus_terminal.h"):
            shutil.copyfile(fm / "lsbus" / f, src / f)
        shutil.copyfile(fm / "policy" / "src" / "App.c", src / "App.c")
        digest = source_hash(*sorted(src.iterdir()), extra=manifest["onnx"]["sha256"])
        token = "{" + str(uuid.UUID(hashlib.md5(digest.encode()).hexdigest())) + "}"
        vr_defines = "\n".join(f"#define VR_{v['key'].upper()} {v['vr']}" for v in variables)
        (src / "config.h").write_text(Template((fm / "policy" / "src" / "config.h.in").read_text()).substitute(
            model_name=name, token=token, dt=repr(SIM_DT), reference_file=REFERENCE, vr_defines=vr_defines))
        sources = [*LIB_SOURCES, *glue, *NODE_SOURCES]
        # the sources alone build without SecOC (an importer's rebuild links no external library); the binary
        # below adds wmpc_secoc.c with -DWMPC_SECOC and OpenSSL libcrypto
        (src / "buildDescription.xml").write_text(build_description(
            name, sources, note="C99; the policy network, observation and node in plain C (no library but libm); "
                                "SecOC needs wmpc_secoc.c, -DWMPC_SECOC and libcrypto"))
        # 3. description and resources
        starts = {"reference_file": REFERENCE, "n_sets": manifest["n_actions"],
                  "catalog_hash32": manifest["catalog_hash32"], "catalog_hash": manifest["catalog_hash"],
                  "onnx_sha256": manifest["onnx"]["sha256"], "secoc_key_weight_select": ""}
        what = (f"weight-selection policy virtual ECU ({manifest['onnx']['learner']} {manifest['onnx']['name']}, "
                f"catalog {manifest['catalog_hash'][:12]}, {manifest['n_actions']} sets) on an FMI-LS-BUS CAN terminal")
        (root / "modelDescription.xml").write_text(policy_model_description(variables, starts, token, name, what))
        write_bus_descriptions(root)
        res = root / "resources"
        res.mkdir()
        shutil.copyfile(pkg / REFERENCE, res / REFERENCE)
        (res / "package_manifest.json").write_text(json.dumps(manifest, indent=1))
        # 4. binary
        def build(output: Path, cc: str | None = None) -> Path:
            return compile_shared_library([src / s for s in [*sources, "wmpc_secoc.c"]], output, include_dirs=[src],
                                          defines=["WMPC_SECOC"], cflags=FMU_CFLAGS, libs=["crypto"], cc=cc)

        if options.binary:
            bdir = root / "binaries" / platform_dir()
            bdir.mkdir(parents=True)
            build(bdir / f"{name}.so")
        for triple in options.targets:
            cross_binary(triple, root, name, build)
        fmu = zip_fmu(root, out / f"{name}.fmu")
    log.info("built %s (%s, catalog %s, reference %s)", fmu, manifest["onnx"]["name"], manifest["catalog_hash"][:12],
             manifest["reference"]["name"])
    return fmu


def cached_policy_fmu(out: str | Path, policy: str | Path | None = None) -> Path:
    """The policy vECU FMU of ``policy`` (default: the shipped one) in ``out/policy_fmu/<ONNX hash>/`` (built
    once; rebuilt when the ONNX, the FMU's C or its variable table change: a stamp of their hashes decides).

    Raises:
        PolicyCompileError, BuildError, ConfigError: the FMU cannot be built.
    """
    from .controller import template_dir
    from .policy_package import shipped_policy

    onnx = Path(policy) if policy is not None else shipped_policy()
    fm = resource_dir("fmus")
    parts = sorted(p for d in ("policy", "lsbus", "fmi3", "can") for p in (fm / d).rglob("*") if p.is_file())
    parts += sorted(p for p in template_dir().iterdir() if p.name.startswith(("wmpc_policy", "wmpc_csv", "wmpc_secoc")))
    stamp = source_hash(onnx, *parts)
    folder = Path(out) / "policy_fmu" / stamp[:12]
    fmu = folder / f"{MODEL_NAME}.fmu"
    mark = folder / "stamp.sha256"
    if fmu.is_file() and mark.is_file() and mark.read_text() == stamp:
        return fmu
    build_policy_fmu(onnx, folder, PolicyFmuOptions(track="oval"))  # the run passes its own reference_file
    mark.write_text(stamp)
    log.info("policy FMU built into %s", fmu)
    return fmu


def policy_fmu_for(out: str | Path):
    """For ``run_sil(policy_fmu=...)``: a function of the resolved policy that gives its vECU FMU (built once
    into ``out``) where the policy is an ONNX file, else ``None`` (a group rule, the default or a constant set
    stays the Python node: the FMU compiles networks)."""

    def fmu_of(resolved) -> Path | None:
        path = getattr(resolved, "path", None)
        return cached_policy_fmu(out, path) if path is not None and Path(path).suffix == ".onnx" else None

    return fmu_of
