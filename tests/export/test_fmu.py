"""The plant FMU: validity, equality with the in-process plant, variant + mapping, bad input."""

import ctypes
import zipfile

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.model_description import read_build_description
from fmpy.validation import validate_fmu

from wmpc_fmi.bench.fmu_plant import synthetic_lap_inputs
from wmpc_fmi.errors import ConfigError, FmuError
from wmpc_fmi.export.fmu import FmuBuildOptions, cached_fmu, fmus_dir
from wmpc_fmi.sim.fmu_plant import FmuPlant, PlantMapping
from wmpc_fmi.sim.plant import CasadiPlant, make_plant
from wmpc_fmi.vehicle import PLANT_PARAM_NAMES, load_vehicle_params, param_vector

MAPS = fmus_dir() / "maps"


@pytest.fixture(scope="session")
def fmu_cache(tmp_path_factory):
    return tmp_path_factory.getbasetemp() / "wmpc_fmu_cache"


@pytest.fixture(scope="session")
def fmu(fmu_cache):
    return cached_fmu(cache=fmu_cache)


@pytest.fixture(scope="session")
def variant_fmu(fmu_cache):
    return cached_fmu(FmuBuildOptions(variant="kmh_deg"), cache=fmu_cache)


@pytest.fixture(scope="module")
def lap():
    x0, U = synthetic_lap_inputs(5500)
    ref = CasadiPlant()
    ref.reset(x0)
    X = np.array([ref.step(u).copy() for u in U])
    return x0, U, X


def run(plant, x0, U):
    plant.reset(x0)
    return np.array([plant.step(u) for u in U])


def test_validate_fmu_reports_no_problems(fmu, variant_fmu):
    assert validate_fmu(str(fmu)) == []
    assert validate_fmu(str(variant_fmu)) == []


def test_archive_layout_and_build_description(fmu, tmp_path):
    with zipfile.ZipFile(fmu) as zf:
        names = set(zf.namelist())
        zf.extract("sources/buildDescription.xml", tmp_path)
    assert {"modelDescription.xml", "binaries/linux64/VehiclePlant.so", "sources/vehicle_plant_fmu.c",
            "sources/plant_step.c", "sources/plant_step.h", "sources/fmu_config.h",
            "sources/fmi2Functions.h"} <= names
    (bc,) = read_build_description(str(tmp_path / "sources/buildDescription.xml"))
    assert bc.modelIdentifier == "VehiclePlant"


def test_model_description_variables(fmu):
    md = read_model_description(str(fmu))
    assert md.fmiVersion == "2.0" and md.coSimulation.canGetAndSetFMUstate
    assert md.defaultExperiment.stepSize == "0.02"
    v = {x.name: x for x in md.modelVariables}
    assert {v["a_req"].causality, v["delta_dot"].causality} == {"input"}
    for name in ("x", "y", "psi", "v_lon", "v_lat", "r", "delta", "speed", "a_lat", "alpha_f", "alpha_r", "F_yf"):
        assert v[name].causality == "output"
    P = dict(zip(PLANT_PARAM_NAMES, param_vector(load_vehicle_params())))
    for name in PLANT_PARAM_NAMES:
        assert v[name].causality == "parameter" and float(v[name].start) == P[name]
    for name in ("x0", "y0", "psi0", "v0"):
        assert v[name].causality == "parameter"
    assert all(x.unit and x.description for x in md.modelVariables)
    assert v["m"].unit == "kg" and v["v_lon"].unit == "m/s"


def test_simulate_fmu_runs(fmu):
    res = simulate_fmu(str(fmu), stop_time=1.0, start_values={"v0": 10.0, "m": 2000.0})
    assert res["time"][-1] == pytest.approx(1.0)
    assert 9.0 < res["v_lon"][-1] < 10.0 and res["x"][-1] == pytest.approx(9.9, rel=0.02)


def test_trajectory_equals_in_process_plant(fmu, lap):
    x0, U, X = lap
    with FmuPlant(fmu) as p:
        Xf = run(p, x0, U)
    assert np.ptp(X[:, 2]) > 2 * np.pi  # it did drive loops
    np.testing.assert_allclose(Xf, X, rtol=1e-9, atol=1e-9)


def test_variant_with_mapping_drives_same_trajectory(variant_fmu, lap):
    x0, U, X = lap
    md = read_model_description(str(variant_fmu))
    units = {x.name: x.unit for x in md.modelVariables}
    assert units["speed_fwd_kmh"] == "km/h" and units["heading_deg"] == "deg" and "v_lon" not in units
    mapping = PlantMapping.load(MAPS / "kmh_deg.yaml")
    with FmuPlant(variant_fmu, mapping, vehicle=load_vehicle_params()) as p:
        Xv = run(p, x0, U)
        assert p.derived[0] == pytest.approx(np.hypot(Xv[-1, 3], Xv[-1, 4]))
    np.testing.assert_allclose(Xv, X, rtol=1e-9, atol=1e-9)


