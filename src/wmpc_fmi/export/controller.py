"""Export the NMPC as a self-contained C package with the catalog compiled in as a lookup table.

The package is made of (1) the sources :func:`wmpc_fmi.mpc.codegen.generate` writes for the in-process
solver - the CasADi-generated model and the RTI driver ``controller_export/driver/wmpc_rti.c``, the very
same file - and (2) the files under ``controller_export/templates/``: the catalog header rendered from
``wmpc_catalog.h.in``, the public API ``wmpc_controller.h/.c``, the replay program ``main.c``, an
allocation check and the ``Makefile``/``CMakeLists.txt``/``README.md`` templates. See
``docs/controller_export.md``.

Two layers load a built package from Python: :class:`ControllerLibrary` mirrors the C symbols of
``wmpc_controller.h`` one to one (see that header), and :class:`ExportedController` is a
:class:`~wmpc_fmi.mpc.controller.Controller` that selects catalog sets by index.

Example:
    >>> pkg = export_controller(Catalog.load("catalog.json"), "build/controller")   # doctest: +SKIP
    >>> ctrl = ExportedController.load(build_package(pkg))                         # doctest: +SKIP
    >>> ctrl.select(3)                                                             # doctest: +SKIP
"""

from __future__ import annotations

import ctypes as C
import json
import logging
import platform
import re
import shutil
from dataclasses import asdict
from pathlib import Path

import casadi as ca
import numpy as np

from .. import __version__
from ..common.build import CASADI_DIR, compile_shared_library, source_hash
from ..common.clib import DoublePtr as _dp
from ..common.clib import as_ptr as _ptr
from ..common.clib import bind_library
from ..common.files import portable_path
from ..common.resources import resource_dir
from ..errors import BuildError, ConfigError, ParameterError, SolverError
from ..mpc.assumptions import ControllerAssumptions
from ..mpc.catalog import Catalog
from ..mpc.codegen import RTI_CFLAGS, generate
from ..mpc.controller import Controller, StepRecord, StepStatus
from ..mpc.ocp import NU, NX, THETA_BOUNDS, THETA_NAMES, OcpSpec
from ..mpc.rti import WmpcInfo, inject_qp_failures, set_cold_start
from .controller_target import HOST, Libraries, Target, find_compiler, host_libraries, resolve_target, target_libraries

log = logging.getLogger(__name__)

#: rendered templates: template file -> file in the package
RENDERED = {"wmpc_catalog.h.in": "wmpc_catalog.h", "Makefile.in": "Makefile",
            "CMakeLists.txt.in": "CMakeLists.txt", "README.md.in": "README.md"}
#: the CMake toolchain file of a cross target (``toolchain-<triple>.cmake``)
TOOLCHAIN_TEMPLATE = "toolchain.cmake.in"
#: files copied as they are: the API, the replay and compare tools with their CSV reader, the allocation check
COPIED = ("wmpc_controller.h", "wmpc_controller.c", "main.c", "compare.c", "wmpc_csv.h", "wmpc_csv.c",
          "alloc_check.c", "alloc_hooks.h", "alloc_hooks.c", "libm_check.c", "wmpc_secoc.h", "wmpc_secoc.c",
          "secoc_check.c")
#: sources of the package library, in link order
LIB_SOURCES = ("wmpc_model.c", "wmpc_rti.c", "wmpc_delay.c", "wmpc_friction.c", "wmpc_controller.c")
LIB_NAME = "libwmpc_controller_py.so"
"""The library :func:`build_package` compiles for Python (the Makefile's ``libwmpc_controller.so`` is the
same code; a separate name keeps ``make clean`` and the Python build out of each other's way)."""
MANIFEST = "manifest.json"
#: flags of the Python build: those of the in-process solver (identical numerics) plus -Werror;
#: CasADi's generated model leaves work-array parameters unused, hence -Wno-unused-parameter
PY_CFLAGS = (*RTI_CFLAGS, "-ffp-contract=off", "-Werror", "-Wno-unused-parameter")
BOUND_TOL = 1e-9
"""Tolerance of the catalog's bound check (:class:`~wmpc_fmi.mpc.catalog.Catalog`), kept in the C re-check."""
_PLACEHOLDER = re.compile(r"@([a-z_0-9]+)@")


def template_dir() -> Path:
    """``controller_export/templates/``, wherever the package is installed
    (:func:`~wmpc_fmi.common.resources.resource_dir`)."""
    return resource_dir("controller_export") / "templates"


