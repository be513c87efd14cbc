"""The bus-simulation FMU (WmpcCanBus.fmu): valid, and it routes frames as the co-simulation master does."""

from __future__ import annotations

import random
import shutil
import struct

import pytest

import can
from wmpc_fmi.can import lsbus
from wmpc_fmi.can.vecu import arbitrate, to_operations
from wmpc_fmi.errors import ConfigError
from wmpc_fmi.export.bus_fmu import PORTS, build_bus_fmu, check_ports

pytestmark = pytest.mark.skipif(shutil.which("cc") is None, reason="needs a C compiler")


@pytest.fixture(scope="module")
def bus_fmu(tmp_path_factory):
    return build_bus_fmu(tmp_path_factory.mktemp("bus"))


class Bus:
    """The bus FMU through fmpy's FMU3Slave, as an importer drives it."""

    def __init__(self, path):
        from fmpy import extract, read_model_description
        from fmpy.fmi3 import FMU3Slave

        self.md = read_model_description(str(path))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.dir = extract(str(path))
        self.s = FMU3Slave(guid=self.md.guid, unzipDirectory=self.dir,
                           modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName="bus")
        self.s.instantiate(eventModeUsed=True)
        self.s.enterInitializationMode(startTime=0.0)
        self.s.exitInitializationMode()  # in Event Mode from here

    def send(self, port: str, raw: bytes) -> None:
        self.s.setBinary([self.vr[f"{port}.Rx_Data"]], [raw])
        self.s.setClock([self.vr[f"{port}.Rx_Clock"]], [True])

    def receive(self, port: str) -> list[lsbus.Operation]:
        if not self.s.getClock([self.vr[f"{port}.Tx_Clock"]])[0]:
            return []
        return list(lsbus.read_operations(self.s.getBinary([self.vr[f"{port}.Tx_Data"]])[0] or b""))

    def counter(self, name: str) -> int:
        return int(self.s.getInt32([self.vr[name]])[0])

    def close(self):
        self.s.terminate()
        self.s.freeInstance()
        shutil.rmtree(self.dir, ignore_errors=True)


def test_the_bus_fmu_is_valid_with_a_terminal_per_node(bus_fmu):
    import zipfile

    from fmpy.validation import validate_fmu

    assert validate_fmu(str(bus_fmu)) == []
    with zipfile.ZipFile(bus_fmu) as z:
        manifest = z.read("extra/org.fmi-standard.fmi-ls-bus/fmi-ls-manifest.xml").decode()
        terminals = z.read("terminalsAndIcons/terminalsAndIcons.xml").decode()
        assert "sources/buildDescription.xml" in z.namelist()
    assert 'isBusSimulationFMU="true"' in manifest and 'fmi-ls-version="1.0.0"' in manifest
    for p in PORTS:
        assert f'name="{p}"' in terminals and f'variableName="{p}.Tx_Clock"' in terminals


