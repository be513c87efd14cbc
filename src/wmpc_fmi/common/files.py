"""Reading the project's YAML files (configurations, mappings, scenarios) with one kind of error."""

from __future__ import annotations

from pathlib import Path

import yaml

from ..errors import ConfigError


def read_yaml_mapping(path: str | Path, what: str = "configuration") -> dict:
    """The top-level mapping of a YAML file (an empty file is ``{}``).

    Raises:
        ConfigError: the file is missing or unreadable, is not valid YAML, or its top level is not a
            mapping; the message names the file and ``what`` it was read as.
    """
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise ConfigError(f"{path}: cannot read the {what}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: cannot read the {what}: {exc}") from exc
    try:
        raw = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: the {what} is not valid YAML: {' '.join(str(exc).split())}") from exc
    except RecursionError:
        raise ConfigError(f"{path}: the {what} is nested too deeply to be a {what}") from None
    if raw is None:
        return {}
    if not isinstance(raw, dict):
        raise ConfigError(f"{path}: a {what} is a mapping at the top level, got {type(raw).__name__}")
    return raw


def portable_path(path: str | Path | None, base: str | Path | None = None) -> str | None:
    """``path`` as artefacts record it: never a machine's absolute path.

    A file of the installed package (``wmpc_fmi/data/...``) is written package-relative as
    ``wmpc_fmi/data/<name>``; any other path relative to ``base`` (default: the working directory, where the
    command ran). A name that is no path (``"default"``, a built-in track) is returned as it is.
    """
    if path is None:
        return None
    text = str(path)
    p = Path(text)
    if not p.is_absolute():
        return text
    import os

    pkg = Path(__file__).resolve().parents[1]
    try:
        return (Path("wmpc_fmi") / p.resolve().relative_to(pkg)).as_posix()
    except ValueError:
        pass
    return Path(os.path.relpath(p, Path(base) if base is not None else Path.cwd())).as_posix()


def file_sha256(path: str | Path) -> str:
    """sha256 hex digest of a file's bytes (read in 1 MiB blocks).

    Raises:
        OSError: the file cannot be read.
    """
    import hashlib

    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()
