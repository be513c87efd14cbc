"""Injected QP failures (the driver's test hook) at top speed and mid-corner under the paper loop with the expert
set: a short burst is bridged by the last converged plan and the controller takes over again; a long one ends in
the latched safe stop, at rest within the corridor. The numbers are those of ``python -m wmpc_fmi.sim.faults``
(docs/nmpc.md, "Injected QP failures")."""

import numpy as np
import pytest

from wmpc_fmi.errors import ParameterError, WmpcError
from wmpc_fmi.mpc.codegen import max_fallback
from wmpc_fmi.mpc.controller import StepStatus
from wmpc_fmi.mpc.ocp import THETA_EXPERT
from wmpc_fmi.mpc.rti import RtiController
from wmpc_fmi.sim import CasadiPlant, ClosedLoop
from wmpc_fmi.sim.faults import CALM_RATE, SITES, qp_failure_burst
from wmpc_fmi.track import load_track

FIELDS = ("x", "x_seen", "cmd", "s", "lat_dev", "vel_dev", "v_ref", "gg_ratio", "status", "qp_iter")


@pytest.fixture(scope="module")
def ctrl():
    with RtiController(theta=THETA_EXPERT, profile="paper") as c:
        yield c


@pytest.fixture(scope="module")
def oval():
    return load_track("oval", usage_lat=0.9, usage_lon=0.9)  # the paper loop's lag needs the 10 % margin


@pytest.fixture(scope="module", params=["oval", "monteblanco"])
def ref(request, oval):
    if request.param == "oval":
        return oval
    try:
        return load_track("monteblanco")
    except WmpcError as exc:
        pytest.skip(f"monteblanco not available: {exc}")


def test_injected_failures_take_the_fallback_then_the_qp_resumes(ctrl, oval):
    loop = ClosedLoop(oval, ctrl, CasadiPlant())
    loop.reset(100)
    assert np.all(loop.run(20).status == StepStatus.OK)
    ctrl.inject_qp_failures(3)
    log = loop.run(6)
    assert list(log.status[:3]) == [StepStatus.QP_FAILED] * 3 and np.all(log.qp_iter[:3] == 0)  # no QP solved
    assert np.all(log.status[3:] <= StepStatus.MAX_ITER)
    ctrl.inject_qp_failures(50)
    ctrl.inject_qp_failures(0)  # replaces: cancelled
    assert np.all(loop.run(3).status <= StepStatus.MAX_ITER)
    ctrl.inject_qp_failures(50)
    loop.reset(100)  # reset clears it
    assert np.all(loop.run(3).status == StepStatus.OK)
    for bad in (-1, 1.5, True, 2**31, "3"):
        with pytest.raises(ParameterError, match="inject_qp_failures"):
            ctrl.inject_qp_failures(bad)


def test_injection_acts_in_the_c_loop_as_in_the_python_loop(oval):
    """Requested before ClosedLoop.run, it holds in the C loop (it lives in the driver's context): same numbers."""
    logs = {}
    for backend in ("python", "c"):
        with RtiController(theta=THETA_EXPERT, profile="paper") as c:
            loop = ClosedLoop(oval, c, CasadiPlant(), backend=backend)
            loop.reset(40)
            first = loop.run(100)
            c.inject_qp_failures(90)  # past WMPC_MAX_FALLBACK: the plan, then the latched safe stop
            second = loop.run(150)
            logs[backend] = (first, second, c.n_failed, max_fallback(c.spec))
    for a, b in zip(logs["python"][:2], logs["c"][:2]):
        for f in FIELDS:
            np.testing.assert_allclose(getattr(a, f), getattr(b, f), rtol=0, atol=1e-12, err_msg=f)
    assert logs["python"][2:] == logs["c"][2:]
    st, n_fb = logs["c"][1].status, logs["c"][3]
    assert np.all(st[:n_fb] == StepStatus.QP_FAILED) and np.all(st[n_fb:] == StepStatus.SAFE_STOP)  # latched