def render_template(name: str, values: dict[str, object]) -> str:
    """Fill the ``@key@`` placeholders of ``controller_export/templates/<name>``.

    Raises:
        BuildError: the template is missing or uses a key not in ``values`` (a template out of step
            with the exporter).
    """
    path = template_dir() / name
    try:
        text = path.read_text()
    except OSError as exc:
        raise BuildError(f"template {path} not readable: {exc}") from exc
    used = set(_PLACEHOLDER.findall(text))
    missing = sorted(used - values.keys())
    if missing:
        raise BuildError(f"template {path}: no value for {missing}; known: {sorted(values)}")
    return _PLACEHOLDER.sub(lambda m: str(values[m.group(1)]), text)


def _c_rows(table: np.ndarray) -> str:
    # repr() of a float round-trips exactly, so the C table holds the same doubles as the catalog
    return ",\n".join("    {" + ", ".join(repr(float(v)) for v in row) + "}" for row in np.asarray(table, float))


def _glibc(target: Target | None) -> bool:
    """Whether ``target`` (``None``: this machine) links glibc, which the allocation hooks need."""
    return target.triple.endswith("-gnu") if target else platform.libc_ver()[0] == "glibc"


def _target_values(target: Target | None, libs: Libraries, host: Libraries) -> dict[str, object]:
    hooks = _glibc(target)
    return {
        "target_name": target.triple if target else f"this machine ({platform.machine()})",
        "triple": target.triple if target else "",
        "processor": target.triple.split("-")[0] if target else platform.machine(),
        "sysroot": target.sysroot if target else "",
        "emulator": target.emulator_command if target else "",
        "emulator_program": target.emulator if target else "",
        "cc_install": target.apt_line(target.apt_compiler) if target else "apt-get install -y gcc",
        "emulator_install": target.apt_line(target.apt_emulator) if target else "the emulator of the target "
                            "(Debian: apt-get install -y --no-install-recommends qemu-user)",
        "cmake_toolchain_arg": f"-DCMAKE_TOOLCHAIN_FILE=toolchain-{target.triple}.cmake " if target else "",
        "hpipm_dir": libs.hpipm_dir,
        "blasfeo_dir": libs.blasfeo_dir,
        "libs_source": libs.source,
        "blasfeo_target": libs.blasfeo_target,
        "alloc_hooks": int(hooks),
        "cmake_alloc_hooks": "ON" if hooks else "OFF",
        "host_hpipm_dir": host.hpipm_dir,
        "host_blasfeo_dir": host.blasfeo_dir,
        "host_blasfeo_target": host.blasfeo_target,
        "host_alloc_hooks": int(_glibc(None)),
    }


#: where a package keeps the HPIPM/BLASFEO it is built against, relative to the package (``deps/host``: the
#: exporting machine's, for the reference build of a cross package's ``make check``)
DEPS_TARGET, DEPS_HOST = "deps/target", "deps/host"


def vendor_libraries(libs: Libraries, dest: Path) -> Path:
    """Copy HPIPM's and BLASFEO's headers and shared libraries of ``libs`` into ``dest/include`` and ``dest/lib``,
    so that a package builds wherever it is moved, without the exporting machine's paths.

    The library under its link name (``libhpipm.so``, ``libblasfeo.so``) and, where the prefix has it, its soname
    (``libblasfeo.so.0``) as a link to it: one copy of each (the casadi wheel holds three of BLASFEO).

    Raises:
        BuildError: a header or library is missing in the prefix.
    """
    if dest.exists():
        shutil.rmtree(dest)
    (dest / "include").mkdir(parents=True)
    (dest / "lib").mkdir()
    for prefix, name, header in ((Path(libs.hpipm_dir), "hpipm", "hpipm_d_ocp_qp.h"),
                                 (Path(libs.blasfeo_dir), "blasfeo", "blasfeo_common.h")):
        headers = sorted((prefix / "include").glob(f"{name}*.h"))
        libdir = prefix / "lib" if (prefix / "lib").is_dir() else prefix
        lib = libdir / f"lib{name}.so"
        if not (prefix / "include" / header).is_file() or not lib.is_file():
            raise BuildError(f"{prefix}: no {name} headers (include/{header}) or library (lib{name}.so) to copy into "
                             "the package")
        for h in headers:
            shutil.copyfile(h, dest / "include" / h.name)
        shutil.copyfile(lib.resolve(), dest / "lib" / lib.name)
        for so in sorted(libdir.glob(f"lib{name}.so.[0-9]")):
            (dest / "lib" / so.name).symlink_to(lib.name)
    return dest


