"""SIL runs over the virtual bus: nominal against the in-process evaluation, every fault kind with its
expected counters and fallbacks, logs read back frame for frame, determinism, pacing, CLI, JUnit."""

import json
import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

import can
from wmpc_fmi.can.nodes import NodeState, SelectState
from wmpc_fmi.can.pytest_plugin import SilRunner
from wmpc_fmi.can.replay import read_log
from wmpc_fmi.cli import main as wmpc

HIL_SIM = Path(__file__).resolve().parents[2] / "hil_sim"
STATE = ["VehPosition", "VehMotion", "VehDynamics"]
BASE = {"track": "oval", "duration": 8.0, "policy": "default", "logs": []}


@pytest.fixture(scope="module")
def pkg_profile(sil_package):
    """The loop profile the SIL's controller package was built for (the shipped catalog's)."""
    from wmpc_fmi.export.controller import ExportedController

    with ExportedController.load(sil_package) as c:
        return c.profile


@pytest.fixture(scope="module")
def cycles(pkg_profile):
    """Controller cycles of a run of T seconds under the package's loop profile (the paper loop drives
    round(T/dt) - 1 steps, as the authors' runs do; ideal round(T/dt))."""
    return lambda T: pkg_profile.n_steps(T, 0.02)


@pytest.fixture(scope="module")
def runner(sil_fmu, sil_package, tmp_path_factory):
    return SilRunner(sil_fmu, sil_package, tmp_path_factory.mktemp("sil_runs"))


@pytest.fixture(scope="module")
def nominal(runner):
    """A 10 s run with an untrained ONNX policy, all frames kept, BLF and ASC written."""
    return runner.run({"name": "nominal", "track": "oval", "duration": 10.0, "policy": "untrained",
                       "compare_in_process": True, "logs": ["blf", "asc"],
                       "criteria": {"in_process.rms_lat_m.ok": {"equals": True},
                                    "in_process.rms_vel_mps.ok": {"equals": True},
                                    "in_process.max_abs_lat_m.ok": {"equals": True},
                                    "in_process_completed": {"equals": True},
                                    "max_abs_lat_m": {"max": 2.0}, "rejected_total": {"max": 0}}},
                      keep_messages=True, plot=True)


@pytest.fixture(scope="module")
def other_set(sil_package):
    """A catalog index other than the default (None for a one-set catalog)."""
    from wmpc_fmi.export.controller import ExportedController

    with ExportedController.load(sil_package) as c:
        return None if c.n_sets == 1 else (c.default_set + 1) % c.n_sets, c.default_set


def _counted(reasons: dict) -> dict:
    """The rejection reasons that counted (the summary lists every reason, 0 where none was rejected)."""
    assert set(reasons) >= {"counter", "crc", "hash", "length", "range"}
    return {k: v for k, v in reasons.items() if v}


def test_nominal_within_5_percent_of_in_process(nominal, cycles, pkg_profile):
    SilRunner.check(nominal)
    s = nominal.summary
    assert s["policy"]["kind"] == "untrained" and s["policy"]["decisions"] == 7
    from wmpc_fmi.can.compare import FLOOR

    for k, v in s["in_process"].items():  # within 5 %, or within the bus-resolution floor
        assert abs(v["rel_diff"]) <= 0.05 or abs(v["sil"] - v["in_process"]) <= FLOOR[k], (k, v)
    assert s["cycles"] == cycles(10.0) and s["sim_s"] == pytest.approx(0.02 * cycles(10.0))
    assert not s["safe_stop"] and s["fallbacks"] == 0 and s["extrapolated_cycles"] == 0
    # the metrics are of the true state; without a state estimate (ideal loop) the controller's view differs by
    # the DBC's resolution only (under the paper loop it sees the lagging estimate against its own window)
    tr, log = nominal.result.trace, nominal.result.log
    if all(w == 1 for w in pkg_profile.estimator_windows) and pkg_profile.metric != "nearest":
        assert np.max(np.abs(log.lat_dev - tr["lat_dev_ctrl"])) < 0.003
        assert np.max(np.abs(log.vel_dev - tr["vel_dev_ctrl"])) < 0.002
    else:
        assert np.all(np.isfinite(tr["lat_dev_ctrl"])) and np.all(np.isfinite(tr["vel_dev_ctrl"]))


