"""Loop profiles: each of the authors' closed-loop conditions against hand-computed cases."""

import dataclasses

import numpy as np
import pytest

from wmpc_fmi.errors import ConfigError
from wmpc_fmi.mpc.ocp import THETA_EXPERT
from wmpc_fmi.mpc.profile import IDEAL, PAPER, LoopProfile, MovingAverageEstimator, get_profile
from wmpc_fmi.mpc.rti import RtiController
from wmpc_fmi.sim import CasadiPlant, ClosedLoop
from wmpc_fmi.sim.lap import nearest_point_deviation, start_state
from wmpc_fmi.track import load_track
from wmpc_fmi.track.reference import build_reference

TWO_PI = 2 * np.pi


def circle(n=60, radius=40.0, v=10.0, phase=0.0):
    """A closed circle, counter-clockwise: heading runs through 0/2pi once a lap."""
    ang = phase + np.arange(n) * TWO_PI / n
    x, y = radius * np.cos(ang), radius * np.sin(ang)
    ds = 2 * radius * np.sin(np.pi / n)
    s = ds * np.arange(n)
    psi = np.unwrap(ang + np.pi / 2 + np.pi / n)  # chord direction from point i to i + 1
    return build_reference("circle", s, x, y, psi, np.full(n, 1 / radius), closed=True, length=ds * n,
                           vehicle=None, v=np.full(n, v))


def planner_oracle(ref, i0, n_nodes=39, tp=3.04):
    """The authors' planner emulator written out plainly: indices and node values (x, y, v, yaw in [0, 2pi))."""
    px = np.append(ref.x, ref.x[0])
    py = np.append(ref.y, ref.y[0])
    pv = np.append(ref.v, ref.v[0])
    pyaw = np.mod(np.append(ref.psi, ref.psi[0]), TWO_PI)
    idx, t = [i0], 0.0
    while t <= tp:
        nxt = idx[-1] + 1 if idx[-1] + 1 < len(px) else 0
        idx.append(nxt)
        t += np.hypot(px[idx[-1]] - px[idx[-2]], py[idx[-1]] - py[idx[-2]]) / pv[idx[-1]]
    pos = np.linspace(0, len(idx) - 1, n_nodes)
    yaw = pyaw[idx]
    if np.any(np.abs(np.diff(yaw)) > np.deg2rad(250)):
        w = np.mod(np.interp(pos, np.arange(len(idx)), np.unwrap(yaw)), TWO_PI)
    else:
        w = np.interp(pos, np.arange(len(idx)), yaw)
    return idx, np.column_stack([np.interp(pos, np.arange(len(idx)), a[idx]) for a in (px, py)] +
                                [w, np.interp(pos, np.arange(len(idx)), pv[idx])])


@pytest.fixture(scope="module")
def paper_ctrl():
    c = RtiController(theta=THETA_EXPERT, profile="paper")
    yield c
    c.close()


# ---------------------------------------------------------------- the object


def test_presets_and_bad_values():
    assert get_profile("paper") is PAPER and get_profile("ideal") is IDEAL and get_profile(None) is PAPER
    with pytest.raises(ConfigError, match="unknown loop profile 'fast'.*paper, ideal"):
        get_profile("fast")
    with pytest.raises(ConfigError, match="window='spline'.*planner"):
        LoopProfile("mine", window="spline")
    with pytest.raises(ConfigError, match="estimator_windows"):
        LoopProfile("mine", estimator_windows=(1, 2))
    with pytest.raises(ConfigError, match="unknown condition.*windw"):
        LoopProfile.from_dict({"windw": "planner"})
    # round trip through a summary/config mapping
    assert LoopProfile.from_dict(PAPER.to_dict()) == PAPER


def test_integrator_is_a_condition_and_keys_the_profile(caplog):
    """The integrator (method and steps) is a controller condition: it goes into the OcpSpec, the profile's
    digest in the evaluation version changes with it, and a record made before it was a condition (``rk4_steps``, RK4 only)
    still loads as what it was."""
    old = PAPER.to_dict()
    del old["integrator"], old["integrator_steps"]
    old["rk4_steps"] = 3
    with caplog.at_level("WARNING"):
        before = LoopProfile.from_dict(old, where="catalog.json")
    assert "catalog.json: profile 'paper' as recorded differs from today's 'paper': integrator 'rk4' (today 'rk2'), " \
           "integrator_steps 3 (today 2)" in caplog.text
    assert (before.integrator, before.integrator_steps) == ("rk4", 3)
    assert before.ocp_spec().substeps == 3 and before.ocp_spec().integrator == "rk4"
    from wmpc_fmi.sim.version import profile_digest

    assert profile_digest(before) != profile_digest(PAPER)  # the evaluation version re-keys
    assert PAPER.mismatch(before.ocp_spec()) == ["integrator: controller 'rk4', profile 'rk2'",
                                                 "substeps: controller 3, profile 2"]
    with pytest.raises(ConfigError, match="integrator='euler'"):
        LoopProfile("mine", integrator="euler")


