import numpy as np
import pytest

from wmpc_fmi.errors import BuildError, ConfigError
from wmpc_fmi.vehicle import codegen, load_vehicle_params, param_vector, plant_step_function
from wmpc_fmi.vehicle.codegen import CompiledPlantStep, build_plant_library, generate_plant_c


@pytest.fixture(scope="module")
def lib(tmp_path_factory):
    return build_plant_library(cache=tmp_path_factory.mktemp("cache"))


def test_generate_writes_c_and_header(tmp_path):
    src = generate_plant_c(tmp_path, dt=0.01, substeps=2, name="my_step")
    assert src == tmp_path / "my_step.c" and src.is_file()
    header = (tmp_path / "my_step.h").read_text()
    assert "int my_step(" in header and "my_step_derived(" in header


def test_generate_rejects_bad_options(tmp_path):
    with pytest.raises(ConfigError, match="C identifier"):
        generate_plant_c(tmp_path, name="not-an-identifier")
    with pytest.raises(ConfigError, match="dt"):
        generate_plant_c(tmp_path, dt=-1.0)


def test_compiled_step_equals_casadi(lib):
    step = CompiledPlantStep.load(lib)
    F = plant_step_function()
    P = param_vector(load_vehicle_params())
    rng = np.random.default_rng(0)
    for _ in range(20):
        x = rng.normal(size=7) * [10, 10, 1, 5, 0.5, 0.3, 0.1] + [0, 0, 0, 15, 0, 0, 0]
        u = rng.normal(size=2) * [1, 0.2]
        xn, d = step(x, u, P)
        xr, dr = (np.asarray(v).ravel() for v in F(x, u, P))
        np.testing.assert_array_equal(xn, xr)
        np.testing.assert_array_equal(d, dr)


def test_build_is_cached_by_source_hash(lib, monkeypatch):
    def no_compile(*a, **k):
        raise AssertionError("compiled although an identical build exists")

    monkeypatch.setattr(codegen, "compile_shared_library", no_compile)
    assert build_plant_library(cache=lib.parent.parent) == lib


def test_cache_dir_from_environment(monkeypatch, tmp_path):
    monkeypatch.setenv("WMPC_CACHE_DIR", str(tmp_path))
    assert codegen.cache_dir() == tmp_path


def test_load_rejects_wrong_library(tmp_path, lib):
    with pytest.raises(BuildError, match="symbol 'nope'"):
        CompiledPlantStep.load(lib, name="nope")
