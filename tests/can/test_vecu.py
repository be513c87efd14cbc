"""The controller vECU FMU (FMI 3.0, FMI-LS-BUS CAN terminal) and the co-simulation master's FMU backend:
the FMU as built and validated, the same commands as the in-process SIL, and bad input at its boundary."""

from __future__ import annotations

import math
import struct
import xml.etree.ElementTree as ET
import zipfile

import numpy as np
import pytest

from wmpc_fmi.can import lsbus
from wmpc_fmi.can.codec import Codec
from wmpc_fmi.can.loop import run_sil
from wmpc_fmi.can.scenario import scenario_from_dict
from wmpc_fmi.can.vecu import Fmu3Node
from wmpc_fmi.errors import FmuError

BASE = {"track": "oval", "policy": "default", "logs": []}


@pytest.fixture(scope="module")
def ctrl_fmu(sil_package, tmp_path_factory):
    from wmpc_fmi.export.controller_fmu import cached_controller_fmu

    return cached_controller_fmu(tmp_path_factory.mktemp("vecu"), sil_package)


@pytest.fixture(scope="module")
def plant_fmu(tmp_path_factory):
    from wmpc_fmi.export.plant_fmu3 import cached_plant_fmu3

    return cached_plant_fmu3(tmp_path_factory.mktemp("plant3"), "paper")


@pytest.fixture(scope="module")
def reference_csv(tmp_path_factory):
    from wmpc_fmi.export.controller import write_reference_csv
    from wmpc_fmi.track import load_track

    return write_reference_csv(tmp_path_factory.mktemp("ref") / "oval.csv", load_track("oval"))


@pytest.fixture(scope="module")
def codec():
    return Codec()


def test_fmu_validates_and_carries_the_ls_bus_terminal(ctrl_fmu):
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(ctrl_fmu)) == []
    with zipfile.ZipFile(ctrl_fmu) as z:
        names = set(z.namelist())
        md = ET.fromstring(z.read("modelDescription.xml"))
        term = ET.fromstring(z.read("terminalsAndIcons/terminalsAndIcons.xml"))
        manifest = ET.fromstring(z.read("extra/org.fmi-standard.fmi-ls-bus/fmi-ls-manifest.xml"))
    assert {"sources/buildDescription.xml", "sources/App.c", "sources/wmpc_rti.c", "sources/wmpc_catalog.h",
            "sources/wmpc_vehicle.c", "resources/reference.csv", "binaries/x86_64-linux/WmpcController.so"} <= names
    assert md.get("fmiVersion") == "3.0" and md.find("CoSimulation").get("hasEventMode") == "true"
    var = {v.get("name"): v for v in md.find("ModelVariables")}
    vr = {v.get("valueReference"): v.get("name") for v in var.values()}
    assert var["CAN.Rx_Clock"].tag == "Clock" and var["CAN.Rx_Clock"].get("causality") == "input"
    assert var["CAN.Tx_Clock"].get("causality") == "output"
    assert {var[n].get("intervalVariability") for n in ("CAN.Rx_Clock", "CAN.Tx_Clock")} == {"triggered"}
    for data, clock in (("CAN.Rx_Data", "CAN.Rx_Clock"), ("CAN.Tx_Data", "CAN.Tx_Clock")):
        assert var[data].tag == "Binary" and vr[var[data].get("clocks")] == clock
        assert var[data].get("mimeType") == 'application/org.fmi-standard.fmi-ls-bus.can; version="1.0.0"'
    t = term.find("Terminals/Terminal")
    assert (t.get("terminalKind"), t.get("matchingRule")) == ("org.fmi-ls-bus.network-terminal",
                                                              "org.fmi-ls-bus.transceiver")
    assert {m.get("memberName") for m in t} == {"Rx_Data", "Tx_Data", "Rx_Clock", "Tx_Clock"}
    ns = "{http://fmi-standard.org/fmi-ls-manifest}"
    assert manifest.get(f"{ns}fmi-ls-version") == "1.0.0" and manifest.get("isBusSimulationFMU") == "false"


