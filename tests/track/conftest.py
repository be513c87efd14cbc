"""Shared-data location for the track tests (skipped cleanly where absent)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest


def _shared() -> Path:
    env = os.environ.get("WMPC_SHARED_DATA")
    return Path(env) if env else Path(__file__).resolve().parents[2].parent / "shared" / "data"


@pytest.fixture(scope="session")
def shared_data() -> Path:
    p = _shared()
    if not (p / "tracks").is_dir():
        pytest.skip(f"shared data not found at {p} (set WMPC_SHARED_DATA)")
    return p


@pytest.fixture(scope="session")
def tumcontrol(shared_data) -> Path:
    p = shared_data / "tracks" / "tumcontrol"
    if not p.is_dir():
        pytest.skip(f"{p} not found")
    return p


@pytest.fixture(scope="session")
def racetrack_db(shared_data) -> Path:
    p = shared_data / "tracks" / "racetrack-database"
    if not (p / "tracks").is_dir():
        pytest.skip(f"{p} not found")
    return p