@pytest.mark.parametrize("k", [5, 40, 200])
@pytest.mark.parametrize("site", SITES)
def test_burst_stays_in_the_corridor(ref, ctrl, site, k):
    r = qp_failure_burst(ref, ctrl, site, k)
    lim = ctrl.spec.vehicle.limits
    n_fb = max_fallback(ctrl.spec)
    # the burst began at the site
    if site == "top speed":
        assert r.v_injected >= 0.9 * ref.v[r.index]  # the paper loop runs ~5 % under the reference peak
    else:
        assert ref.group[r.index_injected] == 1
    assert r.statuses_ok, f"statuses {np.unique(r.log.status)}"  # QP_FAILED, then SAFE_STOP to the end
    assert r.max_dist <= r.corridor, r.line()
    assert lim.a_min - 1e-12 <= r.a_range[0] and r.a_range[1] <= lim.a_max + 1e-12
    assert r.delta_dot_max_cmd <= lim.delta_dot_max + 1e-12 and r.delta_max <= lim.delta_max + 1e-9
    assert r.fallback_delta_dot_max <= r.plan_delta_dot_max + 1e-12  # never steers harder than the plan
    if k <= n_fb:
        assert r.safe_stop_step is None
        assert r.recovered_s is not None and r.recovered_s <= 3.0, r.line()
        assert r.max_excess <= 0.2, r.line()
    else:
        assert r.safe_stop_step == n_fb
        assert r.rest_step is not None, r.line()
        assert r.rest_dist <= r.corridor and r.end_dist <= r.corridor
        a, v = r.log.cmd[n_fb:r.rest_step + 1, 0], r.log.x[n_fb:r.rest_step + 1, 3]
        assert np.all(np.diff(a) <= 1e-12)  # from the plan's acceleration down at the jerk limit, never easing
        assert np.all(np.diff(v[np.flatnonzero(a <= 0)[0]:]) <= 1e-9)  # then braking all the way
        assert r.stop_fast_steps <= 10, f"safe stop steering above {CALM_RATE} rad/s on {r.stop_fast_steps} steps"


#: set 8 of the shipped 17-set catalog (its default), on the oval at the catalog's track usage 0.85: with it a first
#: solve from a car at rest against the 24 m/s reference diverges (docs/vecu.md, "FMI 2.0 at signal level")
THETA_SSP = (1.0, 0.0, 30.0, 0.33960740750530316, 85.17928872668206, 834.137927067492, 500.0)
OK, MAX_ITER, FAILED = StepStatus.OK, StepStatus.MAX_ITER, StepStatus.QP_FAILED


@pytest.mark.parametrize("warm_up,start", [(None, [MAX_ITER, OK, OK, OK, OK]),
                                           (3, [OK, MAX_ITER, FAILED, FAILED, OK])])
def test_a_plan_the_qp_keeps_failing_at_is_replaced_from_the_measurement(warm_up, start):
    """The SSP 1.0 loop's first step (fmpy's Jacobi master hands the controller zeros: a car at rest), then the real
    car at 24 m/s, each command one step late. Before, every QP failed to the safe stop: from the first step with the
    cold start's five iterations (they diverged, the plan's speeds to 1e3 m/s, the fifth QP failed), from the third
    with three (the second step's QP stopped at its iteration limit, and the QPs after it failed at that iterate for
    good). Now the cold start stops at a QP that did not converge and starts again from the next measurement while
    no plan has converged, WMPC_REINIT_AFTER = 2 failed QPs in a row do the same, and a failed QP leaves nothing
    in HPIPM's memory for the next one: the NMPC drives on."""
    from wmpc_fmi.sim.lap import start_state

    ref = load_track("oval", usage_lat=0.85, usage_lon=0.85)
    x8 = start_state(ref, 0, "paper")
    plant = CasadiPlant()
    plant.reset(x8[:7])
    with RtiController(theta=THETA_SSP, profile="paper") as c:
        c.set_reference(ref)
        c.reset(warm_up_iterations=warm_up)
        st, late = [], np.zeros(2)
        for k in range(150):
            rec = c.step(np.zeros(8) if k == 0 else np.append(plant.x, late[0]))
            st.append(rec.status)
            plant.step(late)  # the command of step k reaches the plant at step k + 1
            late = rec.cmd
    assert st[:5] == start and all(s == OK for s in st[5:]), st[:10]
    assert plant.x[3] > 20.0  # driving on, not braking to the safe stop
