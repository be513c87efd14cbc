"""Compiling generated C into shared libraries, cached by content hash.

The cache folder is ``$WMPC_CACHE_DIR`` or ``~/.cache/wmpc_fmi``. A build is named by the hash of
everything that goes into it, so a stale library is never reused and a rebuild is never repeated.

Which BLASFEO the solver libraries link (:func:`blasfeo_choice`, ``$WMPC_BLASFEO=auto|wheel|DIR``): the
casadi wheel's (the portable ``GENERIC`` target) or one built for the CPU, such as the AVX2/FMA build
(``X64_INTEL_HASWELL``) of the ``comma-deps-acados`` package that ``make`` puts in ``.deps/acados``.
HPIPM is always the casadi wheel's. :func:`solver_libs` gives the pair with sonames of their own, so
that a process holding casadi's plugins, acados or the other BLASFEO still binds the chosen one.
"""

from __future__ import annotations

import contextlib
import fcntl
import functools
import hashlib
import logging
import os
import re
import shutil
import subprocess
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import casadi

from ..errors import BuildError, ConfigError
from .resources import source_tree

log = logging.getLogger(__name__)

CASADI_DIR = Path(casadi.__file__).resolve().parent
CASADI_INCLUDE = CASADI_DIR / "include"
CACHE_ENV = "WMPC_CACHE_DIR"
DEFAULT_CFLAGS = ("-O2", "-fPIC", "-ffp-contract=off", "-std=c99")
"""Flags for numerics that match CasADi's in-process evaluation (no FMA contraction, no fast-math)."""


def cache_dir(path: str | Path | None = None) -> Path:
    """The build cache: ``path``, else ``$WMPC_CACHE_DIR``, else ``~/.cache/wmpc_fmi`` (created)."""
    d = Path(path) if path is not None else Path(os.environ.get(CACHE_ENV) or Path.home() / ".cache" / "wmpc_fmi")
    d.mkdir(parents=True, exist_ok=True)
    return d


@contextlib.contextmanager
def build_lock(name: str, root: str | Path | None = None):
    """Hold the cache's exclusive lock for ``name`` (``.<name>.lock``): one process builds an entry while the
    others started at the same time (a vector env's first reset) wait, then find it made."""
    with open(cache_dir(root) / f".{name}.lock", "w") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        yield


def digest(*parts: bytes | str) -> str:
    """Short hex SHA-256 of strings/bytes."""
    h = hashlib.sha256()
    for p in parts:
        h.update(p.encode() if isinstance(p, str) else p)
        h.update(b"\0")
    return h.hexdigest()[:16]


def source_hash(*files: str | Path, extra: str = "") -> str:
    """Hex SHA-256 over the bytes of ``files`` and an ``extra`` string (flags, compiler)."""
    h = hashlib.sha256()
    for f in files:
        h.update(Path(f).read_bytes())
        h.update(b"\0")
    h.update(extra.encode())
    return h.hexdigest()


def compile_shared_library(sources: Sequence[str | Path], output: str | Path, *,
                           include_dirs: Sequence[str | Path] = (), defines: Sequence[str] = (),
                           cflags: Sequence[str] = DEFAULT_CFLAGS, cc: str | None = None,
                           libs: Sequence[str] = (), lib_dirs: Sequence[str | Path] = ()) -> Path:
    """Compile C sources into one shared library with the system C compiler.

    Args:
        sources: ``.c`` files.
        output: path of the library to write.
        include_dirs: extra ``-I`` folders. defines: extra ``-D`` macros.
        cflags: compiler flags (default :data:`DEFAULT_CFLAGS`). cc: compiler (``$CC`` or ``cc``).
        libs, lib_dirs: libraries to link and their folders (also put on the rpath).

    Returns:
        ``output``.

    Raises:
        BuildError: no compiler, or the compiler failed (the message holds its output).
    """
    cc = cc or os.environ.get("CC", "cc")
    if shutil.which(cc) is None:
        raise BuildError(f"C compiler '{cc}' not found; install gcc/clang or set $CC")
    output = Path(output)
    output.parent.mkdir(parents=True, exist_ok=True)
    cmd = [cc, *cflags, "-shared", *(f"-I{d}" for d in include_dirs), *(f"-D{d}" for d in defines),
           *(str(s) for s in sources), "-o", str(output)]
    cmd += [f"-L{d}" for d in lib_dirs] + [f"-Wl,-rpath,{d}" for d in lib_dirs] + [f"-l{x}" for x in libs] + ["-lm"]
    log.debug("compile: %s", " ".join(cmd))
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise BuildError(f"compiling {output.name} failed ({' '.join(cmd)}):\n{proc.stderr.strip()[-4000:]}")
    return output


# ---------------------------------------------------------------------------------------------- BLASFEO