def template_values(catalog: Catalog, spec: OcpSpec, target: Target | None = None,
                    libs: Libraries | None = None, assume: ControllerAssumptions | None = None) -> dict[str, object]:
    """Values of the template placeholders for ``catalog``, ``spec`` and the build ``target``
    (``None``: this machine) with its HPIPM/BLASFEO ``libs`` (default: the casadi wheel's), and what the
    controller ``assume``s (default: the catalog's, :attr:`~wmpc_fmi.mpc.catalog.Catalog.assumptions`)."""
    host = host_libraries()
    assume = assume if assume is not None else catalog.assumptions
    return {
        "model_delay_s": repr(float(assume.delay_steps * spec.sim_dt)),
        "model_mu_scale": repr(float(assume.model_mu_scale)),
        "version": __version__,
        "catalog_source": (portable_path(catalog.source) or "an in-memory catalog").replace("*/", "*_/"),
        "n_sets": len(catalog),
        "default_set": int(catalog.default),
        "catalog_hash": catalog.content_hash,
        "catalog_hash32": catalog.hash32,
        "catalog_hash32_hex": f"0x{catalog.hash32:08x}",
        "n_theta": len(THETA_NAMES),
        "theta_rows": _c_rows(catalog.theta),
        "bounds_rows": _c_rows(THETA_BOUNDS + np.array([-BOUND_TOL, BOUND_TOL])),
        **_target_values(target, libs or host, host),
        "N": spec.N,
        "Ts": spec.Ts,
        "sim_dt": spec.sim_dt,
        "qp_mode": spec.qp_mode,
        "qp_cond_n2": spec.qp_cond_n2,
        "ocp_digest": spec.digest(),
        "casadi_version": ca.__version__,
    }


