"""SecOC in the SIL: on by default, keys from a file given at run time (frames of the log verify with them), every
attack kind rejected by reason with 0 attack frames accepted, SecOC off still runs and lets the same attack through,
the flood's arbitration and the actuators' safe state, and the CLI's key-file errors."""

import json
import math

import pytest

from wmpc_fmi.can.codec import Codec, E2eReceiver
from wmpc_fmi.can.pytest_plugin import SilRunner
from wmpc_fmi.can.replay import read_log
from wmpc_fmi.can.secoc import SecocKeys, SecocReceiver, load_keys
from wmpc_fmi.cli import main as wmpc

BASE = {"track": "oval", "duration": 4.0, "policy": "default", "logs": []}


@pytest.fixture(scope="module")
def runner(sil_fmu, sil_package, tmp_path_factory):
    return SilRunner(sil_fmu, sil_package, tmp_path_factory.mktemp("sil_secoc"))


@pytest.fixture(scope="module")
def keyfile(tmp_path_factory):
    path = tmp_path_factory.mktemp("keys") / "test_keys.json"  # test keys: made here, never committed
    assert wmpc(["sil", "keygen", str(path)]) == 0
    return path


def test_secoc_is_on_by_default_and_every_secured_frame_verifies(runner):
    s = runner.run({**BASE, "criteria": {"rejected_total": {"max": 0}}}).summary
    sec = s["secoc"]
    assert sec["enabled"] and sec["keys"] == "ephemeral"
    assert {m: v["profile"] for m, v in sec["messages"].items()} == {"ActuatorCmd": "P01", "WeightSelect": "P01"}
    n = s["cycles"]
    assert sec["authenticated"] == {"ActuatorCmd": n, "WeightSelect": s["policy"]["decisions"]}
    assert sec["verified"] == {"PLANT": {"ActuatorCmd": n}, "NMPC_ECU": {"WeightSelect": s["policy"]["decisions"]}}
    assert s["bus"]["frames"]["ActuatorCmd"] == n and s["rejected_total"] == 0 and not any(s["plant"]["rejected"].values())


@pytest.fixture(scope="module")
def logged(runner, keyfile):
    """A run with the key file, its BLF log written."""
    return runner.run({**BASE, "logs": ["blf"], "secoc": {"keys": str(keyfile)}})


def test_frames_of_the_sil_log_verify_in_c(logged, keyfile, tmp_path):
    """The log's secured frames verify in the C module (wmpc_secoc.c on libcrypto) as they do in Python."""
    import ctypes as C
    from pathlib import Path

    import can
    from wmpc_fmi.common.build import compile_shared_library
    from wmpc_fmi.common.resources import resource_dir

    if not any(Path(d, "libcrypto.so").exists() for d in ("/usr/lib/x86_64-linux-gnu", "/usr/lib64", "/usr/lib")):
        pytest.skip("needs OpenSSL libcrypto (apt-get install libssl-dev)")
    tpl = resource_dir("controller_export") / "templates"
    lib = compile_shared_library([tpl / "wmpc_secoc.c"], tmp_path / "libsecoc.so", include_dirs=[tpl],
                                 cflags=("-O2", "-fPIC", "-std=c99", "-Wall", "-Werror"), libs=["crypto"])
    c = C.CDLL(str(lib))
    c.wmpc_secoc_create.restype = C.c_void_p
    c.wmpc_secoc_create.argtypes = [C.c_void_p, C.c_char_p]
    c.wmpc_secoc_verify.argtypes = [C.c_void_p, C.c_char_p, C.c_size_t]
    c.wmpc_secoc_free.argtypes = [C.c_void_p]

    class Spec(C.Structure):
        _fields_ = [("data_id", C.c_uint16), ("mac_bits", C.c_uint8), ("fv_tx_bits", C.c_uint8),
                    ("authentic_bytes", C.c_uint8), ("freshness_bits", C.c_uint8), ("attempts", C.c_uint8)]

    keys, codec = load_keys(keyfile), Codec()
    streams = {}
    for n, s in codec.secured.items():
        spec = Spec(s.data_id, s.profile.mac_bits, s.profile.fv_tx_bits, 8, keys.freshness_bits, 1)
        streams[n] = c.wmpc_secoc_create(C.byref(spec), keys.key(n))
    counts = dict.fromkeys(streams, 0)
    last = None
    try:
        with can.BLFReader(logged.summary["logs"][0]) as reader:
            for msg in reader:
                name = codec.name_of(msg.arbitration_id)
                if name in streams:
                    assert c.wmpc_secoc_verify(streams[name], bytes(msg.data), len(msg.data)) == 0, name
                    counts[name] += 1
                    last = bytes(msg.data) if name == "ActuatorCmd" else last
        assert c.wmpc_secoc_verify(streams["ActuatorCmd"], last, len(last)) == 3  # the log replayed: not fresh
    finally:
        for s in streams.values():
            c.wmpc_secoc_free(s)
    assert counts["ActuatorCmd"] == logged.summary["cycles"] and counts["WeightSelect"] >= 2