def test_reset_and_fmu_state_replay(fmu, lap):
    x0, U, X = lap
    with FmuPlant(fmu) as p:
        run(p, x0, U[:100])
        snap = p.get_state()
        a = np.array([p.step(u) for u in U[100:200]])
        p.set_state(snap)
        b = np.array([p.step(u) for u in U[100:200]])
        np.testing.assert_array_equal(a, b)
        p.free_state(snap)
        np.testing.assert_array_equal(run(p, x0, U[:200]), X[:200])


def test_serialized_state_round_trip(fmu):
    with FmuPlant(fmu) as p:
        p.reset([0, 0, 0, 10, 0, 0, 0])
        for _ in range(10):
            p.step([1.0, 0.1])
        s = p._slave
        state = s.getFMUstate()
        blob = s.serializeFMUstate(state)
        s.freeFMUstate(state)
        x10 = p.step([0.0, 0.0])
        restored = s.deSerializeFMUstate(blob)
        s.setFMUstate(restored)
        p._k -= 1
        np.testing.assert_array_equal(p.step([0.0, 0.0]), x10)


def test_make_plant_backend(fmu):
    p = make_plant("fmu", fmu_path=fmu)
    try:
        p.reset([0, 0, 0, 5, 0, 0, 0])
        assert p.step([0, 0]).shape == (7,)
    finally:
        p.close()


# ---------------------------------------------------------------- bad input


@pytest.fixture()
def plant(fmu):
    p = FmuPlant(fmu)
    yield p
    p.close()


def _vr(plant, name):
    return plant._vr_of[name]


def test_negative_mass_is_refused_with_message(plant, caplog):
    s = plant._slave
    plant._call(s.fmi2Reset, plant._c)
    vr = (ctypes.c_uint * 1)(_vr(plant, "m"))
    with pytest.raises(FMICallException) as exc:
        s.fmi2SetReal(plant._c, vr, 1, (ctypes.c_double * 1)(-100.0))
    assert exc.value.status == 3  # fmi2Error
    assert "m [kg] = -100 is outside its range [100, 100000]" in plant.log[-1][1]
    # the importer carries on: nothing was set, the FMU still initialises and steps
    plant._stepping = False
    plant.reset([0, 0, 0, 10, 0, 0, 0])
    assert plant.step([0, 0])[3] < 10


def test_negative_mass_through_the_plant_is_an_fmu_error(fmu):
    heavy = load_vehicle_params()
    bad = heavy.replace(m=1.0)
    object.__setattr__(bad.chassis, "m", -5.0)  # bypass the dataclass check to reach the FMU
    with pytest.raises(FmuError, match=r"fmi2SetReal returned fmi2Error .*m \[kg\] = -5 is outside its range"):
        FmuPlant(fmu, vehicle=bad)


def test_nan_input_is_refused(plant):
    plant.reset([0, 0, 0, 10, 0, 0, 0])
    x1 = plant.step([0.5, 0.0])
    with pytest.raises(FmuError, match="not finite"):
        plant.step([np.nan, 0.0])
    assert plant.step([0.5, 0.0])[0] > x1[0]


def test_unknown_value_reference_is_refused(plant):
    s = plant._slave
    vr = (ctypes.c_uint * 1)(99999)
    out = (ctypes.c_double * 1)()
    with pytest.raises(FMICallException) as exc:
        s.fmi2GetReal(plant._c, vr, 1, out)
    assert exc.value.status == 3 and "unknown value reference 99999" in plant.log[-1][1]
    with pytest.raises(FMICallException):
        s.fmi2SetReal(plant._c, vr, 1, (ctypes.c_double * 1)(1.0))
    assert plant.step([0, 0]).shape == (7,)


def test_step_size_must_be_a_multiple_of_dt(plant):
    with pytest.raises(FMICallException):
        plant._slave.fmi2DoStep(plant._c, 0.0, 0.013, 1)
    assert "not a whole multiple of the fixed step 0.02 s" in plant.log[-1][1]
    with pytest.raises(FMICallException):
        plant._slave.fmi2DoStep(plant._c, 0.0, -0.02, 1)
    with pytest.raises(FMICallException):
        plant._slave.fmi2DoStep(plant._c, 0.0, 1e-6, 1)  # not rounding: a step the FMU cannot take
    assert plant.step([0.0, 0.0]).shape == (7,)  # and it carries on