def test_compare_tolerance():
    from wmpc_fmi.can.compare import compare

    m = {"rms_lat_m": 0.2, "max_abs_lat_m": 1.0, "rms_vel_mps": 0.5, "max_abs_vel_mps": 2.0}
    d = compare({**m, "rms_lat_m": 0.209, "max_abs_lat_m": 1.2}, m)
    assert d["rms_lat_m"]["ok"] and d["rms_lat_m"]["rel_diff"] == pytest.approx(0.045)
    assert not d["max_abs_lat_m"]["ok"] and d["rms_vel_mps"]["ok"]
    small = compare({**m, "rms_lat_m": 0.025}, {**m, "rms_lat_m": 0.01})
    assert small["rms_lat_m"]["rel_diff"] == pytest.approx(1.5) and small["rms_lat_m"]["ok"]  # 1.5 cm: the floor
    assert not compare({**m, "rms_lat_m": 0.05}, {**m, "rms_lat_m": 0.01})["rms_lat_m"]["ok"]


def test_frames_and_bus_load(nominal, cycles):
    s = nominal.summary
    frames = s["bus"]["frames"]
    assert all(frames[m] == cycles(10.0) for m in [*STATE, "ActuatorCmd", "NmpcStatus", "NmpcDiag"])
    assert frames["WeightSelect"] == 7 and s["selections"] == 7  # t = 0, 1.6, ..., 9.6 s
    load, nominal_load = s["bus"]["load"], s["bus"]["load_nominal"]
    assert load["VehPosition"] == pytest.approx(50 * 135 / 500_000)
    assert load["total"] == pytest.approx(nominal_load["total"], rel=0.01) and load["total"] < 0.5
    by = s["bus"]["load_by_sender"]
    # ActuatorCmd is a 12-byte CAN FD frame (SecOC): 34 arbitration bits at 500 kbit/s, 153 data bits at 2 Mbit/s
    assert load["ActuatorCmd"] == pytest.approx(50 * (34 / 500_000 + 153 / 2_000_000))
    assert by["PLANT"] == pytest.approx(3 * load["VehPosition"])
    assert by["NMPC_ECU"] == pytest.approx(2 * 0.0135 + load["ActuatorCmd"])
    assert by["POLICY_ECU"] == pytest.approx(load["WeightSelect"]) and max(by.values()) < 0.5
    assert Path(s["logs"][0]).suffix == ".blf" and all(Path(p).is_file() for p in s["logs"])
    assert {Path(p).name for p in nominal.files["figures"]} == {"lap.png", "timeline.png"}


@pytest.mark.parametrize("suffix", [".blf", ".asc"])
def test_logs_read_back_frame_for_frame(nominal, suffix, cycles):
    path = next(Path(p) for p in nominal.summary["logs"] if p.endswith(suffix))
    kept = nominal.result.messages
    with can.LogReader(str(path)) as reader:
        back = list(reader)
    assert len(back) == len(kept) == nominal.summary["bus"]["frames_total"]
    t0a, t0b = kept[0].timestamp, back[0].timestamp  # ASC stores times relative to its start
    for a, b in zip(kept, back):
        assert (a.arbitration_id, bytes(a.data), a.dlc, a.is_extended_id) == \
               (b.arbitration_id, bytes(b.data), b.dlc, b.is_extended_id)
        assert b.timestamp - t0b == pytest.approx(a.timestamp - t0a, abs=2e-6)
    t = np.array([m.timestamp for m in back])
    assert np.all(np.diff(t) > 0) and t[-1] - t[0] == pytest.approx(0.02 * (cycles(10.0) - 1), abs=1e-3)