def test_profile_sets_the_controller_conditions_and_a_mismatch_is_refused(paper_ctrl):
    spec = paper_ctrl.spec
    assert (spec.window, spec.command, spec.yaw_cost, spec.hessian, spec.shift, spec.hard_bounds,
            spec.brake_limit, spec.integrator, spec.substeps) == ("planner", "node1", "mod2pi", "gn", False, False, 3.5,
                                                                  "rk2", 2)
    with pytest.raises(ConfigError, match="loop profile 'ideal' but the controller was built for profile 'paper'"):
        ClosedLoop(load_track("oval"), paper_ctrl, CasadiPlant(), profile="ideal")


def test_step_count():
    assert PAPER.n_steps(110.0, 0.02) == 5499  # the authors' logs
    assert IDEAL.n_steps(110.0, 0.02) == 5500
    with pytest.raises(ConfigError, match="duration -5"):
        PAPER.n_steps(-5, 0.02)


# ---------------------------------------------------------------- state estimation


def test_moving_average_start_up_by_hand():
    est = MovingAverageEstimator((1, 1, 4, 2, 2, 3, 4, 2))
    x0 = np.arange(8.0)
    np.testing.assert_array_equal(est.reset(x0), x0)  # the first solve sees the initial state as it is
    s1, s2, s3 = np.full(8, 10.0), np.full(8, 20.0), np.full(8, 60.0)
    np.testing.assert_array_equal(est.update(s1), s1)  # one sample: every mean is that sample
    e2 = est.update(s2)
    np.testing.assert_allclose(e2, [20, 20, 15, 15, 15, 15, 15, 15])  # fewer samples than the window
    e3 = est.update(s3)
    np.testing.assert_allclose(e3, [60, 60, 30, 40, 40, 30, 30, 40])
    e4 = est.update(np.full(8, 10.0))
    np.testing.assert_allclose(e4, [10, 10, 25, 35, 35, 30, 25, 35])


def test_the_controller_sees_the_estimate_not_the_plant(paper_ctrl):
    """In the paper loop the NMPC's state is the moving average of the plant states after each step
    (with the applied acceleration); the plant itself integrates its own state."""
    loop = ClosedLoop(load_track("oval", usage_lat=0.9, usage_lon=0.9), paper_ctrl, CasadiPlant())
    loop.reset(0)
    log = loop.run(6)
    seen = log.x_seen
    samples = np.column_stack([np.vstack([log.x[1:], loop.plant.x]), log.cmd[:, 0]])  # after steps 0..5
    want = MovingAverageEstimator(PAPER.estimator_windows)
    np.testing.assert_array_equal(seen[0], want.reset(np.append(log.x[0], 0.0)))
    for k in range(5):
        np.testing.assert_allclose(seen[k + 1], want.update(samples[k]), rtol=0, atol=1e-12)
    assert not np.allclose(seen[3][2], log.x[3][2])  # yaw is averaged over 4 samples: it lags


# ---------------------------------------------------------------- the planner window


@pytest.mark.parametrize("start", [3, 57])
def test_planner_window_by_hand_and_across_the_seam(paper_ctrl, start):
    """Nearest point, points while their time sums to <= Tp (the closing point a repeat of point 0), 39
    nodes uniform in point index; yaw in [0, 2pi), interpolated unwrapped where the window wraps."""
    ref = circle()
    paper_ctrl.set_reference(ref)
    paper_ctrl.reset()
    x = np.r_[ref.x[start] + 0.1, ref.y[start] - 0.05, ref.psi[start], 10.0, 0, 0, 0, 0]
    got = paper_ctrl.reference_window(x)
    idx, want = planner_oracle(ref, start)
    if start == 57:
        assert 60 in idx and idx[idx.index(60) + 1] == 0  # passes the closing point, then wraps
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)
    assert np.all((got[:, 2] >= 0) & (got[:, 2] < TWO_PI))


