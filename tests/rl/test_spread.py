"""Evaluation with error bars: a policy from N spread starts, each against that start's nominal front, the mean
and bootstrap 95 % interval across starts, and paired differences to the rule and the untrained net."""

import json
from types import SimpleNamespace

import numpy as np
import pytest

from wmpc_fmi.cli import main
from wmpc_fmi.errors import ConfigError
from wmpc_fmi.mpc.catalog import Catalog
from wmpc_fmi.rl import EnvOptions
from wmpc_fmi.rl.evaluate import drive
from wmpc_fmi.rl.policy import ConstantPolicy
from wmpc_fmi.rl.rule import GroupRulePolicy
from wmpc_fmi.rl.spread import circuits_above, evaluate_starts, mean_interval, start_points
from wmpc_fmi.rl.switching import SwitchingLoop, load_references
from wmpc_fmi.sim.lap import run_in_start
from wmpc_fmi.sim.perturb import load_perturbation
from wmpc_fmi.track import shared_data_dir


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
    # --perturb: every lap of every start drives the perturbed plant, recorded with the perturbation's hash
    pfile = tmp_path / "p.yaml"
    pfile.write_text("mu_scale: 0.8\ndelay_s: 0.06\n")
    assert main(["rl", "evaluate", "--policy", f"rule={rule_file}", "--catalog", str(cat), "--track", "oval",
                 "--starts", "2", "--duration", "1.6", "--run-in", "0.5", "--start-set", "validation",
                 "--perturb", str(pfile), "--out", str(tmp_path / "pert")]) == 0
    evp = json.loads((tmp_path / "pert" / "evaluation.json").read_text())
    assert evp["perturbation"]["content_hash"] == load_perturbation(pfile).content_hash
    assert evp["perturbation"]["mu_f_scale"] == 0.8 and ev["perturbation"] is None
    for i in (300, 902):
        nom, per = (json.loads((tmp_path / d / "oval" / f"start_{i}" / "summary.json").read_text())
                    for d in ("val", "pert"))
        assert per["perturbation"]["delay_s"]["steer"] == 0.06 and "perturbation" not in nom
        for name in ("rule", "untrained", "expert"):  # the policy, the untrained net and the sets all perturbed
            assert per["policies"][name]["rms_vel_mps"] != nom["policies"][name]["rms_vel_mps"]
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


def _rows(path):
    ev = json.loads(path.read_text())
    return {t: r["per_start"] for t, r in ev["tracks"].items()}


def test_starts_on_two_local_workers_equal_one(small_catalog, tmp_path):
    """One task per (track, start) on the executor: 2 local processes give the per-start numbers of 1."""
    cat = small_catalog.subset([0, 3])
    rule = GroupRulePolicy({"curve": 0, "straight": 1}, n_actions=2, catalog_hash=cat.content_hash)
    pol = {"rule": rule.save(tmp_path / "rule.json")}
    env = EnvOptions(tracks=("oval",), episode_length=6)
    kw = dict(starts=2, duration=0.8, run_in_s=0.5)
    one = evaluate_starts(pol, cat, env, out_dir=tmp_path / "one", **kw)
    two = evaluate_starts(pol, cat, env, out_dir=tmp_path / "two", workers=2, **kw)
    assert _rows(two) == _rows(one) and len(_rows(one)["oval"]) == 2
    assert json.loads(two.read_text())["tracks"] == json.loads(one.read_text())["tracks"]


@pytest.mark.slow  # a Ray instance takes 10-80 s to start on this 2-core machine
def test_starts_on_ray_equal_local(small_catalog, tmp_path):
    pytest.importorskip("ray")
    rule = GroupRulePolicy({"curve": 0, "straight": 3}, n_actions=4, catalog_hash=small_catalog.content_hash)
    pol = {"rule": rule.save(tmp_path / "rule.json")}
    env = EnvOptions(tracks=("oval", "tech"), episode_length=6)
    kw = dict(starts=2, duration=1.6, run_in_s=1.0)
    local = evaluate_starts(pol, small_catalog, env, out_dir=tmp_path / "local", **kw)
    ray = evaluate_starts(pol, small_catalog, env, out_dir=tmp_path / "ray", executor="ray", workers=2,
                          address="local", **kw)
    assert _rows(ray) == _rows(local) and set(_rows(local)) == {"oval", "tech"}


