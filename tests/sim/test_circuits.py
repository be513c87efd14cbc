"""Real circuits of the public racetrack database (../shared/data; skipped without): the expert set under the
paper loop completes every centre line and raceline within the 2 m corridor, from its start line with the
paper's standing start, and from 8 spread starts (`pytest -m slow`) with the mid-track start: the car on the
reference's own motion (`consistent`) and the NMPC's first solve linearised on it (cold plan `reference`).
docs/nmpc.md, "Starts", has the causes of the departures this matrix found and what fixed each."""

import numpy as np
import pytest

from wmpc_fmi.mpc.ocp import THETA_EXPERT
from wmpc_fmi.mpc.rti import RtiController
from wmpc_fmi.sim.starts import USAGE, database_lines, drive_start, line_name
from wmpc_fmi.track import load_track

FILES = database_lines()
pytestmark = pytest.mark.skipif(not FILES, reason="needs ../shared/data/tracks/racetrack-database")
BY_NAME = {line_name(f): f for f in FILES}


def _drive(ctrl, path, k, seconds, mode=None):
    log, row = drive_start(ctrl, load_track(path, usage_lat=USAGE, usage_lon=USAGE), k, start=mode, seconds=seconds)
    return log, row


def _left(run, name):
    log, row = run
    if row["left"]:
        return f"{name}: left after {row['t_end_s']:.2f} s (max |lateral| {row['max_lat_m']:.2f} m)"
    return None


def test_every_circuit_from_its_start_line():
    with RtiController(theta=THETA_EXPERT, profile="paper") as c:
        bad = [_left(_drive(c, f, 0, 30.0), line_name(f)) for f in FILES]
    bad = [b for b in bad if b]
    assert not bad, bad


# (file, spread start k, start mode): each left the corridor before its fix (docs/nmpc.md, "Starts")
FORMER_DEPARTURES = [
    ("racelines/Sochi", 7, "paper"),          # heading wraps in the first window: the cold plan's 2 pi jump
    ("racelines/Catalunya", 8, "paper"),      # the same, mid-corner
    ("racelines/BrandsHatch", 4, "consistent"),  # unwrapped heading 2 pi from the mod-2 pi yaw cost's
    ("tracks/Norisring", 2, "consistent"),    # R = 14 m: cold plan without yaw rate (QPs at MAX_ITER, delta-dot)
]


@pytest.mark.parametrize("name,k,mode", FORMER_DEPARTURES)
def test_former_start_departures(name, k, mode):
    with RtiController(theta=THETA_EXPERT, profile="paper") as c:
        run = _drive(c, BY_NAME[name], k, 4.0, mode)
    assert _left(run, name) is None
    assert not np.any(run[0].status == 1)  # no QP at its iteration limit in the start-up


def test_standing_start_mid_curve_is_not_trackable():
    """The paper's standing start (delta = yaw rate = 0) in Norisring's 14 m hairpin at 8.6 m/s: the steering
    needs 0.5 s at the rate limit, the car runs wide and the g-g circle at 90 % usage leaves too little to
    come back. The mid-track start on the reference's motion stays within 0.5 m."""
    with RtiController(theta=THETA_EXPERT, profile="paper") as c:
        standing = _drive(c, BY_NAME["tracks/Norisring"], 2, 4.0, "paper")[1]
        moving = _drive(c, BY_NAME["tracks/Norisring"], 2, 4.0, "consistent")[1]
    assert standing["left"] and standing["curve"] and standing["startup_rate_limit_steps"] >= 20
    assert not moving["left"] and moving["max_lat_m"] < 0.5 and moving["startup_rate_limit_steps"] == 0


@pytest.mark.slow
@pytest.mark.parametrize("start", range(1, 9))
def test_every_circuit_from_spread_starts(start):
    with RtiController(theta=THETA_EXPERT, profile="paper") as c:
        bad = [_left(_drive(c, f, start, 30.0, "consistent"), line_name(f)) for f in FILES]
    bad = [b for b in bad if b]
    assert not bad, bad


@pytest.mark.slow
def test_every_circuit_with_every_default_catalog_set():
    """Every set of the shipped catalog, at its certified usage, completes every line from its start line."""
    from wmpc_fmi.rl.switching import default_catalog

    cat = default_catalog()
    usage = (cat.track_options or {}).get("usage_lat", USAGE)
    bad = []
    for k, theta in enumerate(cat.theta):
        with RtiController(theta=theta, profile=cat.profile or "paper") as c:
            for f in FILES:
                _, row = drive_start(c, load_track(f, usage_lat=usage, usage_lon=usage), 0, seconds=30.0)
                if row["left"]:
                    bad.append(f"set {k} on {line_name(f)}: left after {row['t_end_s']:.2f} s")
    assert not bad, bad


@pytest.mark.slow
@pytest.mark.parametrize("start", range(1, 9))
def test_every_circuit_with_every_default_catalog_set_from_spread_starts(start):
    """Every set of the shipped catalog, at its certified usage and profile, completes every line from spread
    start ``start`` of 8 with the mid-track start (the car on the reference's motion) within the corridor."""
    from wmpc_fmi.rl.switching import default_catalog

    cat = default_catalog()
    usage = (cat.track_options or {}).get("usage_lat", USAGE)
    refs = [load_track(f, usage_lat=usage, usage_lon=usage) for f in FILES]
    bad = []
    for k, theta in enumerate(cat.theta):
        with RtiController(theta=theta, profile=cat.profile or "paper") as c:
            for f, ref in zip(FILES, refs):
                _, row = drive_start(c, ref, start, start="consistent", seconds=30.0)
                if row["left"]:
                    bad.append(f"set {k} on {line_name(f)} from start {start}: left after {row['t_end_s']:.2f} s "
                               f"(max |lateral| {row['max_lat_m']:.2f} m)")
    assert not bad, bad
