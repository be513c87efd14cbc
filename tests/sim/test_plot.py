"""The lap figure: the g-g panel reads against the limit the ratio checks."""

import numpy as np
import pytest

from wmpc_fmi.sim.lap import LapLog
from wmpc_fmi.sim.plot import gg_points, plot_lap
from wmpc_fmi.track import load_track
from wmpc_fmi.vehicle import gg_ratio, load_vehicle_params


def _log(n=400, seed=0):
    """A LapLog of random speeds, yaw rates and accelerations, braking and accelerating."""
    veh = load_vehicle_params()
    rng = np.random.default_rng(seed)
    x = np.zeros((n, 7))
    x[:, 3] = rng.uniform(2.0, 37.5, n)
    x[:, 5] = rng.uniform(-0.3, 0.3, n)
    cmd = np.column_stack((rng.uniform(-4.5, 3.0, n), np.zeros(n)))
    z = np.zeros(n)
    return LapLog(t=0.02 * np.arange(n), x=x, x_seen=np.column_stack((x, cmd[:, 0])), cmd=cmd, s=z, lat_dev=z, vel_dev=z, v_ref=x[:, 3], gg_ratio=gg_ratio(
        veh, x[:, 3], x[:, 5], cmd[:, 0]), solve_ms=z, qp_iter=z.astype(int), status=z.astype(np.int8),
        group=z.astype(np.int8)), veh


def test_gg_points_distance_is_the_ratio():
    log, veh = _log()
    gx, gy = gg_points(log, veh)
    np.testing.assert_allclose(gx**2 + gy**2, log.gg_ratio, rtol=1e-12)
    inside = log.gg_ratio <= 1.0
    assert inside.any() and (~inside).any()
    assert np.all(np.hypot(gx, gy)[inside] <= 1.0) and np.all(np.hypot(gx, gy)[~inside] > 1.0)


def test_braking_at_the_limit_lies_on_the_circle():
    """Braking at |a_x,min(v)| is ratio 1 and on the unit circle (it read 1.4-1.5 against a_x,max before)."""
    veh = load_vehicle_params()
    log, _ = _log(n=2)
    log.x[:, 3] = (5.0, 30.0)
    log.x[:, 5] = 0.0
    log.cmd[:, 0] = veh.ggv.ax_min_at(log.x[:, 3])
    log.gg_ratio = gg_ratio(veh, log.x[:, 3], log.x[:, 5], log.cmd[:, 0])
    gx, gy = gg_points(log, veh)
    np.testing.assert_allclose(gy, -1.0)
    assert log.gg_ratio == pytest.approx([1.0, 1.0])


def test_a_profile_with_a_constant_braking_limit_is_drawn_with_it():
    """The paper loop judges braking against a constant 3.5 m/s^2: its points read against that."""
    from wmpc_fmi.sim.plot import brake_limit_of

    veh = load_vehicle_params()
    log, _ = _log()
    log.gg_ratio = gg_ratio(veh, log.x[:, 3], log.x[:, 5], log.cmd[:, 0], 3.5)
    log.meta = {"profile": "paper", "profile_conditions": {"brake_limit": 3.5}}
    assert brake_limit_of(log) == 3.5
    gx, gy = gg_points(log, veh, brake_limit_of(log))
    np.testing.assert_allclose(gx**2 + gy**2, log.gg_ratio, rtol=1e-12)


def test_a_real_lap_reads_against_its_own_ratio(tmp_path):
    from wmpc_fmi.mpc.rti import RtiController
    from wmpc_fmi.sim import CasadiPlant, run_lap
    from wmpc_fmi.sim.plot import brake_limit_of

    ref = load_track("tech")
    with RtiController() as c:
        log = run_lap(ref, c, CasadiPlant(), duration=12.0)
    assert (log.cmd[:, 0] < 0).any()  # it braked
    gx, gy = gg_points(log, load_vehicle_params(), brake_limit_of(log))
    np.testing.assert_allclose(gx**2 + gy**2, log.gg_ratio, rtol=1e-9)
    plot_lap(log, ref, tmp_path / "tech.png")


def test_plot_lap_writes_the_figure(tmp_path):
    log, _ = _log()
    path = plot_lap(log, load_track("oval"), tmp_path / "lap.png", title="synthetic")
    assert path.stat().st_size > 10_000 and path.read_bytes()[:4] == b"\x89PNG"
