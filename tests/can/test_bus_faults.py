"""Bus configuration and load, the bus contract per interface, and the fault filter frame by frame."""

import math
import uuid
from pathlib import Path

import pytest

from wmpc_fmi.can import BusConfig, Codec, E2eReceiver, E2eStatus, bus_load, frame_bits
from wmpc_fmi.can.bus import drain
from wmpc_fmi.can.faults import Fault, FaultFilter, FaultKind
from wmpc_fmi.errors import CanError, ConfigError

NAMES = {"VehPosition", "VehMotion", "VehDynamics", "ActuatorCmd", "NmpcStatus", "NmpcDiag", "WeightSelect"}


def test_frame_bits_and_load():
    assert frame_bits(8) == 135 and frame_bits(8, worst_case=False) == 111 and frame_bits(0) == 55
    load = bus_load({"A": 50.0, "B": 50.0}, 500_000)
    assert load["A"] == pytest.approx(50 * 135 / 500_000) and load["total"] == pytest.approx(2 * 50 * 135 / 500_000)


def test_bus_config_errors():
    with pytest.raises(ConfigError, match="not a python-can interface"):
        BusConfig(interface="nonsense")
    with pytest.raises(ConfigError, match="bitrate"):
        BusConfig(bitrate=5)
    with pytest.raises(ConfigError, match="bus: expected a mapping"):
        BusConfig.from_dict([1, 2])
    c = BusConfig.from_dict({"interface": "virtual", "channel": "x", "bitrate": 250000, "preserve_timestamps": True})
    assert c.options == {"preserve_timestamps": True} and c.settle == 0.0
    assert BusConfig(interface="socketcan").settle > 0


def _vcan0() -> bool:
    return Path("/sys/class/net/vcan0").exists()


INTERFACES = [pytest.param("virtual", id="virtual"),
              pytest.param("socketcan", id="socketcan-vcan0",
                           marks=pytest.mark.skipif(not _vcan0(), reason="no vcan0 (see docs/sil.md)"))]


@pytest.mark.parametrize("interface", INTERFACES)
class TestBusContract:
    """What the nodes rely on, for every interface: frames reach the other nodes intact and in order,
    and a node does not receive its own frames."""

    def _pair(self, interface):
        ch = f"t{uuid.uuid4().hex[:6]}" if interface == "virtual" else "vcan0"
        cfg = BusConfig(interface=interface, channel=ch)
        return cfg, cfg.open(), cfg.open()

    def test_delivery_in_order(self, interface):
        import time

        codec = Codec()
        cfg, a, b = self._pair(interface)
        try:
            sent = [codec.encode("VehPosition", {"PosX": float(i), "PosY": -float(i)}, i) for i in range(20)]
            for m in sent:
                a.send(m)
            time.sleep(cfg.settle)
            got = drain(b)
            assert [bytes(m.data) for m in got] == [bytes(m.data) for m in sent]
            assert drain(a) == []
        finally:
            a.shutdown()
            b.shutdown()


def test_open_failure_is_a_can_error():
    with pytest.raises(CanError, match="cannot open bus socketcan:nosuchdev0"):
        BusConfig(interface="socketcan", channel="nosuchdev0").open()


class ListBus:
    def __init__(self):
        self.sent = []

    def send(self, msg):
        self.sent.append(msg)


def _frames(codec, n, name="VehPosition"):
    return [codec.encode(name, {"PosX": float(i), "PosY": 0.0}, i) for i in range(n)]


def test_loss_rate_and_window():
    codec = Codec()
    f = Fault(FaultKind.LOSS, ("VehPosition",), start=1.0, end=3.0, rate=0.25, seed=7)
    filt, bus = FaultFilter([f], codec), ListBus()
    for k, m in enumerate(_frames(codec, 200)):
        filt.process(m, bus, k, k * 0.02)
    dropped = 200 - len(bus.sent)
    assert dropped == filt.hits[0]
    assert 10 <= dropped <= 40  # 25 % of the 100 frames in the window
    # frames outside the window all pass
    xs = [codec.decode(m).signals["PosX"] for m in bus.sent]
    assert all(x in xs for x in range(50)) and all(x in xs for x in range(150, 200))


def test_delay_keeps_order_and_releases():
    codec = Codec()
    f = Fault(FaultKind.DELAY, ("VehPosition",), start=0.0, end=0.1, cycles=3)
    filt, bus = FaultFilter([f], codec), ListBus()
    for k, m in enumerate(_frames(codec, 10)):
        filt.release(k)
        filt.process(m, bus, k, k * 0.02)
        if k == 2:
            assert bus.sent == []  # frames 0..2 are held
        if k == 3:
            assert [codec.decode(m).signals["PosX"] for m in bus.sent] == [0.0]  # frame 0 three cycles late
    xs = [codec.decode(m).signals["PosX"] for m in bus.sent]
    assert xs == [float(i) for i in range(10)]  # in order: the window's last frames go out before frame 5
    assert filt.hits[0] == 5


