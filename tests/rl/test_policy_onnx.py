"""ONNX export and runtime: same actions as SB3, graph checks, bad input."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import onnx
import pytest

from wmpc_fmi.mpc.catalog import Catalog
from wmpc_fmi.rl import EnvOptions, ObservationError, PolicyError, WmpcEnv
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


def test_same_actions_on_10000_random_observations(tiny_model, tiny_onnx, small_catalog):
    sb3 = SB3Policy.load(tiny_model, small_catalog)
    ort = OnnxPolicy(tiny_onnx, small_catalog)
    rng = np.random.default_rng(0)
    space = sb3.model.observation_space
    obs = rng.uniform(space.low, space.high, size=(10_000, space.shape[0])).astype(np.float32)
    a_ort, logits = ort.run(obs)
    a_sb3 = sb3.actions(obs)
    assert a_ort.dtype == np.int64 and a_ort.shape == (10_000,)
    np.testing.assert_array_equal(a_ort, a_sb3)
    np.testing.assert_allclose(logits, sb3.logits(obs), rtol=1e-4, atol=1e-5)
    assert len(np.unique(a_sb3)) > 1  # a random network does not answer with one set only


def test_same_actions_along_a_lap(tiny_model, tiny_onnx, small_catalog):
    sb3 = SB3Policy.load(tiny_model, small_catalog)
    ort = OnnxPolicy(tiny_onnx, small_catalog)
    env = WmpcEnv(EnvOptions(tracks=("oval",), episode_length=30, random_start=False), small_catalog)
    obs, _ = env.reset(seed=0)
    for _ in range(30):
        a = ort.step(obs)
        assert a == sb3.step(obs)
        obs, _, term, trunc, _ = env.step(a)
        if term or trunc:
            break
    env.close()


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
    with pytest.raises(PolicyError, match="unknown policy format"):
        load_policy(tmp_path / "p.pt")
    with pytest.raises(PolicyError, match="no such"):
        OnnxPolicy(tmp_path / "missing.onnx")


@pytest.mark.skipif(not (DATA / "policy.onnx").is_file() or not (DATA / "policy.zip").is_file(),
                    reason="no shipped policy")
def test_shipped_policy_matches_its_sb3_model():
    from wmpc_fmi.rl.env import default_catalog

    ort = OnnxPolicy(DATA / "policy.onnx")
    sb3 = SB3Policy.load(DATA / "policy.zip")
    assert ort.n_actions == sb3.n_actions
    rng = np.random.default_rng(1)
    space = sb3.model.observation_space
    obs = rng.uniform(space.low, space.high, size=(10_000, space.shape[0])).astype(np.float32)
    np.testing.assert_array_equal(ort.run(obs)[0], sb3.actions(obs))
    # a short lap on a training track: the two agree at every switching instant
    cat = default_catalog()
    if len(cat) != ort.n_actions:
        pytest.skip(f"default catalog has {len(cat)} sets, the shipped policy {ort.n_actions}")
    env = WmpcEnv(EnvOptions(tracks=("tech",), episode_length=20, random_start=False), cat)
    obs, _ = env.reset(seed=0)
    for _ in range(20):
        a = ort.step(obs)
        assert a == sb3.step(obs)
        obs, _, term, trunc, _ = env.step(a)
        if term or trunc:
            break
    env.close()