def test_replay_decodes_and_plots(nominal, tmp_path, capsys, cycles):
    blf = next(p for p in nominal.summary["logs"] if p.endswith(".blf"))
    d = read_log(blf)
    assert d["frames"] == nominal.summary["bus"]["frames"] and d["crc_errors"] == {}
    lat = d["signals"]["NmpcStatus"]["LatDev"]
    assert np.max(np.abs(lat - nominal.result.trace["lat_dev_ctrl"])) <= 0.0005 + 1e-9  # 1 mm resolution
    x = d["signals"]["VehPosition"]["PosX"]
    assert np.max(np.abs(x - nominal.result.log.x[:, 0])) <= 0.001 + 1e-9
    out = tmp_path / "replay.png"
    assert wmpc(["sil", "replay", blf, "--out", str(out)]) == 0
    assert out.stat().st_size > 10_000 and f'"ActuatorCmd": {cycles(10.0)}' in capsys.readouterr().out
    assert wmpc(["sil", "replay", str(tmp_path / "missing.blf")]) == 2


def test_lock_step_is_deterministic(runner):
    spec = {**BASE, "duration": 4.0, "faults": [{"type": "loss", "messages": STATE, "rate": 0.2, "start": 1.0}]}
    a, b = runner.run(spec), runner.run(spec)
    assert np.array_equal(a.result.log.x, b.result.log.x) and np.array_equal(a.result.log.cmd, b.result.log.cmd)
    assert a.summary["extrapolated_cycles"] == b.summary["extrapolated_cycles"] > 0


def _run(runner, faults, policy="default", **kw):
    return runner.run({**BASE, "policy": policy, "faults": faults, **kw})


def _safe(res):
    s = res.summary
    assert not s["safe_stop"] and s["max_abs_lat_m"] < 2.0 and not s["stopped_early"], s


def test_frame_loss_extrapolates(runner, cycles):
    res = _run(runner, [{"type": "loss", "messages": STATE, "rate": 0.2, "start": 2.0, "seed": 1},
                        {"type": "loss", "messages": ["ActuatorCmd"], "rate": 0.2, "start": 2.0, "seed": 2}])
    _safe(res)
    s = res.summary
    hits = [f["frames"] for f in s["faults"]]
    assert s["extrapolated_cycles"] >= 0.2 * 300 and s["plant"]["cmd_missing"] == hits[1]
    assert s["bus"]["frames"]["VehPosition"] + s["bus"]["frames"]["VehMotion"] + \
        s["bus"]["frames"]["VehDynamics"] == 3 * cycles(8.0) - hits[0]
    assert s["rejected_total"] == 0  # lost frames are not rejected ones
    assert NodeState.EXTRAPOLATING in res.result.trace["node_state"]


def test_delay_keeps_sequence(runner):
    res = _run(runner, [{"type": "delay", "messages": STATE, "cycles": 3, "start": 2.0, "end": 6.0}])
    _safe(res)
    s = res.summary
    assert s["rejected_total"] == 0 and s["extrapolated_cycles"] == 3 and s["max_stale_cycles"] == 3


def test_corrupt_payload_and_checksum_are_rejected(runner):
    res = _run(runner, [{"type": "corrupt", "target": "payload", "messages": ["VehPosition"], "rate": 0.3,
                         "start": 2.0, "seed": 3},
                        {"type": "corrupt", "target": "checksum", "messages": ["ActuatorCmd"], "rate": 0.3,
                         "start": 2.0, "seed": 4}])
    _safe(res)
    s = res.summary
    hits = [f["frames"] for f in s["faults"]]
    assert _counted(s["rejected"]) == {"crc": hits[0]} and hits[0] > 30
    assert _counted(s["plant"]["rejected"]) == {"crc": hits[1]} and s["plant"]["cmd_missing"] == hits[1]
    assert s["extrapolated_cycles"] == hits[0]


