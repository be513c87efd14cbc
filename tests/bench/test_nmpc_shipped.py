"""The shipped-controller benchmark compares the right two controllers: the default profile's and a919305's."""

import numpy as np

from wmpc_fmi.bench import nmpc as B
from wmpc_fmi.mpc.profile import get_profile
from wmpc_fmi.mpc.rti import RtiController
from wmpc_fmi.sim import CasadiPlant, run_lap
from wmpc_fmi.track import load_track


def test_baseline_is_the_a919305_formulation_and_both_drive():
    ref = load_track("oval", usage_lat=0.9, usage_lon=0.9)
    with B.baseline_controller() as old, RtiController(theta=B._shipped_theta()) as new:
        s = old.spec
        assert (s.integrator, s.substeps, s.jacobians, s.qp_x0, s.qp_free_bounds, s.qp_warm_start, s.qp_tol,
                s.qp_cond_n2) == ("rk4", 3, "unrolled", "bounds", "far", 1, 1e-4, 10)
        # the default profile's loop conditions around the old controller (its own integrator)
        assert old.profile.mismatch(old.spec) == [] and old.profile.estimator_windows == get_profile(None).estimator_windows
        assert new.profile == get_profile(None) and new.spec.digest() != old.spec.digest()
        np.testing.assert_array_equal(old.theta, new.theta)
        logs = [run_lap(ref, c, CasadiPlant(), duration=5.0) for c in (old, new)]
    for log in logs:
        s = log.summary()
        assert s["solver_failures"] == 0 and s["max_abs_lat_m"] < 1.0
    # the two formulations solve the same OCP: 5 s from a standing start (the start-up dominates) to 10 %;
    # full laps of the 26 sets within 1.5 % (docs/nmpc.md, bench nmpc shipped)
    a, b = (log.summary()["rms_lat_m"] for log in logs)
    assert abs(a - b) <= 0.1 * max(a, b)
    st = B._stats([1.0, 2.0, 3.0])
    assert st["median"] == 2.0 and st["max"] == 3.0 and 2.9 < st["p99"] < 3.0