def _time(plant) -> float:
    t = ctypes.c_double()
    plant._slave.fmi2GetRealStatus(plant._c, 2, ctypes.byref(t))  # fmi2LastSuccessfulTime
    return t.value


@pytest.mark.parametrize("master", ["accumulate", "to_grid"])
def test_importer_stepping_to_a_floating_point_time(plant, master):
    """An importer that steps to a time (OMSimulator: t += h, last step the leftover to the stop time)."""
    u = [0.8, 0.05]
    plant.reset([0, 0, 0, 10, 0, 0, 0])
    ref = CasadiPlant()
    ref.reset([0, 0, 0, 10, 0, 0, 0])
    s, c = plant._slave, plant._c
    s.fmi2SetReal(c, plant._in_vr, 2, (ctypes.c_double * 2)(*u))
    t, k, steps = 0.0, 0, []
    while t < 10.0:
        h = min(0.02, 10.0 - t) if master == "accumulate" else (k + 1) * 0.02 - t
        assert s.fmi2DoStep(c, t, h, 1) == 0
        steps.append(h)
        t += h
        k += 1
        if master == "to_grid" and k == 500:
            break
    if master == "accumulate":
        assert len(steps) == 501 and 0 < steps[-1] < 1e-12  # the leftover, a no-op
        assert s.fmi2DoStep(c, t, 1e-14, 1) == 0  # and another one
    assert _time(plant) == 10.0  # on the grid: 500 whole steps
    for _ in range(500):
        x_ref = ref.step(u)
    np.testing.assert_array_equal(plant._read(), x_ref)


def test_whole_multiples_advance_that_many_steps(plant, lap):
    x0, U, X = lap
    plant.reset(x0)
    plant._set_named({"a_req": 0.0, "delta_dot": 0.0})
    assert plant._slave.fmi2DoStep(plant._c, 0.0, 0.1 * (1 + 3e-10), 1) == 0  # 5 steps, within rounding
    assert _time(plant) == 5 * 0.02
    assert plant._slave.fmi2DoStep(plant._c, 0.1 + 1e-15, 0.06, 1) == 0  # 3 more; point within rounding
    assert _time(plant) == 8 * 0.02


def test_declared_ranges_are_what_the_fmu_accepts(fmu, plant):
    md = read_model_description(str(fmu))
    ranged = [v for v in md.modelVariables if v.causality in ("input", "parameter")]
    assert len(ranged) == 2 + 18 + 7 + 10  # inputs, vehicle, initial states, perturbation (delay, lag, noise, a0)
    for v in ranged:
        assert v.min is not None and v.max is not None, v.name
        lo, hi, start = float(v.min), float(v.max), float(v.start)
        assert lo <= start <= hi, v.name
    by = {v.name: v for v in ranged}
    assert float(by["m"].min) > 0 and float(by["v0"].min) == 0.0 and float(by["E_f"].max) == 1.0
    s, c = plant._slave, plant._c
    plant._call(s.fmi2Reset, c)
    plant._stepping = False
    for name, value in (("v0", -5.0), ("v0", 1e9), ("E_f", 5.0), ("m", 0.0), ("a_req", -51.0)):
        vr = (ctypes.c_uint * 1)(_vr(plant, name))
        with pytest.raises(FMICallException) as exc:
            s.fmi2SetReal(c, vr, 1, (ctypes.c_double * 1)(value))
        assert exc.value.status == 3, name
        msg = plant.log[-1][1]
        assert msg.startswith("fmi2SetReal: " + name + " [") and f"= {value:.10g} is outside its range" in msg
    # each bound itself is accepted
    for v in ranged:
        vr = (ctypes.c_uint * 1)(v.valueReference)
        for b in (v.min, v.max):
            assert s.fmi2SetReal(c, vr, 1, (ctypes.c_double * 1)(float(b))) == 0, v.name


def test_variant_declares_ranges_in_its_own_units(variant_fmu):
    v = {x.name: x for x in read_model_description(str(variant_fmu)).modelVariables}
    assert (float(v["speed_fwd_kmh_0"].min), float(v["speed_fwd_kmh_0"].max)) == (0.0, pytest.approx(360.0))
    # lateral speed positive to the right: the SI range [-50, 50] m/s, sign and factor applied
    assert float(v["speed_right_kmh_0"].min) == pytest.approx(-180.0) and float(v["speed_right_kmh_0"].start) == 0.0


def test_vehicle_outside_the_declared_range_is_a_build_error():
    from wmpc_fmi.export.fmu import fmu_spec

    with pytest.raises(ConfigError, match=r"parameters\.m: start value 50\.0 \(from vehicle 'edgar'\) is outside"):
        fmu_spec(load_vehicle_params().replace(m=50.0))


