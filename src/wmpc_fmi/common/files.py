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
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read the {what}: {exc}") from exc
    try:
        raw = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: the {what} is not valid YAML: {exc}") from exc
    if raw is None:
        return {}
    if not isinstance(raw, dict):
        raise ConfigError(f"{path}: a {what} is a mapping at the top level, got {type(raw).__name__}")
    return raw