def _run_both(sil_fmu, sil_package, tmp_path, raw, **fmus):
    scn = scenario_from_dict({**BASE, **raw}, source="<test>")
    py = run_sil(scn.config, fmu=sil_fmu, package=sil_package, out=tmp_path / "py")
    fm = run_sil(scn.config, fmu=sil_fmu, package=sil_package, out=tmp_path / "fmu", **fmus)
    return py, fm


def test_fmu_backend_gives_the_same_commands_as_the_in_process_sil(sil_fmu, sil_package, ctrl_fmu, plant_fmu,
                                                                   tmp_path):
    """Same C, same frames: controller and plant FMUs give the commands and states of the in-process SIL to
    1e-9 (bit for bit here), under frame loss and bad CRCs too."""
    py, fm = _run_both(sil_fmu, sil_package, tmp_path, {
        "name": "loss", "duration": 6.0, "faults": [
            {"type": "loss", "messages": ["VehPosition", "VehMotion", "VehDynamics"], "rate": 0.2, "start": 1.0,
             "seed": 1},
            {"type": "corrupt", "messages": ["VehMotion"], "rate": 0.1, "start": 2.0, "seed": 3},
            {"type": "loss", "messages": ["ActuatorCmd"], "rate": 0.1, "start": 1.0, "seed": 2}]},
        controller_fmu=ctrl_fmu, plant_fmu=plant_fmu)
    assert py.log.cmd.shape == fm.log.cmd.shape
    assert np.max(np.abs(py.log.cmd - fm.log.cmd)) <= 1e-9
    assert np.max(np.abs(py.log.x - fm.log.x)) <= 1e-9
    for key in ("rejected", "fallbacks", "extrapolated_cycles", "safe_stop", "max_stale_cycles", "cycles", "plant"):
        assert py.summary[key] == fm.summary[key], key
    assert fm.summary["rejected"]["crc"] > 0 and fm.summary["extrapolated_cycles"] > 0
    assert fm.summary["plant"]["cmd_missing"] > 0
    assert (fm.summary["backend"], fm.summary["plant_backend"]) == ("fmu", "fmu3") and py.summary["backend"] == "python"
    for key in ("active_set", "node_state", "select_state", "cmd_mode", "stale_cycles"):
        np.testing.assert_array_equal(py.trace[key], fm.trace[key])


def test_plant_fmu_applies_the_perturbation_as_the_python_plant_node(sil_fmu, sil_package, plant_fmu, tmp_path):
    """A ``perturb:`` block reaches the CAN plant FMU's parameters: friction, mass, delay, lag and its seeded noise
    (the same C as the FMI 2.0 plant's, fmus/src/plant_perturb.h) give the Python plant node's run to 1e-9."""
    perturb = {"mu_scale": 0.85, "mass_scale": 1.1, "delay_s": {"accel": 0.05, "steer": 0.03}, "lag_s": 0.06,
               "noise": {"pos_m": 0.02, "yaw_rad": 0.0035, "vel_mps": 0.05, "yaw_rate_rps": 0.0035, "seed": 5}}
    py, fm = _run_both(sil_fmu, sil_package, tmp_path, {"name": "perturbed", "duration": 3.0, "perturb": perturb},
                       plant_fmu=plant_fmu)
    assert fm.summary["plant_backend"] == "fmu3"
    for f in ("x", "cmd", "u_applied", "x_seen"):
        assert np.max(np.abs(getattr(py.log, f) - getattr(fm.log, f))) <= 1e-9, f
    assert not np.allclose(fm.log.u_applied, fm.log.cmd)  # the delay and lag acted
    nominal = run_sil(scenario_from_dict({**BASE, "name": "nominal", "duration": 3.0}, source="<test>").config,
                      fmu=sil_fmu, package=sil_package, plant_fmu=plant_fmu)
    assert np.max(np.abs(nominal.log.x - fm.log.x)) > 1e-3  # and the plant differed


