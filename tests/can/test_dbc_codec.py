"""The vehicle DBC and the E2E-protected codec: loading, checks, round trips, CRC, counters, generated C."""

import shutil
import subprocess
import sys

import numpy as np
import pytest
from cantools.autosar import check_profile2_crc

from wmpc_fmi.can import DBC_PATH, Codec, E2eReceiver, E2eStatus, load_dbc
from wmpc_fmi.can.dbc import REQUIRED
from wmpc_fmi.errors import CanError


def crc8_h2f(data: bytes) -> int:
    """Bitwise CRC-8/AUTOSAR (poly 0x2F, init 0xFF, xorout 0xFF), independent of crccheck."""
    crc = 0xFF
    for b in data:
        crc ^= b
        for _ in range(8):
            crc = ((crc << 1) ^ 0x2F) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
    return crc ^ 0xFF


@pytest.fixture(scope="module")
def codec():
    return Codec()


def test_dbc_loads_with_every_message_and_e2e():
    v = load_dbc()
    assert set(v.names) == set(REQUIRED)
    assert v.bitrate == 500_000
    for name in REQUIRED:
        m = v.message(name)
        secured = name in ("ActuatorCmd", "WeightSelect")
        assert (m.length, m.is_fd) == ((12, True) if secured else (8, False)) and not m.is_extended_frame
        assert len(set(v.e2e[name].data_ids)) == 16
    assert {n: (s.profile.name, s.data_id, s.frame_bytes) for n, s in v.secoc.items()} == {
        "ActuatorCmd": ("P01", 0x110, 12), "WeightSelect": ("P01", 0x130, 12)}
    assert v.data_bitrate == 2_000_000
    assert v.message("WeightSelect").cycle_time == 1600
    assert all(v.message(n).cycle_time == 20 for n in REQUIRED if n != "WeightSelect")


def test_bad_dbc_lists_every_problem(tmp_path):
    text = DBC_PATH.read_text()
    text = text.replace(" SG_ PosY : 40|24@1- (0.002,0) [-16777.216|16777.214] \"m\" NMPC_ECU,POLICY_ECU\n", "")
    text = text.replace('BA_ "E2E_Profile" BO_ 258 "P02";', "")
    bad = tmp_path / "bad.dbc"
    bad.write_text(text)
    with pytest.raises(CanError) as e:
        load_dbc(bad)
    msg = str(e.value)
    assert "VehPosition: signal PosY missing" in msg and "VehMotion: attribute E2E_Profile" in msg
    with pytest.raises(CanError, match="no such DBC"):
        load_dbc(tmp_path / "missing.dbc")
    (tmp_path / "junk.dbc").write_text("this is not a dbc\n")
    with pytest.raises(CanError, match="junk.dbc"):
        load_dbc(tmp_path / "junk.dbc")


def test_secoc_attributes_survive_a_cantools_round_trip_and_are_checked(tmp_path):
    import cantools

    v = load_dbc()
    again = tmp_path / "again.dbc"
    again.write_text(v.db.as_dbc_string())
    w = load_dbc(again)  # cantools keeps the SecOC attributes, the FD frame format and the comments
    assert w.secoc == v.secoc and w.data_bitrate == v.data_bitrate
    assert "SecOC" in w.message("ActuatorCmd").get_signal_by_name("SecOC_MAC").comment
    db = cantools.database.load_file(str(again))
    assert db.get_message_by_name("WeightSelect").is_fd
    text = DBC_PATH.read_text()
    bad = tmp_path / "bad.dbc"
    bad.write_text(text.replace('BA_ "SecOC_Profile" BO_ 304 "P01";', 'BA_ "SecOC_Profile" BO_ 304 "P03";')
                   .replace('BA_ "SecOC_Profile" BO_ 272 "P01";', ""))
    with pytest.raises(CanError) as e:
        load_dbc(bad)
    msg = str(e.value)
    assert "ActuatorCmd: attribute SecOC_Profile missing" in msg
    assert "WeightSelect: signal SecOC_FV must be 71|4@0+ for SecOC P03" in msg
    # a P03 layout (4-bit FV, 28-bit MAC) loads
    p03 = text.replace('BA_ "SecOC_Profile" BO_ 304 "P01";', 'BA_ "SecOC_Profile" BO_ 304 "P03";').replace(
        ' SG_ SecOC_FV : 71|8@0+ (1,0) [0|255] "" NMPC_ECU\n SG_ SecOC_MAC : 79|24@0+ (1,0) [0|16777215] "" NMPC_ECU',
        ' SG_ SecOC_FV : 71|4@0+ (1,0) [0|15] "" NMPC_ECU\n SG_ SecOC_MAC : 67|28@0+ (1,0) [0|268435455] "" NMPC_ECU')
    bad.write_text(p03)
    assert load_dbc(bad).secoc["WeightSelect"].profile.name == "P03"


