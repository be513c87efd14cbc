"""Scenario files: every shipped one loads, bad ones are reported with file and field, criteria logic."""

from pathlib import Path

import pytest

from wmpc_fmi.can.scenario import Criterion, load_scenario, scenario_files, scenario_from_dict
from wmpc_fmi.errors import ConfigError

HIL_SIM = Path(__file__).resolve().parents[2] / "hil_sim"
FAULT_TYPES = {"loss", "delay", "corrupt", "wrong_hash", "bad_index", "silence", "stale"}
ATTACK_TYPES = {"spoof", "replay", "wrong_key", "brute_force", "flood", "compromised_policy"}


def test_every_shipped_scenario_loads_and_the_fault_kinds_are_covered():
    files = scenario_files(HIL_SIM)
    kinds, attacks = set(), set()
    for f in files:
        s = load_scenario(f)
        assert s.name == f.stem and s.criteria, f
        kinds |= {fault.kind.value for fault in s.config.faults}
        attacks |= {a.kind.value for a in s.config.attacks}
        assert any(c.metric in ("safe_stop", "stopped_early") for c in s.criteria), f
        if s.config.attacks and s.config.secoc.enabled:  # every attack scenario checks what was accepted
            assert any(c.metric in ("attack_frames_accepted", "rejected_total") for c in s.criteria), f
    assert kinds == FAULT_TYPES
    assert attacks == ATTACK_TYPES
    targets = {fl.target for f in files for fl in load_scenario(f).config.faults if fl.kind.value == "corrupt"}
    assert targets == {"payload", "checksum"}
    nominal = load_scenario(HIL_SIM / "nominal.yaml")
    assert nominal.compare_in_process and not nominal.config.faults
    assert load_scenario(HIL_SIM / "nominal.yaml", duration=5.0).config.duration == 5.0


def test_bad_attack_and_secoc_entries_are_reported_with_the_field():
    with pytest.raises(ConfigError) as e:
        scenario_from_dict({"attacks": [{"type": "jam"}, {"type": "flood", "load": 1.5, "messages": ["VehPosition"]},
                                        {"type": "replay", "delay": 0.0, "colour": 1}],
                            "secoc": {"enabled": "yes", "attempts": 0},
                            "criteria": {"nominal.rms_lat_m.rel_diff": {"abs_max": 0.01}}})
    msg = str(e.value)
    for part in ("attacks[0].type: 'jam' is not an attack type", "attacks[1]: messages ['VehPosition']",
                 "load=1.5 must be in (0, 1]", "attacks[2]: unknown keys ['colour']", "delay=0.0",
                 "secoc: enabled='yes' must be true or false", "attempts=0", "need compare_nominal: true"):
        assert part in msg, msg
    with pytest.raises(ConfigError, match="secoc: unknown keys"):
        scenario_from_dict({"secoc": {"key": "k.json"}})


def test_bad_scenario_reports_every_problem_with_file_and_field(tmp_path):
    f = tmp_path / "bad.yaml"
    f.write_text("""
track: oval
duraton: 5
bus: {interface: nonsense}
controller: {stale_max_s: -1}
faults:
  - {type: loss, messages: [Nope]}
criteria:
  max_lateral: {max: 2}
  safe_stop: {below: 1}
  max_abs_lat_m: {max: two}
""")
    with pytest.raises(ConfigError) as e:
        load_scenario(f)
    msg = str(e.value)
    for part in (str(f), "unknown keys ['duraton']", "interface='nonsense'", "stale_max_s=-1",
                 "faults[0]", "Nope", "criteria.max_lateral: unknown metric", "unknown comparison 'below'",
                 "criteria.max_abs_lat_m.max: 'two' must be a number"):
        assert part in msg, part
    with pytest.raises(ConfigError, match="scenario: no such file"):
        load_scenario(tmp_path / "none.yaml")
    (tmp_path / "list.yaml").write_text("- 1\n- 2\n")
    with pytest.raises(ConfigError, match="a scenario is a mapping"):
        load_scenario(tmp_path / "list.yaml")
    (tmp_path / "broken.yaml").write_text("a: [1, 2\n")
    with pytest.raises(ConfigError, match="scenario is not valid YAML"):
        load_scenario(tmp_path / "broken.yaml")
    with pytest.raises(ConfigError, match="need compare_in_process: true"):
        scenario_from_dict({"criteria": {"in_process.rms_lat_m.rel_diff": {"abs_max": 0.05}}})
    with pytest.raises(ConfigError, match="no such scenario folder"):
        scenario_files(tmp_path / "nope")
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(ConfigError, match="no \\*.yaml scenario files"):
        scenario_files(empty)