def test_braking_from_rest_stops_instead_of_reversing(plant):
    """a_req = -50 from standstill (and from 5 m/s): the FMU, like the in-process plant, stops at v_lon = 0."""
    for v0 in (0.0, 5.0):
        plant.reset([0, 0, 0, v0, 0, 0, 0])
        ref = CasadiPlant()
        ref.reset([0, 0, 0, v0, 0, 0, 0])
        X = np.array([plant.step([-50.0, 0.0]) for _ in range(40)])  # 0.8 s
        Xr = np.array([ref.step([-50.0, 0.0]).copy() for _ in range(40)])
        np.testing.assert_array_equal(X, Xr)
        assert X[:, 3].min() == 0.0 and X[-1, 3] == 0.0
        assert np.all(np.diff(X[:, 0]) >= 0)  # never rolls back
    x = [plant.step([2.0, 0.0]) for _ in range(50)][-1]  # and drives off again
    assert x[3] == pytest.approx(1.92, abs=0.05)


def test_output_cannot_be_set(plant):
    vr = (ctypes.c_uint * 1)(_vr(plant, "v_lon"))
    with pytest.raises(FMICallException):
        plant._slave.fmi2SetReal(plant._c, vr, 1, (ctypes.c_double * 1)(1.0))
    assert "not an input or parameter" in plant.log[-1][1]


# ---------------------------------------------------------------- mappings


def test_mapping_lists_every_problem(fmu, tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("inputs:\n  a: {name: a_req}\n"  # delta_dot unmapped
                   "outputs:\n  x: {name: x}\n  y: {name: nope}\n  psi: {name: psi}\n  v_lon: {name: v_lon}\n"
                   "  v_lat: {name: v_lat}\n  r: {name: r, scale: 0}\n"  # delta unmapped, bad scale
                   "initial:\n  x: {name: x0}\n  y: {name: y0}\n  psi: {name: psi0}\n  v_lon: {name: v0}\n")
    with pytest.raises(ConfigError) as exc:
        PlantMapping.load(bad)
    msg = str(exc.value)
    assert "inputs.delta_dot: required signal is not mapped" in msg
    assert "outputs.delta: required signal is not mapped" in msg
    assert "outputs.r.scale" in msg and str(bad) in msg


def test_mapping_names_missing_variables(fmu):
    with pytest.raises(ConfigError) as exc:
        FmuPlant(fmu, MAPS / "kmh_deg.yaml")  # the variant's mapping on the SI FMU
    msg = str(exc.value)
    assert "variable 'accel_cmd' is not in VehiclePlant.fmu" in msg
    assert "variable 'pos_east' is not in VehiclePlant.fmu" in msg


def test_mapping_checks_causality(fmu):
    m = {"inputs": {"a": "x", "delta_dot": "delta_dot"},
         "outputs": {k: k for k in ("x", "y", "psi", "v_lon", "v_lat", "r", "delta")},
         "initial": {"x": "x0", "y": "y0", "psi": "psi0", "v_lon": "v0"}}
    with pytest.raises(ConfigError, match="inputs.a: variable 'x' has causality 'output'"):
        FmuPlant(fmu, PlantMapping.from_dict(m))


LOG_AFTER_COLLECTED_PLANT = r"""
import gc, math, sys
from fmpy import read_model_description, extract
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave
from wmpc_fmi.sim.fmu_plant import FmuPlant

path = sys.argv[1]
for _ in range(3):  # plants made and collected: each one used to re-point fmpy's logger proxy at its own callback
    p = FmuPlant(path)
    p.close()
    del p
    gc.collect()
md = read_model_description(path)
s = FMU2Slave(guid=md.guid, unzipDirectory=extract(path), modelIdentifier=md.coSimulation.modelIdentifier,
              instanceName="other")
s.instantiate()  # fmpy's default callbacks, through its logger proxy, as simulate_fmu and fmpy.ssp use them
vr = {v.name: v.valueReference for v in md.modelVariables}
try:
    s.setReal([vr["m"]], [math.nan])  # the FMU logs why it refuses the value
except FMICallException:
    pass
s.freeInstance()
print("ok")
"""


def test_fmpy_default_logging_survives_collected_plants(fmu):
    """fmpy's logger proxy has one process-wide target; a collected FmuPlant must not leave it dangling (it did:
    the next FMU in the process that logged through fmpy's default callbacks crashed, e.g. in ``fmpy.ssp``)."""
    import subprocess
    import sys

    res = subprocess.run([sys.executable, "-c", LOG_AFTER_COLLECTED_PLANT, str(fmu)], capture_output=True, text=True,
                         timeout=120)
    assert res.returncode == 0 and res.stdout.strip().endswith("ok"), res.stderr[-2000:]
