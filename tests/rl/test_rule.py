"""The group rule: picks from the cost table, the switch 1 s ahead of a group change, the rule file, bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest

from wmpc_fmi.cli import main
from wmpc_fmi.mpc.catalog import Catalog
from wmpc_fmi.rl import EnvOptions, PolicyError
from wmpc_fmi.rl.evaluate import drive
from wmpc_fmi.rl.policy import load_policy
from wmpc_fmi.rl.rule import GroupRulePolicy, LapStatistics, cost_table, pick_sets
from wmpc_fmi.rl.rule_fit import _lap_env, fit_rule
from wmpc_fmi.track import load_track
from wmpc_fmi.track.segments import paper_groups


def _stats(catalog, *, completed=None, count=None) -> LapStatistics:
    """Made-up statistics: per set and group (straight, curve) mean squares."""
    lat2 = np.array([[0.010, 0.090], [0.030, 0.020], [0.050, 0.040], [0.002, 0.001]])
    vel2 = np.array([[0.300, 0.200], [0.100, 0.300], [0.040, 0.050], [0.900, 0.800]])
    n = len(catalog)
    return LapStatistics(("oval",), "paper", 110.0, 0, catalog.content_hash,
                         np.full((n, 2), 100.0) if count is None else np.asarray(count, float), lat2[:n], vel2[:n],
                         np.ones(n, bool) if completed is None else np.asarray(completed, bool),
                         {"oval": [{"name": f"set_{k:02d}", "rms_lat_m": 0.1, "rms_vel_mps": 0.2, "max_abs_lat_m": 0.3,
                                    "completed": True} for k in range(n)]})


@pytest.mark.parametrize("w", [0.0, 0.2, 0.35, 0.5, 0.8, 1.0])
def test_picks_are_the_argmin_of_the_cost_table(small_catalog, w):
    stats = _stats(small_catalog)
    cost = cost_table(stats, w)
    expected = w * stats.mean_lat2 / 0.2 ** 2 + (1 - w) * stats.mean_vel2 / 0.6 ** 2
    np.testing.assert_allclose(cost, expected)
    rule = GroupRulePolicy.from_statistics(stats, w, small_catalog)
    assert rule.picks == {"straight": int(np.argmin(expected[:, 0])), "curve": int(np.argmin(expected[:, 1]))}
    assert rule.cost()["curve"] == pytest.approx(expected[:, 1].tolist())


def test_the_weight_moves_the_picks_and_incomplete_sets_are_never_picked(small_catalog):
    stats = _stats(small_catalog)
    # lateral only: set 3 is best in both groups; velocity only: set 2
    assert pick_sets(cost_table(stats, 1.0)) == {"straight": 3, "curve": 3}
    assert pick_sets(cost_table(stats, 0.0)) == {"straight": 2, "curve": 2}
    stats = _stats(small_catalog, completed=[True, True, True, False])
    assert pick_sets(cost_table(stats, 1.0)) == {"straight": 0, "curve": 1}
    # a group with no samples of any set cannot be picked for
    no_curve = _stats(small_catalog, count=[[100, 0]] * 4)
    with pytest.raises(PolicyError, match="curve group"):
        pick_sets(cost_table(no_curve, 0.5))


def test_the_rule_switches_one_second_before_a_group_change(small_catalog):
    ref = load_track("oval", usage_lat=0.85, usage_lon=0.85)
    groups = paper_groups(ref.s, ref.psi, ref.v)
    changes = np.flatnonzero(np.diff(groups)) + 1
    assert len(changes) >= 2, "the oval should have curves and straights"
    # time along the reference at reference speed, computed here on its own (trapezoid in ds / v)
    t = np.concatenate([[0.0], np.cumsum(2 * np.diff(ref.s) / (ref.v[:-1] + ref.v[1:]))])
    rule = GroupRulePolicy({"curve": 0, "straight": 3}, n_actions=4, catalog_hash=small_catalog.content_hash)
    pick = {1: 0, 0: 3}
    for k in changes:
        for dt, group in ((1.15, groups[k - 1]), (0.85, groups[k])):
            s_car = float(np.interp(t[k] - dt, t, ref.s))
            rule.locate(ref, s_car)
            assert rule.step() == pick[int(group)], (k, dt)
    # step without locate: the rule refuses instead of reusing a stale position
    with pytest.raises(PolicyError, match="locate"):
        rule.step()


def test_drive_tells_the_rule_where_the_car_is(small_catalog):
    class Recording(GroupRulePolicy):
        def locate(self, reference, s):
            self.seen.append((reference, s))
            super().locate(reference, s)

    rule = Recording({"curve": 0, "straight": 3}, n_actions=4, catalog_hash=small_catalog.content_hash)
    rule.seen = []
    env = _lap_env(small_catalog, "oval", profile="paper", duration=12.8, start_index=250,
                   env_options=EnvOptions(tracks=("oval",)))
    try:
        tr = drive(env, rule, name="rule", kind="rule", duration=12.8, start_index=250)
    finally:
        env.close()
    ref = env.references[0]
    assert tr.completed and len(rule.seen) == 8
    assert rule.seen[0][1] == pytest.approx(float(ref.s[250]))
    assert all(r is ref for r, _ in rule.seen)
    # each interval's set is the pick of the group 1 s ahead of where the car was when it was chosen
    per_interval = tr.action[::80]
    probe = GroupRulePolicy(rule.picks, n_actions=4)
    assert per_interval.tolist() == [rule.picks["curve" if probe.group_ahead(ref, s) else "straight"]
                                     for _, s in rule.seen]
    assert set(per_interval.tolist()) == {0, 3}, "the drive from point 250 meets a straight and a curve"


def test_fit_drives_fixed_set_laps_and_the_file_round_trips(small_catalog, tmp_path):
    rule = fit_rule(small_catalog, ["oval"], 0.35, duration=8.0, start_index=300)
    st = rule.statistics
    assert st.count.sum(axis=1).tolist() == [400] * 4  # every sample of each 8 s lap is in one group
    assert np.all(st.count > 0) and st.completed.all()
    assert rule.picks == pick_sets(cost_table(st, 0.35))
    assert rule.profile == "paper" and rule.tracks == ("oval",) and rule.lookahead == 1.0
    path = rule.save(tmp_path / "rule.json")
    back = GroupRulePolicy.load(path, small_catalog)
    assert back.picks == rule.picks and back.w == rule.w and back.profile == rule.profile
    assert back.tracks == rule.tracks and back.catalog_hash == small_catalog.content_hash
    np.testing.assert_allclose(back.statistics.mean_lat2, st.mean_lat2)
    np.testing.assert_allclose(back.statistics.mean_vel2, st.mean_vel2)
    assert back.cost() == rule.cost()
    assert json.loads(path.read_text())["statistics"]["laps"]["oval"][0]["name"] == "set_00"
    assert isinstance(load_policy(path, small_catalog), GroupRulePolicy)


def test_a_rule_file_of_another_catalog_is_refused(small_catalog, tmp_path):
    path = GroupRulePolicy.from_statistics(_stats(small_catalog), 0.5, small_catalog).save(tmp_path / "r.json")
    other = Catalog(small_catalog.theta[::-1].copy(), 0)
    with pytest.raises(PolicyError, match=r"r\.json.*catalog_hash .*differs from the catalog in use"):
        GroupRulePolicy.load(path, other)
    with pytest.raises(PolicyError, match="catalog_hash"):
        load_policy(path, other)
    with pytest.raises(PolicyError, match="lap statistics are of catalog"):
        GroupRulePolicy.from_statistics(_stats(small_catalog), 0.5, other)


def test_cli_bad_input_exits_2_naming_file_field_and_value(small_catalog, tmp_path, capsys):
    assert main(["rl", "rule", "fit", "--track", "oval", "--w", "1.5", "-o", str(tmp_path / "r.json")]) == 2
    assert "--w 1.5" in capsys.readouterr().err
    assert main(["rl", "rule", "fit", "--track", "nowhere", "--w", "0.5", "-o", str(tmp_path / "r.json")]) == 2
    assert "--track 'nowhere'" in capsys.readouterr().err
    cat = small_catalog.save(tmp_path / "cat.json")
    good = GroupRulePolicy.from_statistics(_stats(small_catalog), 0.5, small_catalog).to_dict()
    cases = {"picks.curve = 99": {**good, "picks": {"curve": 99, "straight": 0}},
             "format = 'other'": {**good, "format": "other"},
             "field 'catalog_hash' missing": {k: v for k, v in good.items() if k != "catalog_hash"},
             "w = 2": {**good, "w": 2},
             "catalog_hash 000000000000": {**good, "catalog_hash": "0" * 64}}
    for message, content in cases.items():
        bad = tmp_path / "bad.json"
        bad.write_text(json.dumps(content))
        rc = main(["rl", "evaluate", "--policy", str(bad), "--catalog", str(cat), "--track", "oval",
                   "--out", str(tmp_path / "ev")])
        err = capsys.readouterr().err
        assert rc == 2 and str(bad) in err and message in err, (message, err)
