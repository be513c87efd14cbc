"""SecOC: RFC 4493 CMAC vectors, the profiles' trailer layout, freshness reconstruction and its window,
replay/forgery classification, overflow, and the key file's errors."""

import json

import pytest

from wmpc_fmi.can import secoc
from wmpc_fmi.can.secoc import (
    PROFILES,
    SecocKeys,
    SecocReceiver,
    SecocSender,
    SecocSpec,
    SecocStatus,
    cmac,
    load_keys,
    pack_trailer,
    unpack_trailer,
)
from wmpc_fmi.errors import ConfigError, SecocError, SecocKeyError

#: RFC 4493 section 4: key and the four examples (message, tag)
RFC4493_KEY = bytes.fromhex("2b7e151628aed2a6abf7158809cf4f3c")
_M = ("6bc1bee22e409f96e93d7e117393172aae2d8a571e03ac9c9eb76fac45af8e5130c81c46a35ce411"
      "e5fbc1191a0a52eff69f2445df4f9b17ad2b417be66c3710")
RFC4493 = [("", "bb1d6929e95937287fa37d129b756746"),
           (_M[:32], "070a16b46b4d4144f79bdd9dd04a287c"),
           (_M[:80], "dfa66747de9ae63030ca32611497c827"),
           (_M, "51f0bebf7e3b9d92fc49741779363cfe")]
KEY = bytes(range(16))
OTHER = bytes(range(1, 17))


@pytest.mark.parametrize("msg,tag", RFC4493)
def test_rfc4493_vectors(msg, tag):
    assert cmac(RFC4493_KEY, bytes.fromhex(msg)).hex() == tag


@pytest.mark.parametrize("name,mac,fv", [("P01", 24, 8), ("P03", 28, 4)])
def test_profiles_and_trailer_layout(name, mac, fv):
    p = PROFILES[name]
    assert (p.mac_bits, p.fv_tx_bits, p.trailer_bytes) == (mac, fv, 4)
    spec = SecocSpec(p, 0x0110)
    t = pack_trailer(spec, 0x1234_5678_9ABC_DEF5, 0x0ABCDEF & ((1 << mac) - 1))
    assert unpack_trailer(spec, t) == (0xDEF5 & ((1 << fv) - 1), 0x0ABCDEF & ((1 << mac) - 1))
    if name == "P01":  # byte 8 = FV low byte, then the first three CMAC bytes
        assert t == bytes([0xF5, 0xAB, 0xCD, 0xEF])


def test_mac_covers_data_id_pdu_and_full_freshness():
    spec = SecocSpec(PROFILES["P01"], 0x0110)
    pdu = bytes(range(8))
    frame = SecocSender(spec, KEY, start=41).protect(pdu)
    tag = cmac(KEY, b"\x01\x10" + pdu + (42).to_bytes(8, "big"))
    assert frame[:8] == pdu and frame[8] == 42 and frame[9:] == tag[:3]


@pytest.mark.parametrize("name", ["P01", "P03"])
def test_receiver_accepts_in_order_and_across_losses_up_to_the_window(name):
    spec = SecocSpec(PROFILES[name], 7)
    m = 1 << spec.profile.fv_tx_bits
    tx, rx = SecocSender(spec, KEY), SecocReceiver(spec, KEY)
    pdu = bytes(8)
    for _ in range(3 * m):  # wraps of the truncated value
        assert rx.verify(tx.protect(pdu))[0] == SecocStatus.OK
    for _ in range(m - 1):  # the largest gap the window recovers
        tx.protect(pdu)
    st, out = rx.verify(tx.protect(pdu))
    assert st == SecocStatus.OK and out == pdu and rx.latest == tx.fv
    for _ in range(m):  # one more: the reconstruction is off by m, the frame fails
        tx.protect(pdu)
    assert rx.verify(tx.protect(pdu))[0] == SecocStatus.MAC
    rx2 = SecocReceiver(spec, KEY, attempts=2)  # SecOCAuthenticationBuildAttempts 2 recovers it
    rx2.reset(rx.latest)
    assert rx2.verify(tx.protect(pdu))[0] == SecocStatus.OK


