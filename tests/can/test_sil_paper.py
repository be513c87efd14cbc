"""The SIL under the paper's loop: the state estimate sits where a car has it (the state the controller
ECU receives), and the SIL lap agrees with the in-process paper lap within 5 %."""

import pytest

from wmpc_fmi.can.scenario import run_scenario, scenario_from_dict
from wmpc_fmi.export.controller import ExportedController, build_package, export_controller
from wmpc_fmi.mpc.catalog import Catalog, expert_catalog
from wmpc_fmi.track import shared_data_dir


def _run(catalog, track, duration, tmp_path, sil_fmu, **extra):
    pkg = export_controller(catalog, tmp_path / "pkg", profile="paper")
    build_package(pkg)
    with ExportedController.load(pkg) as c:
        assert c.profile.name == "paper" and c.spec.window == "planner"
    raw = {"name": f"paper_{track}", "track": track, "duration": duration, "policy": "default",
           "compare_in_process": True, "bus": {"interface": "virtual", "channel": "wmpc_sil", "bitrate": 500000},
           "criteria": {"in_process.rms_lat_m.rel_diff": {"abs_max": 0.05},
                        "in_process.rms_vel_mps.rel_diff": {"abs_max": 0.05},
                        "in_process.max_abs_lat_m.rel_diff": {"abs_max": 0.05},
                        "in_process_completed": {"equals": True}}, **extra}
    res = run_scenario(scenario_from_dict(raw), fmu=sil_fmu, package=pkg, out=tmp_path / "out")
    assert res.summary["profile"] == "paper"
    assert res.passed, res.failures
    return res


def test_sil_paper_oval_within_5_percent(tmp_path, sil_fmu):
    _run(expert_catalog(), "oval", 30.0, tmp_path, sil_fmu, track_options={"usage_lat": 0.9, "usage_lon": 0.9})


@pytest.mark.slow
@pytest.mark.skipif(shared_data_dir() is None, reason="needs ../shared/data (Monteblanco, the authors' catalog)")
def test_sil_paper_monteblanco_within_5_percent(tmp_path, sil_fmu):
    cat = Catalog.load(shared_data_dir() / "reference" / "paper_catalog_F.csv")
    _run(cat, "monteblanco", 110.0, tmp_path, sil_fmu)
