"""Where the package's non-Python files are: the FMU sources (``fmus/``) and the controller export files
(``controller_export/``), in an installed wheel, an editable install and a source checkout alike.

The project keeps these folders at the top of the repository (one copy); building a wheel copies them
into the package as ``wmpc_fmi/_resources/<name>/`` (``setup.py``). :func:`resource_dir` looks, in order:

1. the override ``$WMPC_FMUS_DIR`` / ``$WMPC_CONTROLLER_EXPORT_DIR`` (e.g. your own FMU wrapper);
2. the copy in the installed package, found with :func:`importlib.resources.files`;
3. the folder of the source tree the package was imported from (``pip install -e .`` or
   ``PYTHONPATH=src``): ``src/wmpc_fmi`` lies two levels below the repository root.

Use :func:`resource_dir` for these folders and ``importlib.resources.files("wmpc_fmi.data")`` for the
shipped data files (vehicle, catalog, policy, DBC), which live inside the package in every layout.
"""

from __future__ import annotations

import os
from importlib import resources
from pathlib import Path

from ..errors import ResourceError

#: resource folder -> the environment variable that overrides it
RESOURCE_ENV = {"fmus": "WMPC_FMUS_DIR", "controller_export": "WMPC_CONTROLLER_EXPORT_DIR"}
#: a file every complete copy of the folder has (what tells a resource folder from an unrelated one)
MARKERS = {"fmus": "variables.yaml", "controller_export": "driver/wmpc_rti.c"}
#: the folder inside the package that a wheel build fills (``setup.py``)
PACKAGED = "_resources"


def source_tree() -> Path | None:
    """The repository root when the package is imported from its source tree (``<root>/src/wmpc_fmi``
    next to ``<root>/pyproject.toml``), else ``None`` (an installed wheel)."""
    pkg = resources.files("wmpc_fmi")
    if not isinstance(pkg, Path):  # imported from a zip: no source tree
        return None
    root = pkg.parent.parent
    return root if pkg.parent.name == "src" and (root / "pyproject.toml").is_file() else None


def _candidates(name: str) -> list[tuple[str, Path]]:
    out = []
    packaged = resources.files("wmpc_fmi").joinpath(PACKAGED, name)
    if isinstance(packaged, Path):
        out.append(("installed package", packaged))
    root = source_tree()
    if root is not None:
        out.append(("source tree", root / name))
    return out


def resource_dir(name: str) -> Path:
    """The folder ``name`` (``"fmus"`` or ``"controller_export"``) as a real directory.

    Raises:
        ValueError: ``name`` is not a resource folder.
        ResourceError: the override names a folder without the expected files, or neither the installed
            package nor a source tree has the folder (the message lists where it looked).
    """
    if name not in RESOURCE_ENV:
        raise ValueError(f"resource_dir({name!r}): valid names {sorted(RESOURCE_ENV)}")
    env, marker = RESOURCE_ENV[name], MARKERS[name]
    override = os.environ.get(env)
    if override:
        path = Path(override)
        if not (path / marker).is_file():
            raise ResourceError(f"${env}={override}: no {marker} there; point it to a copy of the project's "
                                f"{name}/ folder or unset it")
        return path
    tried = _candidates(name)
    for _, path in tried:
        if (path / marker).is_file():
            return path
    where = "; ".join(f"{what} {path}" for what, path in tried) or "nowhere (no file-system install)"
    raise ResourceError(f"the package's {name}/ files are missing (looked in: {where}); reinstall wmpc-fmi "
                        f"from a wheel or sdist built by its setup.py, or set ${env} to the project's {name}/ folder")