def test_fmu_backend_blind_safe_stop_matches(sil_fmu, sil_package, ctrl_fmu, tmp_path):
    """The controller FMU alone (plant: the FMI 2.0 FMU behind the Python node) through the blind safe stop."""
    py, fm = _run_both(sil_fmu, sil_package, tmp_path, {
        "name": "stale", "duration": 6.0,
        "faults": [{"type": "silence", "messages": ["VehPosition", "VehMotion", "VehDynamics"], "start": 2.0}]},
        controller_fmu=ctrl_fmu)
    assert fm.summary["safe_stop"] and fm.summary["safe_stop_t"] == py.summary["safe_stop_t"]
    assert np.max(np.abs(py.log.cmd - fm.log.cmd)) <= 1e-9


# ------------------------------------------------------------------ the FMU's boundary

def _node(ctrl_fmu, reference_csv, **params):
    return Fmu3Node(ctrl_fmu, "test", {"reference_file": str(reference_csv), **params})


def _state_frames(codec, counter, x=(0.0, 0.0, 0.0, 10.0, 0.0, 0.0, 0.0)):
    return [codec.encode("VehPosition", {"PosX": x[0], "PosY": x[1]}, counter),
            codec.encode("VehMotion", {"Yaw": x[2], "VLon": x[3], "VLat": x[4]}, counter),
            codec.encode("VehDynamics", {"YawRate": x[5], "SteerAngle": x[6], "AccLat": 0.0}, counter)]


def _ops(frames):
    return b"".join(lsbus.pack_frame(m.arbitration_id, bytes(m.data), fd=m.is_fd) for m in frames)


def test_malformed_operations_get_a_format_error_and_are_counted(ctrl_fmu, reference_csv):
    node = _node(ctrl_fmu, reference_csv)
    try:
        unknown = struct.pack("<II", 0x77, 8)
        good = lsbus.pack_transmit(0x101, bytes(8))
        wrong_dlc = good[:14] + struct.pack("<H", 5) + good[16:]   # length 24 but dataLength 5
        past_end = struct.pack("<II", 0x10, 200) + bytes(8)
        node.deliver(unknown + wrong_dlc + past_end)
        ops = node.step(0.0)
        errors = [lsbus.parse_format_error(o) for o in ops if o.op_code == lsbus.OpCode.FORMAT_ERROR]
        assert errors == [unknown, wrong_dlc, past_end]
        assert node.get(["format_errors"]) == [3]
        names = [o.name for o in ops]  # the node's own frames still go out (ActuatorCmd: CAN FD, for SecOC)
        assert names.count("CAN_TRANSMIT") == 2 and names.count("CANFD_TRANSMIT") == 1
    finally:
        node.close()


def test_bad_frames_are_rejected_and_counted_by_reason(ctrl_fmu, reference_csv, codec):
    node = _node(ctrl_fmu, reference_csv)
    try:
        hash32 = node.get(["catalog_hash32"])[0]
        frames = _state_frames(codec, 0)
        bad_crc = codec.encode("VehPosition", {"PosX": 1.0, "PosY": 0.0}, 1)
        bad_crc.data[0] ^= 0x5A
        short = codec.encode("VehMotion", {"Yaw": 0.0, "VLon": 10.0, "VLat": 0.0}, 1)
        wrong_hash = codec.encode("WeightSelect", {"PolicyState": 0, "SetIndex": 1, "CatalogHash": hash32 ^ 1}, 0)
        bad_index = codec.encode("WeightSelect", {"PolicyState": 0, "SetIndex": 250, "CatalogHash": hash32}, 1)
        node.deliver(_ops(frames) + _ops([bad_crc, wrong_hash, bad_index])
                     + lsbus.pack_transmit(short.arbitration_id, bytes(short.data)[:7]))
        node.step(0.0)
        node.deliver(_ops([frames[0]]))  # the same counter again: a repeated (stale) frame
        node.step(0.02)
        got = dict(zip(["rejected_crc", "rejected_length", "rejected_hash", "rejected_range", "rejected_counter",
                        "rejected_frames", "node_state"],
                       node.get(["rejected_crc", "rejected_length", "rejected_hash", "rejected_range",
                                 "rejected_counter", "rejected_frames", "node_state"])))
        assert got == {"rejected_crc": 1, "rejected_length": 1, "rejected_hash": 1, "rejected_range": 1,
                       "rejected_counter": 1, "rejected_frames": 5, "node_state": 1}  # repeated: not fresh
    finally:
        node.close()