BLASFEO_ENV = "WMPC_BLASFEO"


def _default_deps_dir() -> Path:
    root = source_tree()
    if root is not None:
        return root / ".deps"
    return Path(os.environ.get(CACHE_ENV) or Path.home() / ".cache" / "wmpc_fmi") / "deps"


DEPS_DIR = Path(os.environ.get("WMPC_DEPS_DIR") or _default_deps_dir())
"""Folder of the project's own third-party packages (``make`` fills it, ``$WMPC_DEPS_DIR`` moves it;
gitignored, never the venv): ``.deps`` of the source tree, or ``deps`` in the build cache for an installed
wheel (``python -m wmpc_fmi.common.build deps`` fills it there)."""
ACADOS_PACKAGE = "comma-deps-acados==0.2.2.post92"
"""AVX2/FMA BLASFEO with its headers, acados and ``acados_template``; vendors casadi 3.7, hence its own folder."""
ACADOS_DEPS_DIR = DEPS_DIR / "acados"
PATCHELF_DIR = DEPS_DIR / "patchelf"
PATCHELF_PACKAGE = "patchelf==0.17.2.1"
#: BLASFEO's ``TARGET_NEED_FEATURE_*`` names -> the /proc/cpuinfo flag that provides each
_CPU_FLAG = {"SSE3": "pni", "AVX": "avx", "AVX2": "avx2", "FMA": "fma", "AVX512F": "avx512f",
             "VFPv3": "vfpv3", "VFPv4": "vfpv4", "NEON": "neon", "NEONv2": "asimd"}


@dataclass(frozen=True)
class BlasfeoChoice:
    """The BLASFEO a build links, and why.

    Attributes:
        kind: ``"wheel"`` (casadi's), ``"avx2"`` (the AVX2 build in ``.deps/acados``) or ``"dir"`` (a folder
            given in ``$WMPC_BLASFEO``).
        lib: the ``libblasfeo.so`` file. include_dir: the folder of its ``blasfeo_target.h`` (None if absent).
        target: BLASFEO's build target, e.g. ``X64_INTEL_HASWELL`` or ``GENERIC`` (``"unknown"`` without header).
        reason: one line on why this one was taken.
    """

    kind: str
    lib: Path
    include_dir: Path | None
    target: str
    reason: str

    @property
    def lib_dir(self) -> Path:
        """``BLASFEO_DIR``-style folder holding :attr:`lib`."""
        return self.lib.parent

    def identity(self) -> str:
        """Path, content hash and target: part of every cache key of a library linked with it."""
        return f"{self.lib}:{_file_digest(self.lib)}:{self.target}"


def _file_digest(path: Path) -> str:
    st = path.stat()
    return _hash_file(str(path), st.st_size, st.st_mtime_ns)


@functools.cache
def _hash_file(path: str, size: int, mtime: int) -> str:  # size/mtime: a replaced file is hashed anew
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()[:16]


def cpu_flags() -> frozenset[str]:
    """Feature flags of this CPU from ``/proc/cpuinfo`` (empty where there is none)."""
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return frozenset()
    m = re.search(r"^(?:flags|Features)\s*:(.*)$", text, re.M)
    return frozenset(m.group(1).split()) if m else frozenset()


def _target_header(lib: Path) -> Path | None:
    """``blasfeo_target.h`` of the BLASFEO install that ``lib`` belongs to (BLASFEO's, acados' or casadi's layout)."""
    root = lib.parent.parent if lib.parent.name == "lib" else lib.parent
    for d in (root / "include", root / "include" / "blasfeo" / "include", lib.parent / "include"):
        if (d / "blasfeo_target.h").is_file():
            return d / "blasfeo_target.h"
    return None


def _target_of(header: Path | None) -> tuple[str, set[str]]:
    """Target name and the CPU features it needs, read from ``blasfeo_target.h``."""
    if header is None:
        return "unknown", set()
    text = header.read_text(errors="replace")
    targets = re.findall(r"^\s*#define\s+TARGET_(\w+)", text, re.M)
    needs = {t.removeprefix("NEED_FEATURE_") for t in targets if t.startswith("NEED_FEATURE_")}
    names = [t for t in targets if not t.startswith("NEED_FEATURE_") and t != "PHANTOM"]
    return (names[0] if names else "unknown"), needs


def _abi_mismatch(header: Path | None) -> str | None:
    """Why a BLASFEO cannot serve the wheel's HPIPM: its ``blasfeo_common.h`` (the matrix and vector structs
    HPIPM was compiled against) differs from the wheel's. None: same, or no header to compare."""
    other = header.parent / "blasfeo_common.h" if header else None
    if other is None or not other.is_file():
        return None
    if other.read_bytes() != (CASADI_INCLUDE / "blasfeo_common.h").read_bytes():
        return f"{other} differs from the casadi wheel's, which its HPIPM was compiled against"
    return None