@pytest.mark.parametrize("fault, reason", [({"type": "wrong_hash", "start": 2.0}, "hash"),
                                           ({"type": "bad_index", "start": 2.0}, "range"),
                                           ({"type": "silence", "messages": ["WeightSelect"], "start": 2.0}, None)])
def test_bad_or_missing_selection_holds_then_falls_back(runner, other_set, fault, reason):
    k, default = other_set
    res = _run(runner, [fault], policy=f"constant:{k if k is not None else 0}")
    _safe(res)
    s, tr = res.summary, res.result.trace
    # selections at 0.0 and 1.6 s are valid; 3.2, 4.8, 6.4 s are rejected (or never sent)
    assert s["selections"] == 2 and _counted(s["rejected"]) == ({reason: 3} if reason else {})
    assert s["fallbacks"] == 1
    t_fb = tr["t"][np.argmax(tr["select_state"] == SelectState.FALLBACK)]
    assert t_fb == pytest.approx(1.6 + 3.4 + 0.02, abs=1e-9)  # the timeout after the last valid selection
    hold = tr["select_state"][(tr["t"] > 1.6 + 1.7 + 0.03) & (tr["t"] < t_fb)]
    assert len(hold) and np.all(hold == SelectState.HOLD)
    if k is not None:
        assert np.all(tr["active_set"][(tr["t"] > 0) & (tr["t"] < t_fb)] == k)  # the last valid set is held
        assert np.all(tr["active_set"][tr["t"] >= t_fb] == default)


def test_refused_observations_hold_the_last_decision(runner, monkeypatch):
    """A non-finite observation is refused by the ONNX policy; the policy ECU holds its last set and counts it."""
    from wmpc_fmi.can import nodes

    observe = nodes.PolicyNode.observe
    calls = []

    def poisoned(self):
        obs = observe(self)
        calls.append(self.t)
        if obs is not None and len(calls) in (1, 3, 4):  # at 0.0 s (nothing to hold yet), 3.2 s and 4.8 s
            obs = np.array(obs, dtype=float)
            obs[0] = np.nan
        return obs

    monkeypatch.setattr(nodes.PolicyNode, "observe", poisoned)
    res = _run(runner, [], policy="untrained")
    _safe(res)
    s, tr = res.summary, res.result.trace
    assert s["policy"]["refused_observations"] == 3 and s["policy"]["decisions"] == 2  # 1.6 s and 6.4 s
    assert s["selections"] == 4  # 1.6 s, the two holds, 6.4 s; nothing sent at 0.0 s
    assert s["fallbacks"] == 0 and not np.any(tr["select_state"] == SelectState.FALLBACK)
    assert np.all(tr["select_state"][tr["t"] < 1.6 - 0.01] == SelectState.DEFAULT)  # no set sent at 0.0 s
    assert np.all(tr["select_state"][tr["t"] > 1.6 - 0.01] == SelectState.VALID)  # held, never overdue


def test_short_stale_state_is_extrapolated(runner):
    res = _run(runner, [{"type": "stale", "messages": STATE, "start": 3.0, "end": 3.1}])
    _safe(res)
    s = res.summary
    assert _counted(s["rejected"]) == {"counter": 15} and s["max_stale_cycles"] == 5 and s["extrapolated_cycles"] == 5


