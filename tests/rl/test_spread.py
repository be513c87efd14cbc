"""Evaluation with error bars: a policy from N spread starts, each against that start's nominal front, the mean
and bootstrap 95 % interval across starts, and paired differences to the rule and the untrained net."""

import json
from types import SimpleNamespace

import numpy as np
import pytest

from wmpc_fmi.cli import main
from wmpc_fmi.errors import ConfigError
from wmpc_fmi.rl import EnvOptions
from wmpc_fmi.rl.evaluate import drive
from wmpc_fmi.rl.policy import ConstantPolicy
from wmpc_fmi.rl.rule import GroupRulePolicy
from wmpc_fmi.rl.spread import evaluate_starts, mean_interval, start_points
from wmpc_fmi.rl.switching import SwitchingLoop
from wmpc_fmi.sim.lap import run_in_start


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
                           out_dir=tmp_path / "ev", run_in_s=1.0)
    ev = json.loads(path.read_text())
    assert (ev["run_in_s"], ev["start_set"], ev["start_mode"]) == (1.0, "report", "consistent")
    res = ev["tracks"]["oval"]
    assert [r["start_index"] for r in res["per_start"]] == [0, 401, 802]  # the oval's 1203 points, spread
    assert [r["run_in_from"] for r in res["per_start"]][0] == 0  # the start line has no run-in (as certification)
    assert all(r["run_in_from"] < r["start_index"] for r in res["per_start"][1:])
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
    ev = json.loads((tmp_path / "cli" / "evaluation.json").read_text())
    assert ev["run_in_s"] == 2.0  # the default with --starts > 1
    assert main(["rl", "evaluate", "--policy", f"rule={rule_file}", "--catalog", str(cat), "--track", "oval",
                 "--starts", "2", "--duration", "1.6", "--run-in", "0.5", "--start-set", "validation",
                 "--out", str(tmp_path / "val")]) == 0
    ev = json.loads((tmp_path / "val" / "evaluation.json").read_text())
    assert (ev["run_in_s"], ev["start_set"]) == (0.5, "validation")
    assert [r["start_index"] for r in ev["tracks"]["oval"]["per_start"]] == [300, 902]
    assert main(["rl", "evaluate", "--policy", str(rule_file), "--catalog", str(cat), "--track", "oval",
                 "--start-set", "validation"]) == 2  # one start is --start-index
    assert main(["rl", "evaluate", "--policy", str(rule_file), "--catalog", str(cat), "--track", "oval",
                 "--starts", "0"]) == 2


@pytest.mark.parametrize("n", [16, 17, 100, 1203, 4377])
@pytest.mark.parametrize("starts", [1, 2, 3, 8, 9])
def test_validation_starts_apart_from_the_reported_ones(n, starts):
    ref = SimpleNamespace(s=np.arange(n, dtype=float), name="line")
    if n < 2 * starts:
        with pytest.raises(ConfigError, match=f"at least {2 * starts} points"):
            start_points(ref, starts, "validation")
        return
    report, val = start_points(ref, starts, "report"), start_points(ref, starts, "validation")
    assert len(val) == len(set(val)) == starts and not set(val) & set(report)
    assert all(0 <= i < n for i in val) and val == sorted(val)
    # each validation point lies between its reported point and the next
    for k, i in enumerate(val):
        assert report[k] < i < (report[k + 1] if k + 1 < starts else n)


def test_start_points_refuse_what_cannot_be_apart():
    ref = SimpleNamespace(s=np.arange(15, dtype=float), name="short")
    with pytest.raises(ConfigError, match="at least 16 points"):
        start_points(ref, 8, "validation")
    with pytest.raises(ConfigError, match="valid: report, validation"):
        start_points(ref, 2, "train")


def test_run_in_is_driven_but_not_scored(small_catalog):
    """A run with run-in is the tail of a run driven from the run-in point: the same laps, scored from the start
    point on; the start line has none."""
    env = SwitchingLoop(EnvOptions(tracks=("oval",), episode_length=8, random_start=False, start="consistent"),
                        small_catalog)
    try:
        ref = env.references[0]
        assert run_in_start(ref, 0, 2.0) == (0, 0) and run_in_start(ref, 401, 0.0) == (401, 0)
        i_drive, k = run_in_start(ref, 401, 1.0)
        assert k == 50 and i_drive == ref.index_before(401, 1.0) < 401
        tr = drive(env, ConstantPolicy(1), name="a", kind="nominal", duration=2.0, start_index=401, run_in_s=1.0)
        whole = drive(env, ConstantPolicy(1), name="b", kind="nominal", duration=3.0, start_index=i_drive)
    finally:
        env.close()
    assert len(tr.s) == 100 and tr.completed
    np.testing.assert_array_equal(tr.lat_dev, whole.lat_dev[50:])
    np.testing.assert_array_equal(tr.s, whole.s[50:])
    assert abs(tr.s[0] - ref.s[401]) < 0.05 * ref.v[401]  # the scoring starts at the start point
