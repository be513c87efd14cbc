"""The closed loop in C gives the same numbers as the Python step loop (it mirrors it)."""

import numpy as np
import pytest

from wmpc_fmi.errors import ConfigError
from wmpc_fmi.mpc.ocp import THETA_EXPERT
from wmpc_fmi.mpc.rti import RtiController
from wmpc_fmi.sim import CasadiPlant, ClosedLoop, StopRule
from wmpc_fmi.track import load_track

FIELDS = ("x", "x_seen", "cmd", "s", "lat_dev", "vel_dev", "v_ref", "gg_ratio", "status", "qp_iter")


@pytest.mark.parametrize("profile", ["paper", "ideal"])
def test_c_loop_equals_python_loop(profile):
    ref = load_track("oval", usage_lat=0.9, usage_lon=0.9)
    logs = {}
    for backend in ("python", "c"):
        with RtiController(theta=THETA_EXPERT, profile=profile) as c:
            loop = ClosedLoop(ref, c, CasadiPlant(), backend=backend)
            assert loop.backend == backend
            loop.reset(40)
            first = loop.run(300)
            second = loop.run(200, theta=[10, 2, 10, 3, 200, 1500, 800])  # continues from where it was
            logs[backend] = (first, second, loop.plant.x.copy(), loop.a, c.n_steps)
    for a, b in zip(logs["python"][:2], logs["c"][:2]):
        for f in FIELDS:
            np.testing.assert_allclose(getattr(a, f), getattr(b, f), rtol=0, atol=1e-12, err_msg=f)
    np.testing.assert_allclose(logs["python"][2], logs["c"][2], rtol=0, atol=1e-12)
    assert logs["python"][3:] == logs["c"][3:]


def test_c_loop_stops_where_the_python_loop_stops():
    ref = load_track("oval")
    out = {}
    for backend in ("python", "c"):
        with RtiController(theta=THETA_EXPERT, profile="paper") as c:
            loop = ClosedLoop(ref, c, CasadiPlant(), backend=backend)
            loop.reset(0)
            out[backend] = loop.run(3000, stop=StopRule(max_lat_dev=0.3, max_gg_ratio=1.02))
    assert out["c"].stopped_early and len(out["c"].t) == len(out["python"].t) < 3000


def test_c_loop_snapshot_restore_replays_exactly():
    ref = load_track("oval", usage_lat=0.9, usage_lon=0.9)
    with RtiController(theta=THETA_EXPERT, profile="paper") as c:
        loop = ClosedLoop(ref, c, CasadiPlant(), backend="c")
        loop.reset(0)
        loop.run(100)
        snap = loop._c.snapshot()
        a = loop.run(50)
        assert loop._c.x[0] != a.x[0, 0]
        loop._c.restore(snap)
        np.testing.assert_array_equal(loop._c.x, a.x[0])  # plant state, acceleration and estimate come back
        assert loop._c.state.n_samples == 100


def test_c_backend_refused_for_other_plants():
    class Plant:
        dt = 0.02
        x = np.zeros(7)

    with RtiController(profile="ideal") as c, pytest.raises(ConfigError, match="backend='c' needs"):
        ClosedLoop(load_track("oval"), c, Plant(), backend="c")
