"""The CLI's input layer: every option is parsed and checked by the parser, before a command runs.

Options get a checking ``type=`` from here (``number``, ``count``, ``seed``, ``in_file``, ``out_dir``,
``out_file``, ``image_file``) instead of a bare ``float``/``int``/``Path``: argparse calls it while parsing, so
a bad value never reaches the command, and :class:`~wmpc_fmi.cli.WmpcArgumentParser` turns its complaint
into the one error of the CLI (:class:`~wmpc_fmi.errors.ConfigError`, exit 2, one line ``wmpc CMD: error:
--flag VALUE: what is wrong; valid: ...``). Values that only a file can check (a start index against the
track, a set index against the catalog) are checked by the functions at the end of this module, called by
the command before any build, solve or worker starts. docs/input_contract.md says how to add an option.

Example::

    p.add_argument("--substeps", type=count(hi=100, cost=lambda n: f"{n * 7.4e3 / 1e6:.3g} MB of C"), default=4)
"""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path

from ..errors import ConfigError

#: the largest seed numpy's and torch's generators take
SEED_MAX = 2**32 - 1


class _Check:
    """A checking ``type=`` for argparse: ``__call__(text) -> value`` or :class:`argparse.ArgumentTypeError`
    with ``"TEXT: what is wrong; valid: ..."`` (the parser puts the flag in front)."""

    def __init__(self, name: str, func):
        self.__name__ = name
        self._func = func

    def __call__(self, text):
        return self._func(text)

    def __repr__(self) -> str:
        return self.__name__


def _fail(text, why: str):
    raise argparse.ArgumentTypeError(f"{text}: {why}")


def _bounds_text(gt, ge, lt, le, unit: str) -> str:
    lo = f"> {gt:g}" if gt is not None else f">= {ge:g}" if ge is not None else ""
    hi = f"< {lt:g}" if lt is not None else f"<= {le:g}" if le is not None else ""
    both = " and ".join(p for p in (lo, hi) if p)
    return f"a finite number{f' of {unit}' if unit else ''}{' ' + both if both else ''}"


def number(*, gt: float | None = None, ge: float | None = None, lt: float | None = None, le: float | None = None,
           unit: str = "") -> _Check:
    """A finite float within the given bounds (``gt``/``ge`` below, ``lt``/``le`` above).

    ``nan``, ``inf`` and values outside fail, e.g. ``--duration -5: must be a finite number of seconds > 0``.
    """
    valid = _bounds_text(gt, ge, lt, le, unit)

    def parse(text):
        try:
            v = float(text)
        except ValueError:
            _fail(text, f"not a number; valid: {valid}")
        if not (math.isfinite(v) and (gt is None or v > gt) and (ge is None or v >= ge)
                and (lt is None or v < lt) and (le is None or v <= le)):
            _fail(text, f"must be {valid}")
        return v

    return _Check("number", parse)


def count(*, lo: int = 1, hi: int | None = None, cost=None, what: str = "") -> _Check:
    """An integer in ``lo..hi``; ``hi`` bounds what could exhaust the machine, and ``cost(n)`` (a string:
    the projected time, memory or size of ``n``) goes into the message of a value above it."""

    def parse(text):
        try:
            v = int(text)
        except ValueError:
            _fail(text, f"not an integer; valid: {lo}..{hi if hi is not None else ''}{what}")
        if v < lo:
            _fail(text, f"must be an integer >= {lo}{what}")
        if hi is not None and v > hi:
            extra = f" (it would take {cost(v)})" if cost is not None else ""
            _fail(text, f"too large{extra}; valid: {lo}..{hi}{what}")
        return v

    return _Check("count", parse)


def size_text(n_bytes: float) -> str:
    """``880 GB``: a byte count with its unit, for cost messages."""
    for unit in ("B", "kB", "MB", "GB", "TB"):
        if n_bytes < 1000 or unit == "TB":
            return f"{n_bytes:.3g} {unit}"
        n_bytes /= 1000


#: a random seed: an integer in 0..2**32-1 (numpy's and torch's range)
seed = count(lo=0, hi=SEED_MAX)

#: the longest simulated run a command takes [s]: 10 h, 1.8 M closed-loop steps (about 1 h here at 2.1 ms a step)
DURATION_MAX = 36000.0

#: a simulated duration [s]: at least one 0.02 s step, at most :data:`DURATION_MAX`
duration = number(ge=0.02, le=DURATION_MAX, unit="seconds")

#: a speed-profile usage factor of the g-g-v limits, in (0, 1]
usage = number(gt=0, le=1)

#: a reference point index (checked against the track by :func:`start_index`)
point_index = count(lo=0)

#: an index (a set of a catalog, checked against it by the command)
index = count(lo=0)

#: parallel processes: 1..256
workers = count(lo=1, hi=256, what=" processes")


def in_file(*suffixes: str, what: str = "file") -> _Check:
    """An existing, readable file (with one of ``suffixes``, lower case, if given)."""

    def parse(text):
        p = Path(text)
        if not p.exists():
            _fail(text, f"no such {what}")
        if p.is_dir():
            _fail(text, f"is a folder, not a {what}")
        if not os.access(p, os.R_OK):
            _fail(text, f"cannot read the {what} (permission denied)")
        if suffixes and p.suffix.lower() not in suffixes:
            _fail(text, f"not a {what}: valid extensions {', '.join(suffixes)}")
        return p

    return _Check(what.replace(" ", "_"), parse)