def test_bad_parameters_give_fmi3_error_with_a_message_and_keep_the_value(ctrl_fmu):
    from fmpy import extract, read_model_description
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi3 import FMU3Slave

    md = read_model_description(str(ctrl_fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    msgs = []
    unzip = extract(str(ctrl_fmu))
    s = FMU3Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier="WmpcController", instanceName="bad")
    s.instantiate(eventModeUsed=True, logMessage=lambda env, st, cat, m: msgs.append(m.decode()))
    try:
        s.enterInitializationMode()
        assert s.getFloat64([vr["model_delay_s"]]) == [0.0]  # the catalog assumes no delay
        s.setFloat64([vr["model_delay_s"]], [0.1])  # the package's wmpc_controller_set_model_delay at init
        assert s.getFloat64([vr["model_delay_s"]]) == [0.1]
        for name, value in (("stale_max_s", math.nan), ("stale_max_s", -1.0), ("safe_stop_decel", 1e9),
                            ("model_delay_s", -0.02), ("model_delay_s", 3.0)):
            before = s.getFloat64([vr[name]])[0]
            with pytest.raises(FMICallException):
                s.setFloat64([vr[name]], [value])
            assert s.getFloat64([vr[name]]) == [before]
            assert name in msgs[-1] and "must be finite" in msgs[-1]
        with pytest.raises(FMICallException):
            s.setInt32([vr["start_set"]], [999])
        assert "start_set = 999" in msgs[-1]
        s.setString([vr["reference_file"]], ["/no/such/reference.csv"])
        with pytest.raises(FMICallException):
            s.exitInitializationMode()
        assert "/no/such/reference.csv" in msgs[-1]
    finally:
        s.freeInstance()


def test_calls_out_of_place_are_refused(ctrl_fmu, reference_csv):
    node = _node(ctrl_fmu, reference_csv)
    try:
        node.deliver(b"")
        node._call("enterStepMode")
        node.event_mode = False
        with pytest.raises(FmuError, match="Event Mode only"):
            node._call("setBinary", node._rx, [lsbus.pack_confirm(1)])
        with pytest.raises(FmuError, match="fixed step"):
            node._call("doStep", 0.0, 0.05)
        node._call("doStep", 0.0, 0.02)
        node._call("enterEventMode")
        assert node._call("getClock", node._tx_clock) == [True]
        assert node._call("getClock", node._tx_clock) == [False]  # reading the clock resets it
        node._call("enterStepMode")
        node._call("doStep", 0.02, 0.02)
        node._call("enterEventMode")
        node._call("getBinary", node._tx)
        node._call("enterStepMode")
        node._call("enterEventMode")  # a new event without a step: nothing was sent in it
        with pytest.raises(FmuError, match="Tx_Clock has not ticked"):
            node._call("getBinary", node._tx)
    finally:
        node.close()


def test_a_missing_fmu_or_wrong_step_is_a_clear_error(tmp_path):
    with pytest.raises(FmuError, match="not a readable FMU"):
        Fmu3Node(tmp_path / "none.fmu")


def test_plant_fmu_validates_and_refuses_bad_parameters_and_frames(plant_fmu, codec):
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(plant_fmu)) == []
    with pytest.raises(FmuError, match=r"v0 \[m/s\] = nan: must be finite"):
        Fmu3Node(plant_fmu, "bad", {"v0": math.nan})
    with pytest.raises(FmuError, match=r"m \[kg\] = -5: must be finite and in"):
        Fmu3Node(plant_fmu, "bad", {"m": -5.0})
    for name, value, says in (("delay_accel", -0.1, r"delay_accel \[s\] = -0.1: must be finite and in \[0, 2.5\]"),
                              ("noise_vel", math.nan, r"noise_vel \[m/s\] = nan: must be finite"),
                              ("noise_seed", 2.5, r"noise_seed \[1\] = 2.5: must be a whole number")):
        with pytest.raises(FmuError, match=says):
            Fmu3Node(plant_fmu, "bad", {name: value})
    node = Fmu3Node(plant_fmu, "plant", {"v0": 10.0})
    try:
        first = node.read_tx()  # the initial event: the state frames of the initial state
        assert [lsbus.parse_transmit(o).id for o in first] == [0x101, 0x102, 0x103]
        assert codec.decode(_msg(first[1])).signals["VLon"] == 10.0
        good = codec.encode("ActuatorCmd", {"CmdMode": 0, "AccelReq": 1.0, "SteerRateReq": 0.0}, 0)
        bad = codec.encode("ActuatorCmd", {"CmdMode": 0, "AccelReq": -9.0, "SteerRateReq": 0.0}, 1)
        bad.data[0] ^= 0x5A
        node.deliver(_ops([good, bad]) + struct.pack("<II", 0x99, 8))
        ops = node.step(0.0)
        assert [o.name for o in ops] == ["FORMAT_ERROR", "CAN_TRANSMIT", "CAN_TRANSMIT", "CAN_TRANSMIT"]
        assert node.get(["a_req", "rejected_crc", "format_errors", "cmd_missing"]) == [1.0, 1, 1, 0]
        node.step(0.02)  # nothing delivered: the command is held
        assert node.get(["a_req", "cmd_missing"]) == [1.0, 1]
        with pytest.raises(FmuError, match="not a parameter"):
            node.set("a_req", 2.0)
    finally:
        node.close()


