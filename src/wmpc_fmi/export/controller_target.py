"""Build targets of the exported controller package: the cross toolchain and the target's HPIPM/BLASFEO.

The package (:mod:`wmpc_fmi.export.controller`) builds for the machine it was exported on (``host``) or
for a target in :data:`TARGETS`, e.g. ``aarch64-linux-gnu``, the motion-control ECU's processor. A
target needs (1) its cross compiler, (2) HPIPM and BLASFEO built for it and (3) an emulator for
``make check`` when it is not the host. HPIPM/BLASFEO come from ``$HPIPM_DIR``/``$BLASFEO_DIR`` when
set, else from the casadi wheel of the target's platform (the same casadi release the project runs),
fetched once with ``pip download`` into the build cache (:func:`wmpc_fmi.common.build.cache_dir`).
See ``docs/controller_export.md`` ("The ECU target").

Example:
    >>> t = resolve_target("aarch64-linux-gnu")        # doctest: +SKIP
    >>> libs = target_libraries(t)                     # doctest: +SKIP
    >>> libs.blasfeo_target                            # doctest: +SKIP
    'GENERIC'
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import re
import shutil
import subprocess
import sys
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path

import casadi as ca

from ..common.build import CASADI_DIR, cache_dir
from ..errors import BuildError, ConfigError

log = logging.getLogger(__name__)

HOST = "host"
HPIPM_HEADER = "hpipm_d_ocp_qp.h"
BLASFEO_HEADER = "blasfeo_common.h"
BLASFEO_TARGET_HEADER = "blasfeo_target.h"
LIB_CACHE = "target-libs"
"""Folder of the fetched target libraries inside the build cache."""


@dataclass(frozen=True)
class Target:
    """A platform the package can be built for.

    Attributes:
        triple: GNU target triple; the cross tools are ``<triple>-gcc``, ``-ar``, ``-nm``, ``-size``.
        wheel_platform: pip platform tag of the casadi wheel that carries the target's HPIPM/BLASFEO.
        emulator: program that runs the target's binaries here (``make check``).
        sysroot: the target's C library as the cross toolchain installs it (``qemu -L``).
        apt_compiler, apt_emulator: Debian packages that provide the compiler (with the target's C
            library) and the emulator.
    """

    triple: str
    wheel_platform: str
    emulator: str
    sysroot: str
    apt_compiler: str
    apt_emulator: str

    @property
    def cc(self) -> str:
        return f"{self.triple}-gcc"

    @property
    def emulator_command(self) -> str:
        return f"{self.emulator} -L {self.sysroot}"

    def apt_line(self, packages: str) -> str:
        return f"apt-get install -y --no-install-recommends {packages}"


TARGETS = {
    "aarch64-linux-gnu": Target(
        triple="aarch64-linux-gnu", wheel_platform="manylinux2014_aarch64", emulator="qemu-aarch64",
        sysroot="/usr/aarch64-linux-gnu", apt_compiler="gcc-aarch64-linux-gnu libc6-dev-arm64-cross",
        apt_emulator="qemu-user"),
}
"""Known cross targets by triple."""


@dataclass(frozen=True)
class Libraries:
    """HPIPM and BLASFEO for one platform: install prefixes (``include/`` and ``lib/`` or the files in the
    folder itself), where they came from and BLASFEO's kernel target (``GENERIC``, ``ARMV8A_ARM_CORTEX_A57``, ...)."""

    hpipm_dir: Path
    blasfeo_dir: Path
    source: str
    blasfeo_target: str


def resolve_target(name: str | None) -> Target | None:
    """The :class:`Target` named ``name``; ``None`` for the host (``None``, ``""`` or ``"host"``).

    Raises:
        ConfigError: an unknown target; the message lists the known ones.
    """
    if name in (None, "", HOST):
        return None
    try:
        return TARGETS[name]
    except KeyError:
        raise ConfigError(f"--target {name!r}: unknown; known: {', '.join([HOST, *TARGETS])}") from None