def test_replay_forgery_wrong_key_and_length_are_rejected_by_reason():
    spec = SecocSpec(PROFILES["P01"], 0x130)
    tx, rx = SecocSender(spec, KEY), SecocReceiver(spec, KEY)
    frames = [tx.protect(bytes([i] * 8)) for i in range(5)]
    for f in frames:
        assert rx.verify(f)[0] == SecocStatus.OK
    latest = rx.latest
    assert rx.verify(frames[2])[0] == SecocStatus.FRESHNESS  # replayed: authentic once, not fresh
    assert rx.verify(frames[-1])[0] == SecocStatus.FRESHNESS  # repeated
    wrong = SecocSender(spec, OTHER, start=tx.fv).protect(bytes(8))
    assert rx.verify(wrong)[0] == SecocStatus.MAC
    forged = bytearray(tx.protect(bytes(8)))
    forged[3] ^= 1  # payload changed after authentication (valid E2E could be recomputed: no key needed)
    assert rx.verify(bytes(forged))[0] == SecocStatus.MAC
    assert rx.verify(bytes(11))[0] == SecocStatus.WRONG_LENGTH
    assert rx.latest == latest and rx.verified == 5  # rejected frames change nothing


def test_freshness_overflow_is_a_clear_error_and_never_wraps():
    spec = SecocSpec(PROFILES["P01"], 1)
    tx = SecocSender(spec, KEY, freshness_bits=8, start=254)
    rx = SecocReceiver(spec, KEY, freshness_bits=8)
    rx.reset(253)
    assert rx.verify(tx.protect(bytes(8)))[0] == SecocStatus.OK and tx.fv == 255
    with pytest.raises(SecocError, match="freshness value exhausted at 255 .*renew the key"):
        tx.protect(bytes(8))
    # a frame made with a wrapped counter (value 1 again) is never fresh: the receiver does not wrap either
    again = SecocSender(spec, KEY, freshness_bits=8).protect(bytes(8))
    assert rx.verify(again)[0] != SecocStatus.OK


def test_key_file_roundtrip_and_every_error(tmp_path):
    keys = SecocKeys.random(["ActuatorCmd", "WeightSelect"])
    p = keys.save(tmp_path / "k.json")
    assert (p.stat().st_mode & 0o777) == 0o600
    back = load_keys(p)
    assert back.keys == keys.keys and back.freshness_bits == 64 and back.source == str(p)
    with pytest.raises(SecocKeyError, match=r"nope.json: SecOC key file not found .*wmpc sil keygen"):
        load_keys(tmp_path / "nope.json")
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(SecocKeyError, match="bad.json: SecOC key file is not JSON"):
        load_keys(bad)
    bad.write_text(json.dumps({"format": "x", "freshness_bits": 12,
                               "keys": {"ActuatorCmd": "00" * 15, "WeightSelect": "zz" * 16, "NmpcDiag": 3}}))
    with pytest.raises(SecocKeyError) as ei:
        load_keys(bad)
    text = str(ei.value)
    for part in ("format: 'x'", "freshness_bits: 12", "keys.ActuatorCmd: 15 bytes, AES-128 needs 16",
                 "keys.WeightSelect: not hex", "keys.NmpcDiag: int"):
        assert part in text, text
    assert isinstance(ei.value, ConfigError)
    with pytest.raises(SecocKeyError, match=r"keys.NmpcStatus: missing"):
        back.key("NmpcStatus")
    with pytest.raises(SecocKeyError, match="8 bytes, AES-128 needs 16"):
        SecocSender(SecocSpec(PROFILES["P01"], 1), bytes(8))
    with pytest.raises(SecocError, match="profile 'P02' unknown"):
        secoc.profile("P02")
