"""Checks of command-line values that no option object checks, so bad values exit 2 before any work.

Each returns nothing and raises :class:`~wmpc_fmi.errors.ConfigError` naming the option and the value.
"""

from __future__ import annotations

import math

from ..errors import ConfigError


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