def _writable_parent(text, p: Path) -> None:
    """The nearest existing ancestor of ``p`` is a folder we may create things in."""
    anc = p.parent if p.parent != p else p
    while not anc.exists() and anc != anc.parent:
        anc = anc.parent
    anc = anc if str(anc) else Path(".")
    if not anc.is_dir():
        _fail(text, f"{anc} is a file, not a folder")
    _probe(text, anc)


def _probe(text, folder: Path) -> None:
    """``folder`` takes a new file: a temporary one is created and removed (``os.access`` says yes to root on
    ``/proc`` and to a full or read-only-mounted disk's folders alike)."""
    import tempfile

    if not os.access(folder, os.W_OK | os.X_OK):
        _fail(text, f"cannot write into {folder} (permission denied)")
    try:
        fd, name = tempfile.mkstemp(dir=folder, prefix=".wmpc-write-check-")
    except OSError as exc:
        _fail(text, f"cannot write into {folder} ({exc.strerror or exc})")
    os.close(fd)
    os.unlink(name)


def _out_dir(text):
    p = Path(text)
    if p.exists() and not p.is_dir():
        _fail(text, "is a file; give a folder to write into")
    if p.is_dir():
        _probe(text, p)
    else:
        _writable_parent(text, p)
    return p


#: an output folder: not an existing file, and creatable / writable
out_dir = _Check("out_dir", _out_dir)


def out_file(*suffixes: str, what: str = "file") -> _Check:
    """An output file: not a folder, in a folder that can be created or written (``suffixes``: valid
    extensions, lower case)."""

    def parse(text):
        p = Path(text)
        if p.is_dir() or str(text).endswith(("/", os.sep)):
            _fail(text, f"is a folder; give the {what} to write")
        if suffixes and p.suffix.lower() not in suffixes:
            _fail(text, f"unknown extension {p.suffix or '(none)'!r}; valid: {', '.join(suffixes)}")
        if p.exists() and not os.access(p, os.W_OK):
            _fail(text, f"cannot overwrite this {what} (read-only or permission denied)")
        _writable_parent(text, p)
        return p

    return _Check(what.replace(" ", "_"), parse)


def image_suffixes() -> tuple[str, ...]:
    """Extensions matplotlib can write (``.png``, ``.pdf``, ``.svg``, ...)."""
    from matplotlib.backend_bases import FigureCanvasBase

    return tuple(sorted(f".{k}" for k in FigureCanvasBase.get_supported_filetypes()))


def _image(text):
    return out_file(*image_suffixes(), what="image")(text)


#: an image to write, with an extension matplotlib knows
image_file = _Check("image", _image)


# -- checks of values against files, called by a command before any work -------------------------------------

def positive_finite(value: float | None, flag: str, unit: str = "") -> None:
    """``value`` (if given) is a finite number > 0, e.g. ``--duration``.

    Raises:
        ConfigError: ``--duration -5.0: must be a finite number of seconds > 0``.
    """
    if value is not None and not (math.isfinite(value) and value > 0):
        raise ConfigError(f"{flag} {value!r}: must be a finite number{f' of {unit}' if unit else ''} > 0")


def usage_factor(value: float | None, flag: str) -> None:
    """``value`` (if given) is a speed-profile usage factor in (0, 1].

    Raises:
        ConfigError: naming ``flag`` and the value.
    """
    if value is not None and not (math.isfinite(value) and 0 < value <= 1):
        raise ConfigError(f"{flag} {value!r}: must be in (0, 1]")


def start_index(value: int, n_points: int | None = None, track: str = "") -> None:
    """``value`` is a reference point index: ``>= 0`` and, given the track's ``n_points``, below it.

    Raises:
        ConfigError: ``--start-index 999999: out of range for track oval (1203 points: 0..1202)``.
    """
    if value < 0:
        raise ConfigError(f"--start-index {value}: must be >= 0")
    if n_points is not None and value >= n_points:
        raise ConfigError(f"--start-index {value}: out of range for track {track} ({n_points} points: "
                          f"0..{n_points - 1})")


def track(name: str, flag: str = "--track", **options):
    """Load track ``name`` (built-in, file or shared-data name) for a command, before any work.

    Raises:
        ConfigError: it cannot be loaded (the flag, the name and why).
    """
    from ..errors import WmpcError
    from ..track import load_track

    try:
        return load_track(name, **options)
    except ConfigError:
        raise
    except (WmpcError, ValueError, OSError) as exc:
        raise ConfigError(f"{flag} {name!r}: cannot load it: {exc}") from exc


def certified_catalog(catalog, allow: bool, what: str) -> None:
    """Refuse to deploy a catalog that is not certified set by set (bound to its θ), unless ``allow``.

    Raises:
        ConfigError: naming the catalog, the sets and ``--allow-uncertified``.
    """
    import logging

    bad = catalog.uncertified()
    if not bad:
        return
    text = (f"{catalog.source or 'catalog'}: {len(bad)} of {len(catalog)} sets not certified ({'; '.join(bad[:3])}"
            f"{' ...' if len(bad) > 3 else ''})")
    if not allow:
        raise ConfigError(f"{text}: {what} would run sets no certification lap has checked (they may leave the "
                          "corridor or the g-g limits); certify it (wmpc catalog certify) or pass "
                          "--allow-uncertified")
    logging.getLogger(__name__).warning("%s; exported anyway (--allow-uncertified)", text)