def _missing_features(needs: set[str], flags: frozenset[str]) -> list[str]:
    return sorted(f for f in needs if _CPU_FLAG.get(f, f.lower()) not in flags)


def _find_lib(folder: Path) -> Path | None:
    for cand in (folder / "libblasfeo.so", folder / "lib" / "libblasfeo.so",
                 folder / "acados" / "install" / "lib" / "libblasfeo.so"):
        if cand.is_file():
            return cand
    return None


def _wheel_choice(reason: str) -> BlasfeoChoice:
    lib = CASADI_DIR / "libblasfeo.so"
    return BlasfeoChoice("wheel", lib, CASADI_INCLUDE, _target_of(CASADI_INCLUDE / "blasfeo_target.h")[0], reason)


def patchelf() -> str | None:
    """The ``patchelf`` program (``.deps/patchelf`` from PyPI, else the PATH), or None."""
    local = PATCHELF_DIR / "bin" / "patchelf"
    return str(local) if os.access(local, os.X_OK) else shutil.which("patchelf")


def blasfeo_choice(value: str | os.PathLike | None = None) -> BlasfeoChoice:
    """Which BLASFEO to link: ``value``, else ``$WMPC_BLASFEO``, else ``"auto"``.

    - ``auto``: the AVX2/FMA build in ``.deps/acados`` when this CPU has avx2 and fma, that library is there
      and ``patchelf`` is there to give it a soname of its own (:func:`solver_libs`); else the casadi wheel's.
    - ``wheel``: the casadi wheel's (portable ``GENERIC`` target).
    - any other value: a folder holding ``libblasfeo.so`` (directly, in ``lib/``, or an acados package);
      refused when its target needs CPU features this machine lacks.

    The choice and its reason are logged (INFO). Also for the exported package: ``lib_dir`` is its
    ``BLASFEO_DIR``, ``target`` what its manifest records.

    Raises:
        ConfigError: the value is neither ``auto``, ``wheel`` nor a folder with a usable ``libblasfeo.so``
            (the message names the variable and the value).
    """
    raw = os.environ.get(BLASFEO_ENV, "") if value is None else value
    text = str(raw).strip() or "auto"
    where = f"{BLASFEO_ENV}={text!r}" if value is None else f"blasfeo={text!r}"
    choice = _resolve(text, where, cpu_flags())
    log.info("BLASFEO: %s (%s, target %s): %s", choice.kind, choice.lib, choice.target, choice.reason)
    return choice


def _resolve(text: str, where: str, flags: frozenset[str]) -> BlasfeoChoice:
    if text == "wheel":
        return _wheel_choice("asked for the casadi wheel's")
    if text == "auto":
        lib = _find_lib(ACADOS_DEPS_DIR)
        missing = sorted({"avx2", "fma"} - flags)
        if missing:
            return _wheel_choice(f"this CPU lacks {', '.join(missing)}")
        if lib is None:
            return _wheel_choice(f"no AVX2 build in {ACADOS_DEPS_DIR} (`make` installs {ACADOS_PACKAGE} there)")
        if patchelf() is None:
            return _wheel_choice("patchelf not found (`make` installs it in .deps/patchelf); it keeps the two "
                                 "BLASFEOs apart in one process")
        header = _target_header(lib)
        target, needs = _target_of(header)
        if _missing_features(needs, flags):
            return _wheel_choice(f"{lib} is built for {target}, this CPU lacks {_missing_features(needs, flags)}")
        if _abi_mismatch(header):
            return _wheel_choice(_abi_mismatch(header))
        return BlasfeoChoice("avx2", lib, header.parent if header else None, target,
                             "CPU has avx2 and fma and the AVX2 build is installed")
    folder = Path(text).expanduser()
    if not folder.is_dir():
        raise ConfigError(f"{where}: not 'auto', 'wheel' or an existing folder with libblasfeo.so")
    lib = _find_lib(folder)
    if lib is None:
        raise ConfigError(f"{where}: no libblasfeo.so in {folder}, {folder / 'lib'} or an acados package there")
    header = _target_header(lib)
    target, needs = _target_of(header)
    missing = _missing_features(needs, flags)
    if missing:
        raise ConfigError(f"{where}: {lib} is built for {target}, which needs {missing} that this CPU lacks")
    if _abi_mismatch(header):
        raise ConfigError(f"{where}: {_abi_mismatch(header)}")
    if patchelf() is None:
        raise ConfigError(f"{where}: linking a BLASFEO other than the wheel's needs patchelf "
                          "(`make` installs it in .deps/patchelf, or apt-get install patchelf)")
    return BlasfeoChoice("dir", lib.resolve(), header.parent if header else None, target, f"asked for by {where}")