def test_corrupt_stale_and_resealed_frames_against_the_receiver():
    codec = Codec()
    faults = [Fault(FaultKind.CORRUPT, ("VehMotion",), target="checksum"),
              Fault(FaultKind.CORRUPT, ("VehDynamics",), target="payload", seed=3),
              Fault(FaultKind.STALE, ("VehPosition",), start=0.05),
              Fault(FaultKind.WRONG_HASH, ("WeightSelect",)),
              Fault(FaultKind.BAD_INDEX, ("WeightSelect",), value=200)]
    filt, bus = FaultFilter(faults, codec), ListBus()
    rx = {n: E2eReceiver(codec, n) for n in ("VehMotion", "VehDynamics", "VehPosition")}
    for k in range(6):
        t = k * 0.02
        filt.process(codec.encode("VehMotion", {"Yaw": 0.1, "VLon": 10.0, "VLat": 0.0}, k), bus, k, t)
        filt.process(codec.encode("VehDynamics", {"YawRate": 0.0, "SteerAngle": 0.0, "AccLat": 0.0}, k), bus, k, t)
        filt.process(codec.encode("VehPosition", {"PosX": float(k), "PosY": 0.0}, k), bus, k, t)
    st = {n: [] for n in rx}
    for k, m in enumerate(bus.sent):
        name = codec.name_of(m.arbitration_id)
        st[name].append(rx[name].check(m, k // 3).status)
    assert all(s == E2eStatus.WRONG_CRC for s in st["VehMotion"])
    assert all(s == E2eStatus.WRONG_CRC for s in st["VehDynamics"])  # CRC8 catches every single-bit error
    # position: frames 0..2 pass, then frame 2 repeats (same counter): REPEATED
    assert st["VehPosition"][:3] == [E2eStatus.INITIAL, E2eStatus.OK, E2eStatus.OK]
    assert st["VehPosition"][3:] == [E2eStatus.REPEATED] * 3
    filt.process(codec.encode("WeightSelect", {"PolicyState": 0, "SetIndex": 3, "CatalogHash": 0xABCD0123}, 0), bus,
                 0, 0.0)
    ws = bus.sent[-1]
    assert codec.crc("WeightSelect", bytes(ws.data)) == ws.data[0]  # a sender fault: the CRC is valid
    sig = codec.decode(ws).signals
    assert sig["CatalogHash"] == 0xABCD0123 ^ 0xFFFFFFFF and sig["SetIndex"] == 200
    assert [r["frames"] for r in filt.report()] == [6, 6, 3, 1, 1]


@pytest.mark.parametrize("entry, match", [
    ({"type": "explode"}, "not a fault type"),
    ({"type": "loss", "messages": ["VehPosition"], "rate": 2}, "rate=2.0 must be in"),
    ({"type": "loss", "messages": ["Nope"]}, r"messages \['Nope'\] not in the DBC"),
    ({"type": "delay", "messages": ["VehPosition"], "cycles": 0}, "cycles=0"),
    ({"type": "delay", "messages": ["VehPosition"], "cycles": 1.5}, "cycles=1.5 must be an integer"),
    ({"type": "loss", "messages": ["VehPosition"], "start": 5, "end": 2}, "need 0 <= start < end"),
    ({"type": "corrupt", "messages": ["VehPosition"], "target": "crc"}, "target='crc'"),
    ({"type": "wrong_hash", "messages": ["VehPosition"]}, "acts on WeightSelect only"),
    ({"type": "silence", "messages": ["WeightSelect"], "rate": 0.5}, r"unknown keys \['rate'\]"),
    ("loss", "expected a mapping"),
])
def test_fault_entries_are_checked(entry, match):
    with pytest.raises(ConfigError, match=match) as e:
        Fault.from_dict(entry, "faults[0]", NAMES)
    assert "faults[0]" in str(e.value)


def test_fault_defaults():
    f = Fault.from_dict({"type": "bad_index", "start": 1}, "f", NAMES)
    assert f.messages == ("WeightSelect",) and f.value is None and math.isinf(f.end) and f.active(1.0)
    assert not f.active(0.99)


def test_can_fd_frame_time_and_mixed_bus_load():
    from wmpc_fmi.can.bus import bus_load, fd_frame_bits, frame_time

    # 12 data bytes: arbitration SOF..BRS 17 + CRC delimiter..IFS 13 + 4 stuff bits; data phase ESI, DLC, 96 data
    # bits, stuff count 4, CRC-17, 6 fixed and 25 dynamic stuff bits
    assert fd_frame_bits(12) == (34, 153)
    assert fd_frame_bits(12, worst_case=False) == (30, 128)
    assert fd_frame_bits(20)[1] == fd_frame_bits(16)[1] + 32 + 4 + 1 + 8  # 4 bytes more, CRC-21 above 16 bytes
    assert frame_time(12, 500_000, fd=True, data_bitrate=2_000_000) == pytest.approx(34 / 5e5 + 153 / 2e6)
    assert frame_time(12, 500_000, fd=True) > frame_time(8, 500_000)  # without bit-rate switch FD costs more
    load = bus_load({"A": 50.0, "B": 50.0}, 500_000, sizes={"A": (12, True)}, data_bitrate=2_000_000)
    assert load["B"] == pytest.approx(50 * 135 / 500_000) and load["A"] == pytest.approx(50 * 144.5e-6)
    assert load["total"] == pytest.approx(load["A"] + load["B"])
