import pytest

from wmpc_fmi.bench.fmu_plant import bench_fmu_plant


def test_bench_reports_both_plants(monkeypatch, tmp_path_factory):
    monkeypatch.setenv("WMPC_CACHE_DIR", str(tmp_path_factory.getbasetemp() / "wmpc_fmu_cache"))
    r = bench_fmu_plant(n_steps=200, repeats=1)
    assert r["fmu_us_per_step"] > 0 and r["casadi_us_per_step"] > 0
    assert r["ratio_fmu_over_casadi"] == pytest.approx(r["fmu_us_per_step"] / r["casadi_us_per_step"], rel=0.02)
    assert r["max_abs_state_diff"] == 0.0
