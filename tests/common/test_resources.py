"""Where the FMU sources and the controller export files are found: override, installed package, source tree."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from wmpc_fmi.cli import main
from wmpc_fmi.common import resources
from wmpc_fmi.common.resources import MARKERS, RESOURCE_ENV, resource_dir, source_tree
from wmpc_fmi.errors import ResourceError
from wmpc_fmi.export.controller import render_template
from wmpc_fmi.export.fmu import fmus_dir
from wmpc_fmi.mpc.codegen import driver_dir

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(autouse=True)
def no_overrides(monkeypatch):
    for env in RESOURCE_ENV.values():
        monkeypatch.delenv(env, raising=False)


def test_source_tree_resolves_to_the_checkout_folders():
    # the tests run on the checkout (PYTHONPATH=src or `pip install -e .`): the top-level folders are the one copy
    assert source_tree() == ROOT
    assert resource_dir("fmus") == ROOT / "fmus" == fmus_dir()
    assert resource_dir("controller_export") == ROOT / "controller_export"
    assert driver_dir() == ROOT / "controller_export" / "driver"


def test_override_is_used(monkeypatch, tmp_path):
    copy = tmp_path / "ce"
    shutil.copytree(ROOT / "controller_export", copy)
    (copy / "templates" / "README.md.in").write_text("my package @version@\n")
    monkeypatch.setenv("WMPC_CONTROLLER_EXPORT_DIR", str(copy))
    assert render_template("README.md.in", {"version": "9.9"}) == "my package 9.9\n"
    assert driver_dir() == copy / "driver"


def test_bad_override_names_the_variable(monkeypatch, tmp_path, capsys):
    monkeypatch.setenv("WMPC_FMUS_DIR", str(tmp_path))
    with pytest.raises(ResourceError, match=r"\$WMPC_FMUS_DIR=.*no variables.yaml"):
        fmus_dir()
    assert main(["fmu", "build", "-o", str(tmp_path / "out")]) == 2
    assert "WMPC_FMUS_DIR" in capsys.readouterr().err


def test_installed_copy_comes_before_a_source_tree(monkeypatch, tmp_path):
    # an installed wheel: <site-packages>/wmpc_fmi/_resources/<name>/, no pyproject.toml two levels up
    pkg = tmp_path / "site-packages" / "wmpc_fmi"
    for name, marker in MARKERS.items():
        f = pkg / resources.PACKAGED / name / marker
        f.parent.mkdir(parents=True)
        f.write_text("x")
    monkeypatch.setattr(resources.resources, "files", lambda _name: pkg)
    assert source_tree() is None
    assert resource_dir("fmus") == pkg / "_resources" / "fmus"
    assert resource_dir("controller_export") == pkg / "_resources" / "controller_export"


def test_missing_everywhere_says_where_it_looked(monkeypatch, tmp_path):
    pkg = tmp_path / "site-packages" / "wmpc_fmi"
    pkg.mkdir(parents=True)
    monkeypatch.setattr(resources.resources, "files", lambda _name: pkg)
    with pytest.raises(ResourceError, match=r"fmus/ files are missing \(looked in: installed package .*_resources"):
        resource_dir("fmus")
    with pytest.raises(ValueError, match="valid names"):
        resource_dir("templates")