def test_long_stale_state_ends_in_the_safe_stop(runner):
    res = _run(runner, [{"type": "stale", "messages": STATE, "start": 3.0}], abort_lat_m=50.0)
    s, log, tr = res.summary, res.result.log, res.result.trace
    assert s["safe_stop"] and s["safe_stop_t"] == pytest.approx(3.2)  # bound 0.2 s = 10 cycles
    after = log.t >= 3.2
    # the driver's safe stop: braking, steering along the last plan (bounded rate), held once standing
    assert np.all(np.abs(log.cmd[after, 1]) <= 0.322 + 1e-9) and np.all(np.diff(log.cmd[after, 0]) <= 1e-12)
    assert log.cmd[-1, 0] == pytest.approx(-3.0, abs=1e-3)  # ramped at the jerk limit to -3 m/s^2
    assert log.x[-1, 3] < log.x[np.argmax(after), 3] - 5.0  # and it slows down
    # blind, the node dead-reckons the speed from the command less drag and rolling resistance: within 0.3 m/s
    # (the command alone drifted 1 m/s high over a stop from 24 m/s on the oval, and the stop ended 2.05 m off)
    assert np.max(np.abs(log.x_seen[after, 3] - log.x[after, 3])) < 0.3
    assert s["safe_stop_max_lat_m"] == pytest.approx(np.max(np.abs(log.lat_dev[after])), abs=0.05)
    assert np.all(tr["node_state"][after] == NodeState.SAFE_STOP) and np.all(tr["cmd_mode"][after] == 2)
    frozen = int(np.sum(log.t >= 3.0))
    assert _counted(s["rejected"]) == {"counter": 3 * frozen}  # every frozen frame, to the end (no resynchronisation)
    assert np.all(tr["stale_cycles"][log.t >= 3.0] == np.minimum(np.arange(1, frozen + 1), 255))


def test_realtime_pacing(runner, cycles):
    res = runner.run({**BASE, "duration": 1.0, "realtime": True})
    s = res.summary
    assert s["realtime"] and s["wall_s"] >= 0.02 * cycles(1.0) - 0.02 and s["cycles"] == cycles(1.0)
    assert s["step_rate_hz"] <= 51.0


def test_policy_for_another_catalog_is_refused(sil_package, tmp_path, monkeypatch):
    from wmpc_fmi.can.loop import load_reference
    from wmpc_fmi.can.policy import catalog_of, resolve_policy, untrained_onnx
    from wmpc_fmi.export.controller import ExportedController
    from wmpc_fmi.mpc.catalog import Catalog
    from wmpc_fmi.rl.observation import PolicyError

    ref = load_reference("oval")
    with ExportedController.load(sil_package) as c:
        cat = catalog_of(c)
        theta = cat.theta.copy()
        theta[:, 0] = np.clip(theta[:, 0] * 1.01, 1.0, 30.0)
        theta[0, 0] = 2.0 if theta[0, 0] != 2.0 else 3.0
        other = Catalog(theta, cat.default)
        path = untrained_onnx(other, ref, tmp_path / "other.onnx")
        with pytest.raises(PolicyError, match="trained for catalog"):
            resolve_policy(str(path), c, ref)
        import wmpc_fmi.can.policy as policy_module

        monkeypatch.setattr(policy_module, "SHIPPED_POLICY", path)  # a shipped policy for another catalog
        monkeypatch.setattr(policy_module, "SHIPPED_RULE", tmp_path / "no_rule.json")  # and no shipped rule
        with pytest.raises(PolicyError, match="trained for catalog"):
            resolve_policy("shipped", c, ref)
        auto = resolve_policy("auto", c, ref, tmp_path)
        assert auto.kind == "untrained" and "does not fit this controller's catalog" in auto.label
        assert auto.hash32 == c.hash32
        with pytest.raises(Exception, match="not a policy"):
            resolve_policy("bogus", c, ref)