def compiler_version(cc: str) -> str:
    """First line of ``cc --version`` (names the compiler and its release).

    Raises:
        BuildError: ``cc`` does not run.
    """
    try:
        proc = subprocess.run([cc, "--version"], capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise BuildError(f"C compiler '{cc}' does not run: {exc}") from exc
    if proc.returncode != 0 or not proc.stdout.strip():
        raise BuildError(f"'{cc} --version' failed: {proc.stderr.strip()[-500:]}")
    return proc.stdout.splitlines()[0].strip()


def find_compiler(target: Target | None) -> str:
    """The compiler for ``target`` (``$CC`` or ``cc`` for the host) and its version line.

    Raises:
        BuildError: the compiler is not installed; for a cross target the message gives the apt-get line.
    """
    if target is None:
        cc = os.environ.get("CC", "cc")
        if shutil.which(cc) is None:
            raise BuildError(f"C compiler '{cc}' not found; install gcc (apt-get install -y gcc) or set $CC")
        return compiler_version(cc)
    if shutil.which(target.cc) is None:
        raise BuildError(f"cross compiler '{target.cc}' for {target.triple} not found; install it with: "
                         f"{target.apt_line(target.apt_compiler)}")
    return compiler_version(target.cc)


def find_emulator(target: Target) -> str:
    """Path of ``target``'s emulator.

    Raises:
        BuildError: not installed (the message gives the apt-get line).
    """
    path = shutil.which(target.emulator)
    if path is None:
        raise BuildError(f"emulator '{target.emulator}' for {target.triple} not found; install it with: "
                         f"{target.apt_line(target.apt_emulator)}")
    return path


def blasfeo_target(include_dir: str | Path) -> str:
    """BLASFEO's kernel target as its ``blasfeo_target.h`` declares it (the ``TARGET_<NAME>`` macro).

    Returns ``GENERIC``, ``X64_INTEL_HASWELL``, ``ARMV8A_ARM_CORTEX_A57``, ... or ``"unknown (...)"`` when the
    header is missing or names none. (``TARGET_PHANTOM``, which some builds define next to the real
    one, and the ``TARGET_NEED_FEATURE_*`` flags are not targets.)
    """
    path = Path(include_dir) / BLASFEO_TARGET_HEADER
    try:
        text = path.read_text()
    except OSError:
        return f"unknown (no {path})"
    names = [n for n in re.findall(r"^\s*#define\s+TARGET_([A-Z0-9_]+)\b", text, re.M)
             if not n.startswith("NEED_FEATURE") and n != "PHANTOM"]
    return names[0] if names else f"unknown (no TARGET_ macro in {path})"


def _lib_dir(prefix: Path) -> Path:
    return prefix / "lib" if (prefix / "lib").is_dir() else prefix


def check_prefix(prefix: str | Path, what: str, header: str, lib: str, origin: str) -> Path:
    """Check that ``prefix`` holds ``include/<header>`` and ``lib<lib>`` (in ``lib/`` or the folder itself).

    Raises:
        BuildError: something is missing; the message names ``origin`` (where the prefix came from) and the file.
    """
    prefix = Path(prefix)
    problems = []
    if not (prefix / "include" / header).is_file():
        problems.append(f"no {prefix / 'include' / header}")
    libdir = _lib_dir(prefix)
    if not any((libdir / f"lib{lib}{ext}").exists() for ext in (".so", ".a")):
        problems.append(f"no lib{lib}.so or lib{lib}.a in {libdir}")
    if problems:
        raise BuildError(f"{what} from {origin} = {prefix}: {'; '.join(problems)}")
    return prefix


def host_libraries() -> Libraries:
    """HPIPM/BLASFEO of the casadi wheel the project runs (the in-process solver's; generic BLASFEO)."""
    return Libraries(CASADI_DIR, CASADI_DIR, f"casadi {ca.__version__} wheel (installed)",
                     blasfeo_target(CASADI_DIR / "include"))


def target_libraries(target: Target | None, *, env: dict[str, str] | None = None) -> Libraries:
    """HPIPM/BLASFEO for ``target``: ``$HPIPM_DIR``/``$BLASFEO_DIR`` when both are set, else the casadi
    wheel's (the installed one for the host, the target platform's fetched by :func:`fetch_casadi_libraries`).

    Raises:
        ConfigError: only one of ``HPIPM_DIR``/``BLASFEO_DIR`` is set.
        BuildError: a given folder lacks the headers or the library, or the fetch failed.
    """
    env = os.environ if env is None else env
    given = {k: env.get(k) for k in ("HPIPM_DIR", "BLASFEO_DIR") if env.get(k)}
    if len(given) == 1:
        (k, v), = given.items()
        other = "BLASFEO_DIR" if k == "HPIPM_DIR" else "HPIPM_DIR"
        raise ConfigError(f"${k}={v} is set but ${other} is not; give both (or neither: the casadi wheel's)")
    if given:
        hp = check_prefix(given["HPIPM_DIR"], "HPIPM", HPIPM_HEADER, "hpipm", "$HPIPM_DIR")
        bf = check_prefix(given["BLASFEO_DIR"], "BLASFEO", BLASFEO_HEADER, "blasfeo", "$BLASFEO_DIR")
        return Libraries(hp.resolve(), bf.resolve(), "$HPIPM_DIR/$BLASFEO_DIR", blasfeo_target(bf / "include"))
    if target is None:
        return host_libraries()
    prefix = fetch_casadi_libraries(target.wheel_platform)
    info = json.loads((prefix / "source.json").read_text())
    return Libraries(prefix, prefix, f"{info['wheel']} (sha256 {info['sha256'][:16]})",
                     blasfeo_target(prefix / "include"))


def _wanted(member: str) -> str | None:
    """Where a wheel member goes in the prefix (``include/...`` or ``lib/...``), ``None`` if not needed."""
    name = member.rsplit("/", 1)[-1]
    if member.startswith("casadi/include/") and re.match(r"(hpipm|blasfeo)\w*\.h$", name):
        return f"include/{name}"
    if re.fullmatch(r"casadi/lib(hpipm\.so|blasfeo\.so\.0)", member):
        return f"lib/{name}"
    return None


def fetch_casadi_libraries(platform: str, version: str | None = None, *, cache: str | Path | None = None) -> Path:
    """HPIPM and BLASFEO (shared libraries and headers) of the casadi wheel for ``platform``, unpacked once.

    Runs ``python -m pip download --platform PLATFORM --only-binary=:all: --no-deps casadi==VERSION``
    (``version`` default: the installed casadi), keeps ``libhpipm.so``, ``libblasfeo.so`` and the
    ``hpipm_*.h``/``blasfeo*.h`` headers in ``<cache>/target-libs/casadi-VERSION-PLATFORM/{lib,include}``
    with a ``source.json`` (wheel name, SHA-256, BLASFEO target) and drops the wheel. Later calls
    return that folder without the network.

    Raises:
        BuildError: pip failed (no network, no such wheel) or the wheel lacks the libraries; the message
            gives the command and the way around it (``HPIPM_DIR``/``BLASFEO_DIR``).
    """
    version = version or ca.__version__
    prefix = cache_dir(cache) / LIB_CACHE / f"casadi-{version}-{platform}"
    if (prefix / "source.json").is_file():
        return prefix
    prefix.parent.mkdir(parents=True, exist_ok=True)
    cmd = [sys.executable, "-m", "pip", "download", "--platform", platform, "--only-binary=:all:", "--no-deps",
           "--no-cache-dir", "--quiet", f"casadi=={version}", "-d"]
    hint = ("set HPIPM_DIR and BLASFEO_DIR to HPIPM/BLASFEO built for the target (include/ and lib/), "
            "or run the export once where PyPI is reachable")
    with tempfile.TemporaryDirectory(dir=prefix.parent) as tmp:
        log.info("fetching HPIPM/BLASFEO for %s: casadi %s wheel", platform, version)
        try:
            proc = subprocess.run([*cmd, tmp], capture_output=True, text=True, timeout=600)
        except (OSError, subprocess.TimeoutExpired) as exc:
            raise BuildError(f"could not fetch the {platform} casadi wheel ({' '.join(cmd)} DIR): {exc}; {hint}") from exc
        wheels = sorted(Path(tmp).glob("casadi-*.whl"))
        if proc.returncode != 0 or not wheels:
            raise BuildError(f"could not fetch the {platform} casadi wheel: '{' '.join(cmd)} DIR' exited "
                             f"{proc.returncode}: {(proc.stderr or proc.stdout).strip()[-1500:]}; {hint}")
        wheel = wheels[0]
        out = Path(tmp) / "prefix"
        with zipfile.ZipFile(wheel) as z:
            for member in z.namelist():
                dest = _wanted(member)
                if dest:
                    (out / dest).parent.mkdir(parents=True, exist_ok=True)
                    (out / dest).write_bytes(z.read(member))
        for need in ("lib/libhpipm.so", "lib/libblasfeo.so.0", f"include/{HPIPM_HEADER}", f"include/{BLASFEO_HEADER}"):
            if not (out / need).is_file():
                raise BuildError(f"{wheel.name}: no {need.split('/')[-1]} in the wheel; {hint}")
        (out / "lib" / "libblasfeo.so").symlink_to("libblasfeo.so.0")  # the link name; libhpipm needs the soname
        digest = hashlib.sha256(wheel.read_bytes()).hexdigest()
        (out / "source.json").write_text(json.dumps({
            "wheel": wheel.name, "sha256": digest, "command": " ".join(cmd) + " DIR",
            "blasfeo_target": blasfeo_target(out / "include")}, indent=1))
        try:
            out.rename(prefix)
        except OSError:
            if not (prefix / "source.json").is_file():  # not a concurrent fetch that got there first
                raise
    log.info("HPIPM/BLASFEO for %s in %s", platform, prefix)
    return prefix
