"""The fast RTI NMPC: tracking, weights switching, status and fallbacks, and the reference solver."""

import numpy as np
import pytest

from wmpc_fmi.errors import ParameterError
from wmpc_fmi.mpc.controller import StepStatus
from wmpc_fmi.mpc.ocp import THETA_EXPERT, OcpSpec
from wmpc_fmi.mpc.rti import RtiController
from wmpc_fmi.sim import CasadiPlant, ClosedLoop, StopRule, run_lap
from wmpc_fmi.track import load_track


@pytest.fixture(scope="module")
def oval():
    return load_track("oval")


@pytest.fixture(scope="module")
def ctrl():
    """The mechanisms (fallbacks, windows, reset) are tested on the ideal profile's controller: hard
    bounds make an infeasible QP easy to provoke."""
    c = RtiController(profile="ideal")
    yield c
    c.close()


@pytest.mark.parametrize("profile", ["paper", "ideal"])
def test_tracks_the_oval(oval, profile):
    # the paper's loop lags: like the authors' references (about 10 % slower than the g-g-v limits) it needs
    # a speed profile below the limits; at usage 1.0 it leaves the oval's first curve
    ref = load_track("oval", usage_lat=0.9, usage_lon=0.9) if profile == "paper" else oval
    with RtiController(theta=THETA_EXPERT, profile=profile) as ctrl:
        log = run_lap(ref, ctrl, CasadiPlant(), duration=30.0)
    s = log.summary()
    assert s["profile"] == profile
    assert s["steps"] == (1499 if profile == "paper" else 1500)
    assert s["solver_failures"] == 0
    assert s["max_abs_lat_m"] < 2.0
    assert s["rms_vel_mps"] < 1.5
    assert s["max_gg_ratio"] < 1.05
    assert s["distance_m"] > 0.9 * np.sum(oval.v[:1] * 30.0) * 0.5  # it drives, not stands


def test_weights_change_behaviour_without_rebuild(oval, ctrl):
    loop = ClosedLoop(oval, ctrl, CasadiPlant())
    res = {}
    for name, theta in {"tight": [30, 1, 1, 2, 100, 1000, 1000], "loose": [1, 1, 30, 2, 100, 1000, 1000]}.items():
        loop.reset(100)
        res[name] = loop.run(750, theta=theta).summary()
    # more position weight -> smaller lateral error; more velocity weight -> smaller velocity error
    assert res["tight"]["rms_lat_m"] < res["loose"]["rms_lat_m"]
    assert res["loose"]["rms_vel_mps"] < res["tight"]["rms_vel_mps"]


def test_out_of_bounds_theta_rejected_and_kept(ctrl):
    before = ctrl.theta
    with pytest.raises(ParameterError, match="r_w=1000"):
        ctrl.set_theta([5, 1, 15, 4, 1000, 1000, 1000])
    np.testing.assert_allclose(ctrl.theta, before)


def _running(ref, ctrl):
    """The measured NMPC state after 50 closed-loop steps on ``ref`` and a good step from it."""
    loop = ClosedLoop(ref, ctrl, CasadiPlant())
    loop.reset(0)
    loop.run(50)
    x = np.r_[loop.plant.x, loop.a]
    good = ctrl.step(x)
    assert good.status.ok
    return x, good


def test_nan_state_gives_fallback_not_crash(oval, ctrl):
    x, good = _running(oval, ctrl)
    bad = x.copy()
    bad[3] = np.nan
    rec = ctrl.step(bad)
    assert rec.status == StepStatus.NAN_STATE
    assert np.all(np.isfinite(rec.cmd))
    # the fallback follows the last plan: close to the last good command
    assert abs(rec.cmd[1] - good.cmd[1]) < 0.05
    # and the controller recovers at the next good state
    assert ctrl.step(x).status.ok


