"""The optional parts of the package (``pip install 'wmpc-fmi[<extra>]'``) and the one check for them.

The core (vehicle model, tracks, NMPC, laps, FMU, controller export, CAN/SIL with an ONNX policy in
onnxruntime) needs none of them. :func:`require_extra` is called where a feature first needs an extra,
so a missing one ends in a :class:`~wmpc_fmi.errors.MissingExtraError` (exit code 2 in the CLI) that
names the extra to install, not in an ``ImportError`` from deep inside. The lists here mirror
``[project.optional-dependencies]`` in ``pyproject.toml`` (``tests/test_packaging.py`` checks that).
"""

from __future__ import annotations

import importlib.util

from ..errors import MissingExtraError

#: extra -> the import names it provides that the package uses
EXTRAS: dict[str, tuple[str, ...]] = {
    "mobo": ("torch", "gpytorch", "botorch"),
    # the evaluation's Pareto front and hypervolume are BoTorch's (rl/pareto.py); TensorBoard, also in
    # the extra, is optional at run time (training logs without it)
    "rl": ("torch", "gymnasium", "stable_baselines3", "onnx", "botorch"),
    "ray": ("ray",),
}


def missing_modules(extra: str) -> tuple[str, ...]:
    """The import names of ``extra`` that cannot be found (without importing anything).

    Raises:
        ValueError: ``extra`` is not one of :data:`EXTRAS`.
    """
    if extra not in EXTRAS:
        raise ValueError(f"unknown extra {extra!r}; valid: {sorted(EXTRAS)}")
    return tuple(m for m in EXTRAS[extra] if importlib.util.find_spec(m) is None)


def has_extra(extra: str) -> bool:
    """True when every module of ``extra`` is installed."""
    return not missing_modules(extra)


def require_extra(extra: str, feature: str) -> None:
    """Raise unless ``extra`` is installed.

    Args:
        extra: a key of :data:`EXTRAS`.
        feature: what needs it, for the message (e.g. ``"wmpc rl train"``).

    Raises:
        MissingExtraError: a module of the extra is missing; the message says what to install.
    """
    missing = missing_modules(extra)
    if missing:
        raise MissingExtraError(f"{feature} needs the [{extra}] extra, which is not installed (no module "
                                f"{', '.join(missing)}): pip install 'wmpc-fmi[{extra}]' "
                                f"(or 'wmpc-fmi[all]'; in a checkout, make venv)", extra, missing)
