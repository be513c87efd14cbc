"""The environment: checkers, observation contents, termination, bad input."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from wmpc_fmi.errors import ConfigError
from wmpc_fmi.rl import ENV_ID, EnvOptions, ObservationOptions, PolicyError, WmpcEnv
from wmpc_fmi.rl.reward import normalise


def _rms(a):
    return float(np.sqrt(np.mean(np.square(a))))


def test_gymnasium_checker(oval_env):
    from gymnasium.utils.env_checker import check_env

    check_env(oval_env, skip_render_check=True)


def test_sb3_checker(small_catalog):
    from stable_baselines3.common.env_checker import check_env

    env = WmpcEnv(EnvOptions(tracks=("oval",), episode_length=4), small_catalog)
    check_env(env, warn=True)
    env.close()


def test_registered_id():
    env = gym.make(ENV_ID, options=EnvOptions(tracks=("oval",), episode_length=2))
    assert isinstance(env.unwrapped, WmpcEnv)
    env.close()


def test_spaces_and_layout(oval_env, small_catalog):
    assert oval_env.action_space.n == len(small_catalog)
    assert oval_env.observation_space.shape == (3 + 2 * 10,)
    obs, info = oval_env.reset(seed=3)
    assert obs.dtype == np.float32 and oval_env.observation_space.contains(obs)
    assert obs[1] == 0.0 and obs[2] == 0.0  # no interval driven yet


def test_observation_holds_the_interval_just_driven(oval_env):
    """The authors read the deviations one step before they were written; ours are of the last interval."""
    opts = oval_env.options
    oval_env.reset(seed=0, options={"start_index": 100})
    seen = []
    for a in (0, 3, 1, 2):
        obs, reward, term, trunc, info = oval_env.step(a)
        log = oval_env.last_log
        lat, vel = _rms(log.lat_dev), _rms(log.vel_dev)
        assert len(log.s) == opts.steps_per_switch
        assert obs[1] == pytest.approx(normalise(lat, opts.reward.lat_bounds), rel=1e-5, abs=1e-7)
        assert obs[2] == pytest.approx(normalise(vel, opts.reward.vel_bounds), rel=1e-5, abs=1e-7)
        assert info["interval"].rms_lat == pytest.approx(lat)
        assert info["interval"].action == a
        assert obs[0] == pytest.approx(oval_env._plant.x[3] / opts.observation.v_max, rel=1e-5)
        seen.append((obs[1], obs[2]))
    # the values change from interval to interval (not a constant such as the mid value)
    assert len({round(float(v), 6) for v, _ in seen}) > 1
    assert len({round(float(v), 6) for _, v in seen}) > 1


def test_preview_is_sampled_in_time(small_catalog):
    env = WmpcEnv(EnvOptions(tracks=("tech",), observation=ObservationOptions(n_preview=5)), small_catalog)
    ref = env.references[0]
    prev = env._previews[0]
    i = 200
    v, r = prev.sample(ref.s[i])
    assert v[0] == pytest.approx(ref.v[i], rel=1e-6)
    # the distance to the last sample is the integral of v over the 3.04 s horizon
    t = prev._t
    t_end = np.interp(ref.s[i], prev._s, t) + 3.04
    s_end = np.interp(t_end, t, prev._s)
    assert s_end - ref.s[i] == pytest.approx(3.04 * np.mean(ref.v[i:i + 60]), rel=0.15)
    assert r[0] == pytest.approx(ref.yaw_rate[i], abs=1e-6)


def test_terminates_past_the_lateral_limit(small_catalog):
    env = WmpcEnv(EnvOptions(tracks=("oval",), max_lat_dev=0.005, episode_length=50), small_catalog)
    env.reset(seed=0, options={"start_index": 300})
    for _ in range(10):
        obs, r, term, trunc, info = env.step(0)
        if term:
            break
    assert term and not trunc
    assert info["interval"].max_abs_lat > 0.005
    assert env.observation_space.contains(obs)
    env.close()


def test_truncates_after_episode_length(small_catalog):
    env = WmpcEnv(EnvOptions(tracks=("oval",), episode_length=2), small_catalog)
    env.reset(seed=0)
    assert env.step(1)[3] is False
    _, _, term, trunc, _ = env.step(1)
    assert trunc and not term
    env.close()


def test_reset_is_deterministic(oval_env):
    a = oval_env.reset(seed=7)[0], oval_env.step(2)[:2]
    b = oval_env.reset(seed=7)[0], oval_env.step(2)[:2]
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1][0], b[1][0])
    assert a[1][1] == b[1][1]


def test_bad_action(oval_env):
    oval_env.reset(seed=0)
    with pytest.raises(PolicyError, match="valid 0..3"):
        oval_env.step(4)
    with pytest.raises(PolicyError, match="one integer"):
        oval_env.step(1.5)


def test_bad_options(small_catalog):
    with pytest.raises(ConfigError, match="switching_time"):
        EnvOptions(switching_time=0.031)
    with pytest.raises(ConfigError, match="cannot load track"):
        WmpcEnv(EnvOptions(tracks=("no_such_track",)), small_catalog)
    env = WmpcEnv(EnvOptions(tracks=("oval",)), small_catalog)
    with pytest.raises(ConfigError, match="not one of"):
        env.reset(options={"track": "tech"})


def test_warns_when_the_profile_differs_from_the_catalogs_certification(small_catalog, caplog):
    import dataclasses

    cat = dataclasses.replace(small_catalog, provenance={"certification": {"track_options": {"usage_lat": 0.85,
                                                                                            "usage_lon": 0.85}}})
    with caplog.at_level("WARNING", logger="wmpc_fmi.rl.env"):
        WmpcEnv(EnvOptions(tracks=("oval",)), cat)
    assert not caplog.records
    with caplog.at_level("WARNING", logger="wmpc_fmi.rl.env"):
        WmpcEnv(EnvOptions(tracks=("oval",), usage_lat=1.0, usage_lon=1.0), cat)
    assert "certified at" in caplog.text


def test_start_option_places_the_car_on_the_paths_motion(small_catalog):
    """``env.start: consistent`` starts on the path's yaw rate and steering; the profile's ``paper`` start
    stands (yaw rate 0); an unknown start is refused naming the field."""
    from wmpc_fmi.sim.lap import start_state

    for start, moving in (("consistent", True), ("paper", False)):
        env = WmpcEnv(EnvOptions(tracks=("oval",), episode_length=2, start=start, profile="paper"), small_catalog)
        ref = env.references[0]
        idx = int(np.argmax(np.abs(ref.kappa)))  # on the oval's curve
        env.reset(seed=0, options={"start_index": idx})
        x = env._plant.x
        expect = start_state(ref, idx, start)
        assert np.allclose(x[:7], expect[:7]), start
        assert (abs(x[5]) > 1e-3) == moving
        env.close()
    with pytest.raises(ConfigError, match="start='standing'"):
        EnvOptions(start="standing")


def test_snapshot_restore_replays_every_action_exactly(small_catalog):
    """From one snapshot each set gives the same interval as a straight run from that state, bit for bit, and
    the episode carries on from a restored branch as if it had never left it; stale snapshots are refused."""
    env = WmpcEnv(EnvOptions(tracks=("oval",), episode_length=8, start="consistent"), small_catalog)
    env.reset(seed=0, options={"start_index": 40})
    env.step(0)
    snap = env.snapshot()
    branches = {}
    for a in range(len(small_catalog)):
        env.restore(snap)
        obs, r, *_ = env.step(a)
        lat = env.last_log.lat_dev.copy()
        obs2, r2, *_ = env.step(1)
        branches[a] = (obs, r, lat, obs2, r2)
    # a fresh episode driven straight through 0, 2, 1 equals the branch a = 2
    env.reset(seed=0, options={"start_index": 40})
    env.step(0)
    obs, r, *_ = env.step(2)
    lat = env.last_log.lat_dev.copy()
    obs2, r2, *_ = env.step(1)
    b = branches[2]
    assert r == b[1] and r2 == b[4]
    assert np.array_equal(obs, b[0]) and np.array_equal(obs2, b[3]) and np.array_equal(lat, b[2])
    assert len({round(v[1], 12) for v in branches.values()}) > 1  # the sets do differ
    with pytest.raises(RuntimeError, match="another episode"):
        env.restore(snap)
    env.close()


def test_controller_restore_refuses_a_foreign_snapshot():
    from wmpc_fmi.errors import SolverError
    from wmpc_fmi.mpc.rti import RtiController
    from wmpc_fmi.track import load_track

    ref = load_track("oval")
    c1, c2 = RtiController(), RtiController()
    for c in (c1, c2):
        c.set_reference(ref)
    snap = c1.snapshot()
    with pytest.raises(SolverError, match="not a snapshot"):
        c2.restore(snap)
    with pytest.raises(SolverError, match="not a snapshot"):
        c1.restore(snap[:-8])
    c1.set_reference(ref)  # a new reference invalidates earlier snapshots
    with pytest.raises(SolverError, match="not a snapshot"):
        c1.restore(snap)
    c1.restore(c1.snapshot())
    c1.close(), c2.close()


def test_env_drives_a_perturbed_plant(small_catalog):
    from wmpc_fmi.sim.perturb import PerturbedPlant

    out = {}
    for name, pert in (("nominal", None), ("delayed", {"delay_s": 0.1, "noise": {"pos_m": 0.05, "seed": 2}})):
        env = WmpcEnv(EnvOptions(tracks=("oval",), episode_length=4, random_start=False), small_catalog, perturb=pert)
        env.reset(seed=0)
        env.step(0)
        out[name] = (env.last_log.lat_dev.copy(), env._plant, env._loop.backend)
        env.close()
    assert isinstance(out["delayed"][1], PerturbedPlant) and out["delayed"][2] == "c"
    assert not np.allclose(out["nominal"][0], out["delayed"][0])