def test_frames_of_the_sil_log_verify_with_the_run_time_key_file(logged, keyfile):
    res = logged
    assert res.summary["secoc"]["keys"] == keyfile.name
    log = read_log(res.summary["logs"][0])
    assert log["crc_errors"] == {}
    import can

    keys, codec = load_keys(keyfile), Codec()
    rx = {n: E2eReceiver(codec, n, secoc=SecocReceiver(codec.secured[n], keys.key(n))) for n in codec.secured}
    seen = {n: 0 for n in codec.secured}
    with can.BLFReader(res.summary["logs"][0]) as reader:
        for k, msg in enumerate(reader):
            name = codec.name_of(msg.arbitration_id)
            if name in rx:
                assert msg.is_fd and len(msg.data) == 12
                assert rx[name].check(msg, k).status.ok, (name, k)
                seen[name] += 1
    assert seen["ActuatorCmd"] == res.summary["cycles"] and seen["WeightSelect"] >= 2
    other = SecocKeys.random(codec.secured)  # the same log under other keys: nothing verifies
    bad = E2eReceiver(codec, "ActuatorCmd", secoc=SecocReceiver(codec.secured["ActuatorCmd"], other.key("ActuatorCmd")))
    with can.BLFReader(res.summary["logs"][0]) as reader:
        first = next(m for m in reader if codec.name_of(m.arbitration_id) == "ActuatorCmd")
    assert bad.check(first, 0).status.name == "SECOC_MAC"


@pytest.mark.parametrize("attack, node, reason", [
    ({"type": "spoof", "start": 1.0}, "PLANT", "secoc_mac"),
    ({"type": "wrong_key", "start": 1.0}, "NMPC_ECU", "secoc_mac"),
    ({"type": "replay", "start": 0.5, "delay": 0.5}, "PLANT", "secoc_freshness"),
    ({"type": "brute_force"}, "PLANT", "secoc_mac"),
])
def test_attacks_are_rejected_by_reason_and_none_accepted(runner, attack, node, reason):
    res = runner.run({**BASE, "attacks": [attack], "compare_nominal": True,
                      "criteria": {"attack_frames_accepted": {"equals": 0},
                                   "nominal.rms_lat_m.rel_diff": {"abs_max": 0.01}}})
    SilRunner.check(res)
    s = res.summary
    assert s["attack_frames_sent"] > 50
    assert s["secoc"]["rejected"][node][reason] > 20
    assert s["nominal"]["rms_lat_m"]["rel_diff"] == 0.0  # rejected frames change nothing: the same lap exactly


def test_secoc_off_still_runs_and_the_same_spoof_then_takes_the_car(runner):
    attack = [{"type": "spoof", "messages": ["ActuatorCmd"], "start": 1.0}]
    on = runner.run({**BASE, "attacks": attack}).summary
    off = runner.run({**BASE, "attacks": attack, "secoc": {"enabled": False}, "abort_lat_m": 50.0}).summary
    assert on["attack_frames_accepted"] == 0 and not off["secoc"]["enabled"]
    assert off["attack_frames_accepted"] > 50 and not any(off["secoc"]["rejected"]["PLANT"].values())
    assert off["max_abs_lat_m"] > 3 * on["max_abs_lat_m"] + 1.0  # the forged steering rate drives it off the path
    plain = runner.run({**BASE, "secoc": {"enabled": False}}).summary  # unsafe but a valid configuration
    assert plain["secoc"]["authenticated"] == {"ActuatorCmd": 0, "WeightSelect": 0} and plain["rejected_total"] == 0
    assert math.isclose(plain["rms_lat_m"], runner.run(BASE).summary["rms_lat_m"], rel_tol=0.0, abs_tol=1e-12)


def test_flood_saturation_loses_every_frame_and_the_actuators_take_their_safe_state(runner):
    s = runner.run({**BASE, "duration": 3.0, "abort_lat_m": 50.0,
                    "attacks": [{"type": "flood", "load": 1.0, "start": 1.0}]}).summary
    assert s["attack_frames_accepted"] == 0 and s["lost_arbitration"]["ActuatorCmd"] >= 99
    assert s["plant"]["cmd_timeout_t"] == pytest.approx(1.1)  # held 0.1 s (5 cycles), then its own safe state
    assert s["safe_stop"] and s["safe_stop_t"] == pytest.approx(1.2)  # the controller's stale-state bound
    partial = runner.run({**BASE, "duration": 3.0, "attacks": [{"type": "flood", "load": 0.9, "start": 1.0}]}).summary
    assert not any(partial["lost_arbitration"].values()) and not partial["safe_stop"] and partial["attack_frames_sent"] > 5000


def test_compromised_policy_frames_are_authentic_and_the_catalog_bounds_them(runner):
    s = runner.run({**BASE, "duration": 6.0, "policy": "auto",
                    "attacks": [{"type": "compromised_policy"}]}).summary
    a = s["attacks"][0]
    assert s["rejected_total"] == 0 and a["frames_accepted"] == a["frames_sent"] == s["selections"] >= 3
    assert s["set_changes"] >= 2 and len(set(a["sets"])) == 2
    assert s["catalog_bound"]["feasibility_max_lat_m"] == 2.0 and s["max_abs_lat_m"] < 2.0


def test_cli_key_file_errors_exit_2_naming_the_file(tmp_path, capsys, keyfile):
    scn = tmp_path / "s.yaml"
    scn.write_text("track: oval\nduration: 1.0\n")
    assert wmpc(["sil", "run", "--scenario", str(scn), "--secoc-keys", str(tmp_path / "none.json")]) == 2
    assert "none.json: SecOC key file not found" in capsys.readouterr().err
    short = tmp_path / "short.json"
    raw = json.loads(keyfile.read_text())
    raw["keys"]["ActuatorCmd"] = raw["keys"]["ActuatorCmd"][:30]
    short.write_text(json.dumps(raw))
    assert wmpc(["sil", "test", str(tmp_path), "--secoc-keys", str(short)]) == 2
    assert "keys.ActuatorCmd: 15 bytes, AES-128 needs 16" in capsys.readouterr().err
    assert wmpc(["sil", "keygen", str(keyfile)]) == 2  # never overwritten silently
    assert "exists" in capsys.readouterr().err