def _msg(op):
    import can

    fr = lsbus.parse_transmit(op)
    return can.Message(arbitration_id=fr.id, data=fr.data, is_extended_id=False)


def test_plant_fmu_verifies_secoc_with_the_provisioned_key(plant_fmu, codec):
    """With ``secoc_key_actuator_cmd`` set the plant FMU takes Python-authenticated commands and rejects a forged one
    (valid CRC and counter, no key) and a replayed one, counted by reason."""
    from wmpc_fmi.can.secoc import SecocSender

    key = bytes(range(0x20, 0x30))
    tx = SecocSender(codec.secured["ActuatorCmd"], key)
    with pytest.raises(FmuError, match="secoc_key_actuator_cmd: 32 hex digits"):
        Fmu3Node(plant_fmu, "bad", {"secoc_key_actuator_cmd": "abc"})
    node = Fmu3Node(plant_fmu, "plant", {"v0": 10.0, "secoc_key_actuator_cmd": key.hex()})
    try:
        node.read_tx()
        sig = {"CmdMode": 0, "AccelReq": 1.0, "SteerRateReq": 0.0}
        good = codec.encode("ActuatorCmd", sig, 0, secoc=tx)
        node.deliver(_ops([good]))
        node.step(0.0)
        forged = codec.encode("ActuatorCmd", {**sig, "AccelReq": 2.5}, 1)  # no key: the trailer is a guess
        node.deliver(_ops([forged, good]))  # good again: a replay
        node.step(0.02)
        assert node.get(["a_req", "rejected_secoc_mac", "rejected_secoc_freshness", "cmd_missing"]) == [1.0, 1, 1, 1]
        node.deliver(_ops([codec.encode("ActuatorCmd", {**sig, "AccelReq": 0.5}, 1, secoc=tx)]))
        node.step(0.04)
        assert node.get(["a_req", "rejected_secoc_mac"]) == [0.5, 1]
    finally:
        node.close()


