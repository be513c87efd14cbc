"""``wmpc export policy``: the C package builds with -Werror, its step allocates nothing, and ``make check``
replays onnxruntime's answers and the Python policy node's decisions (and fails when they differ)."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from wmpc_fmi.cli import main

ROOT = Path(__file__).resolve().parents[2]
N_SHIPPED = len(json.loads((ROOT / "src" / "wmpc_fmi" / "data" / "catalog_default.json").read_text())["sets"])
pytestmark = pytest.mark.skipif(shutil.which("make") is None or shutil.which("cc") is None,
                                reason="needs make and a C compiler")


def _make(pkg: Path, *targets: str) -> subprocess.CompletedProcess:
    return subprocess.run(["nice", "-n", "10", "make", "-C", str(pkg), *targets], capture_output=True, text=True,
                          timeout=300)


@pytest.fixture(scope="module")
def package(tmp_path_factory):
    out = tmp_path_factory.mktemp("policy_pkg") / "policy"
    assert main(["export", "policy", "-o", str(out), "--track", "tech"]) == 0
    return out


def test_make_check_passes(package):
    proc = _make(package, "check")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    log = proc.stdout
    assert "-Werror" in log
    assert "network steps (1 refused): 0 allocations, 0 frees" in log
    assert "10400 observations: 0 different actions" in log and "decisions (25 expected), 0 different: passed" in log
    assert "check: passed" in log


def test_manifest_records_what_made_it(package):
    m = json.loads((package / "manifest.json").read_text())
    assert m["onnx"]["name"] == "policy.onnx" and m["onnx"]["learner"] == "fitted-q"
    assert m["catalog_hash32"] == int(m["catalog_hash"][:8], 16) and m["n_actions"] == N_SHIPPED
    assert m["observation"]["switch_cycles"] == 80 and m["reference"]["name"] == "tech"
    assert m["demo"]["decisions"] == 25 and m["demo"]["distinct_sets"] > 1
    text = "".join(p.read_text() for p in package.iterdir() if p.suffix in (".json", ".h", ".c", ".md"))
    assert str(package) not in text and str(ROOT) not in text  # no machine path in the package


def test_make_check_fails_on_another_answer(package, tmp_path):
    pkg = tmp_path / "pkg"
    shutil.copytree(package, pkg)  # with the build of test_make_check_passes (timestamps kept)
    decisions = pkg / "demo" / "expected_decisions.csv"
    rows = np.loadtxt(decisions, delimiter=",", skiprows=1)
    rows[3, 1] = (rows[3, 1] + 1) % N_SHIPPED
    np.savetxt(decisions, rows, delimiter=",", fmt="%d", header="k,set", comments="")
    proc = _make(pkg, "check")
    assert proc.returncode != 0 and "1 different: FAILED" in proc.stdout
    actions = pkg / "demo" / "expected_actions.csv"
    lines = actions.read_text().splitlines()
    cells = lines[5].split(",")
    cells[4] = repr(float(cells[4]) + 1e-4)  # one logit off by 1e-4
    lines[5] = ",".join(cells)
    actions.write_text("\n".join(lines) + "\n")
    proc = _make(pkg, "check")
    m = re.search(r"largest logit difference ([0-9.e+-]+) \(tolerance 1e-05\): FAILED", proc.stdout)
    assert proc.returncode != 0 and m and float(m.group(1)) == pytest.approx(1e-4, rel=0.05), proc.stdout


def test_cli_errors_exit_2(tmp_path, capsys):
    bad = tmp_path / "bad.onnx"
    bad.write_text("not onnx")
    assert main(["export", "policy", "--policy", str(bad), "-o", str(tmp_path / "x")]) == 2
    assert "bad.onnx: not a readable ONNX file" in capsys.readouterr().err
    four = tmp_path / "four.json"
    from wmpc_fmi.mpc.catalog import Catalog
    from wmpc_fmi.mpc.ocp import THETA_EXPERT

    Catalog(np.tile(THETA_EXPERT, (4, 1)), 0, ("t",) * 4).save(four)
    assert main(["export", "policy", "--catalog", str(four), "-o", str(tmp_path / "y"), "--no-demo"]) == 2
    assert f"{N_SHIPPED} actions but the catalog" in capsys.readouterr().err
