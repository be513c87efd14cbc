"""Compiling generated C into shared libraries, cached by content hash.

The cache folder is ``$WMPC_CACHE_DIR`` or ``~/.cache/wmpc_fmi``. A build is named by the hash of
everything that goes into it, so a stale library is never reused and a rebuild is never repeated.
"""

from __future__ import annotations

import hashlib
import logging
import os
import shutil
import subprocess
from collections.abc import Sequence
from pathlib import Path

import casadi

from ..errors import BuildError

log = logging.getLogger(__name__)

REPO_ROOT = Path(__file__).resolve().parents[3]
CONTROLLER_EXPORT_DIR = REPO_ROOT / "controller_export"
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
