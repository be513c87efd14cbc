"""Real circuits of the public racetrack database (../shared/data; skipped without): the expert set under the
paper loop completes every centre line and raceline from its start line within the 2 m corridor. The
spread-start matrix is `pytest -m slow` (docs/mobo.md lists where it still leaves the corridor)."""

import numpy as np
import pytest

from wmpc_fmi.mpc.ocp import THETA_EXPERT
from wmpc_fmi.mpc.rti import RtiController
from wmpc_fmi.sim import CasadiPlant, ClosedLoop, StopRule
from wmpc_fmi.track import load_track, shared_data_dir

DATA = shared_data_dir()
FILES = (sorted((DATA / "tracks" / "racetrack-database" / "tracks").glob("*.csv"))
         + sorted((DATA / "tracks" / "racetrack-database" / "racelines").glob("*.csv"))) if DATA else []
pytestmark = pytest.mark.skipif(not FILES, reason="needs ../shared/data/tracks/racetrack-database")
USAGE = {"usage_lat": 0.9, "usage_lon": 0.9}  # the paper loop's margin below the g-g-v limits


def _drive(ctrl, path, start, seconds):
    ref = load_track(path, **USAGE)
    loop = ClosedLoop(ref, ctrl, CasadiPlant())
    loop.reset(start * ref.n_points // 9)
    log = loop.run(loop.profile.n_steps(seconds, 0.02), stop=StopRule(max_lat_dev=2.0))
    return log


def test_every_circuit_from_its_start_line():
    bad = []
    with RtiController(theta=THETA_EXPERT, profile="paper") as c:
        for f in FILES:
            log = _drive(c, f, 0, 30.0)
            if log.stopped_early or np.any(log.status > 1):
                bad.append(f"{f.parent.name}/{f.stem}: left after {log.t[-1]:.2f} s")
    assert not bad, bad


@pytest.mark.slow
@pytest.mark.parametrize("start", range(1, 9))
def test_every_circuit_from_spread_starts(start):
    bad = []
    with RtiController(theta=THETA_EXPERT, profile="paper") as c:
        for f in FILES:
            log = _drive(c, f, start, 30.0)
            if log.stopped_early or np.any(log.status > 1):
                bad.append(f"{f.parent.name}/{f.stem}: left after {log.t[-1]:.2f} s")
    assert not bad, bad


@pytest.mark.slow
def test_every_circuit_with_every_default_catalog_set():
    """Every set of the shipped catalog, at its certified usage, completes every line from its start line."""
    from wmpc_fmi.rl.switching import default_catalog

    cat = default_catalog()
    opts = cat.track_options or USAGE
    bad = []
    for k, theta in enumerate(cat.theta):
        with RtiController(theta=theta, profile=cat.profile or "paper") as c:
            for f in FILES:
                ref = load_track(f, **opts)
                loop = ClosedLoop(ref, c, CasadiPlant())
                loop.reset(0)
                log = loop.run(loop.profile.n_steps(30.0, 0.02), stop=StopRule(max_lat_dev=2.0))
                if log.stopped_early or np.any(log.status > 1):
                    bad.append(f"set {k} on {f.parent.name}/{f.stem}: left after {log.t[-1]:.2f} s")
    assert not bad, bad