def test_criteria():
    summary = {"max_abs_lat_m": 0.5, "safe_stop": False, "rejected": {"crc": 3}, "in_process": {"rms_lat_m": {
        "rel_diff": -0.07}}}
    assert Criterion("max_abs_lat_m", "max", 2.0).check(summary).passed
    r = Criterion("max_abs_lat_m", "max", 0.4).check(summary)
    assert not r.passed and "max_abs_lat_m = 0.5 > max 0.4" in r.text
    assert Criterion("safe_stop", "equals", False).check(summary).passed
    assert not Criterion("safe_stop", "equals", True).check(summary).passed
    assert Criterion("rejected.crc", "min", 3).check(summary).passed
    r = Criterion("rejected.hash", "max", 0).check(summary)  # a leaf the summary lacks fails, never reads as 0
    assert not r.passed and "not in the summary" in r.text
    assert not Criterion("rejected.hash", "min", 1).check(summary).passed
    assert not Criterion("in_process.rms_lat_m.rel_diff", "abs_max", 0.05).check(summary).passed
    r = Criterion("fallbacks", "max", 0).check(summary)
    assert not r.passed and "not in the summary" in r.text
    assert not Criterion("max_abs_lat_m", "max", 2.0).check({"max_abs_lat_m": float("nan")}).passed


@pytest.mark.parametrize("metric, needle", [
    ("rejected.crcc", "valid under 'rejected': counter, crc, hash, length, range"),
    ("bus.load.totl", "valid under 'bus.load': ActuatorCmd"),
    ("plant.no_such_counter", "valid under 'plant': cmd_fallback_cycles, cmd_missing, cmd_timeout_t, rejected"),
    ("policy.rejected.crcc", "valid under 'policy.rejected'"),
    ("max_lateral", "valid metrics: "),
    ("bus.load", "is a group, not a value; name one of: bus.load.ActuatorCmd"),
    ("max_abs_lat_m.x", "'max_abs_lat_m' is a value, not a group"),
    ("in_process.rms_lat_m.rel_dif", "valid under 'in_process.rms_lat_m': abs_diff, in_process, ok, rel_diff, sil"),
    ("groups.curvy.rms_lat_m", "valid under 'groups': curve, straight"),
])
def test_criteria_are_checked_to_the_leaf(metric, needle):
    """A typo at any depth is refused at load, naming the valid names there (it used to read as 0 and pass)."""
    with pytest.raises(ConfigError) as e:
        scenario_from_dict({"compare_in_process": True, "criteria": {metric: {"max": 1}}}, source="s.yaml")
    assert f"criteria.{metric}: " in str(e.value) and needle in str(e.value)


def test_every_counter_of_the_summary_may_be_named():
    """The valid leaves come from the SIL summary itself: every rejection reason, message and node."""
    from wmpc_fmi.can.loop import REJECT_REASONS

    for metric in ("rejected.crc", "rejected.hash", "plant.rejected.counter", "policy.refused_observations",
                   "bus.load.total", "bus.frames.WeightSelect", "bus.load_by_sender.PLANT", "controller_timing.max_ms",
                   "groups.curve.rms_lat_m", "solve_ms.p99", "in_process.rms_lat_m.rel_diff", "safe_stop_t"):
        scenario_from_dict({"compare_in_process": True, "criteria": {metric: {"max": 1}}})
    assert set(REJECT_REASONS) >= {"crc", "counter", "length", "hash", "range"}


def test_a_scenario_file_must_state_its_criteria(tmp_path):
    f = tmp_path / "s.yaml"
    for text in ("", "track: oval\n", "track: oval\ncriteria:\n", "track: oval\ncriteria: {}\n"):
        f.write_text(text)
        with pytest.raises(ConfigError, match=r"criteria: .*always passes.*'criteria: none'"):
            load_scenario(f)
    f.write_text("track: oval\ncriteria: none\n")
    assert load_scenario(f).criteria == ()
    f.write_text("track: oval\ncriteria: [max_abs_lat_m]\n")
    with pytest.raises(ConfigError, match="expected a mapping of metric"):
        load_scenario(f)
    for bad, needle in (("{max: .nan}", "must be a finite number"), ("{abs_max: -1}", "must be >= 0"),
                        ("{max: .inf}", "must be a finite number")):
        f.write_text(f"track: oval\ncriteria: {{max_abs_lat_m: {bad}}}\n")
        with pytest.raises(ConfigError, match=needle):
            load_scenario(f)


def test_the_shipped_perturbed_scenario_perturbs_its_plant():
    s = load_scenario(HIL_SIM / "perturbed_plant.yaml")
    p = s.config.perturb
    assert (p.mu_f_scale, p.mass_scale, p.delay_s, p.lag_s) == (0.8, 1.15, (0.04, 0.04), (0.05, 0.05))
    assert p.noise.active and s.compare_in_process
    assert {"plant_mu_scale", "max_abs_lat_m", "in_process.rms_lat_m.rel_diff"} <= {c.metric for c in s.criteria}


def test_perturb_block():
    s = scenario_from_dict({"perturb": {"mu_scale": 0.8, "delay_s": {"steer": 0.05}}})
    assert s.config.perturb.mu_f_scale == 0.8 and s.config.perturb.delay_s == (0.0, 0.05)
    with pytest.raises(ConfigError, match=r"perturb: perturbation: delay_s\.accel=-1"):
        scenario_from_dict({"perturb": {"delay_s": -1}}, source="x.yaml")
