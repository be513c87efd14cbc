"""Fitted Q-iteration: every set tried per state, resume, the fit's targets, export and evaluation."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from wmpc_fmi.errors import ConfigError
from wmpc_fmi.mpc.catalog import Catalog
from wmpc_fmi.rl import EnvOptions, ObservationOptions, RewardOptions, WmpcEnv
from wmpc_fmi.rl.config import TrainConfig
from wmpc_fmi.rl.fqi import DATA_FILE, POLICY_FILE, FqiOptions, Transitions, collect, fit, run
from wmpc_fmi.rl.observation import Normalisation
from wmpc_fmi.rl.policy import load_policy
from wmpc_fmi.rl.q_policy import QPolicy


def test_collect_tries_every_set_from_each_state(small_catalog):
    """Each row holds every set's outcome from that state: the row's reward of set a equals driving set a
    from a fresh episode placed the same way (the first state of an episode)."""
    opts = EnvOptions(tracks=("oval",), episode_length=3, start="consistent")
    env = WmpcEnv(opts, small_catalog)
    data = collect(env, FqiOptions(states=4, explore=0.0, seed=5), progress=False)
    assert data.obs.shape == (4, opts.observation.size)
    assert data.reward.shape == (4, len(small_catalog)) and data.next_obs.shape == (4, 4, opts.observation.size)
    assert np.all(np.ptp(data.reward, axis=1) > 0)  # the sets differ from one state
    # first state: the episode's start, reproduced with the same seed sequence
    rng = np.random.default_rng([5, 0])  # episode 0's own generator
    obs0, info = env.reset(seed=int(rng.integers(2**31)))
    assert np.array_equal(obs0, data.obs[0])
    for a in range(len(small_catalog)):
        env.reset(seed=None, options={"track": info["track"], "start_index": info["start_index"]})
        o2, r, *_ = env.step(a)
        assert r == data.reward[0, a] and np.array_equal(o2, data.next_obs[0, a])
    # explore = 0: the episode carries on along the one-step best branch
    assert np.array_equal(data.obs[1], data.next_obs[0, int(np.argmax(data.reward[0]))])
    env.close()


def _same_data(a: Transitions, b: Transitions) -> None:
    for k in ("obs", "reward", "next_obs", "terminated", "episode"):
        np.testing.assert_array_equal(getattr(a, k), getattr(b, k), err_msg=k)
    assert a.episodes_done == b.episodes_done


def test_collection_on_workers_gives_the_serial_data_and_resumes(small_catalog, tmp_path):
    """Episodes split over 2 local worker processes (mobo.executor.map_calls) give the data of one process
    with the same seed, bit for bit; a collection cut short and resumed gives the data collected at once."""
    opts = EnvOptions(tracks=("oval",), episode_length=3, start="consistent")
    env = WmpcEnv(opts, small_catalog)
    fo = FqiOptions(states=8, explore=0.5, seed=3, checkpoint_every=2)
    serial = collect(env, fo, progress=False)
    assert serial.n_states == 8 and list(serial.episode) == [0, 0, 0, 1, 1, 1, 2, 2]
    assert serial.episodes_done == 2  # episode 2 was cut at the 8th state
    parallel = collect(env, fo, progress=False, workers=2, out_dir=tmp_path)
    _same_data(serial, parallel)
    _same_data(parallel, Transitions.load(tmp_path / DATA_FILE))
    # resume: the first 4 states (episode 1 cut after one state), then on to 8
    first = collect(env, dataclasses.replace(fo, states=4), progress=False)
    assert first.episodes_done == 1 and first.n_states == 4
    _same_data(serial, collect(env, fo, data=first, progress=False))
    assert serial.head(4).episodes_done == 1 and serial.head(6).episodes_done == 2
    env.close()
    legacy = Transitions(serial.obs, serial.reward, serial.next_obs, serial.terminated)
    with pytest.raises(ConfigError, match="per-episode seeds"):
        collect(env, fo, data=legacy, progress=False)


def test_fit_regresses_the_bellman_targets():
    """A toy MDP whose best next state is known: with gamma 0 the greedy action is the one-step best, with
    gamma > 0 the Q network prefers the action that leads to the rewarding state."""
    rng = np.random.default_rng(0)
    S, A, d = 400, 2, 3
    obs = rng.uniform(-1, 1, (S, d)).astype(np.float32)
    # action 0 pays 0.5 now and leads to a state marked by obs[2] = -1 (worth 0 later);
    # action 1 pays 0.3 now and leads to obs[2] = +1, where action 1 pays 1.0
    reward = np.where(obs[:, 2:3] > 0, [[0.5, 1.0]], [[0.5, 0.3]])
    nxt = np.repeat(obs[:, None, :], A, axis=1).copy()
    nxt[:, 0, 2], nxt[:, 1, 2] = -1.0, 1.0
    data = Transitions(obs, reward, nxt, np.zeros((S, A), bool))
    plain = dict(members=1, steps=0)  # one network, `epochs` passes per iteration (the fit before the ensemble)
    myopic, _ = fit(data, FqiOptions(gamma=0.0, iterations=2, epochs=60, seed=1, **plain), progress=False)
    far, hist = fit(data, FqiOptions(gamma=0.8, iterations=25, epochs=30, seed=1, **plain), progress=False)
    low = QPolicy(myopic, d, A).actions(obs[obs[:, 2] < -0.2])
    assert np.mean(low == 0) > 0.95  # one step: 0.5 > 0.3
    q = QPolicy(far, d, A).scores(obs[obs[:, 2] < -0.2])
    # Q(s, 1) = 0.3 + 0.8 V(+1), V(+1) = 1 / (1 - 0.8) = 5: 4.3 against Q(s, 0) = 0.5 + 0.8 V(-1) = 0.5 + 0.8 * 4.3
    assert np.mean(np.argmax(q, axis=1) == 1) > 0.95
    np.testing.assert_allclose(np.median(q[:, 1]), 4.3, rtol=0.1)
    assert len(hist) == 25


def test_run_resumes_exports_and_evaluates(small_catalog, tmp_path):
    """`run` writes data, policy and config; --resume continues the data; the ONNX export gives the same
    actions as the Q policy; `load_policy` opens the .pt; bad options name the field."""
    from wmpc_fmi.rl.onnx_export import export_onnx
    from wmpc_fmi.rl.onnx_policy import OnnxPolicy

    env = EnvOptions(tracks=("oval",), episode_length=3, start="consistent")
    cfg = dataclasses.replace(TrainConfig(), env=env)
    opts = FqiOptions(states=3, iterations=2, epochs=2, checkpoint_every=1)
    s = run(cfg, small_catalog, opts, tmp_path, progress=False)
    assert s["states"] == 3 and (tmp_path / DATA_FILE).is_file() and (tmp_path / POLICY_FILE).is_file()
    s2 = run(cfg, small_catalog, dataclasses.replace(opts, states=5), tmp_path, resume=True, progress=False)
    cat_file = small_catalog.save(tmp_path / "cat.json")  # a catalog file given by its absolute path
    s3 = run(dataclasses.replace(cfg, catalog=str(cat_file)), Catalog.load(cat_file),
             dataclasses.replace(opts, states=2), tmp_path / "head", progress=False, data_from=tmp_path / DATA_FILE)
    assert s3["states"] == 2 and s3["collect_wall_s"] < s2["collect_wall_s"]
    # several pools one after the other
    s5 = run(cfg, small_catalog, dataclasses.replace(opts, states=8), tmp_path / "two", progress=False,
             data_from=[tmp_path / DATA_FILE, tmp_path / DATA_FILE])
    assert s5["states"] == 8 and len(s5["data_from"]) == 2
    both = Transitions.concatenate([Transitions.load(tmp_path / DATA_FILE)] * 2)
    assert both.n_states == 10 and both.episode[5] > both.episode[4]
    # the run's records name their files relative to the run folder, never by this machine's absolute path
    import yaml

    head = (tmp_path / "head" / "config.yaml").read_text()
    assert str(tmp_path) not in head and str(tmp_path) not in (tmp_path / "head" / "fqi.json").read_text()
    rec = yaml.safe_load(head)
    assert rec["catalog"] == rec["catalog_source"] == "../cat.json"
    assert s3["data_from"] == f"../{DATA_FILE}" and s3["policy"] == POLICY_FILE
    # data of a larger catalog reused for some of its sets (found by their weights)
    sub = small_catalog.subset([2, 0])
    s4 = run(cfg, sub, dataclasses.replace(opts, states=5), tmp_path / "sub", progress=False,
             data_from=tmp_path / DATA_FILE, data_catalog=small_catalog)
    assert s4["actions"] == 2 and load_policy(tmp_path / "sub" / POLICY_FILE, sub).n_actions == 2
    d = Transitions.load(tmp_path / DATA_FILE)
    np.testing.assert_array_equal(d.select_actions([2, 0]).reward, d.reward[:, [2, 0]])
    with pytest.raises(ConfigError, match="not in the data's catalog"):
        from wmpc_fmi.mpc.ocp import THETA_EXPERT

        new = THETA_EXPERT.copy()
        new[0] = 29.0  # a set the data's catalog does not have
        other = Catalog(np.vstack([sub.theta, new]), 0)
        run(cfg, other, opts, tmp_path / "x", progress=False, data_from=tmp_path / DATA_FILE, data_catalog=small_catalog)
    d = Transitions.load(tmp_path / DATA_FILE)
    assert s2["states"] == 5 and d.n_states == 5 and d.wall_s >= s["collect_wall_s"]
    pol = load_policy(tmp_path / POLICY_FILE, small_catalog)
    onnx_path = export_onnx(tmp_path / POLICY_FILE, tmp_path / "q.onnx", catalog=small_catalog)
    ort = OnnxPolicy(onnx_path, small_catalog)
    raw = np.random.default_rng(0).uniform(0, 30, (200, env.observation.size)).astype(np.float32)
    norm = Normalisation.from_options(ObservationOptions(), RewardOptions())
    np.testing.assert_array_equal(ort.run(raw)[0], pol.actions(norm(raw)))
    with pytest.raises(ConfigError, match="explore=2"):
        FqiOptions(explore=2)
    with pytest.raises(ConfigError, match="no transitions.npz"):
        run(cfg, small_catalog, opts, tmp_path / "empty", resume=True, progress=False)


@pytest.mark.parametrize("kw", [dict(members=3, target="double"), dict(head="advantage", members=1, steps=0),
                                dict(members=2, head="advantage", steps=40)])
def test_ensemble_and_advantage_fits_learn_the_toy_mdp_and_export(kw, tmp_path):
    """The fit options (an ensemble with double-Q targets, the advantage apart from the state value, fixed
    steps per iteration) learn the toy MDP's far-sighted action; the policy saves, loads and exports to ONNX
    with the same actions."""
    from wmpc_fmi.rl.onnx_export import export_onnx
    from wmpc_fmi.rl.onnx_policy import OnnxPolicy

    rng = np.random.default_rng(0)
    S, A, d = 300, 2, ObservationOptions().size
    obs = rng.uniform(-1, 1, (S, d)).astype(np.float32)
    reward = np.where(obs[:, 2:3] > 0, [[0.5, 1.0]], [[0.5, 0.3]])
    nxt = np.repeat(obs[:, None, :], A, axis=1).copy()
    nxt[:, 0, 2], nxt[:, 1, 2] = -1.0, 1.0
    opts = FqiOptions(gamma=0.8, iterations=15, epochs=20, seed=1, net_arch=(32, 32), **kw)
    net, hist = fit(Transitions(obs, reward, nxt, np.zeros((S, A), bool)), opts, progress=False)
    pol = QPolicy(net, d, A)
    assert np.mean(pol.actions(obs[obs[:, 2] < -0.2]) == 1) > 0.9 and len(hist) == 15
    pol.save(tmp_path / POLICY_FILE, {"net_arch": list(opts.net_arch), "members": opts.members, "head": opts.head})
    back = QPolicy.load(tmp_path / POLICY_FILE)
    np.testing.assert_allclose(back.scores(obs), pol.scores(obs), rtol=1e-6)
    ort = OnnxPolicy(export_onnx(back, tmp_path / "q.onnx"))
    raw = rng.uniform(0, 30, (200, d)).astype(np.float32)
    norm = Normalisation.from_options(ObservationOptions(), RewardOptions())
    np.testing.assert_array_equal(ort.run(raw)[0], back.actions(norm(raw)))


def test_fit_options_are_checked():
    with pytest.raises(ConfigError, match="target=double needs members >= 2"):
        FqiOptions(target="double", members=1)
    with pytest.raises(ConfigError, match="head='v'"):
        FqiOptions(head="v")


def test_quadratic_reward_is_the_rule_cost_of_the_interval_deviations():
    """reward=quadratic: 1 - c/c_max with c the group rule's cost of the interval's RMS deviations, read back
    from the next observation in SI; 1 on the reference, 0 at the observation's bounds; 'env' keeps the data's."""
    from wmpc_fmi.rl.fqi import fit_reward
    from wmpc_fmi.rl.rule import LAT_SCALE, VEL_SCALE

    norm = Normalisation.from_options(ObservationOptions(), RewardOptions())
    d = ObservationOptions().size
    lat = np.array([[0.0, 0.1, 0.4]])  # [m]; the bound of RewardOptions().lat_bounds is 0.4
    vel = np.array([[0.0, 0.3, 1.0]])  # [m/s]
    raw = np.zeros((1, 3, d), np.float32)
    raw[..., 1], raw[..., 2] = lat, vel
    nxt = norm(raw.reshape(3, d)).reshape(1, 3, d)
    data = Transitions(np.zeros((1, d), np.float32), np.full((1, 3), 0.5), nxt, np.zeros((1, 3), bool))
    r = fit_reward(data, FqiOptions(reward="quadratic", reward_w=0.35), norm)
    c = 0.35 * lat ** 2 / LAT_SCALE ** 2 + 0.65 * vel ** 2 / VEL_SCALE ** 2
    np.testing.assert_allclose(r, 1 - c / c[0, 2], atol=1e-6)
    assert r[0, 0] == pytest.approx(1.0) and r[0, 2] == pytest.approx(0.0, abs=1e-6)
    np.testing.assert_array_equal(fit_reward(data, FqiOptions(), None), data.reward)
    with pytest.raises(ConfigError, match="needs the observation's normalisation"):
        fit_reward(data, FqiOptions(reward="quadratic"), None)
