"""ONNX export and runtime: same actions as SB3, graph checks, bad input."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import onnx
import pytest

from wmpc_fmi.mpc.catalog import Catalog
from wmpc_fmi.rl import EnvOptions, ObservationError, ObservationOptions, PolicyError, RewardOptions, WmpcEnv
from wmpc_fmi.rl.observation import Normalisation
from wmpc_fmi.rl.onnx_policy import OnnxPolicy
from wmpc_fmi.rl.policy import SB3Policy, load_policy

DATA = Path(__file__).resolve().parents[2] / "src" / "wmpc_fmi" / "data"


def test_graph_is_valid(tiny_onnx, small_catalog):
    model = onnx.load(str(tiny_onnx))
    onnx.checker.check_model(model, full_check=True)
    assert max(o.version for o in model.opset_import if o.domain in ("", "ai.onnx")) >= 17
    outs = {o.name: o.type.tensor_type.elem_type for o in model.graph.output}
    assert outs == {"action": onnx.TensorProto.INT64, "logits": onnx.TensorProto.FLOAT}
    meta = {p.key: p.value for p in model.metadata_props}
    assert meta["wmpc.n_actions"] == str(len(small_catalog))
    assert meta["wmpc.catalog_hash"] == small_catalog.content_hash
    norm = Normalisation.from_options(ObservationOptions(), RewardOptions())
    np.testing.assert_allclose(json.loads(meta["wmpc.obs_scale"]), norm.scale, rtol=1e-6)
    assert json.loads(meta["wmpc.obs_names"])[:3] == ["v [m/s]", "rms_lat [m]", "rms_vel [m/s]"]


def test_same_actions_on_10000_random_observations(tiny_model, tiny_onnx, small_catalog, random_raw_observations):
    """The graph normalises SI observations exactly as the environment does before SB3 sees them."""
    sb3 = SB3Policy.load(tiny_model, small_catalog)
    ort = OnnxPolicy(tiny_onnx, small_catalog)
    raw = random_raw_observations(10_000)
    norm = Normalisation.from_options(ObservationOptions(), RewardOptions())
    a_ort, logits = ort.run(raw)
    a_sb3 = sb3.actions(norm(raw))
    assert a_ort.dtype == np.int64 and a_ort.shape == (10_000,)
    np.testing.assert_array_equal(a_ort, a_sb3)
    np.testing.assert_allclose(logits, sb3.logits(norm(raw)), rtol=1e-4, atol=1e-5)
    assert len(np.unique(a_sb3)) > 1  # a random network does not answer with one set only


def test_normalisation_is_inside_the_graph(tiny_onnx, random_raw_observations):
    ort = OnnxPolicy(tiny_onnx)
    raw = random_raw_observations(200, seed=3)
    _, logits = ort.run(raw)
    # speeds past v_max (40 m/s) clip to 1: the logits do not change
    fast = raw.copy()
    fast[:, 0] = 40.0
    faster = raw.copy()
    faster[:, 0] = 80.0
    np.testing.assert_allclose(ort.run(fast)[1], ort.run(faster)[1], rtol=1e-6)
    # a raw (unscaled) speed of 20 m/s is not the same input as a normalised 0.5 fed raw
    half = raw.copy()
    half[:, 0] = 0.5
    mid = raw.copy()
    mid[:, 0] = 20.0
    assert not np.allclose(ort.run(half)[1], ort.run(mid)[1])
    assert np.all(np.isfinite(logits))


def test_env_observation_is_the_normalised_raw_one(oval_env):
    obs, info = oval_env.reset(seed=0)
    np.testing.assert_array_equal(obs, oval_env.normalisation(info["raw_observation"]))
    obs, _, _, _, info = oval_env.step(1)
    raw = info["raw_observation"]
    np.testing.assert_array_equal(obs, oval_env.normalisation(raw))
    assert raw[0] == pytest.approx(oval_env._plant.x[3], rel=1e-6)
    assert raw[1] == pytest.approx(info["interval"].rms_lat, rel=1e-6)


def test_same_actions_along_a_lap(tiny_model, tiny_onnx, small_catalog):
    """One full lap of the oval: the ONNX policy (SI input) and SB3 (normalised input) agree at every switch."""
    sb3 = SB3Policy.load(tiny_model, small_catalog)
    ort = OnnxPolicy(tiny_onnx, small_catalog)
    env = WmpcEnv(EnvOptions(tracks=("oval",), episode_length=60, random_start=False), small_catalog)
    obs, info = env.reset(seed=0)
    lap = env.reference.length
    driven, actions = 0.0, []
    while driven < lap:
        a = ort.step(info["raw_observation"])
        assert a == sb3.step(obs)
        actions.append(a)
        obs, _, term, trunc, info = env.step(a)
        xy = env.last_log.x[:, :2]
        driven += float(np.sum(np.hypot(*np.diff(xy, axis=0).T)))
        assert not term and not trunc
    env.close()
    assert len(actions) >= 25  # about 46 s of the oval


def test_export_reads_the_run_config(tiny_model, small_catalog, tmp_path):
    """A policy next to a training config.yaml exports with that run's options and catalog hash."""
    import shutil

    import yaml

    from wmpc_fmi.rl.config import TrainConfig
    from wmpc_fmi.rl.onnx_export import export_onnx

    run = tmp_path / "run"
    (run / "best").mkdir(parents=True)
    shutil.copy(tiny_model, run / "best" / "best_model.zip")
    cfg = TrainConfig(env=EnvOptions(tracks=("oval",), reward=RewardOptions(lat_bounds=(0.0, 0.8))))
    (run / "config.yaml").write_text(yaml.safe_dump({**cfg.to_dict(), "catalog_hash": small_catalog.content_hash}))
    path = export_onnx(run / "best" / "best_model.zip", tmp_path / "p.onnx")
    meta = OnnxPolicy(path, small_catalog).metadata
    assert meta["wmpc.catalog_hash"] == small_catalog.content_hash
    assert json.loads(meta["wmpc.obs_scale"])[1] == pytest.approx(1 / 0.8)
    with pytest.raises(PolicyError, match="trained on catalog"):
        export_onnx(run / "best" / "best_model.zip", tmp_path / "q.onnx", catalog=Catalog(small_catalog.theta[::-1].copy(), 0))
    with pytest.raises(PolicyError, match="takes 23 observations"):
        export_onnx(tiny_model, tmp_path / "r.onnx",
                    env_options=EnvOptions(observation=ObservationOptions(n_preview=5)))