@pytest.mark.slow
def test_controller_fmu_cross_built_for_aarch64(sil_package, tmp_path):
    """binaries/aarch64-linux as `wmpc export controller --target` builds the package (cross compiler, the
    target's HPIPM/BLASFEO): an AArch64 shared object exporting the FMI 3.0 functions, next to its solver libraries."""
    import shutil
    import subprocess

    from wmpc_fmi.export.controller_fmu import ControllerFmuOptions, build_controller_fmu
    from wmpc_fmi.mpc.catalog import Catalog

    if shutil.which("aarch64-linux-gnu-gcc") is None or shutil.which("aarch64-linux-gnu-nm") is None:
        pytest.skip("no aarch64 cross toolchain (apt-get install gcc-aarch64-linux-gnu libc6-dev-arm64-cross)")
    fmu = build_controller_fmu(Catalog.load(sil_package / "catalog.json"), tmp_path,
                               ControllerFmuOptions(binary=False, targets=("aarch64-linux-gnu",)), package=sil_package)
    with zipfile.ZipFile(fmu) as z:
        names = set(z.namelist())
        z.extractall(tmp_path / "x")
    assert {"binaries/aarch64-linux/WmpcController.so", "binaries/aarch64-linux/libhpipm.so",
            "binaries/aarch64-linux/libblasfeo.so.0"} <= names
    so = tmp_path / "x" / "binaries" / "aarch64-linux" / "WmpcController.so"
    assert so.read_bytes()[18:20] == (183).to_bytes(2, "little")  # ELF e_machine EM_AARCH64
    syms = subprocess.run(["aarch64-linux-gnu-nm", "-D", "--defined-only", str(so)], capture_output=True,
                          text=True, check=True).stdout
    exported = {line.split()[-1] for line in syms.splitlines() if " T " in line}
    assert {"fmi3InstantiateCoSimulation", "fmi3DoStep", "fmi3SetBinary", "fmi3GetClock"} <= exported
    assert not any(s.startswith("wmpc_") for s in exported)  # the controller's own symbols stay hidden


ALLOC_SCRIPT = r"""
import ctypes, sys
from wmpc_fmi.can.codec import Codec
from wmpc_fmi.can.vecu import Fmu3Node, to_operations
count = ctypes.CDLL(None).fmu_alloc_count
count.restype = ctypes.c_long
codec = Codec()
ctrl = Fmu3Node(sys.argv[1], "c", {"reference_file": sys.argv[3]})
plant = Fmu3Node(sys.argv[2], "p", {"v0": 10.0})
at_setup = count()
frames = plant.read_tx()
from wmpc_fmi.can import lsbus
import can
TX = (lsbus.OpCode.CAN_TRANSMIT, lsbus.OpCode.CANFD_TRANSMIT)  # the secured commands are CAN FD frames
msgs = lambda ops: [can.Message(arbitration_id=lsbus.parse_frame(o).id, data=lsbus.parse_frame(o).data,
                                is_fd=o.op_code == lsbus.OpCode.CANFD_TRANSMIT) for o in ops if o.op_code in TX]
before = count()
for k in range(150):
    ctrl.deliver(to_operations(msgs(frames)))
    out = ctrl.step(k * 0.02)
    plant.deliver(to_operations(msgs(out)))
    frames = plant.step(k * 0.02)
import json
print(json.dumps([at_setup, count() - before, ctrl.get(["qp_iter", "node_state"])]))
"""