def test_planner_window_nodes_follow_the_points_not_time(paper_ctrl):
    """Where the points are unevenly spaced the nodes are too (uniform in index, not in time)."""
    n = 400
    s = np.cumsum(np.r_[0, np.where(np.arange(n - 1) % 2 == 0, 1.0, 3.0)])
    ref = build_reference("line", s, s, np.zeros(n), np.zeros(n), np.zeros(n), closed=False, length=s[-1],
                          vehicle=None, v=np.full(n, 20.0))
    paper_ctrl.set_reference(ref)
    paper_ctrl.reset()
    w = paper_ctrl.reference_window(np.r_[0.2, 0, 0, 20, 0, 0, 0, 0])
    assert w[0, 0] == 0.0  # node 0 is the nearest point itself, not the projection
    pos = np.linspace(0, 31, 39)  # 32 points: 2 m average spacing, 62 m > 20 m/s * 3.04 s
    np.testing.assert_allclose(w[:, 0], np.interp(pos, np.arange(32), s[:32]), atol=1e-9)


# ---------------------------------------------------------------- command timing, yaw cost, metric, start


def test_node1_command_is_the_planned_acceleration_one_node_ahead(paper_ctrl):
    ref = load_track("oval", usage_lat=0.9, usage_lon=0.9)
    loop = ClosedLoop(ref, paper_ctrl, CasadiPlant())
    loop.reset(10)
    loop.run(30)
    rec = paper_ctrl.step(np.r_[loop.plant.x, loop.a])
    xs, _ = paper_ctrl.plan()
    assert rec.cmd[0] == np.clip(xs[1, 7], -3.5, 2.5)  # within the actuator range
    with RtiController(theta=THETA_EXPERT, profile="ideal") as ideal:
        ClosedLoop(ref, ideal, CasadiPlant()).reset(10)
        x = np.r_[loop.plant.x, 0.3]
        rec = ideal.step(x)
        _, us = ideal.plan()
        assert rec.cmd[0] == pytest.approx(0.3 + 0.02 * us[0, 0], abs=1e-12)


def test_yaw_cost_mod_2pi_across_the_seam(paper_ctrl):
    """A lap on the circle takes the heading through 2pi: the yaw reference stays in [0, 2pi) while the
    state's yaw keeps counting, and the car still follows the circle."""
    ref = circle(n=120, radius=60.0, v=12.0)
    loop = ClosedLoop(ref, paper_ctrl, CasadiPlant())
    loop.reset(0)
    log = loop.run(int(ref.length / 12.0 / 0.02) + 100)
    assert log.x[-1, 2] > TWO_PI + np.pi / 2  # the continuous yaw passed 2pi
    assert np.max(np.abs(log.lat_dev)) < 0.5
    assert log.summary()["solver_failures"] == 0


def test_nearest_point_metric_by_hand():
    ref = circle()
    x = np.array([ref.x[5], ref.y[5] + 1.0, 0.0, 11.0, 0, 0, 0])  # 1 m north of point 5, heading east
    lat, vel = nearest_point_deviation(ref, 5, x)
    assert lat == pytest.approx(1.0) and vel == pytest.approx(1.0)  # left of the point: positive
    x[2] = np.pi / 2  # heading north: the offset is straight behind, no lateral part
    lat, _ = nearest_point_deviation(ref, 5, x)
    assert lat == pytest.approx(0.0, abs=1e-12)


def test_start_states():
    ref = load_track("oval")
    i = 300
    p = start_state(ref, i, "paper")
    np.testing.assert_allclose(p, [ref.x[i], ref.y[i], ref.psi[i] % TWO_PI, ref.v[i], 0, 0, 0, 0])
    c = start_state(ref, i, "consistent")
    # the heading in [0, 2pi) as the paper start's (the mod-2pi yaw cost's reference lies there): an unwrapped
    # one 2 pi k away made the first QPs turn the car (docs/nmpc.md, "Starts")
    turned = dataclasses.replace(ref, psi=np.asarray(ref.psi) - 2 * TWO_PI)  # the same path, headings 4 pi lower
    assert start_state(turned, i, "consistent")[2] == pytest.approx(p[2], abs=1e-9)
    np.testing.assert_allclose(c[:5], p[:5])
    assert c[5] == pytest.approx(ref.v[i] * ref.kappa[i]) and c[7] == pytest.approx(ref.a[i])
    assert c[6] == pytest.approx(np.arctan(ref.kappa[i] * (1.484 + 1.644)))
    with pytest.raises(ConfigError, match="start index 999999 is not a point"):
        start_state(ref, 999999, "paper")