def test_infeasible_qp_gives_fallback_not_crash(oval, ctrl):
    """A measured acceleration far above the hard limit cannot be brought back within the jerk bound by
    the first interval: the QP is infeasible. The step must report it and follow the last plan."""
    x, good = _running(oval, ctrl)
    bad = x.copy()
    bad[7] = 30.0  # a [m/s^2], limit +2.5, jerk >= -8 m/s^3
    rec = ctrl.step(bad)
    assert rec.status == StepStatus.QP_FAILED
    assert np.all(np.isfinite(rec.cmd))
    assert abs(rec.cmd[0] - good.cmd[0]) < 0.5 and abs(rec.cmd[1] - good.cmd[1]) < 0.05
    assert ctrl.step(x).status.ok


def test_hard_bounds_option_reshapes_the_qp_at_run_time(oval):
    """Without hard bounds the QP holds no jerk/acceleration bound at all (not one moved far away); turning
    them on with wmpc_set_options re-creates the QP with them, turning them off drops them again, and a
    snapshot taken in one shape restores into the other."""
    import ctypes

    from wmpc_fmi.mpc.rti import WmpcOptions

    with RtiController(OcpSpec(hard_bounds=False), profile=None) as c:
        x, _ = _running(oval, c)
        bad = x.copy()
        bad[7] = 30.0
        snap = c.snapshot()
        assert c.step(bad).status.ok  # no hard bound: only the soft g-g circle holds the acceleration
        opts = WmpcOptions.from_spec(c.spec)
        opts.hard_bounds = 1
        assert c.lib.wmpc_set_options(c._ctx, ctypes.byref(opts)) == 0
        assert c.step(x).status.ok
        assert c.step(bad).status == StepStatus.QP_FAILED  # the hard jerk bound is in the QP now
        assert c.step(x).status.ok
        _, us = c.plan()
        assert np.all(us[:, 0] >= -8.0 - 1e-6) and np.all(us[:, 0] <= 6.0 + 1e-6)
        c.restore(snap)  # back to the snapshot's options and QP shape
        got = WmpcOptions()
        c.lib.wmpc_get_options(c._ctx, ctypes.byref(got))
        assert got.hard_bounds == 0
        assert c.step(bad).status.ok
        assert c.lib.wmpc_set_options(c._ctx, ctypes.byref(opts)) == 0
        opts.hard_bounds = 0
        assert c.lib.wmpc_set_options(c._ctx, ctypes.byref(opts)) == 0
        assert c.step(x).status.ok and c.step(bad).status.ok


def test_safe_stop_after_long_outage(oval, ctrl):
    loop = ClosedLoop(oval, ctrl, CasadiPlant())
    loop.reset(0)
    loop.run(20)
    bad = np.full(8, np.nan)
    statuses = [ctrl.step(bad) for _ in range(200)]
    assert statuses[0].status == StepStatus.NAN_STATE
    last = statuses[-1]
    assert last.status == StepStatus.SAFE_STOP
    # braking; past the last plan the steering follows the reference's curvature (the oval's straight here)
    assert last.cmd[0] == pytest.approx(-3.0) and abs(last.cmd[1]) < 1e-9


def test_no_reference_status():
    c = RtiController()
    rec = c.step(np.array([0, 0, 0, 10, 0, 0, 0, 0.0]))
    assert rec.status == StepStatus.NO_REFERENCE
    assert np.all(np.isfinite(rec.cmd))
    c.close()


def test_open_reference_end_is_flagged():
    from wmpc_fmi.track import reference_from_path

    s = np.linspace(0, 300, 301)
    ref = reference_from_path(s, np.zeros_like(s), name="line", closed=False)
    c = RtiController()
    loop = ClosedLoop(ref, c, CasadiPlant())
    loop.reset(0)
    log = loop.run(5000)
    # the run stops once the horizon (v Tp ahead) passes the end of the reference
    assert log.t[-1] < 100
    assert log.s[-1] > 300 - 37.5 * 3.04 - 10
    c.close()


def test_window_is_time_resampled(oval, ctrl):
    ctrl.set_reference(oval)
    ctrl.reset()
    x = np.r_[oval.x[0], oval.y[0], oval.psi[0], oval.v[0], 0, 0, 0, 0]
    w = ctrl.reference_window(x)
    assert w.shape == (39, 4)
    step = np.hypot(np.diff(w[:, 0]), np.diff(w[:, 1]))
    # consecutive nodes are Ts apart in time: distance = v * Ts
    np.testing.assert_allclose(step, 0.5 * (w[:-1, 3] + w[1:, 3]) * 0.08, rtol=0.05)