def _iv(mean, low, high):
    return {"mean": mean, "low": low, "high": high, "n": 8}


def test_circuits_above_counts_intervals_above_zero():
    tracks = {
        "A": {"paired_differences": {"net - rule": _iv(1.0, 0.2, 1.8), "net - untrained": _iv(2.0, 0.5, 3.0)}},
        "B": {"paired_differences": {"net - rule": _iv(0.5, -0.1, 1.0), "net - untrained": _iv(2.0, 0.5, 3.0)}},
        "C": {"paired_differences": {"net - rule": _iv(0.5, 0.1, 1.0), "net - untrained": _iv(0.1, 0.0, 0.3)}},
        "D": {"paired_differences": {"net - rule": _iv(0.5, None, None), "net - untrained": _iv(1.0, None, None)}},
        "E": {"paired_differences": {"net - rule": _iv(0.9, 0.3, 1.4), "net - untrained": _iv(0.4, 0.1, 0.6)}},
    }
    got = circuits_above({"policies": ["net", "rule"], "tracks": tracks})
    assert list(got) == ["net"]  # the rule is a baseline, not counted
    assert got["net"]["above"] == ["A", "E"] and (got["net"]["k"], got["net"]["n"]) == (2, 5)
    assert got["net"]["line"] == "net above rule and untrained (interval > 0) on 2 of 5 circuits: A, E"
    # no rule among the policies: above the untrained net alone
    solo = {t: {"paired_differences": {"net - untrained": r["paired_differences"]["net - untrained"]}}
            for t, r in tracks.items()}
    assert circuits_above({"policies": ["net"], "tracks": solo})["net"]["above"] == ["A", "B", "E"]


@pytest.mark.skipif(shared_data_dir() is None, reason="no ../shared/data (racetrack-database)")
def test_unseen_circuits_in_one_call(small_catalog, tmp_path, capsys):
    """``--track oval --track Budapest``: a racetrack-database centre line by name, at the usage the catalog's
    certification records, one evaluation.json with both tracks and the k-of-n line."""
    prov = {"certification": {"tracks": ["tech"], "track_options": {"usage_lat": 0.9, "usage_lon": 0.9}}}
    cat = Catalog(small_catalog.theta, 1, small_catalog.origin, provenance=prov)
    assert cat.track_options == {"usage_lat": 0.9, "usage_lon": 0.9}
    env_refs = load_references(EnvOptions(tracks=("Budapest",), usage_lat=0.9, usage_lon=0.9))
    assert env_refs[0].name == "Budapest" and env_refs[0].closed
    rule = GroupRulePolicy({"curve": 0, "straight": 3}, n_actions=4, catalog_hash=cat.content_hash)
    rule_file = rule.save(tmp_path / "rule.json")
    net = tmp_path / "net.json"
    GroupRulePolicy({"curve": 1, "straight": 2}, n_actions=4, catalog_hash=cat.content_hash).save(net)
    cfile = cat.save(tmp_path / "cat.json")
    assert main(["rl", "evaluate", "--policy", f"net={net}", f"rule={rule_file}", "--catalog", str(cfile),
                 "--track", "oval", "--track", "Budapest", "--starts", "2", "--duration", "0.8", "--run-in", "0.5",
                 "--out", str(tmp_path / "ev")]) == 0
    assert "net above rule and untrained (interval > 0) on 0 of 2 circuits" in capsys.readouterr().out
    ev = json.loads((tmp_path / "ev" / "evaluation.json").read_text())
    assert list(ev["tracks"]) == ["oval", "Budapest"] and ev["across_tracks"]["net"]["n"] == 2
    assert ev["track_options"] == {"usage_lat": 0.9, "usage_lon": 0.9}
    assert ev["track_options_from"] == "catalog certification"
    assert [r["start_index"] for r in ev["tracks"]["Budapest"]["per_start"]] == [0, 2188]