def test_cli_run_names_the_failed_criterion(sil_package, tmp_path, capsys):
    f = tmp_path / "strict.yaml"
    f.write_text("track: oval\nduration: 2.0\npolicy: default\nlogs: [blf]\n"
                 "criteria:\n  max_abs_lat_m: {min: 1.0}\n  safe_stop: {equals: false}\n")
    rc = wmpc(["sil", "run", "--scenario", str(f), "--out", str(tmp_path / "o"), "--controller", str(sil_package),
               "--no-plot"])
    out = capsys.readouterr().out
    assert rc == 1 and "1 criteria failed: max_abs_lat_m" in out and "[PASS] safe_stop" in out
    assert (tmp_path / "o" / "summary.json").is_file() and (tmp_path / "o" / "strict.blf").is_file()
    # the criteria's template (an empty run through the same summary code) has exactly a real run's leaves
    from wmpc_fmi.can.scenario import metric_template

    def leaves(d, pre=""):
        return {x for k, v in d.items() for x in (leaves(v, f"{pre}{k}.") if isinstance(v, dict) and v
                                                   else [f"{pre}{k}"])}

    real = json.loads((tmp_path / "o" / "summary.json").read_text())
    real = {k: v for k, v in real.items() if k not in ("criteria", "passed", "description")}
    tpl = {k: v for k, v in metric_template().items() if not k.startswith(("in_process", "nominal"))}
    assert leaves(real) == leaves(tpl)
    rc = wmpc(["sil", "run", "--scenario", str(f), "--out", str(tmp_path / "o2"), "--controller", str(sil_package),
               "--no-plot", "--bus", "virtual:mychannel", "--duration", "1.0"])
    assert rc == 1 and json.loads((tmp_path / "o2" / "summary.json").read_text())["bus"]["channel"].startswith(
        "mychannel-")
    assert wmpc(["sil", "run", "--scenario", str(f), "--controller", str(sil_package), "--bus", "nonsense"]) == 2
    assert "interface='nonsense' is not a python-can interface" in capsys.readouterr().err
    f.write_text("track: oval\nduration: -2\ncriteria: none\n")
    assert wmpc(["sil", "run", "--scenario", str(f), "--controller", str(sil_package)]) == 2
    assert "duration: -2 must be a finite number > 0" in capsys.readouterr().err


def test_cli_test_writes_junit(sil_package, tmp_path, capsys):
    d = tmp_path / "scn"
    d.mkdir()
    (d / "a_ok.yaml").write_text("track: oval\nduration: 1.0\npolicy: default\nlogs: []\n"
                                 "criteria: {max_abs_lat_m: {max: 2.0}}\n")
    (d / "b_fail.yaml").write_text("track: oval\nduration: 1.0\npolicy: default\nlogs: []\n"
                                   "criteria: {fallbacks: {min: 1}}\n")
    (d / "c_bad.yaml").write_text("track: oval\nfaults: [{type: nope}]\n")
    junit = tmp_path / "report.xml"
    argv = ["sil", "test", str(d), "--out", str(tmp_path / "o"), "--junit", str(junit), "--controller",
            str(sil_package)]
    # a bad scenario file is bad input: exit 2 naming it, before any scenario runs (no report)
    assert wmpc(argv) == 2 and not junit.exists()
    err = capsys.readouterr().err
    assert "1 of 3 scenarios invalid" in err and "c_bad.yaml" in err and "not a fault type" in err
    (d / "c_bad.yaml").unlink()
    rc = wmpc(argv)
    assert rc == 1
    suite = ET.parse(junit).getroot().find("testsuite")
    assert (suite.get("tests"), suite.get("failures"), suite.get("errors")) == ("2", "1", "0")
    cases = {c.get("name"): c for c in suite.findall("testcase")}
    assert cases["a_ok"].find("failure") is None and cases["a_ok"].find("error") is None
    assert "fallbacks = 0 < min 1" in cases["b_fail"].find("failure").get("message")
    assert (tmp_path / "o" / "a_ok" / "summary.json").is_file()


@pytest.mark.slow
def test_every_hil_sim_scenario_passes(sil_fmu, sil_package, tmp_path):
    from wmpc_fmi.can.scenario import run_folder

    results = run_folder(HIL_SIM, fmu=sil_fmu, package=sil_package, out=tmp_path)
    failed = {r.scenario.name: r.failures for r in results if not r.passed}
    assert not failed, failed
    assert not math.isnan(results[0].summary["rms_lat_m"])


