"""The closed loop's friction estimate takes its stretches as one sequence: every pair of consecutive measured
states counts, as in the package's C estimator (wmpc_friction.c, fed every step)."""

import numpy as np

from wmpc_fmi.mpc.assumptions import ControllerAssumptions, FrictionEstimator
from wmpc_fmi.mpc.ocp import THETA_EXPERT
from wmpc_fmi.mpc.rti import RtiController
from wmpc_fmi.sim import ClosedLoop
from wmpc_fmi.sim.perturb import Perturbation, perturbed_plant
from wmpc_fmi.track import load_track


def test_stretches_give_the_samples_of_the_whole_run():
    ref = load_track("oval", usage_lat=0.9, usage_lon=0.9)
    with RtiController(theta=THETA_EXPERT, profile="paper") as c:
        plant = perturbed_plant(Perturbation(mu_f_scale=0.7, mu_r_scale=0.7))
        loop = ClosedLoop(ref, c, plant, assume=ControllerAssumptions(estimate_friction=True, friction_prior=1.0))
        loop.reset(330)  # in the curve
        log = loop.run(95)  # 10 stretches of 10 steps, the last one of 5
        est = loop._friction
    whole = FrictionEstimator(c.spec.vehicle)
    whole.update(log.x_seen, log.cmd)
    assert est.samples == whole.samples > 60  # the oval's curve: cornering nearly all along
    np.testing.assert_allclose(est.cost, whole.cost, rtol=1e-12)
    split = FrictionEstimator(c.spec.vehicle)  # and a stretch of one state, and an empty one, change nothing
    for a, b in ((0, 37), (37, 38), (38, 38), (38, 95)):
        split.update(log.x_seen[a:b], log.cmd[a:b])
    assert split.samples == whole.samples
    np.testing.assert_allclose(split.cost, whole.cost, rtol=1e-12)
    split.reset()
    split.update(log.x_seen[50:], log.cmd[50:])  # after a reset the previous stretch is forgotten
    part = FrictionEstimator(c.spec.vehicle)
    part.update(log.x_seen[50:], log.cmd[50:])
    assert split.samples == part.samples