def export_controller(catalog: Catalog | str | Path, out_dir: str | Path, spec: OcpSpec | None = None, *,
                      demo=None, profile=None, target: str | None = None,
                      assume: ControllerAssumptions | None = None, provenance: dict | None = None) -> Path:
    """Write the C package of the NMPC with ``catalog`` compiled in, to be built for ``target``.

    Args:
        catalog: a :class:`~wmpc_fmi.mpc.catalog.Catalog` or the path of a catalog file (JSON or
            headerless 7-column CSV; validated on load).
        out_dir: package folder (created; files of an earlier export are overwritten).
        spec: OCP options (default :class:`~wmpc_fmi.mpc.ocp.OcpSpec`).
        profile: loop profile whose controller conditions the package is built for (default: the one the
            catalog was made under, else ``paper``; with only ``spec`` given, the spec as it is); recorded in
            the manifest with the OCP options.
        demo: optional ``(reference, states, commands)`` for ``demo/``: a
            :class:`wmpc_fmi.track.Reference`, states ``(n, 8)`` [SI] and the commands ``(n, 2)``
            [m/s^2, rad/s] they produced (see :func:`demo_run`). ``make check`` replays it on the target.
        target: ``None``/``"host"`` (this machine) or a triple of
            :data:`~wmpc_fmi.export.controller_target.TARGETS` (``"aarch64-linux-gnu"``): the package's
            Makefile and ``toolchain-<triple>.cmake`` cross-build for it against its HPIPM/BLASFEO
            (``$HPIPM_DIR``/``$BLASFEO_DIR``, else fetched once into the build cache, see
            :func:`~wmpc_fmi.export.controller_target.target_libraries`).
        assume: what the controller assumes beyond its model (default: the catalog's ``assumptions``, else
            nothing): ``model_delay_s`` becomes the package's default delay compensation (``WMPC_MODEL_DELAY_S``,
            a runtime setting: ``wmpc_controller_set_model_delay``), ``model_mu_scale`` the friction the model and
            its g-g-v constraint are generated for (compile-time: a spec of its own, another OCP digest).
            Recorded in ``manifest.json`` (``assumptions``). ``estimate_friction`` is refused: the online
            estimate runs in the Python loop only.
        provenance: the catalog, policy and vehicle hashes of the set the package is exported in
            (:func:`~wmpc_fmi.export.provenance.provenance_record`), the manifest's ``provenance``.

    Returns:
        ``out_dir``.

    Raises:
        ParameterError: the catalog file is unreadable or invalid (θ out of bounds, wrong column count,
            NaN); the message names the file, set and value.
        ConfigError: an unknown ``target``, or only one of ``HPIPM_DIR``/``BLASFEO_DIR`` set.
        BuildError: a template is missing or out of step with the exporter; the target's cross compiler
            is not installed, or its HPIPM/BLASFEO could not be fetched (the message says how to get them).
    """
    from ..mpc.profile import profile_for, resolve
    from ..sim.version import vehicle_digest

    if not isinstance(catalog, Catalog):
        catalog = Catalog.load(catalog)
    prof, spec = resolve(spec, profile if (profile is not None or spec is not None) else profile_for(catalog))
    if profile is not None:
        profile_for(catalog, profile)  # warns when the catalog was made under another profile
    assume = assume if assume is not None else catalog.assumptions
    if assume.estimate_friction:
        raise ConfigError("export_controller: estimate_friction: the online friction estimate is not in the "
                          "controller's C (it runs in the Python loop); valid: false")
    vehicle = spec.vehicle  # the car it is exported for (``assume`` may compile a model of other friction)
    spec = assume.spec(spec)
    tgt = resolve_target(target)
    if tgt is None:
        try:
            compiler = find_compiler(None)
        except BuildError as exc:  # the sources can be exported for a machine that has one
            compiler = f"none found here ({exc})"
    else:
        compiler = find_compiler(tgt)
    libs = target_libraries(tgt)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    # 1. the same sources as the in-process solver
    generate(spec, out)
    # 2. the solver libraries, copied in (the build files name them relative to the package), and the templates
    host = host_libraries()
    vendor_libraries(libs, out / DEPS_TARGET)
    if tgt is not None:
        vendor_libraries(host, out / DEPS_HOST)
    elif (out / DEPS_HOST).exists():
        shutil.rmtree(out / DEPS_HOST)
    deps_host = DEPS_HOST if tgt is not None else DEPS_TARGET
    values = {**template_values(catalog, spec, tgt, libs, assume), "hpipm_dir": DEPS_TARGET,
              "blasfeo_dir": DEPS_TARGET, "host_hpipm_dir": deps_host, "host_blasfeo_dir": deps_host}
    rendered = dict(RENDERED)
    if tgt is not None:
        rendered[TOOLCHAIN_TEMPLATE] = f"toolchain-{tgt.triple}.cmake"
    for src, dst in rendered.items():
        (out / dst).write_text(render_template(src, values))
    for name in COPIED:
        shutil.copyfile(template_dir() / name, out / name)
    # 3. the catalog and what the package is made of
    catalog.save(out / "catalog.json")
    if demo is not None:
        write_demo(out / "demo", *demo)
    manifest = {
        "format": "wmpc-controller-package/1",
        "wmpc_fmi_version": __version__,
        "casadi_version": ca.__version__,
        "catalog_source": portable_path(catalog.source),
        "catalog_hash": catalog.content_hash,
        "catalog_hash32": catalog.hash32,
        "n_sets": len(catalog),
        "default_set": int(catalog.default),
        "ocp": {k: v for k, v in asdict(spec).items() if k != "vehicle"},
        "ocp_digest": spec.digest(),
        "vehicle": {"name": vehicle.name, "digest": vehicle_digest(vehicle)},
        "assumptions": {"model_delay_s": float(values["model_delay_s"]), "model_mu_scale": assume.model_mu_scale},
        "profile": prof.name,
        "profile_conditions": prof.to_dict(),
        "hpipm_dir": DEPS_TARGET,
        "target": {"name": tgt.triple if tgt else HOST, "machine": values["processor"], "compiler": compiler,
                   "hpipm_dir": DEPS_TARGET, "blasfeo_dir": DEPS_TARGET,
                   "libraries": libs.source, "blasfeo_target": libs.blasfeo_target,
                   "emulator": values["emulator"] or None, "cflags": "-O2 -ffp-contract=off"},
        "check_reference": {"machine": platform.machine(), "hpipm_dir": str(values["host_hpipm_dir"]),
                            "blasfeo_target": values["host_blasfeo_target"]},
        "sources": {p.name: source_hash(p) for p in sorted(out.iterdir()) if p.suffix in (".c", ".h")},
    }
    if provenance is not None:
        manifest["provenance"] = dict(provenance)
    (out / MANIFEST).write_text(json.dumps(manifest, indent=1, default=float))
    log.info("exported the controller (%d sets, catalog %s) for %s to %s", len(catalog), catalog.content_hash[:12],
             tgt.triple if tgt else HOST, out)
    return out


def build_package(package_dir: str | Path, *, force: bool = False) -> Path:
    """Compile the package's sources into a shared library for Python (reused while the sources match).

    Use the package's ``Makefile`` or ``CMakeLists.txt`` for the car; this build exists so that tests and
    the SIL can drive the exported code through :class:`ExportedController`.

    Returns:
        Path of the library (``package_dir/libwmpc_controller_py.so``).

    Raises:
        BuildError: sources missing or the compiler failed.
    """
    pkg = Path(package_dir)
    sources = [pkg / n for n in LIB_SOURCES]
    headers = sorted(pkg.glob("*.h"))
    missing = [str(p) for p in sources if not p.is_file()]
    if missing:
        raise BuildError(f"{pkg}: not an exported controller package, missing {missing}")
    lib = pkg / LIB_NAME
    stamp = pkg / (LIB_NAME + ".sha256")
    digest = source_hash(*sources, *headers, extra=" ".join(PY_CFLAGS))
    if lib.exists() and not force and stamp.exists() and stamp.read_text() == digest:
        return lib
    log.info("building %s", lib)
    compile_shared_library(sources, lib, include_dirs=[pkg, CASADI_DIR / "include"], libs=["hpipm", "blasfeo"],
                           lib_dirs=[CASADI_DIR], cflags=PY_CFLAGS)
    stamp.write_text(digest)
    return lib