@pytest.mark.parametrize("profile_name", ["P01", "P03"])
def test_e2e_and_secoc_compose(tmp_path, profile_name):
    from wmpc_fmi.can.secoc import SecocReceiver, SecocSender

    path = DBC_PATH
    if profile_name == "P03":
        path = tmp_path / "p03.dbc"
        path.write_text(DBC_PATH.read_text().replace('BA_ "SecOC_Profile" BO_ 272 "P01";', 'BA_ "SecOC_Profile" BO_ 272 "P03";')
                        .replace(' SG_ SecOC_FV : 71|8@0+ (1,0) [0|255] "" PLANT\n SG_ SecOC_MAC : 79|24@0+ (1,0) [0|16777215] "" PLANT',
                                 ' SG_ SecOC_FV : 71|4@0+ (1,0) [0|15] "" PLANT\n SG_ SecOC_MAC : 67|28@0+ (1,0) [0|268435455] "" PLANT'))
    codec = Codec(str(path))
    spec = codec.secured["ActuatorCmd"]
    assert spec.profile.name == profile_name
    key = bytes(range(16))
    tx = SecocSender(spec, key)
    rx = E2eReceiver(codec, "ActuatorCmd", secoc=SecocReceiver(spec, key))
    sig = {"CmdMode": 0, "AccelReq": 1.25, "SteerRateReq": -0.05}
    frames = [codec.encode("ActuatorCmd", sig, c, secoc=tx) for c in range(20)]
    m = frames[0]
    assert m.is_fd and m.bitrate_switch and len(m.data) == 12
    assert check_profile2_crc(bytes(m.data[:8]), codec.dbc.e2e["ActuatorCmd"].data_ids[0])
    assert codec.decode(m).signals == pytest.approx(sig, abs=1e-4)
    assert "SecOC_MAC" not in codec.decode(m).signals
    assert rx.check(frames[0], 0).status == E2eStatus.INITIAL
    for k in range(1, 5):
        assert rx.check(frames[k], k).status == E2eStatus.OK
    assert rx.check(frames[2], 5).status == E2eStatus.SECOC_FRESHNESS  # a replay: valid CRC and counter window
    forged = codec.encode("ActuatorCmd", {**sig, "AccelReq": 2.5}, 5)  # valid E2E, no key: zero trailer
    forged.data[8:] = frames[5].data[8:]  # even with the authentic frame's trailer
    assert rx.check(forged, 5).status == E2eStatus.SECOC_MAC
    assert rx.check(frames[5], 5).status == E2eStatus.OK
    unsecured = codec.encode("ActuatorCmd", sig, 6)
    assert unsecured.data[8:] == bytes(4)  # SecOC off: trailer zero, never verifies
    assert rx.check(unsecured, 6).status == E2eStatus.SECOC_MAC
    assert E2eReceiver(codec, "ActuatorCmd").check(unsecured, 6).status.ok  # a receiver with SecOC off takes it


