"""Exception hierarchy of wmpc-fmi.

Every error the package raises on purpose derives from :class:`WmpcError` and, where one fits,
from the matching built-in, so ``except ValueError`` keeps working for callers that do not know us.
"""

from __future__ import annotations


class WmpcError(Exception):
    """Root of all wmpc-fmi errors."""


class ConfigError(WmpcError, ValueError):
    """A configuration file or option is invalid (unknown key, bad range, wrong type)."""


class TrackFormatError(WmpcError, ValueError):
    """A track or reference file is malformed. The message names file, field and value."""


class ParameterError(WmpcError, ValueError):
    """A parameter vector (e.g. NMPC weights θ) has the wrong shape or is out of bounds."""


class BuildError(WmpcError, RuntimeError):
    """Generating or compiling C code failed."""


class SolverError(WmpcError, RuntimeError):
    """A solver failed in a way that cannot be handled by the runtime fallback.

    Attributes:
        status: the solver status code.
        iterate: the last iterate, if any.
    """

    def __init__(self, message: str, status: int | None = None, iterate=None):
        super().__init__(message)
        self.status = status
        self.iterate = iterate


class FmuError(WmpcError, RuntimeError):
    """An FMU is broken, missing a variable, or returned an error status."""


class CanError(WmpcError, RuntimeError):
    """A CAN frame or DBC is invalid."""


class ResourceError(WmpcError, FileNotFoundError):
    """A file the package ships (FMU sources, controller templates, RTI driver) cannot be found."""


class MissingExtraError(WmpcError, ImportError):
    """A feature needs an optional part of the package (an extra such as ``[rl]``) that is not installed.

    Attributes:
        extra: the extra to install (``pip install 'wmpc-fmi[<extra>]'``).
        missing: the import names that are not there.
    """

    def __init__(self, message: str, extra: str, missing: tuple[str, ...] = ()):
        super().__init__(message)
        self.extra = extra
        self.missing = tuple(missing)


class SecocError(CanError):
    """SecOC cannot authenticate or verify: an unknown profile, a frame of the wrong length, or a freshness
    value that is exhausted (the key must be renewed)."""


class SecocKeyError(SecocError, ConfigError):
    """A SecOC key file is missing or malformed, or a key is not 16 bytes (AES-128). The message names the
    file and the field."""
