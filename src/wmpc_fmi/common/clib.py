"""Loading the project's C shared libraries through ctypes with their signatures declared.

Both the in-process RTI solver and the exported controller package are plain C libraries; this is the
one place that opens such a library and checks that every symbol the Python side calls is there.
"""

from __future__ import annotations

import ctypes as C
from pathlib import Path

import numpy as np

from ..errors import BuildError

#: ``double *`` in argument lists
DoublePtr = C.POINTER(C.c_double)


def as_ptr(a: np.ndarray):
    """A ``double *`` to the data of a C-contiguous float64 array (the caller keeps ``a`` alive)."""
    return a.ctypes.data_as(DoublePtr)


def bind_library(target, path: str | Path, signatures: dict, what: str) -> C.CDLL:
    """Open ``path`` and set each symbol of ``signatures`` (``name -> (restype, argtypes)``) as an
    attribute of ``target`` with its types declared.

    Raises:
        BuildError: the file does not load, or a symbol is missing (``what`` names the library kind).
    """
    try:
        lib = C.CDLL(str(path))
    except OSError as exc:
        raise BuildError(f"{path}: cannot load the {what} library: {exc}") from exc
    for name, (res, args) in signatures.items():
        try:
            fn = getattr(lib, name)
        except AttributeError as exc:
            raise BuildError(f"{path}: symbol {name} missing; not a {what} library") from exc
        fn.restype, fn.argtypes = res, args
        setattr(target, name, fn)
    return lib
