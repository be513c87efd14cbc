import numpy as np
import pytest

from wmpc_fmi.errors import ConfigError
from wmpc_fmi.vehicle import (
    gg_ratio,
    gg_ratio_expr,
    load_vehicle_params,
    param_vector,
    plant_step_function,
    prediction_ode,
)


@pytest.fixture(scope="module")
def p():
    return load_vehicle_params()


def test_tyre_peaks_match_design(p):
    # DESIGN.md: D_f = 1.2 F_z,f and D_r = 2.1 F_z,r; the authors' files give 15591.4 N and 24629.5 N
    assert p.chassis.F_zf * p.tyre.mu_f == pytest.approx(15591.427, rel=1e-5)
    assert p.chassis.F_zr * p.tyre.mu_r == pytest.approx(24629.523, rel=1e-5)


def test_straight_line_drag_decelerates(p):
    step = plant_step_function()
    x = np.array([0, 0, 0, 30.0, 0, 0, 0])
    xn = np.asarray(step(x, [0, 0], param_vector(p))[0]).ravel()
    drag = 0.5 * 1.225 * 2.9 * 0.35 * 30**2 / 2520 + 0.01 * 9.81
    assert (30 - xn[3]) / 0.02 == pytest.approx(drag, rel=1e-3)
    assert xn[0] == pytest.approx(0.6, rel=1e-2) and abs(xn[1]) < 1e-12


def test_steady_cornering_turns_left_for_positive_delta(p):
    step = plant_step_function()
    x = np.array([0, 0, 0, 15.0, 0, 0, 0.05])
    for _ in range(200):
        x = np.asarray(step(x, [0.1, 0], param_vector(p))[0]).ravel()
    assert x[5] > 0.1 and x[1] > 0


def test_plant_stops_at_standstill_instead_of_reversing(p):
    step = plant_step_function()
    P = param_vector(p)
    for v0, a in ((0.0, -50.0), (5.0, -50.0), (0.3, -3.5), (0.0, 0.0)):
        x = np.array([0, 0, 0.4, v0, 0, 0, 0.0])
        X = []
        for _ in range(40):
            x = np.asarray(step(x, [a, 0.0], P)[0]).ravel()
            X.append(x)
        X = np.array(X)
        assert X[:, 3].min() == 0.0 and X[-1, 3] == 0.0, (v0, a)
        assert np.all(np.diff(X[:, 0]) >= 0) and np.all(np.diff(X[:, 1]) >= 0)  # heading 0.4 rad: never rolls back
    for _ in range(50):  # a drive force moves it off again
        x = np.asarray(step(x, [2.0, 0.0], P)[0]).ravel()
    assert 1.8 < x[3] < 2.0


def test_prediction_model_keeps_no_standstill_switch(p):
    """The NMPC's model is smooth through v = 0 (the switch is the plant's only)."""
    f = prediction_ode(p)
    xdot = np.asarray(f([0, 0, 0, 0.0, 0, 0, 0, -3.0], [0.0, 0.0])).ravel()
    assert xdot[3] == pytest.approx(-3.0)


def test_prediction_model_matches_plant_dynamics(p):
    f = prediction_ode(p)
    from wmpc_fmi.vehicle import plant_ode_function

    g = plant_ode_function()
    x8 = np.array([1, 2, 0.3, 20, 0.5, 0.2, 0.03, 1.0])
    a = np.asarray(f(x8, [2.0, 0.1])).ravel()
    b = np.asarray(g(x8[:7], [x8[7], 0.1], param_vector(p))).ravel()
    np.testing.assert_allclose(a[:7], b, rtol=1e-12)
    assert a[7] == 2.0


def test_gg_ratio_expr_matches_numeric(p):
    import casadi as ca

    v, r, a = ca.SX.sym("v"), ca.SX.sym("r"), ca.SX.sym("a")
    fn = ca.Function("g", [v, r, a], [gg_ratio_expr(p, v, r, a)])
    for vv in (5.0, 11.5, 20.0, 40.0):
        assert float(fn(vv, 0.2, 1.0)) == pytest.approx(float(gg_ratio(p, vv, 0.2, 1.0)), rel=1e-12)


def test_bad_vehicle_file_is_named(tmp_path):
    f = tmp_path / "veh.yaml"
    f.write_text("chassis: {m: -1}\n")
    with pytest.raises(ConfigError, match="veh.yaml"):
        load_vehicle_params(f)


def test_replace_rejects_unknown(p):
    assert p.replace(m=3000.0).chassis.m == 3000.0
    with pytest.raises(ConfigError, match="unknown vehicle parameter"):
        p.replace(mass=3000.0)