def test_the_bus_fmu_routes_frames_as_the_master_does(bus_fmu):
    """Random rounds of frames (classic and 12-byte CAN FD) from the three nodes: each port gets the frames of the other nodes in the order
    the master hands a node its frames (``to_operations(arbitrate(...))``), a confirm of each own frame in its
    arbitration slot; nothing for a round with no frames; the counters add up."""
    rng = random.Random(7)
    bus = Bus(bus_fmu)
    routed = confirms = 0
    t = 0.0
    try:
        for rnd in range(40):
            def frame():
                fd = rng.random() < 0.3  # the SecOC-secured messages are 12-byte CAN FD frames
                return can.Message(arbitration_id=rng.choice((0x100, 0x101, 0x102, 0x110, 0x111, 0x120, 0x7FF)),
                                   data=bytes(rng.randrange(256) for _ in range(12 if fd else rng.randrange(9))),
                                   is_extended_id=False, is_fd=fd, bitrate_switch=fd)

            sent = {p: [frame() for _ in range(rng.randrange(4))] for p in PORTS}
            if rnd % 2:
                bus.s.enterStepMode()
                event, *_ = bus.s.doStep(currentCommunicationPoint=t, communicationStepSize=0.02)
                t += 0.02
                assert not event  # everything was read: nothing ticks again
                bus.s.enterEventMode()
            for p in PORTS:
                if sent[p]:
                    bus.send(p, to_operations(sent[p]))
            bus.s.updateDiscreteStates()
            everything = [m for p in PORTS for m in sent[p]]  # the master's bus order: the nodes' turns
            for p in PORTS:
                ops = bus.receive(p)
                others = [m for q in PORTS if q != p for m in sent[q]]
                got = b"".join(op.raw for op in ops if op.op_code in (lsbus.OpCode.CAN_TRANSMIT, lsbus.OpCode.CANFD_TRANSMIT))
                assert got == to_operations(arbitrate(others)), (rnd, p)
                own_ids = [lsbus.parse_id(op) for op in ops if op.op_code == lsbus.OpCode.CONFIRM]
                assert own_ids == [m.arbitration_id for m in arbitrate(everything) if any(m is s for s in sent[p])]
                # the confirms sit in their arbitration slots among the transmits
                ids = [lsbus.parse_id(op) if op.op_code == lsbus.OpCode.CONFIRM else lsbus.parse_frame(op).id
                       for op in ops]
                assert ids == sorted(ids)
                routed += len(others)
                confirms += len(sent[p])
        assert bus.counter("frames_routed") == routed and bus.counter("confirms") == confirms
        assert routed > 100
    finally:
        bus.close()


def test_a_frame_nobody_read_ticks_again_after_the_step(bus_fmu):
    bus = Bus(bus_fmu)
    try:
        bus.send("Plant", to_operations([can.Message(arbitration_id=0x100, data=bytes(8))]))
        bus.s.updateDiscreteStates()
        assert bus.s.getClock([bus.vr["Controller.Tx_Clock"]])[0]  # ticked, but Tx_Data not read
        bus.s.enterStepMode()
        event, *_ = bus.s.doStep(currentCommunicationPoint=0.0, communicationStepSize=0.02)
        assert event
        bus.s.enterEventMode()
        (op,) = bus.receive("Controller")
        assert lsbus.parse_transmit(op).id == 0x100
        assert [o.op_code for o in bus.receive("Policy")] == [lsbus.OpCode.CAN_TRANSMIT]
    finally:
        bus.close()


def test_a_malformed_operation_gets_a_format_error_and_is_not_routed(bus_fmu):
    bus = Bus(bus_fmu)
    try:
        bad = struct.pack("<II", 0x7777, 8)  # unknown opcode
        short = lsbus.pack_transmit(0x101, bytes(8))[:-2]  # a length past the end
        bus.send("Policy", bad + lsbus.pack_transmit(0x120, bytes(8)))
        bus.send("Controller", short)
        bus.s.updateDiscreteStates()
        pol = bus.receive("Policy")
        assert [o.op_code for o in pol] == [lsbus.OpCode.FORMAT_ERROR, lsbus.OpCode.CONFIRM]
        assert lsbus.parse_format_error(pol[0]) == bad
        ctl = bus.receive("Controller")
        assert [o.op_code for o in ctl] == [lsbus.OpCode.FORMAT_ERROR, lsbus.OpCode.CAN_TRANSMIT]
        assert [lsbus.parse_transmit(o).id for o in bus.receive("Plant")] == [0x120]
        assert bus.counter("format_errors") == 2 and bus.counter("frames_routed") == 2
        bus.s.enterStepMode()
        event, *_ = bus.s.doStep(currentCommunicationPoint=0.0, communicationStepSize=0.02)
        assert not event  # all read: dropped at Step Mode, nothing ticks again
        bus.s.enterEventMode()
        from fmpy.fmi1 import FMICallException

        with pytest.raises(FMICallException):
            bus.s.getBinary([bus.vr["Plant.Tx_Data"]])  # Tx_Clock has not ticked in this event
    finally:
        bus.close()


@pytest.mark.parametrize("ports", [("Plant",), ("A", "A"), ("Plant", "no-id")])
def test_bad_port_lists_are_refused(ports):
    with pytest.raises(ConfigError, match="ports"):
        check_ports(ports)
