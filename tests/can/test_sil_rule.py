"""The group rule on the policy ECU: a rule file as the scenario's policy, the node telling it where the car is,
and the SIL lap against the in-process run of the same rule."""

import numpy as np
import pytest

from wmpc_fmi.can.pytest_plugin import SilRunner


@pytest.fixture(scope="module")
def rule_file(sil_package, tmp_path_factory):
    from wmpc_fmi.can.policy import catalog_of
    from wmpc_fmi.export.controller import ExportedController
    from wmpc_fmi.rl.rule import GroupRulePolicy

    with ExportedController.load(sil_package) as c:
        cat = catalog_of(c)
    if len(cat) < 2:
        pytest.skip("a one-set catalog has nothing to switch between")
    rule = GroupRulePolicy({"curve": len(cat) - 1, "straight": 0}, n_actions=len(cat), catalog_hash=cat.content_hash,
                           w=0.5, profile=cat.profile or "paper")
    return rule.save(tmp_path_factory.mktemp("rule") / "rule.json")


def test_the_rule_switches_on_the_bus_as_in_process(sil_fmu, sil_package, rule_file, tmp_path):
    runner = SilRunner(sil_fmu, sil_package, tmp_path)
    res = runner.run({"name": "rule", "track": "oval", "duration": 16.0, "start_index": 250, "policy": str(rule_file),
                      "compare_in_process": True,
                      "criteria": {"in_process.rms_lat_m.ok": {"equals": True},
                                   "in_process.rms_vel_mps.ok": {"equals": True},
                                   "in_process_completed": {"equals": True}}})
    s = res.summary
    assert res.passed, s
    assert s["policy"]["kind"] == "rule" and s["set_changes"] >= 1
    assert np.isfinite(s["max_abs_lat_m"]) and s["max_abs_lat_m"] < 2.0
