"""The policy vECU FMU (FMI 3.0, one FMI-LS-BUS CAN terminal): validate_fmu finds no problem, it answers
the same frames as the SIL's Python policy node byte for byte (faults included), and bad input at its
boundary gets a Format Error or fmi3Error."""

from __future__ import annotations

import shutil
import zipfile
from pathlib import Path

import pytest
from fmpy import extract, read_model_description
from fmpy.fmi3 import FMU3Slave

from wmpc_fmi.can.codec import Codec
from wmpc_fmi.can.lsbus import CAN_MIME_TYPE, OpCode, pack_frame, pack_transmit, parse_frame, read_operations
from wmpc_fmi.export.policy_fmu import PolicyFmuOptions, build_policy_fmu
from wmpc_fmi.export.policy_package import node_feed, python_node_decisions, shipped_policy
from wmpc_fmi.track import load_track
from wmpc_fmi.vehicle import SIM_DT

ROOT = Path(__file__).resolve().parents[2]
PPO_RUN = ROOT / "runs" / "rl_paper_default" / "policy.onnx"
TRACK = "oval"


@pytest.fixture(scope="module")
def fmu(tmp_path_factory):
    from wmpc_fmi.export.policy_fmu import cached_policy_fmu

    # built once per test session (tests/can/test_vecu_policy.py uses the same); its reference is the oval's
    return cached_policy_fmu(tmp_path_factory.getbasetemp() / "policy_fmu_cache")


class FmuNode:
    """The FMU behind a minimal master: each cycle the frames go in as CAN transmit operations in Event Mode,
    then one 20 ms step; what the Tx clock carries comes back."""

    def __init__(self, path: Path, *, reference_file: str | None = None):
        md = read_model_description(str(path))
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.fmu = FMU3Slave(guid=md.guid, unzipDirectory=str(path) if Path(path).is_dir() else extract(str(path)),
                             modelIdentifier=md.coSimulation.modelIdentifier, instanceName="policy")
        self.fmu.instantiate(eventModeUsed=True)
        self.fmu.enterInitializationMode(startTime=0.0)
        if reference_file is not None:
            self.fmu.setString([self.vr["reference_file"]], [reference_file])
        self.fmu.exitInitializationMode()  # -> Event Mode

    def cycle(self, k: int, ops: bytes) -> bytes:
        if ops:
            self.fmu.setBinary([self.vr["CAN.Rx_Data"]], [ops])
            self.fmu.setClock([self.vr["CAN.Rx_Clock"]], [True])
        self.fmu.updateDiscreteStates()
        self.fmu.enterStepMode()
        event = self.fmu.doStep(k * SIM_DT, SIM_DT)[0]
        self.fmu.enterEventMode()
        if event and self.fmu.getClock([self.vr["CAN.Tx_Clock"]])[0]:
            return bytes(self.fmu.getBinary([self.vr["CAN.Tx_Data"]])[0])
        return b""

    def int32(self, name: str) -> int:
        return int(self.fmu.getInt32([self.vr[name]])[0])

    def close(self):
        self.fmu.terminate()
        self.fmu.freeInstance()


def _faulty_feed(ref, n: int, codec: Codec) -> list[list]:
    """:func:`node_feed` with faults: a corrupted CRC, a repeated frame, lost position frames, a short frame
    and frames of messages the policy node does not listen to."""
    feed = node_feed(ref, n, seed=4, codec=codec)
    bad = feed[150][0]
    feed[150][0] = type(bad)(arbitration_id=bad.arbitration_id, data=bytes([bad.data[0] ^ 0xFF]) + bytes(bad.data[1:]))
    feed[300].append(feed[300][1])  # VehMotion twice: the second is a repeated counter
    for k in range(400, 430):
        feed[k] = [m for m in feed[k] if codec.name_of(m.arbitration_id) != "VehPosition"]
    short = feed[500][2]
    feed[500][2] = type(short)(arbitration_id=short.arbitration_id, data=bytes(short.data[:6]))
    act = codec.encode("ActuatorCmd", {"CmdMode": 0, "AccelReq": 1.0, "SteerRateReq": 0.0}, 0)
    for k in range(0, n, 7):
        feed[k].append(act)
    return feed


def _ops(frames) -> bytes:
    return b"".join(pack_frame(m.arbitration_id, bytes(m.data), fd=m.is_fd) for m in frames)


def _fmu_frames(path: Path, feed) -> tuple[list[tuple[int, bytes]], FmuNode]:
    node = FmuNode(path)
    out = []
    for k, frames in enumerate(feed):
        for op in read_operations(node.cycle(k, _ops(frames))):
            assert op.op_code == OpCode.CANFD_TRANSMIT  # WeightSelect: 12 bytes with the SecOC trailer
            out.append((k, parse_frame(op).data))
    return out, node


def test_validate_fmu_finds_no_problem(fmu):
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(fmu)) == []
    names = set(zipfile.ZipFile(fmu).namelist())
    assert {"terminalsAndIcons/terminalsAndIcons.xml", "extra/org.fmi-standard.fmi-ls-bus/fmi-ls-manifest.xml",
            "resources/reference.csv", "sources/buildDescription.xml", "sources/App.c",
            "sources/wmpc_policy_net.c"} <= names
    assert any(n.startswith("binaries/") and n.endswith("/WmpcPolicy.so") for n in names)
    md = read_model_description(str(fmu))
    assert md.coSimulation.hasEventMode
    import xml.etree.ElementTree as ET

    root = ET.fromstring(zipfile.ZipFile(fmu).read("modelDescription.xml"))
    assert [b.get("mimeType") for b in root.iter("Binary")] == [CAN_MIME_TYPE, CAN_MIME_TYPE]
    assert CAN_MIME_TYPE == 'application/org.fmi-standard.fmi-ls-bus.can; version="1.0.0"'


