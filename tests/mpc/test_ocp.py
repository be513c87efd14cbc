import numpy as np
import pytest

from wmpc_fmi.errors import ParameterError
from wmpc_fmi.mpc.ocp import THETA_BOUNDS, THETA_EXPERT, OcpSpec, gg_constraint, parse_theta, validate_theta
from wmpc_fmi.vehicle import gg_ratio, load_vehicle_params


def test_expert_theta_inside_bounds():
    validate_theta(THETA_EXPERT)


@pytest.mark.parametrize(
    "theta, match",
    [
        ([1, 2, 3], "expected 7 values"),
        ([0.5, 1, 10, 1, 100, 1000, 1000], r"q_xy=0.5 outside \[1, 30\]"),
        ([5, 1, 10, 1, 500, 1000, 1000], r"r_w=500 outside \[20, 400\]"),
        ([5, 1, 10, 1, 100, float("nan"), 1000], "L1=nan is not finite"),
    ],
)
def test_bad_theta_is_named(theta, match):
    with pytest.raises(ParameterError, match=match):
        validate_theta(theta)


def test_parse_theta_cli_string():
    th = parse_theta("5,1,15,4,300,1000,1000")
    np.testing.assert_allclose(th, THETA_EXPERT)
    with pytest.raises(ParameterError, match="--theta"):
        parse_theta("5,1,x")


def test_bounds_are_the_papers():
    assert THETA_BOUNDS.shape == (7, 2)
    assert THETA_BOUNDS[4].tolist() == [20, 400]


def test_gg_constraint_matches_metric_and_brakes_on_ax_min():
    spec = OcpSpec()
    g = gg_constraint(spec)
    veh = load_vehicle_params()
    for v, r, a in [(20.0, 0.2, 1.0), (20.0, 0.1, -3.0), (8.0, 0.5, 2.0)]:
        x = np.array([0, 0, 0, v, 0, r, 0, a])
        h, jh, jphi = (np.asarray(o) for o in g(x))
        assert h.item() == pytest.approx(float(gg_ratio(veh, v, r, a)), rel=1e-12)
        # GGN: gradient of h = 2 phi' Jphi
        phi = np.array([a / (veh.ggv.ax_max_at(v) if a >= 0 else -veh.ggv.ax_min_at(v)), v * r / veh.ggv.ay_max_at(v)])
        np.testing.assert_allclose(jh.ravel(), 2 * phi @ jphi, rtol=1e-9, atol=1e-12)
    # braking at the table's a_x,min is exactly on the circle when driving straight
    assert float(gg_ratio(veh, 20.0, 0.0, -3.5)) == pytest.approx(1.0)


@pytest.mark.parametrize("integrator, steps", [("rk4", 3), ("rk4", 1), ("rk2", 2)])
def test_sensitivity_jacobians_equal_the_unrolled_integrators(integrator, steps):
    """The Jacobians propagated stage by stage are the derivative of the discrete map itself: equal to
    ca.jacobian of the unrolled steps (RK4: the plant's own rk4; RK2: the explicit midpoint written out)."""
    import casadi as ca

    from wmpc_fmi.mpc.ocp import NU, NX, discrete_dynamics
    from wmpc_fmi.vehicle import prediction_ode
    from wmpc_fmi.vehicle.model import rk4

    spec = OcpSpec(substeps=steps, integrator=integrator)
    f = prediction_ode(spec.vehicle)
    x, u = ca.SX.sym("x", NX), ca.SX.sym("u", NU)
    if integrator == "rk4":
        xn = rk4(lambda x_, u_, _p: f(x_, u_), x, u, None, spec.Ts, steps)
    else:
        xn, h = x, spec.Ts / steps
        for _ in range(steps):
            xn = xn + h * f(xn + h / 2 * f(xn, u), u)
    ref = ca.Function("ref", [x, u], [xn, ca.jacobian(xn, x), ca.jacobian(xn, u)])
    disc = discrete_dynamics(spec)
    assert disc.n_instructions() < ref.n_instructions()
    rng = np.random.default_rng(1)
    for v in (3.0, 15.0, 37.0):
        xv = np.array([10.0, -4.0, 0.7, v, 0.4, 0.3, 0.05, 1.2]) + 0.05 * rng.normal(size=NX)
        uv = rng.normal(size=NU)
        for got, want in zip(disc(xv, uv), ref(xv, uv)):
            got, want = np.array(got), np.array(want)
            assert np.max(np.abs(got - want)) <= 1e-13 * max(1.0, np.max(np.abs(want)))
    with pytest.raises(ParameterError, match="integrator"):
        OcpSpec(integrator="euler")