def test_reference_solver_agrees_with_rti(oval):
    from wmpc_fmi.mpc.reference import ReferenceController

    results = {}
    for cls in (RtiController, ReferenceController):
        with cls(OcpSpec(), theta=THETA_EXPERT) as c:
            loop = ClosedLoop(oval, c, CasadiPlant())
            loop.reset(50, x0=None)
            results[cls.__name__] = loop.run(100, stop=StopRule(max_lat_dev=2.0))
    a, b = results["RtiController"], results["ReferenceController"]
    assert np.max(np.abs(a.lat_dev - b.lat_dev)) < 0.02
    assert np.max(np.abs(a.vel_dev - b.vel_dev)) < 0.05


@pytest.mark.parametrize("profile", ["paper", "ideal"])
def test_reset_forgets_the_previous_run(oval, profile):
    """After reset, a run is bit-identical to the same run on a fresh controller (HPIPM's warm start and
    iterates included): MOBO evaluations and RL episodes must not depend on what ran before."""
    th_a, th_b = [20, 3, 5, 1, 100, 600, 1800], list(THETA_EXPERT)
    with RtiController(theta=th_b, profile=profile) as fresh:
        want = run_lap(oval, fresh, CasadiPlant(), duration=8.0)
    with RtiController(theta=th_a, profile=profile) as used:
        run_lap(oval, used, CasadiPlant(), duration=8.0, start_index=200)
        used.set_theta(th_b)
        got = run_lap(oval, used, CasadiPlant(), duration=8.0)
    np.testing.assert_array_equal(got.x, want.x)


@pytest.mark.parametrize("profile", ["paper", "ideal"])
def test_reset_recovers_a_failed_controller(profile):
    """A run from a wild state (yaw rate 3 rad/s, v_lat 8 m/s, steering at full lock) ends in failures and
    the safe stop; after reset the same controller drives a normal lap exactly as a fresh one does (an
    ECU cannot be recreated)."""
    mb = load_track("oval", usage_lat=0.9, usage_lon=0.9)
    with RtiController(theta=THETA_EXPERT, profile=profile) as fresh:
        want = run_lap(mb, fresh, CasadiPlant(), duration=6.0)
    with RtiController(theta=THETA_EXPERT, profile=profile) as used:
        loop = ClosedLoop(mb, used, CasadiPlant())
        wild = np.r_[mb.x[0], mb.y[0], mb.psi[0], 30.0, 8.0, 3.0, 0.6, 0.0]
        loop.reset(x0=wild)
        bad = loop.run(600)
        assert np.any(bad.status != StepStatus.OK) and np.max(np.abs(bad.lat_dev)) > 2.0  # the wild run did fail
        got = run_lap(mb, used, CasadiPlant(), duration=6.0)
    np.testing.assert_array_equal(got.x, want.x)
    np.testing.assert_array_equal(got.cmd, want.cmd)