# ---------------------------------------------------------------- demo / replay files


def write_reference_csv(path: str | Path, ref) -> Path:
    """Write a reference as ``s,x,y,psi,v`` rows with the ``# closed=... length=...`` line ``wmpc_replay`` reads."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    table = np.column_stack([ref.s, ref.x, ref.y, ref.psi, ref.v])
    header = f"# reference {ref.name}: closed={int(ref.closed)} length={float(ref.length)!r}\ns,x,y,psi,v"
    np.savetxt(path, table, delimiter=",", fmt="%.17g", header=header, comments="")
    return path


def write_states_csv(path: str | Path, states: np.ndarray, sets: np.ndarray | None = None) -> Path:
    """Write ``(n, 8)`` NMPC states [SI] (and optionally a per-row catalog set index) for ``wmpc_replay``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    states = np.asarray(states, float).reshape(-1, NX)
    cols = "x,y,psi,v_lon,v_lat,r,delta,a"
    if sets is not None:
        states = np.column_stack([states, np.asarray(sets, float)])
        cols += ",set"
    fmt = ["%.17g"] * NX + (["%d"] if sets is not None else [])
    np.savetxt(path, states, delimiter=",", fmt=fmt, header=cols, comments="")
    return path


def read_commands_csv(path: str | Path) -> dict[str, np.ndarray]:
    """Read the ``a,delta_dot,status,qp_iter,solve_ms,active_set`` file ``wmpc_replay`` writes."""
    path = Path(path)
    try:
        data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    except (OSError, ValueError) as exc:
        raise ConfigError(f"{path}: not a commands CSV: {exc}") from exc
    names = ("a", "delta_dot", "status", "qp_iter", "solve_ms", "active_set")
    return {n: data[:, i] for i, n in enumerate(names)}


class _DelayCompensated(Controller):
    """``inner`` behind the delay compensation as the package's ``wmpc_controller_step`` does it (the ring starts
    from the first measured acceleration after a reset), so that a recorded run of a package with a delay holds
    the states it measured and the commands it sent (:func:`demo_run`)."""

    def __init__(self, inner, steps: int):
        from ..mpc.assumptions import DelayPredictor

        super().__init__(inner.theta)
        self.inner, self.spec, self.profile = inner, inner.spec, getattr(inner, "profile", None)
        self._pred, self._fresh = DelayPredictor(steps, inner.spec.vehicle, dt=inner.spec.sim_dt), True

    def set_reference(self, ref) -> None:
        self.inner.set_reference(ref)

    def _set_theta(self, theta) -> None:
        self.inner.set_theta(theta)

    def _reset(self) -> None:
        self.inner._reset()
        self._fresh = True

    def _cold_start(self, mode, iterations) -> None:
        self.inner._cold_start(mode, iterations)

    def _step(self, x):
        if self._fresh:
            self._pred.reset(float(x[7]))
            self._fresh = False
        rec = self.inner.step(self._pred.predict(x))
        self._pred.push(rec.cmd)
        return rec


def demo_run(ref, catalog: Catalog, spec: OcpSpec | None = None, *, duration: float = 10.0, profile=None,
             assume: ControllerAssumptions | None = None):
    """Drive ``duration`` seconds with the in-process controller and return ``(ref, states, commands)``.

    States are the ``(n, 8)`` NMPC inputs, commands the ``(n, 2)`` outputs; the default set drives. The
    profile defaults as in :func:`export_controller` (the catalog's), and the solver runs on the BLASFEO the
    package links (the casadi wheel's), so the recording is what the package computes, bit for bit. With the
    package's ``assume`` (default: the catalog's assumptions) the controller is built for its friction and
    compensates its delay as the package does: the states are the measured ones, before the prediction.
    """
    from ..mpc.codegen import build
    from ..mpc.profile import profile_for, resolve
    from ..mpc.rti import RtiController
    from ..sim import CasadiPlant, ClosedLoop

    assume = assume if assume is not None else catalog.assumptions
    if profile is None and spec is None:
        profile = profile_for(catalog)
    _, full = resolve(spec, profile)
    full = assume.spec(full)
    with RtiController(full, theta=catalog[catalog.default], library=build(full, blasfeo="wheel")) as ctrl:
        drive = _DelayCompensated(ctrl, assume.delay_steps) if assume.delay_steps > 0 else ctrl
        loop = ClosedLoop(ref, drive, CasadiPlant())
        loop.reset(0)
        lap = loop.run(loop.profile.n_steps(duration, ctrl.spec.sim_dt))
    return ref, lap.x_seen, lap.cmd