def test_users_write_sil_tests_with_the_plugin(sil_package, tmp_path):
    """A user's project: the plugin in its top-level conftest.py, a SIL test with the ``sil`` fixture."""
    import subprocess
    import sys

    (tmp_path / "conftest.py").write_text('pytest_plugins = ["wmpc_fmi.can.pytest_plugin"]\n')
    (tmp_path / "test_user.py").write_text('''
def test_loss(sil):
    res = sil.run({"track": "oval", "duration": 3.0, "policy": "default", "logs": ["blf"],
                   "faults": [{"type": "loss", "messages": ["VehPosition"], "rate": 0.3, "start": 1.0}],
                   "criteria": {"max_abs_lat_m": {"max": 2.0}, "safe_stop": {"equals": False}}})
    sil.check(res)
    assert res.summary["extrapolated_cycles"] > 0


def test_fails(sil):
    sil.check(sil.run({"track": "oval", "duration": 1.0, "policy": "default", "logs": [],
                       "criteria": {"fallbacks": {"min": 1}}}))
''')
    r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", str(tmp_path),
                        f"--sil-controller={sil_package}"], capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert "1 failed, 1 passed" in r.stdout, r.stdout + r.stderr
    assert "SIL scenario run0: fallbacks = 0 < min 1" in r.stdout


def test_no_state_until_every_state_frame_has_arrived(runner):
    res = _run(runner, [{"type": "silence", "messages": ["VehMotion"], "start": 0.0, "end": 0.1}], duration=2.0)
    tr, log = res.result.trace, res.result.log
    assert np.all(tr["node_state"][:5] == NodeState.NO_STATE) and np.all(log.cmd[:5] == 0.0)
    assert tr["node_state"][5] == NodeState.NORMAL and not res.summary["safe_stop"]
    assert np.all(tr["cmd_mode"][:5] == 2)  # the command frames say so


def test_demo_hook_rows(sil_fmu, sil_package, tmp_path, monkeypatch):
    """``make demo`` calls ``wmpc_fmi.can.demo.run``; here with short runs."""
    from wmpc_fmi.can import demo

    monkeypatch.setattr(demo, "NOMINAL_S", 3.0)
    monkeypatch.setattr(demo, "FAULT_S", 6.0)
    monkeypatch.setattr(demo, "SILENT_AT", 2.0)
    rows = demo.run(tmp_path / "sil", fmu=sil_fmu, package=sil_package, track="oval")
    names = [r[0] for r in rows]
    assert names == ["SIL policy", "SIL nominal", "SIL replay", "SIL loss_and_crc", "SIL policy_silent"]
    assert all("FAIL" not in r[1] for r in rows), rows
    if rows[0][1].startswith("UNTRAINED"):
        assert all("UNTRAINED" in r[1] for r in rows if r[0] not in ("SIL policy", "SIL replay"))
    summary = json.loads((tmp_path / "sil" / "summary.json").read_text())
    assert summary["runs"]["policy_silent"]["fallbacks"] == 1 and summary["runs"]["nominal"]["passed"]
    assert all(Path(r[2]).is_file() for r in rows[1:])


def test_sil_with_a_perturbed_plant(runner):
    """A perturb block acts in the SIL plant node: the command the plant gets is the controller's, delayed."""
    res = runner.run({"track": "oval", "duration": 3.0, "policy": "constant:0", "logs": [],
                      "perturb": {"delay_s": 0.1, "mu_scale": 0.9, "noise": {"pos_m": 0.02, "seed": 4}},
                      "criteria": {"safe_stop": {"equals": False}}})
    SilRunner.check(res)
    log = res.result.log
    assert np.allclose(log.u_applied[5:, 0], log.cmd[:-5, 0]) and not np.allclose(log.u_applied[:, 0], log.cmd[:, 0])
