"""Evaluation with error bars: a policy from N spread starts, each against that start's nominal front, the mean
and bootstrap 95 % interval across starts, and paired differences to the rule and the untrained net."""

import json

import numpy as np
import pytest

from wmpc_fmi.cli import main
from wmpc_fmi.rl import EnvOptions
from wmpc_fmi.rl.rule import GroupRulePolicy
from wmpc_fmi.rl.spread import evaluate_starts, mean_interval


def test_mean_interval():
    m = mean_interval([1.0, 2.0, 3.0, 4.0, 10.0])
    assert m["mean"] == pytest.approx(4.0) and m["low"] < 4.0 < m["high"] and m["n"] == 5
    assert mean_interval([2.0, 2.0, 2.0]) == {"mean": 2.0, "low": 2.0, "high": 2.0, "n": 3}
    assert mean_interval([1.0, 3.0])["low"] is None  # too few starts for an interval


def test_spread_starts_with_paired_differences(tiny_onnx, small_catalog, tmp_path, capsys):
    rule = GroupRulePolicy({"curve": 0, "straight": 3}, n_actions=4, catalog_hash=small_catalog.content_hash)
    rule_file = rule.save(tmp_path / "rule.json")
    env = EnvOptions(tracks=("oval",), episode_length=6)
    path = evaluate_starts({"net": tiny_onnx, "rule": rule_file}, small_catalog, env, starts=3, duration=3.2,
                           out_dir=tmp_path / "ev")
    res = json.loads(path.read_text())["tracks"]["oval"]
    assert [r["start_index"] for r in res["per_start"]] == [0, 401, 802]  # the oval's 1203 points, spread
    for name in ("net", "rule", "untrained"):
        m = res["exclusive_hv_pct"][name]
        assert m["n"] == 3 and m["low"] <= m["mean"] <= m["high"]
    d = res["paired_differences"]["net - rule"]
    per = [r["exclusive_hv_pct"]["net"] - r["exclusive_hv_pct"]["rule"] for r in res["per_start"]]
    assert d["mean"] == pytest.approx(np.mean(per)) and set(res["paired_differences"]) == {
        "net - rule", "net - untrained", "rule - untrained"}
    assert (tmp_path / "ev" / "evaluation_intervals.png").stat().st_size > 0
    # the command line: --starts, and a bad value
    cat = small_catalog.save(tmp_path / "cat.json")
    assert main(["rl", "evaluate", "--policy", f"rule={rule_file}", "--catalog", str(cat), "--track", "oval",
                 "--starts", "2", "--duration", "3.2", "--out", str(tmp_path / "cli")]) == 0
    assert "rule - untrained" in capsys.readouterr().out
    assert main(["rl", "evaluate", "--policy", str(rule_file), "--catalog", str(cat), "--track", "oval",
                 "--starts", "0"]) == 2