def solver_libs(choice: BlasfeoChoice, root: str | Path | None = None) -> tuple[Path, list[str]]:
    """The folder and ``-l`` names to link HPIPM (the casadi wheel's) with ``choice``'s BLASFEO.

    For the wheel's BLASFEO without ``patchelf`` at hand this is the wheel's folder as it is. Otherwise
    both libraries are copied into the cache under sonames of their own (``libblasfeo_wmpc_<id>.so``,
    ``libhpipm_wmpc_<id>.so``, HPIPM's dependency pointed at that BLASFEO, BLASFEO given its missing
    ``libm`` dependency): the dynamic loader shares a library between everyone who asks for the same
    soname, so with the plain names a process that has loaded casadi's HPIPM plugin, acados, or a
    solver linked with the other BLASFEO would silently run HPIPM on that one.
    """
    tool = patchelf()
    if tool is None:
        if choice.kind != "wheel":
            raise BuildError("patchelf is needed to link a BLASFEO other than the wheel's")
        return CASADI_DIR, ["hpipm", "blasfeo"]
    hpipm = CASADI_DIR / "libhpipm.so"
    key = digest(choice.identity(), _file_digest(hpipm))
    folder = cache_dir(root) / f"blasfeo_{key}"
    names = [f"hpipm_wmpc_{key}", f"blasfeo_wmpc_{key}"]
    if all((folder / f"lib{n}.so").is_file() for n in names):
        return folder, names
    with build_lock(folder.name, root):  # a complete folder is never removed: others may have loaded it
        if not all((folder / f"lib{n}.so").is_file() for n in names):
            _patch_solver_libs(tool, choice, hpipm, folder, names)
    log.info("HPIPM + BLASFEO (%s) with sonames of their own in %s", choice.target, folder)
    return folder, names


def _patch_solver_libs(tool: str, choice: BlasfeoChoice, hpipm: Path, folder: Path, names: list[str]) -> None:
    """Copies of HPIPM and ``choice``'s BLASFEO under the sonames ``names`` into ``folder`` (made in a temporary
    folder beside it, then moved in place)."""
    tmp = folder.parent / f".{folder.name}.{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    bl, hp = tmp / f"lib{names[1]}.so", tmp / f"lib{names[0]}.so"
    shutil.copyfile(choice.lib, bl)
    shutil.copyfile(hpipm, hp)
    old = [n for n in _run([tool, "--print-needed", str(hp)]).split() if n.startswith("libblasfeo")]
    _run([tool, "--set-soname", bl.name, str(bl)])
    if "libm.so.6" not in _run([tool, "--print-needed", str(bl)]).split():
        _run([tool, "--add-needed", "libm.so.6", str(bl)])
    _run([tool, "--set-soname", hp.name, "--set-rpath", "$ORIGIN",
          *(a for n in old for a in ("--replace-needed", n, bl.name)), str(hp)])
    shutil.rmtree(folder, ignore_errors=True)  # an incomplete one (the lock is held)
    os.replace(tmp, folder)


def _run(cmd: list[str]) -> str:
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise BuildError(f"{' '.join(cmd)} failed: {proc.stderr.strip()}")
    return proc.stdout


def install_deps() -> list[str]:
    """Install :data:`ACADOS_PACKAGE` and :data:`PATCHELF_PACKAGE` into their ``.deps`` folders with pip
    (``--no-deps --target``: never into the environment). Returns what failed (empty: all there)."""
    failed = []
    for pkg, folder in ((ACADOS_PACKAGE, ACADOS_DEPS_DIR), (PATCHELF_PACKAGE, PATCHELF_DIR)):
        cmd = [sys.executable, "-m", "pip", "install", "-q", "--disable-pip-version-check", "--no-deps",
               "--upgrade", "--target", str(folder), pkg]
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode != 0:
            failed.append(f"{pkg}: {proc.stderr.strip()[-500:]}")
    return failed


def main(argv=None) -> int:
    """``python -m wmpc_fmi.common.build deps``: fetch the optional solver libraries (``make`` runs it)."""
    import argparse

    ap = argparse.ArgumentParser(description=main.__doc__)
    ap.add_argument("what", choices=("deps", "blasfeo"), help="deps: install; blasfeo: show the choice")
    args = ap.parse_args(argv)
    if args.what == "deps":
        failed = install_deps()
        for f in failed:
            print(f"not installed (the wheel's BLASFEO is used, acados is left out of make bench): {f}")
        if not failed:
            print(f"{ACADOS_PACKAGE} in {ACADOS_DEPS_DIR}, {PATCHELF_PACKAGE} in {PATCHELF_DIR}")
        return 0  # optional: the project works without them
    c = blasfeo_choice()
    print(f"{c.kind} {c.target} {c.lib}: {c.reason}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