@pytest.mark.parametrize("policy", ["shipped", pytest.param("ppo", marks=pytest.mark.slow)])
def test_answers_like_the_python_policy_node(fmu, tmp_path, policy):
    """1600 cycles (32 s, 20 decisions) with faults: the same WeightSelect frames at the same cycles, byte for
    byte (set, catalog hash, counter, CRC), and the same rejected-frame counts."""
    if policy == "ppo":
        if not PPO_RUN.is_file():
            pytest.skip("runs/rl_paper_default/policy.onnx not in this tree")
        path, onnx = build_policy_fmu(PPO_RUN, tmp_path, PolicyFmuOptions(track=TRACK)), PPO_RUN
    else:
        path, onnx = fmu, shipped_policy()
    codec = Codec()
    ref = load_track(TRACK)
    feed = _faulty_feed(ref, 1600, codec)
    py_frames, py_node = python_node_decisions(feed, onnx, ref, codec=codec)
    c_frames, c_node = _fmu_frames(path, feed)
    assert [(k, bytes(m.data)) for k, m in py_frames] == c_frames
    assert len(c_frames) == 20 and len({codec.decode(m).signals["SetIndex"] for _, m in py_frames}) > 1
    assert c_node.int32("rejected_crc") == py_node.rejected["crc"] == 1
    assert c_node.int32("rejected_counter") == py_node.rejected["counter"] >= 1
    assert c_node.int32("rejected_length") == py_node.rejected["length"] == 1
    assert c_node.int32("decisions") == 20 and c_node.int32("set_index") == codec.decode(py_frames[-1][1]).signals["SetIndex"]
    assert c_node.fmu.getUInt32([c_node.vr["catalog_hash32"]])[0] == py_node.hash32
    c_node.close()


def test_malformed_operations_answer_format_error(fmu):
    node = FmuNode(fmu)
    codec = Codec()
    frames = node_feed(load_track(TRACK), 1, codec=codec)[0]
    good = _ops(frames)
    unknown = (0x0099).to_bytes(4, "little") + (12).to_bytes(4, "little") + b"\0" * 4
    wrong_len = bytearray(pack_transmit(0x101, bytes(frames[0].data)))
    wrong_len[4:8] = (20).to_bytes(4, "little")  # says 20 bytes; a transmit of 8 data bytes is 24
    tx = node.cycle(0, good + unknown + bytes(wrong_len[:20]))
    ops = list(read_operations(tx))  # the two answers, then the decision of cycle 0 (the good frames)
    assert [op.op_code for op in ops] == [OpCode.FORMAT_ERROR, OpCode.FORMAT_ERROR, OpCode.CANFD_TRANSMIT]
    assert ops[0].raw[10:] == unknown and ops[1].raw[10:] == bytes(wrong_len[:20])  # the faulty operations
    assert node.int32("format_errors") == 2 and node.int32("frames_received") == len(frames)
    truncated = good[:-3]  # the last operation's length runs past the Binary
    ops = list(read_operations(node.cycle(1, truncated)))
    assert [op.op_code for op in ops] == [OpCode.FORMAT_ERROR] and node.int32("format_errors") == 3
    node.close()


def test_bad_reference_file_is_an_error(fmu, tmp_path, capfd):
    from fmpy.fmi1 import FMICallException

    with pytest.raises(FMICallException, match="fmi3ExitInitializationMode"):
        FmuNode(fmu, reference_file=str(tmp_path / "missing.csv"))
    assert "reference_file '" in capfd.readouterr().out
    bad = tmp_path / "bad.csv"
    bad.write_text("# reference x: closed=1 length=10.0\ns,x,y,v,yaw_rate\n0,0,0,1,0\n0,1,0,1,0\n")
    with pytest.raises(FMICallException):
        FmuNode(fmu, reference_file=str(bad))
    assert "rejected (non-finite values, s not increasing" in capfd.readouterr().out
    bad.write_text("s,x,y\n0,0,0\n1,1,0\n")
    with pytest.raises(FMICallException):
        FmuNode(fmu, reference_file=str(bad))
    assert "2 rows of 3 columns; expected >= 2 rows of s,x,y,v,yaw_rate" in capfd.readouterr().out


def test_tx_outside_its_clock_is_refused(fmu):
    from fmpy.fmi1 import FMICallException

    node = FmuNode(fmu)
    assert node.cycle(0, b"") == b""  # no state frames yet: no decision, the Tx clock does not tick
    with pytest.raises(FMICallException):
        node.fmu.getBinary([node.vr["CAN.Tx_Data"]])
    node.close()


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("cmake") is None, reason="fmpy's source build needs cmake")
def test_source_fmu_rebuilds_with_fmpy(tmp_path):
    """A source-only FMU (``--sources-only``) compiled by fmpy's own builder from its buildDescription.xml
    answers the feed as the Python node does."""
    from fmpy.build import build_platform_binary

    src_fmu = build_policy_fmu(None, tmp_path, PolicyFmuOptions(track=TRACK, binary=False))
    assert not any(n.startswith("binaries/") for n in zipfile.ZipFile(src_fmu).namelist())
    unzipped = Path(extract(str(src_fmu), str(tmp_path / "unzipped"))).resolve()
    build_platform_binary(str(unzipped))
    codec = Codec()
    ref = load_track(TRACK)
    feed = node_feed(ref, 400, seed=9, codec=codec)
    py_frames, _ = python_node_decisions(feed, shipped_policy(), ref, codec=codec)
    c_frames, node = _fmu_frames(unzipped, feed)
    assert [(k, bytes(m.data)) for k, m in py_frames] == c_frames and len(c_frames) == 5
    node.close()
