"""Helpers of the export tests."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest


@pytest.fixture
def machine_paths():
    """``holders(folder) -> [(file, path)]``: the text files under ``folder`` that name an absolute path of this
    machine (the folder itself, the venv and its casadi wheel, the build cache, the repository, the home)."""
    from wmpc_fmi.common.build import CASADI_DIR, cache_dir

    def holders(folder: Path) -> list[tuple[str, str]]:
        needles = {str(Path(folder).resolve()), str(CASADI_DIR), str(cache_dir()), sys.prefix,
                   str(Path(__file__).resolve().parents[2]), str(Path.home()) + "/"}
        found = []
        for f in sorted(Path(folder).rglob("*")):
            if not f.is_file() or f.is_symlink():
                continue
            data = f.read_bytes()
            if b"\0" in data:
                continue  # a binary (the copied solver libraries)
            text = data.decode("utf-8", "replace")
            found += [(str(f.relative_to(folder)), n) for n in needles if n in text]
        return found

    return holders
