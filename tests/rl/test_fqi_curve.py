"""The fitted-Q learning curve: policies grouped by variant, states and seed; intervals over seeds and starts."""

from __future__ import annotations

import json

import numpy as np

from wmpc_fmi.rl.fqi_curve import curve_points, plot_curve, two_level_interval


def _result(values: dict) -> dict:
    """A curve_evaluation.json dict: ``values[name]`` = per-start exclusive hypervolume on one track."""
    n = len(next(iter(values.values())))
    rows = [{"start_index": 10 * k, "exclusive_hv_pct": {name: v[k] for name, v in values.items()}} for k in range(n)]
    return {"catalog_hash": "ab", "run_in_s": 2.0, "duration_s": 110.0,
            "policies": {k: f"{k}.pt" for k in values if k != "untrained"}, "tracks": {"oval": rows}}


def test_two_level_interval_covers_the_spread_of_seeds_and_starts():
    same = two_level_interval(np.full((3, 4), 2.0))
    assert same["mean"] == same["low"] == same["high"] == 2.0
    v = np.array([[1.0, 1.2, 0.8, 1.0], [3.0, 3.2, 2.8, 3.0], [2.0, 2.2, 1.8, 2.0]])
    iv = two_level_interval(v)
    assert iv["low"] < 2.0 < iv["high"] and iv["per_seed"] == [1.0, 3.0, 2.0]
    # the seeds differ by far more than the starts: the interval is wider than the starts' alone
    assert iv["high"] - iv["low"] > 0.8
    tight = two_level_interval(v - v.mean(axis=1, keepdims=True) + 2.0)
    assert tight["high"] - tight["low"] < 0.4


def test_curve_groups_variants_states_and_seeds_and_plots(tmp_path):
    vals = {"rule": [1.0, 2.0, 1.5], "untrained": [0.5, 0.5, 0.5]}
    for s in range(3):
        vals[f"base_n500_s{s}"] = [3.0 + s, 2.0, 2.5]
        vals[f"base_n2000_s{s}"] = [1.0, 1.0, 1.0 + s]
        vals[f"ens_n500_s{s}"] = [4.0, 4.0, 4.0]
    res = _result(vals)
    pts = curve_points(res)["oval"]
    assert pts["rule"] == 1.5 and pts["untrained"] == 0.5 and pts["starts"] == [0, 10, 20]
    base = pts["variants"]["base"]
    assert [p["states"] for p in base] == [500, 2000]
    assert base[0]["names"] == ["base_n500_s0", "base_n500_s1", "base_n500_s2"]
    np.testing.assert_allclose(base[0]["exclusive_hv_pct"]["mean"], np.mean([3, 2, 2.5, 4, 2, 2.5, 5, 2, 2.5]))
    np.testing.assert_allclose(pts["variants"]["ens"][0]["minus_rule"]["mean"], 2.5)
    out = plot_curve(res, tmp_path / "curve.png")
    assert (tmp_path / "curve.png").stat().st_size > 1000
    assert json.loads((tmp_path / "curve.json").read_text())["tracks"]["oval"]["variants"].keys() == out["oval"]["variants"].keys()


def test_merge_pools_policies_of_evaluations_at_the_same_starts():
    import pytest

    from wmpc_fmi.errors import ConfigError
    from wmpc_fmi.rl.fqi_curve import merge_evaluations

    a = _result({"rule": [1.0, 2.0], "x_n500_s0": [3.0, 4.0]})
    for r in a["tracks"]["oval"]:
        r["completed"] = {n: True for n in r["exclusive_hv_pct"]}
    b = json.loads(json.dumps(a))
    for r in b["tracks"]["oval"]:
        r["exclusive_hv_pct"] = {"rule": r["exclusive_hv_pct"]["rule"], "y_n500_s0": 5.0}
        r["completed"] = {"rule": True, "y_n500_s0": False}
    b["policies"] = {"rule": "r.json", "y_n500_s0": "y.pt"}
    m = merge_evaluations([a, b], alias={"y_n500_s0": "z_n500_s0"})
    assert set(m["policies"]) == {"rule", "x_n500_s0", "z_n500_s0"}
    assert m["tracks"]["oval"][1]["exclusive_hv_pct"]["z_n500_s0"] == 5.0
    b["tracks"]["oval"][0]["exclusive_hv_pct"]["rule"] = 9.0
    with pytest.raises(ConfigError, match="rule on oval from point 0"):
        merge_evaluations([a, b])
    b["tracks"]["oval"] = b["tracks"]["oval"][:1]
    with pytest.raises(ConfigError, match="other tracks or starts"):
        merge_evaluations([a, b])


def test_evaluate_curve_drives_the_chosen_validation_starts(tiny_onnx, small_catalog, tmp_path):
    """`evaluate_curve` drives the named policies from the chosen validation starts (never a reported point,
    with the run-in) and `plot` groups them; a start index outside the set is refused."""
    import pytest

    from wmpc_fmi.errors import ConfigError
    from wmpc_fmi.rl import EnvOptions
    from wmpc_fmi.rl.fqi_curve import evaluate_curve
    from wmpc_fmi.rl.rule import GroupRulePolicy

    rule = GroupRulePolicy({"curve": 0, "straight": 3}, n_actions=4, catalog_hash=small_catalog.content_hash)
    pols = {"rule": rule.save(tmp_path / "rule.json"), "net_n10_s0": tiny_onnx}
    env = EnvOptions(tracks=("oval",), episode_length=4)
    path = evaluate_curve(pols, small_catalog, env, starts=2, take=[1], duration=1.6, run_in_s=0.5,
                          out_dir=tmp_path / "ev")
    res = json.loads(path.read_text())
    rows = res["tracks"]["oval"]
    assert [r["start_index"] for r in rows] == [902] and res["take"] == [1]  # (2k + 1) n // 4 of 1203 points
    assert set(rows[0]["exclusive_hv_pct"]) >= {"rule", "net_n10_s0", "untrained"}
    assert curve_points(res)["oval"]["variants"]["net"][0]["states"] == 10
    with pytest.raises(ConfigError, match="--take"):
        evaluate_curve(pols, small_catalog, env, starts=2, take=[2], duration=1.6, out_dir=tmp_path / "x")