def test_the_fmus_allocate_nothing_in_the_steps(ctrl_fmu, plant_fmu, reference_csv, tmp_path):
    """Allocations from inside the FMU binaries and their solver libraries, counted by an LD_PRELOAD allocator:
    some at instantiation (the check can count), none over 150 cycles of controller and plant."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    from wmpc_fmi.common.build import compile_shared_library

    hook = compile_shared_library([Path(__file__).parent / "data" / "fmu_alloc_count.c"], tmp_path / "count.so",
                                  cflags=("-O2", "-fPIC", "-Wall"), libs=["dl"])
    env = {**os.environ, "LD_PRELOAD": str(hook)}
    res = subprocess.run([sys.executable, "-c", ALLOC_SCRIPT, str(ctrl_fmu), str(plant_fmu), str(reference_csv)],
                         capture_output=True, text=True, env=env, timeout=300)
    assert res.returncode == 0, res.stderr[-2000:]
    import json

    at_setup, in_steps, (qp_iter, node_state) = json.loads(res.stdout.strip().splitlines()[-1])
    assert at_setup > 0 and node_state == 0 and qp_iter > 0
    assert in_steps == 0


def test_fmi2_signal_controller_closes_the_loop_with_the_fmi2_plant_in_an_ssp1(sil_package, sil_fmu, tmp_path):
    """The same node at signal level (FMI 2.0, DBC signals as Reals) and the FMI 2.0 plant FMU in an SSP 1.0
    run by fmpy.ssp (Jacobi steps: one cycle more delay than the bus loop): 20 s on the oval, on the path."""
    from fmpy.ssp.simulation import simulate_ssp
    from fmpy.ssp.ssd import read_ssd, read_ssv
    from fmpy.validation import validate_fmu

    from wmpc_fmi.can.loop import true_deviation
    from wmpc_fmi.export.controller_fmu import ControllerFmuOptions, build_controller_fmu
    from wmpc_fmi.export.ssp import write_signal_loop_ssp
    from wmpc_fmi.mpc.catalog import Catalog
    from wmpc_fmi.mpc.profile import get_profile
    from wmpc_fmi.sim.lap import start_state
    from wmpc_fmi.track import load_track
    from wmpc_fmi.vehicle import load_vehicle_params

    cat = Catalog.load(sil_package / "catalog.json")
    ctrl = build_controller_fmu(cat, tmp_path, ControllerFmuOptions(fmi_version=2, model_name="WmpcControllerSignals"),
                                package=sil_package)
    assert validate_fmu(str(ctrl)) == []
    from fmpy import read_model_description

    delay = {v.name: v for v in read_model_description(str(ctrl)).modelVariables}["model_delay_s"]
    assert (delay.valueReference, delay.causality, float(delay.start)) == (56, "parameter", 0.0)
    ref = load_track("oval", **cat.track_options)
    x = start_state(ref, 0, get_profile("paper").start, load_vehicle_params())[:7]
    x0 = dict(zip(("x0", "y0", "psi0", "v0", "v_lat0", "r0", "delta0"), map(float, x)))
    ssp = str(write_signal_loop_ssp(tmp_path / "loop.ssp", sil_fmu, ctrl, x0))
    read_ssd(ssp, validate=True)  # SystemStructure.ssd against fmpy's SSP 1.0 schema
    res = simulate_ssp(ssp, stop_time=20.0, step_size=0.02, parameter_set=read_ssv(ssp, resource="resources/start.ssv"))
    assert len(res) >= 1000 and abs(res["plant.x"][0] - x[0]) < 1.0  # the start set by the parameter set
    s, lat = float(ref.s[0]), []
    for r in res:
        s, d, _, _ = true_deviation(ref, r["plant.x"], r["plant.y"], r["plant.v_lon"], s)
        lat.append(d)
    assert np.max(np.abs(lat)) < 2.0
    assert s > 400.0  # it drove (24 m/s for 20 s)
    assert set(res["controller.NodeState"]) == {0.0} and set(res["controller.StepStatus"]) <= {0.0, 1.0}
    # bad input at the signal FMU's boundary: a NaN signal is refused, the last value kept
    from fmpy import extract, read_model_description
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(str(ctrl))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    s2 = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(ctrl)), modelIdentifier="WmpcControllerSignals",
                   instanceName="c2")
    from fmpy import calloc, free
    from fmpy.fmi2 import (
        fmi2CallbackAllocateMemoryTYPE,
        fmi2CallbackFreeMemoryTYPE,
        fmi2CallbackFunctions,
        fmi2CallbackLoggerTYPE,
    )

    msgs = []
    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(lambda env, name, st, cat, m: msgs.append(m.decode()))
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    s2.instantiate(callbacks=cb)
    try:
        s2.setupExperiment(startTime=0.0)
        s2.enterInitializationMode()
        s2.exitInitializationMode()
        s2.setReal([vr["VLon"]], [12.0])
        with pytest.raises(FMICallException):
            s2.setReal([vr["VLon"]], [math.nan])
        assert s2.getReal([vr["VLon"]]) == [12.0]
        assert "is not finite; kept 12" in msgs[-1]
        with pytest.raises(FMICallException):
            s2.doStep(0.0, 0.05)  # the fixed 20 ms step only
    finally:
        s2.freeInstance()


def _aarch64_fmu_exports(fmu, tmp_path, name):
    import shutil
    import subprocess

    with zipfile.ZipFile(fmu) as z:
        names = set(z.namelist())
        z.extractall(tmp_path / "x")
    assert f"binaries/aarch64-linux/{name}.so" in names and f"binaries/x86_64-linux/{name}.so" in names
    so = tmp_path / "x" / "binaries" / "aarch64-linux" / f"{name}.so"
    assert so.read_bytes()[18:20] == (183).to_bytes(2, "little")  # ELF e_machine EM_AARCH64
    nm = shutil.which("aarch64-linux-gnu-nm")
    syms = subprocess.run([nm, "-D", "--defined-only", str(so)], capture_output=True, text=True, check=True).stdout
    return {line.split()[-1] for line in syms.splitlines() if " T " in line}


@pytest.mark.slow
def test_plant_and_policy_fmus_cross_built_for_aarch64(tmp_path):
    """The CAN plant and the policy vECU get binaries/aarch64-linux as the controller FMU does (the target's
    cross compiler and libcrypto); an unknown target is refused by name before anything is built."""
    import shutil
    from pathlib import Path

    from wmpc_fmi.errors import ConfigError
    from wmpc_fmi.export.plant_fmu3 import PlantFmu3Options, build_plant_fmu3
    from wmpc_fmi.export.policy_fmu import PolicyFmuOptions, build_policy_fmu

    with pytest.raises(ConfigError, match="targets \\['riscv'\\] unknown"):
        PlantFmu3Options(targets=("riscv",))
    with pytest.raises(ConfigError, match="targets \\['riscv'\\] unknown"):
        PolicyFmuOptions(targets=("riscv",))
    if shutil.which("aarch64-linux-gnu-gcc") is None or shutil.which("aarch64-linux-gnu-nm") is None \
            or not Path("/usr/lib/aarch64-linux-gnu/libcrypto.so").exists():
        pytest.skip("no aarch64 cross toolchain or libcrypto (.ci/run installs them)")
    plant = build_plant_fmu3(tmp_path / "plant", PlantFmu3Options(targets=("aarch64-linux-gnu",)))
    exported = _aarch64_fmu_exports(plant, tmp_path / "p", plant.stem)
    assert {"fmi3InstantiateCoSimulation", "fmi3DoStep", "fmi3SetBinary", "fmi3GetClock"} <= exported
    policy = build_policy_fmu(None, tmp_path / "policy", PolicyFmuOptions(targets=("aarch64-linux-gnu",)))
    exported = _aarch64_fmu_exports(policy, tmp_path / "q", policy.stem)
    assert {"fmi3InstantiateCoSimulation", "fmi3DoStep", "fmi3SetBinary", "fmi3GetClock"} <= exported
