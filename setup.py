"""Build hook: the wheel carries the top-level ``fmus/`` and ``controller_export/`` folders.

Everything else is declared in ``pyproject.toml``. The two folders stay where the project keeps them
(one copy in the repository, and in the sdist through ``MANIFEST.in``); ``build_py`` adds their files to
the package as ``wmpc_fmi/_resources/<folder>/``, where ``wmpc_fmi.common.resources`` finds them with
``importlib.resources``. An editable install maps nothing extra: the package finds the folders in its
source tree.
"""

from __future__ import annotations

import os
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

ROOT = Path(__file__).resolve().parent
RESOURCE_DIRS = ("fmus", "controller_export")
PACKAGE = "wmpc_fmi"
TARGET = "_resources"
#: never shipped: build outputs and caches that may sit in a working tree
SKIP_DIRS = {"__pycache__", "build"}
SKIP_SUFFIXES = {".so", ".o", ".a", ".pyc", ".dylib", ".dll"}


def resource_files(folder: Path) -> list[str]:
    """Files under ``folder`` (paths relative to ``folder``'s parent), without hidden files and build outputs."""
    out = []
    for dirpath, dirnames, filenames in os.walk(folder):
        dirnames[:] = sorted(d for d in dirnames if d not in SKIP_DIRS and not d.startswith("."))
        for f in sorted(filenames):
            if not f.startswith(".") and Path(f).suffix not in SKIP_SUFFIXES:
                out.append(os.path.relpath(os.path.join(dirpath, f), folder.parent))
    return out


class BuildPyWithResources(build_py):
    """``build_py`` whose package data also holds ``wmpc_fmi/_resources/{fmus,controller_export}/**``."""

    def _get_data_files(self):
        data = super()._get_data_files()
        missing = [d for d in RESOURCE_DIRS if not (ROOT / d).is_dir()]
        if missing:
            raise FileNotFoundError(f"cannot build wmpc-fmi: {', '.join(missing)} missing beside setup.py in {ROOT}")
        build_dir = os.path.join(self.build_lib, PACKAGE, TARGET)
        # (package, source dir, build dir, file names relative to both): setuptools copies, lists and,
        # for a strict editable install, links these like any package data
        files = [f for d in RESOURCE_DIRS for f in resource_files(ROOT / d)]
        data.append((f"{PACKAGE}.{TARGET}", str(ROOT), build_dir, files))
        return data


setup(cmdclass={"build_py": BuildPyWithResources})