def default_check_track() -> str:
    """The track of the recorded run a cross-target export replays in ``make check`` when none is named:
    ``monteblanco`` where the shared data holds it, else the built-in ``tech``."""
    from ..track import shared_data_dir

    data = shared_data_dir()
    if data is not None and (data / "tracks" / "tumcontrol" / "reftraj_monteblanco_edgar.json").is_file():
        return "monteblanco"
    return "tech"


def write_demo(folder: str | Path, ref, states: np.ndarray, commands: np.ndarray) -> Path:
    """Write ``reference.csv``, ``states.csv`` and ``commands_expected.csv`` into ``folder``."""
    folder = Path(folder)
    write_reference_csv(folder / "reference.csv", ref)
    write_states_csv(folder / "states.csv", states)
    np.savetxt(folder / "commands_expected.csv", np.asarray(commands, float).reshape(-1, 2), delimiter=",",
               fmt="%.17g", header="a,delta_dot", comments="")
    return folder


# ---------------------------------------------------------------- loading a built package

class WmpcTiming(C.Structure):
    _fields_ = [("n_steps", C.c_long), ("last_ms", C.c_double), ("max_ms", C.c_double),
                ("total_ms", C.c_double), ("last_qp_ms", C.c_double)]


class ControllerLibrary:
    """Bottom layer: the C API of ``wmpc_controller.h`` with argument types declared."""

    SIGNATURES = {
        "wmpc_catalog_n_sets": (C.c_int, []),
        "wmpc_catalog_default_set": (C.c_int, []),
        "wmpc_catalog_hash": (C.c_char_p, []),
        "wmpc_catalog_hash32": (C.c_uint32, []),
        "wmpc_catalog_theta": (C.c_int, [C.c_int, _dp]),
        "wmpc_controller_create": (C.c_void_p, []),
        "wmpc_controller_free": (None, [C.c_void_p]),
        "wmpc_controller_reset": (None, [C.c_void_p]),
        "wmpc_request_safe_stop": (None, [C.c_void_p, C.c_int]),
        "wmpc_inject_qp_failures": (C.c_int, [C.c_void_p, C.c_int]),
        "wmpc_set_cold_start": (C.c_int, [C.c_void_p, C.c_int, C.c_int]),
        "wmpc_controller_set_reference": (C.c_int, [C.c_void_p, C.c_int, _dp, _dp, _dp, _dp, _dp, C.c_double,
                                                    C.c_int]),
        "wmpc_controller_set_window": (C.c_int, [C.c_void_p, _dp]),
        "wmpc_controller_select": (C.c_int, [C.c_void_p, C.c_int]),
        "wmpc_controller_set_model_delay": (C.c_int, [C.c_void_p, C.c_double]),
        "wmpc_controller_model_delay": (C.c_double, [C.c_void_p]),
        "wmpc_model_mu_scale": (C.c_double, []),
        "wmpc_controller_set_friction_estimate": (C.c_int, [C.c_void_p, C.c_int]),
        "wmpc_controller_friction_estimate": (C.c_double, [C.c_void_p]),
        "wmpc_controller_friction_cost": (C.c_long, [C.c_void_p, _dp]),
        "wmpc_controller_step": (C.c_int, [C.c_void_p, _dp, _dp]),
        "wmpc_controller_active_set": (C.c_int, [C.c_void_p]),
        "wmpc_controller_get_info": (None, [C.c_void_p, C.POINTER(WmpcInfo)]),
        "wmpc_controller_get_timing": (None, [C.c_void_p, C.POINTER(WmpcTiming)]),
        "wmpc_controller_rti": (C.c_void_p, [C.c_void_p]),
        "wmpc_get_plan": (None, [C.c_void_p, _dp, _dp]),
    }

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self._lib = bind_library(self, self.path, self.SIGNATURES, "exported controller")