def test_cold_start_options_of_reset():
    """reset(cold_plan=..., warm_up_iterations=...) sets the first solve after it and no later one: a plain
    reset() afterwards drives exactly as a fresh controller; bad values are refused by name."""
    oval = load_track("oval", usage_lat=0.9, usage_lon=0.9)
    i = int(np.argmax(np.abs(oval.kappa)))  # mid-curve: yaw rate and steering of the reference far from 0
    with RtiController(theta=THETA_EXPERT, profile="paper") as fresh:
        loop = ClosedLoop(oval, fresh, CasadiPlant())
        loop.reset(i, start="consistent", cold_plan="measured")
        measured = loop.run(1)
        loop.reset(i, start="consistent")  # the consistent start's default cold plan is the reference's motion
        on_ref = loop.run(1)
        loop.reset(i, start="consistent", cold_plan="reference", warm_up_iterations=1)
        one = loop.run(1)
        loop.reset(0)
        want = loop.run(300)
    assert not np.array_equal(measured.cmd, on_ref.cmd) and not np.array_equal(on_ref.cmd, one.cmd)
    assert one.qp_iter[0] < on_ref.qp_iter[0]  # one SQP iteration against the default five
    with RtiController(theta=THETA_EXPERT, profile="paper") as used:
        loop = ClosedLoop(oval, used, CasadiPlant())
        loop.reset(i, start="consistent", cold_plan="reference", warm_up_iterations=20)
        loop.run(50)
        loop.reset(0)
        got = loop.run(300)
        np.testing.assert_array_equal(got.cmd, want.cmd)
        for bad, match in (({"cold_plan": "warm"}, "cold_plan='warm'"), ({"warm_up_iterations": 0}, "warm_up_iterations=0"),
                           ({"warm_up_iterations": 101}, "1..100"), ({"warm_up_iterations": 2.5}, "2.5")):
            with pytest.raises(ParameterError, match=match):
                used.reset(**bad)


def test_max_iter_iterate_never_drives():
    """With a QP iteration limit of 1 nothing converges: the command then comes from the last converged
    plan (never from an unconverged iterate) and a run of such steps ends in the safe stop."""
    import dataclasses

    from wmpc_fmi.mpc.profile import IDEAL

    oval = load_track("oval")
    with RtiController(theta=THETA_EXPERT, profile="ideal") as good:
        loop = ClosedLoop(oval, good, CasadiPlant())
        loop.reset(0)
        loop.run(50)
        xs, _ = good.plan()
    spec = dataclasses.replace(IDEAL.ocp_spec(), qp_iter_max=1)
    with RtiController(spec, theta=THETA_EXPERT) as c:
        loop = ClosedLoop(oval, c, CasadiPlant())
        loop.reset(0)
        log = loop.run(200)
    st = log.status
    assert np.all(st[st != StepStatus.OK] >= StepStatus.MAX_ITER)
    assert StepStatus.SAFE_STOP in st  # no converged plan for long: the documented safe stop
    assert np.all(np.abs(log.cmd[:, 1]) <= 0.322 + 1e-12)


@pytest.mark.parametrize("profile", ["paper", "ideal"])
@pytest.mark.parametrize("where, lead, settle, pose_known, bound", [
    ("top speed", 150, 150, True, 1.0), ("curve entry", 20, 150, True, 1.0), ("mid-corner", -60, 150, True, 1.0),
    ("curve entry, pose unknown", 20, 50, False, 2.0),
    # stopping from 29-30 m/s outlasts the 3 s plan: past it the steering follows the reference's curvature by
    # distance (holding the steering instead ended 6.7 / 11.2 m off; docs/sil.md)
    ("before the curve, pose unknown", 80, 50, False, 5.0)])
def test_requested_safe_stop_ends_on_the_path(profile, where, lead, settle, pose_known, bound):
    """The latched safe stop brakes to standstill; with the pose known it steers for the reference (pure
    pursuit on the window), without it along the last converged plan by distance, then holds."""
    ref = load_track("oval", usage_lat=0.9, usage_lon=0.9)
    i_curve = int(np.flatnonzero(np.abs(ref.kappa) > 0.005)[0])
    with RtiController(theta=THETA_EXPERT, profile=profile) as c:
        loop = ClosedLoop(ref, c, CasadiPlant())
        loop.reset(i_curve - lead - 4 * settle if pose_known else i_curve - lead)
        loop.run(settle)
        c.request_safe_stop(pose_known=pose_known)
        log = loop.run(900)
        assert np.all(log.status == StepStatus.SAFE_STOP)
        stopped = np.flatnonzero(log.x[:, 3] < 0.1)
        assert len(stopped), "the car did not stop"
        k = int(stopped[0])
        assert np.all(np.diff(log.x[: k + 1, 3]) <= 1e-9)  # braking all the way
        assert np.max(np.abs(log.lat_dev[: k + 1])) < bound, where
        loop.reset(0)  # resets the controller, which clears the latch
        assert np.all(loop.run(5).status == StepStatus.OK)
