"""Metrics that see plant-model mismatch: applied g-g against the plant's friction, departure, deviation from nominal."""

import numpy as np
import pytest

from wmpc_fmi.mpc.ocp import THETA_EXPERT
from wmpc_fmi.mpc.rti import RtiController
from wmpc_fmi.sim import CasadiPlant, ClosedLoop
from wmpc_fmi.sim.lap import LapLog
from wmpc_fmi.sim.metrics import applied_gg_ratio, departure, deviation_from_nominal, summarize
from wmpc_fmi.sim.perturb import perturbed_plant
from wmpc_fmi.track import load_track
from wmpc_fmi.vehicle import load_vehicle_params


def _log(s, lat, v=20.0):
    n = len(s)
    x = np.zeros((n, 7))
    x[:, 0], x[:, 3] = s, v
    z = np.zeros(n)
    return LapLog(t=0.02 * np.arange(n), x=x, x_seen=np.zeros((n, 8)), cmd=np.zeros((n, 2)), s=np.asarray(s, float),
                  lat_dev=np.asarray(lat, float), vel_dev=z, v_ref=z + v, gg_ratio=z, solve_ms=z, qp_iter=z.astype(int),
                  status=np.zeros(n, np.int8), group=z.astype(np.int8))


def test_departure_time_place_and_side():
    ref = load_track("oval")
    s = np.linspace(0, 200, 101)
    lat = np.zeros(101)
    lat[60:] = -2.5
    d = departure(_log(s, lat), 2.0, ref)
    assert d["step"] == 60 and d["t_s"] == pytest.approx(1.2) and d["s_m"] == pytest.approx(120) and d["side"] == "right"
    assert "ref_index" in d
    assert departure(_log(s, np.zeros(101))) is None
    assert summarize(_log(s, lat))["departure"]["t_s"] == pytest.approx(1.2)


def test_deviation_from_nominal_compares_at_the_same_arc_length():
    s = np.linspace(0, 100, 51)
    nominal = _log(s, 0.3 * np.sin(s / 10))
    slower = _log(np.linspace(0, 100, 101), 0.3 * np.sin(np.linspace(0, 100, 101) / 10))  # same path, half the speed
    d = deviation_from_nominal(slower, nominal)
    assert d["max_lat_diff_m"] < 0.01 and d["time_diff_s"] == pytest.approx(1.0) and d["compared_m"] == pytest.approx(100)
    off = _log(s, 0.3 * np.sin(s / 10) + 0.2)
    assert deviation_from_nominal(off, nominal)["rms_lat_diff_m"] == pytest.approx(0.2)


def test_applied_gg_scales_with_the_plants_friction():
    v = load_vehicle_params()
    X = np.zeros((1, 7))
    X[0, 3] = 20.0
    D = np.zeros((1, 6))
    D[0, 1] = 0.5 * float(v.ggv.ay_max_at(20.0))
    r1 = applied_gg_ratio(v, X, np.zeros((1, 2)), D, 1.0)
    r2 = applied_gg_ratio(v, X, np.zeros((1, 2)), D, 0.5)
    assert r1[0] == pytest.approx(0.25) and r2[0] == pytest.approx(1.0)


def test_lower_friction_shows_in_the_applied_gg_not_in_the_commanded():
    """The issue's finding: the commanded g-g ratio is the same at every friction; the applied one is not."""
    ref = load_track("oval", usage_lat=0.85, usage_lon=0.85)
    out = {}
    for mu in (1.0, 0.8):
        plant = CasadiPlant() if mu == 1.0 else perturbed_plant({"mu_scale": mu})
        with RtiController(theta=THETA_EXPERT, profile="paper") as c:
            loop = ClosedLoop(ref, c, plant)
            loop.reset(0)
            out[mu] = loop.run(1000)
    assert np.all(np.isfinite(out[0.8].gg_applied)) and np.all(np.isfinite(out[1.0].tyre_usage))
    s0, s1 = summarize(out[1.0]), summarize(out[0.8])
    assert s1["max_gg_applied"] > 1.3 * s0["max_gg_applied"]
    assert abs(s1["max_gg_ratio"] - s0["max_gg_ratio"]) < 0.1 * s0["max_gg_ratio"]
    assert s1["plant_mu_scale"] == 0.8 and s1["max_tyre_usage"]["front"] > s0["max_tyre_usage"]["front"]
