"""The bus loop as an SSP 2.0 and as an fmu-manipulation-toolbox container FMU run by fmpy.simulate_fmu."""

from __future__ import annotations

import re
import shutil
import zipfile
from pathlib import Path

import pytest

from wmpc_fmi.export.loop_container import build_container, run_container, scenario_loop, write_scenario_ssp
from wmpc_fmi.export.ssp import check_ssp2

pytest.importorskip("fmu_manipulation_toolbox")
pytestmark = pytest.mark.skipif(shutil.which("cc") is None, reason="needs a C compiler")

NOMINAL = Path(__file__).resolve().parents[2] / "hil_sim" / "nominal.yaml"


@pytest.fixture(scope="module")
def loop(sil_package, tmp_path_factory):
    out = tmp_path_factory.mktemp("loop")
    setup = scenario_loop(NOMINAL, out, package=sil_package)
    return setup, write_scenario_ssp(setup, out / "wmpc_bus_loop.ssp", stop_time=10.0), out


def _rewrite(ssp: Path, dst: Path, edit) -> Path:
    with zipfile.ZipFile(ssp) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "SystemStructure.ssd":
                data = edit(data.decode()).encode()
            zout.writestr(item, data)
    return dst


def test_the_ssp2_wires_each_terminal_as_four_connections_and_is_valid(loop):
    setup, ssp, _ = loop
    assert check_ssp2(ssp) == []
    with zipfile.ZipFile(ssp) as z:
        names = set(z.namelist())
        ssd = z.read("SystemStructure.ssd").decode()
    assert {"SystemStructure.ssd", "resources/start.ssv", "resources/WmpcCanBus.fmu", "resources/WmpcController.fmu",
            "resources/WmpcPolicy.fmu", "resources/VehiclePlantCan.fmu"} <= names
    assert 'version="2.0"' in ssd
    for port in ("Plant", "Policy", "Controller"):
        comp = port.lower()
        for a, b, c, d in ((comp, "CAN.Tx_Data", "bus", f"{port}.Rx_Data"), (comp, "CAN.Tx_Clock", "bus", f"{port}.Rx_Clock"),
                           ("bus", f"{port}.Tx_Data", comp, "CAN.Rx_Data"), ("bus", f"{port}.Tx_Clock", comp, "CAN.Rx_Clock")):
            assert f'startElement="{a}" startConnector="{b}" endElement="{c}" endConnector="{d}"' in ssd
    assert len(re.findall("<ssd:Connection ", ssd)) == 12
    assert setup.x0["v0"] > 20  # the scenario's start: on the reference at its speed


@pytest.mark.parametrize("edit, expected", [
    (lambda s: s.replace('version="2.0"', 'version="1.0"', 1), "version='1.0'"),
    (lambda s: s.replace("<ssd:Elements>", "<ssd:Elements><ssd:Bogus/>", 1), "SystemStructure.ssd"),
    (lambda s: s.replace('endConnector="Plant.Rx_Data"', 'endConnector="Plant.Rx_Clock"', 1), "Binary to Clock"),
    (lambda s: s.replace('startConnector="CAN.Tx_Data"', 'startConnector="CAN.Rx_Data"', 1), "expected output -> input"),
    (lambda s: s.replace('source="resources/WmpcPolicy.fmu"', 'source="resources/Nope.fmu"', 1), "not in the archive"),
    (lambda s: s.replace('name="CAN.Tx_Clock" kind="output"', 'name="CAN.Tx_Clok" kind="output"', 1), "no variable"),
])
def test_the_ssp2_check_finds_what_is_wrong(loop, tmp_path, edit, expected):
    _, ssp, _ = loop
    problems = check_ssp2(_rewrite(ssp, tmp_path / "bad.ssp", edit))
    assert any(expected in p for p in problems), problems


def test_the_container_runs_the_loop_on_the_path(loop):
    """10 s of the nominal oval in fmu-manipulation-toolbox's container, run by fmpy.simulate_fmu."""
    setup, ssp, out = loop
    fmu = build_container(ssp, out / "container", setup.x0, setup.secoc)
    res = run_container(fmu, 10.0, setup)
    assert res["cycles"] == 500 and res["sim_s"] == pytest.approx(10.0)
    assert res["max_abs_lat_m"] < 2.0 and res["rms_lat_m"] < 0.3
    assert res["path_s_m"] > 200  # about 24 m/s for 10 s: the car drives the path
    assert res["frames_routed"] > 5000 and res["format_errors"] == 0
    assert res["rejected_frames"] == 0 and res["fallbacks"] == 0 and not res["safe_stop"]


@pytest.mark.slow
def test_the_container_matches_the_master_over_60_s(loop, sil_fmu, sil_package, tmp_path):
    """60 s of the nominal scenario: the container's RMS lateral deviation within 2 % of the master's
    (``wmpc sil run --backend fmu``, the same FMUs and metric)."""
    from wmpc_fmi.can.scenario import load_scenario, run_scenario
    from wmpc_fmi.export.controller_fmu import cached_controller_fmu
    from wmpc_fmi.export.plant_fmu3 import cached_plant_fmu3
    from wmpc_fmi.export.policy_fmu import policy_fmu_for

    setup, _, out = loop
    ssp = write_scenario_ssp(setup, tmp_path / "loop60.ssp", stop_time=60.0)
    res = run_container(build_container(ssp, tmp_path / "container", setup.x0, setup.secoc), 60.0, setup)
    scn = load_scenario(NOMINAL, duration=60.0)
    master = run_scenario(scn, fmu=sil_fmu, package=sil_package, out=tmp_path / "master", plot=False,
                          controller_fmu=cached_controller_fmu(out, sil_package),
                          plant_fmu=cached_plant_fmu3(out, "paper"), policy_fmu=policy_fmu_for(out)).summary
    assert res["cycles"] == 3000 and res["max_abs_lat_m"] < 2.0
    assert master["backend"] == "fmu"
    assert res["rms_lat_m"] == pytest.approx(master["rms_lat_m"], rel=0.02)


def test_the_container_nodes_authenticate_with_the_scenarios_secoc_keys(loop, tmp_path):
    """The keys reach the FMUs as start values: with the policy's WeightSelect key not the controller's, the
    controller rejects every selection (SecOC MAC), where the run above rejected none."""
    setup, ssp, _ = loop
    assert set(setup.secoc) == {"controller", "plant", "policy"} and setup.secoc["policy"]
    wrong = {**setup.secoc, "policy": {k: "00" * (len(v) // 2) for k, v in setup.secoc["policy"].items()}}
    res = run_container(build_container(ssp, tmp_path / "container", setup.x0, wrong), 2.0, setup)
    assert res["rejected_frames"] > 0 and res["max_abs_lat_m"] < 2.0