class ExportedController(Controller):
    """The exported C package driven from Python (tests, SIL). It runs catalog sets only.

    Build the library with :func:`build_package` and load it with :meth:`load`. Use
    :class:`~wmpc_fmi.mpc.rti.RtiController` for arbitrary θ (MOBO); this class is for checking what
    goes on the car.

    Args:
        library: a loaded :class:`ControllerLibrary`.
        spec: the OCP the package was generated for (horizon of :meth:`plan`); default from the
            package's ``manifest.json`` next to the library, else :class:`~wmpc_fmi.mpc.ocp.OcpSpec`.

    Raises:
        SolverError: ``wmpc_controller_create`` returned NULL.
    """

    def __init__(self, library: ControllerLibrary, spec: OcpSpec | None = None):
        self.lib = library
        n = library.wmpc_catalog_n_sets()
        self.table = np.zeros((n, len(THETA_NAMES)))
        for k in range(n):
            library.wmpc_catalog_theta(k, _ptr(self.table[k]))
        self.table.setflags(write=False)
        super().__init__(self.table[library.wmpc_catalog_default_set()])
        self.spec = spec or _spec_from_manifest(library.path.parent / MANIFEST)
        self.profile = _profile_from_manifest(library.path.parent / MANIFEST, self.spec)
        self._ctx = library.wmpc_controller_create()
        if not self._ctx:
            raise SolverError("wmpc_controller_create returned NULL (out of memory)")
        self._x = np.zeros(NX)
        self._cmd = np.zeros(2)
        self._info = WmpcInfo()
        self._xp, self._cp, self._ip = _ptr(self._x), _ptr(self._cmd), C.byref(self._info)

    @classmethod
    def load(cls, path: str | Path, spec: OcpSpec | None = None) -> ExportedController:
        """Load a built package: its folder (library built by :func:`build_package`) or a library path.

        Raises:
            BuildError: no built library there, or it is not an exported controller.
        """
        path = Path(path)
        lib = path / LIB_NAME if path.is_dir() else path
        if not lib.is_file():
            raise BuildError(f"{lib}: no built controller library; call build_package({str(path)!r}) first")
        return cls(ControllerLibrary(lib), spec)

    # -- catalog
    @property
    def n_sets(self) -> int:
        return len(self.table)

    @property
    def catalog_hash(self) -> str:
        return self.lib.wmpc_catalog_hash().decode()

    @property
    def hash32(self) -> int:
        return int(self.lib.wmpc_catalog_hash32())

    @property
    def default_set(self) -> int:
        return int(self.lib.wmpc_catalog_default_set())

    @property
    def active_set(self) -> int:
        return int(self.lib.wmpc_controller_active_set(self._ctx))

    def select(self, index: int) -> None:
        """Make catalog set ``index`` active from the next step on.

        Raises:
            ParameterError: ``index`` is not in the table; the active set stays as it was.
        """
        rc = self.lib.wmpc_controller_select(self._ctx, int(index))
        if rc != 0:
            raise ParameterError(f"select({index}): no such set (status {StepStatus(rc).name}); valid "
                                 f"0..{self.n_sets - 1}; set {self.active_set} stays active")
        self._theta = self.table[int(index)].copy()

    def _set_theta(self, theta: np.ndarray) -> None:
        hits = np.flatnonzero(np.all(self.table == theta, axis=1))
        if not len(hits):
            self._theta = self.table[self.active_set].copy()  # the base class stored theta already
            raise ParameterError(f"set_theta({theta.tolist()}): not a set of the compiled-in catalog "
                                 f"({self.n_sets} sets); the exported controller runs catalog sets only, use select()")
        self.select(int(hits[0]))

    # -- what the controller assumes
    @property
    def model_delay(self) -> float:
        """The actuator delay the package compensates [s] (whole steps)."""
        return float(self.lib.wmpc_controller_model_delay(self._ctx))

    def set_model_delay(self, seconds: float) -> None:
        """Compensate a pure actuator delay of ``seconds`` from the next step on (``wmpc_controller_set_model_delay``).

        Raises:
            ParameterError: not a delay the package buffers; the delay stays as it was.
        """
        if self.lib.wmpc_controller_set_model_delay(self._ctx, float(seconds)) != 0:
            from ..mpc.assumptions import DELAY_CAP

            raise ParameterError(f"set_model_delay({seconds!r}): valid: seconds in "
                                 f"[0, {(DELAY_CAP - 3) * self.spec.sim_dt:g}]; {self.model_delay:g} s stays")

    def set_friction_estimate(self, on: bool) -> None:
        """Estimate the friction online in the C step (``wmpc_controller_set_friction_estimate``; it forgets the
        samples so far). The estimate is reported, the reference is not slowed to it (that is the Python loop's)."""
        self.lib.wmpc_controller_set_friction_estimate(self._ctx, int(bool(on)))

    def friction_estimate(self) -> tuple[float | None, int, np.ndarray]:
        """``(estimate or None before enough cornering samples, samples, cost per factor of FRICTION_GRID)``."""
        cost = np.zeros(15)
        n = int(self.lib.wmpc_controller_friction_cost(self._ctx, _ptr(cost)))
        mu = float(self.lib.wmpc_controller_friction_estimate(self._ctx))
        return (mu if mu > 0 else None), n, cost

    @property
    def model_mu_scale(self) -> float:
        """The friction factor the package's model was generated for."""
        return float(self.lib.wmpc_model_mu_scale())

    # -- inputs
    def set_reference(self, ref) -> None:
        """Give the path to follow (a :class:`wmpc_fmi.track.Reference`).

        Raises:
            ParameterError: the C side rejected the reference.
        """
        arrays = [np.ascontiguousarray(a, dtype=float) for a in (ref.s, ref.x, ref.y, ref.psi, ref.v)]
        rc = self.lib.wmpc_controller_set_reference(self._ctx, len(arrays[0]), *map(_ptr, arrays),
                                                    float(ref.length), int(ref.closed))
        if rc != 0:
            raise ParameterError(f"reference '{ref.name}' rejected (non-finite values or s not increasing)")

    def _reset(self) -> None:
        self.lib.wmpc_controller_reset(self._ctx)

    def _cold_start(self, mode, iterations) -> None:
        set_cold_start(self.lib, self.lib.wmpc_controller_rti(self._ctx), mode, iterations)

    def request_safe_stop(self, pose_known: bool = True) -> None:
        """Latch the driver's safe stop (``wmpc_request_safe_stop`` on ``wmpc_controller_rti``); reset clears it."""
        self.lib.wmpc_request_safe_stop(self.lib.wmpc_controller_rti(self._ctx), int(pose_known))

    def inject_qp_failures(self, n: int) -> None:
        """Test hook: the next ``n`` steps take their QP as failed (``wmpc_inject_qp_failures`` on
        ``wmpc_controller_rti``, see :meth:`~wmpc_fmi.mpc.rti.RtiController.inject_qp_failures`); reset clears it."""
        inject_qp_failures(self.lib, self.lib.wmpc_controller_rti(self._ctx), n)

    # -- hot path
    def _step(self, x):
        self._x[:] = x
        st = self.lib.wmpc_controller_step(self._ctx, self._xp, self._cp)
        self.lib.wmpc_controller_get_info(self._ctx, self._ip)
        i = self._info
        return StepRecord(self._cmd.copy(), StepStatus(st), i.qp_iter, i.solve_ms, i.s, i.lat_dev, i.vel_dev,
                          i.v_ref, bool(i.ref_end), i.near_index)

    # -- outputs
    def timing(self) -> dict[str, float]:
        """Step-time statistics of the C side since create/reset: n_steps, last/max/mean/last_qp [ms]."""
        t = WmpcTiming()
        self.lib.wmpc_controller_get_timing(self._ctx, C.byref(t))
        return {"n_steps": t.n_steps, "last_ms": t.last_ms, "max_ms": t.max_ms,
                "mean_ms": t.total_ms / t.n_steps if t.n_steps else 0.0, "last_qp_ms": t.last_qp_ms}

    def plan(self) -> tuple[np.ndarray, np.ndarray]:
        """Last plan: states ``(N+1, 8)`` and inputs ``(N, 2)``."""
        xs, us = np.zeros((self.spec.N + 1, NX)), np.zeros((self.spec.N, NU))
        self.lib.wmpc_get_plan(self.lib.wmpc_controller_rti(self._ctx), _ptr(xs), _ptr(us))
        return xs, us

    def close(self) -> None:
        if self._ctx:
            self.lib.wmpc_controller_free(self._ctx)
            self._ctx = None


def _profile_from_manifest(path: Path, spec: OcpSpec):
    """The loop profile the package was built for (manifest's ``profile_conditions``, else from its spec)."""
    from ..mpc.profile import LoopProfile, profile_of_spec

    try:
        cond = json.loads(path.read_text()).get("profile_conditions") if path.is_file() else None
        return LoopProfile.from_dict(cond, where=f"{path}: profile_conditions") if cond else profile_of_spec(spec)
    except (OSError, ValueError) as exc:
        raise ConfigError(f"{path}: field 'profile_conditions' unreadable: {exc}") from exc


def _spec_from_manifest(path: Path) -> OcpSpec:
    if not path.is_file():
        return OcpSpec()
    try:
        ocp = json.loads(path.read_text()).get("ocp", {})
        spec = OcpSpec(**ocp)
    except (OSError, ValueError, TypeError) as exc:
        raise ConfigError(f"{path}: field 'ocp' unreadable: {exc}") from exc
    return spec