def test_wrong_observation_shape(tiny_model, tiny_onnx):
    for pol in (SB3Policy.load(tiny_model), OnnxPolicy(tiny_onnx)):
        with pytest.raises(ObservationError, match=r"expected shape \(23,\)"):
            pol.step(np.zeros(22, np.float32))
        with pytest.raises(ObservationError, match="NaN"):
            pol.step(np.full(23, np.nan, np.float32))


def test_action_count_mismatch(tiny_model, tiny_onnx, small_catalog):
    other = small_catalog.subset([0, 1, 2])
    with pytest.raises(PolicyError, match="4 actions but the catalog"):
        OnnxPolicy(tiny_onnx, other)
    with pytest.raises(PolicyError, match="4 actions but the catalog"):
        SB3Policy.load(tiny_model, other)
    with pytest.raises(PolicyError, match="4 actions but the catalog"):
        load_policy(tiny_model, other)
    same_size = Catalog(small_catalog.theta[::-1].copy(), 0)
    with pytest.raises(PolicyError, match="trained for catalog"):
        OnnxPolicy(tiny_onnx, same_size)


def test_unknown_policy_file(tmp_path):
    """A suffix no loader knows is refused with the valid ones; .pt is a fitted Q network (test_fqi.py)."""
    with pytest.raises(PolicyError, match="unknown policy format"):
        load_policy(tmp_path / "p.pkl")
    with pytest.raises(PolicyError, match="no such"):
        OnnxPolicy(tmp_path / "missing.onnx")


@pytest.mark.skipif(not (DATA / "policy.onnx").is_file(), reason="no shipped policy")
def test_shipped_policy_fits_the_shipped_catalog():
    """The shipped policy.onnx indexes the shipped catalog (hash in its metadata) and drives a training track."""
    from wmpc_fmi.rl.env import default_catalog

    cat = default_catalog()
    ort = OnnxPolicy(DATA / "policy.onnx", cat)  # raises on another size or hash
    assert ort.metadata.get("wmpc.catalog_hash") == cat.content_hash
    onnx.checker.check_model(onnx.load(str(DATA / "policy.onnx")), full_check=True)
    env = WmpcEnv(EnvOptions(tracks=("tech",), episode_length=10, random_start=False), cat)
    assert int(ort.metadata["wmpc.obs_dim"]) == env.observation_space.shape[0]
    obs, info = env.reset(seed=0)
    for _ in range(10):
        obs, _, term, trunc, info = env.step(ort.step(info["raw_observation"]))
        assert not term
    env.close()


@pytest.mark.skipif(not (DATA / "policy.onnx").is_file(), reason="no shipped policy")
def test_shipped_policy_refuses_a_non_finite_observation():
    """onnxruntime itself answers a NaN observation with an action; the wrapper refuses it, naming the element."""
    import onnxruntime

    pol = OnnxPolicy(DATA / "policy.onnx")
    obs = np.full(pol.obs_dim, 10.0, np.float32)
    obs[0] = np.nan
    raw = onnxruntime.InferenceSession(str(DATA / "policy.onnx"), providers=["CPUExecutionProvider"])
    (action, *_) = raw.run(None, {raw.get_inputs()[0].name: obs[None]})
    assert action.shape == (1,)  # the graph alone gives an answer: the check must be the wrapper's
    with pytest.raises(ObservationError, match=r"OnnxPolicy.step: the observation is not finite: element 0 = nan"):
        pol.step(obs)
    obs[0], obs[5] = 10.0, np.inf
    with pytest.raises(ObservationError, match=r"element 5 = inf \(1 non-finite"):
        pol.step(obs)
    batch = np.full((3, pol.obs_dim), 1.0, np.float32)
    batch[2, 1] = -np.inf
    with pytest.raises(ObservationError, match=r"element \(2, 1\) = -inf"):
        pol.run(batch)
