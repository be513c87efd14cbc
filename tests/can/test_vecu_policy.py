"""The policy vECU FMU as the SIL's POLICY_ECU node (``run_sil(policy_fmu=...)``): the same decisions, counters
and closed loop as the Python policy node with onnxruntime, faults on the bus included."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from wmpc_fmi.can.loop import run_sil
from wmpc_fmi.can.scenario import scenario_from_dict
from wmpc_fmi.errors import ConfigError

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def policy_fmu(tmp_path_factory):
    from wmpc_fmi.export.policy_fmu import cached_policy_fmu

    # built once per test session (tests/export/test_policy_fmu.py uses the same)
    return cached_policy_fmu(tmp_path_factory.getbasetemp() / "policy_fmu_cache")


def test_policy_fmu_node_runs_the_loop_like_the_python_node(sil_fmu, sil_package, policy_fmu, tmp_path):
    scn = scenario_from_dict({
        "name": "policy_fmu", "track": "oval", "policy": "shipped", "duration": 8.0, "logs": [], "faults": [
            {"type": "loss", "messages": ["NmpcStatus", "VehPosition"], "rate": 0.2, "start": 0.5, "seed": 5},
            {"type": "corrupt", "messages": ["NmpcDiag"], "rate": 0.1, "start": 1.0, "seed": 6}]}, source="<test>")
    py = run_sil(scn.config, fmu=sil_fmu, package=sil_package, out=tmp_path / "py")
    fm = run_sil(scn.config, fmu=sil_fmu, package=sil_package, out=tmp_path / "fmu", policy_fmu=policy_fmu)
    assert "policy_fmu" not in py.summary and fm.summary["policy_fmu"]["steps"] == fm.summary["cycles"] > 390
    assert py.summary["policy"] == fm.summary["policy"]
    assert fm.summary["policy"]["decisions"] == 5 and fm.summary["policy"]["rejected"]["crc"] > 0
    np.testing.assert_array_equal(py.trace["active_set"], fm.trace["active_set"])
    assert len(set(fm.trace["active_set"])) > 1  # the policy switched sets
    assert np.max(np.abs(py.log.cmd - fm.log.cmd)) <= 1e-9 and np.max(np.abs(py.log.x - fm.log.x)) <= 1e-9


def test_a_policy_fmu_of_another_onnx_is_refused(sil_fmu, sil_package, policy_fmu, tmp_path):
    """The shipped policy with one weight changed: the same catalog and action count, another network."""
    import onnx
    from onnx import numpy_helper

    from wmpc_fmi.export.policy_package import shipped_policy

    model = onnx.load(str(shipped_policy()))
    w = next(t for t in model.graph.initializer if numpy_helper.to_array(t).ndim == 2)
    arr = numpy_helper.to_array(w).copy()
    arr.flat[0] += 0.5
    w.CopyFrom(numpy_helper.from_array(arr, w.name))
    other = tmp_path / "other.onnx"
    onnx.save(model, str(other))
    scn = scenario_from_dict({"name": "other", "track": "oval", "policy": str(other), "duration": 0.1,
                              "logs": []}, source="<test>")
    with pytest.raises(ConfigError, match="built from another ONNX than"):
        run_sil(scn.config, fmu=sil_fmu, package=sil_package, out=tmp_path, policy_fmu=policy_fmu)


@pytest.mark.slow
def test_sil_run_fmu_backend_runs_all_three_fmus(sil_fmu, sil_package, tmp_path):
    """``wmpc sil run --backend fmu`` on a scenario with the shipped ONNX policy: controller, plant and policy
    FMUs on the master's bus, the scenario's criteria pass."""
    import json

    from wmpc_fmi.cli import main

    scn = tmp_path / "short.yaml"
    scn.write_text("name: short\ntrack: oval\npolicy: shipped\nduration: 4.0\nlogs: []\n"
                   "criteria:\n  max_abs_lat_m: {max: 2.0}\n  policy.decisions: {min: 3}\n")
    assert main(["sil", "run", "--scenario", str(scn), "--backend", "fmu", "--out", str(tmp_path / "out"), "--no-plot",
                 "--fmu", str(sil_fmu), "--controller", str(sil_package)]) == 0
    s = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert (s["backend"], s["plant_backend"]) == ("fmu", "fmu3")
    assert s["policy_fmu"]["fmu"] == "WmpcPolicy.fmu" and s["policy"]["decisions"] == 3


def test_non_onnx_policies_stay_python(sil_fmu, sil_package, tmp_path):
    from wmpc_fmi.export.policy_fmu import policy_fmu_for

    scn = scenario_from_dict({"name": "d", "track": "oval", "policy": "default", "duration": 1.0, "logs": []},
                             source="<test>")
    res = run_sil(scn.config, fmu=sil_fmu, package=sil_package, out=tmp_path, policy_fmu=policy_fmu_for(tmp_path))
    assert "policy_fmu" not in res.summary and not (tmp_path / "policy_fmu").exists()