def test_roundtrip_within_resolution(codec):
    rng = np.random.default_rng(0)
    for _ in range(200):
        x, y = rng.uniform(-5000, 5000, 2)
        psi, v, vy = rng.uniform(-3.14, 3.14), rng.uniform(0, 40), rng.uniform(-3, 3)
        c = int(rng.integers(16))
        fr = codec.decode(codec.encode("VehPosition", {"PosX": x, "PosY": y}, c))
        assert fr.counter == c
        assert abs(fr.signals["PosX"] - x) <= 0.001 + 1e-9 and abs(fr.signals["PosY"] - y) <= 0.001 + 1e-9
        fr = codec.decode(codec.encode("VehMotion", {"Yaw": psi, "VLon": v, "VLat": vy}, c))
        assert abs(fr.signals["Yaw"] - psi) <= 5e-5 + 1e-9 and abs(fr.signals["VLon"] - v) <= 5e-4 + 1e-9


def test_saturation_and_bad_values(codec):
    n0 = codec.saturated
    fr = codec.decode(codec.encode("ActuatorCmd", {"CmdMode": 0, "AccelReq": -50.0, "SteerRateReq": 1.0}, 0))
    assert fr.signals["AccelReq"] == pytest.approx(-32.768) and fr.signals["SteerRateReq"] == pytest.approx(0.65534)
    assert codec.saturated == n0 + 2
    with pytest.raises(CanError, match="not finite"):
        codec.encode("ActuatorCmd", {"CmdMode": 0, "AccelReq": float("nan"), "SteerRateReq": 0.0}, 0)
    with pytest.raises(CanError, match="no message 'Nope'"):
        codec.encode("Nope", {}, 0)
    with pytest.raises(CanError, match="ActuatorCmd"):
        codec.encode("ActuatorCmd", {"AccelReq": 1.0}, 0)  # signals missing


def test_crc_is_autosar_profile2(codec):
    for c in range(16):
        m = codec.encode("WeightSelect", {"PolicyState": 0, "SetIndex": c, "CatalogHash": 0x12345678}, c)
        data = bytes(m.data[:8])  # the authentic PDU (the SecOC trailer follows)
        assert data[1] & 0xF == c
        did = codec.dbc.e2e["WeightSelect"].data_ids[c]
        assert data[0] == crc8_h2f(data[1:] + bytes([did]))
        assert check_profile2_crc(data, did)
        assert not check_profile2_crc(data, (did + 1) & 0xFF)


def test_receiver_counter_and_crc_states(codec):
    rx = E2eReceiver(codec, "VehPosition")

    def frame(c):
        return codec.encode("VehPosition", {"PosX": 1.0, "PosY": 2.0}, c)

    assert rx.check(frame(3), 0).status == E2eStatus.INITIAL
    assert rx.check(frame(4), 1).status == E2eStatus.OK
    assert rx.check(frame(4), 2).status == E2eStatus.REPEATED
    assert rx.check(frame(6), 3).status == E2eStatus.OK_SOME_LOST
    assert rx.check(frame(5), 4).status == E2eStatus.WRONG_SEQUENCE  # an old frame
    bad = frame(7)
    bad.data[4] ^= 0x10
    assert rx.check(bad, 4).status == E2eStatus.WRONG_CRC
    assert rx.last_counter == 6  # rejected frames leave the state alone
    assert rx.check(frame(7), 5).status == E2eStatus.OK
    assert rx.check(frame(2), 40).status == E2eStatus.INITIAL  # resynchronised after a long gap
    assert rx.check(frame(2), 80).status == E2eStatus.REPEATED  # but a frozen frame never is
    short = frame(3)
    short.data = short.data[:6]
    short.dlc = 6
    assert rx.check(short, 81).status == E2eStatus.WRONG_LENGTH


@pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler")
def test_generated_c_source_compiles(tmp_path):
    subprocess.run([sys.executable, "-m", "cantools", "generate_c_source", str(DBC_PATH), "-o", str(tmp_path)],
                   check=True, capture_output=True)
    c_files = list(tmp_path.glob("*.c"))
    assert c_files
    r = subprocess.run(["cc", "-std=c99", "-Wall", "-Wextra", "-Werror", "-c", str(c_files[0]), "-o",
                        str(tmp_path / "dbc.o")], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    h = (tmp_path / c_files[0].with_suffix(".h").name).read_text()
    assert "WEIGHT_SELECT_FRAME_ID (0x130u)" in h
