import json

import numpy as np
import pytest

from wmpc_fmi.cli import main
from wmpc_fmi.mpc.rti import RtiController
from wmpc_fmi.sim import CasadiPlant, ClosedLoop, StopRule
from wmpc_fmi.track import load_track


def test_stop_rule_stops_early():
    ref = load_track("oval")
    with RtiController() as c:
        loop = ClosedLoop(ref, c, CasadiPlant())
        x0 = loop.reset(0)
        x0 = x0.copy()
        x0[1] += 3.0  # start 3 m beside the line
        loop.reset(0, x0=x0)
        log = loop.run(500, stop=StopRule(max_lat_dev=2.0))
    assert log.stopped_early and len(log.t) == 1
    assert log.summary()["feasible"] is False


def test_groups_are_reported():
    ref = load_track("oval", usage_lat=0.9, usage_lon=0.9)  # the paper loop needs the margin (docs/nmpc.md)
    with RtiController() as c:
        loop = ClosedLoop(ref, c, CasadiPlant())
        loop.reset(0)
        s = loop.run(1500).summary()
    assert set(s["groups"]) == {"curve", "straight"}
    assert s["groups"]["curve"]["steps"] > 100 and s["groups"]["straight"]["steps"] > 100
    assert s["groups"]["curve"]["steps"] + s["groups"]["straight"]["steps"] == s["steps"]


def test_lap_cli_writes_summary(tmp_path):
    out = tmp_path / "lap"
    rc = main(["lap", "--track", "oval", "--duration", "4", "--theta", "5,1,15,4,300,1000,1000", "--out", str(out),
               "--plot"])
    assert rc == 0
    s = json.loads((out / "summary.json").read_text())
    for key in ("rms_lat_m", "max_abs_lat_m", "rms_vel_mps", "max_abs_vel_mps", "max_gg_ratio", "feasible", "steps",
                "wall_s", "solve_ms", "groups"):
        assert key in s
    assert set(s["solve_ms"]) >= {"median", "p99", "max"}
    assert s["steps"] == 199 and s["profile"] == "paper"  # the paper loop's step count: int(T / dt) - 1
    assert s["profile_conditions"]["window"] == "planner"
    assert (out / "lap.png").stat().st_size > 10_000


def test_lap_cli_catalog_csv_and_bad_theta(tmp_path, capsys):
    cat = tmp_path / "cat.csv"
    cat.write_text("5,1,15,4,300,1000,1000\n10,2,10,2,200,800,800\n")
    assert main(["lap", "--track", "oval", "--duration", "1", "--catalog", str(cat), "--set", "1",
                 "--out", str(tmp_path / "o")]) == 0
    assert json.loads((tmp_path / "o" / "summary.json").read_text())["set"] == 1
    assert main(["lap", "--track", "oval", "--duration", "1", "--catalog", str(cat), "--set", "5",
                 "--out", str(tmp_path / "o")]) == 2
    assert "out of range" in capsys.readouterr().err
    assert main(["lap", "--track", "oval", "--duration", "1", "--theta", "1,2,3", "--out", str(tmp_path / "o")]) == 2


def test_fmu_plant_drives_the_same_lap(tmp_path):
    pytest.importorskip("fmpy")
    for plant in ("casadi", "fmu"):
        assert main(["lap", "--track", "oval", "--duration", "6", "--plant", plant, "--out", str(tmp_path / plant)]) == 0
    a = np.load(tmp_path / "casadi" / "log.npz")
    b = np.load(tmp_path / "fmu" / "log.npz")
    np.testing.assert_allclose(a["x"], b["x"], rtol=1e-9, atol=1e-9)
