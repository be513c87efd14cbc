"""The policy network compiled to C against onnxruntime: the same actions and logits within 1e-5 on
10 000 random observations and on observations from real laps, for the fitted-Q and PPO exports; the
compiler's errors on graphs it cannot compile."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import onnx
import pytest

from wmpc_fmi.bench.policy_c import lap_observations as lap_observations_of_the_authors
from wmpc_fmi.export.policy_c import (
    REFUSED,
    CompiledPolicy,
    PolicyCompileError,
    build_policy_library,
    generate_policy_c,
    read_policy_graph,
)
from wmpc_fmi.export.policy_package import random_observations as _random
from wmpc_fmi.mpc.catalog import Catalog
from wmpc_fmi.mpc.ocp import THETA_EXPERT
from wmpc_fmi.rl.observation import ObservationError
from wmpc_fmi.rl.onnx_policy import OnnxPolicy

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = ROOT / "src" / "wmpc_fmi" / "data" / "policy.onnx"
PPO_RUN = ROOT / "runs" / "rl_paper_default" / "policy.onnx"
N_SHIPPED = len(Catalog.load(ROOT / "src" / "wmpc_fmi" / "data" / "catalog_default.json"))  # the policy's actions
LOGIT_TOL = 1e-5


def random_observations(n: int, seed: int = 0) -> np.ndarray:
    """``(n, 23)`` SI observations over the documented ranges and past them (the graph's clip is exercised)."""
    return _random(n, 10, seed)


@pytest.fixture(scope="module")
def lap_observations():
    """Observations along the authors' 26 Monteblanco laps, built as the policy node builds them."""
    obs = lap_observations_of_the_authors()
    if obs is None:
        pytest.skip("the authors' lap logs are not in the shared data (set WMPC_SHARED_DATA)")
    return obs


def _compiled(onnx_path: Path, tmp: Path) -> CompiledPolicy:
    generate_policy_c(onnx_path, tmp)
    return CompiledPolicy(build_policy_library(tmp))


def _tiny_ppo_onnx(out: Path, width: int) -> Path:
    """An untrained SB3 PPO (seed 1) with two ``width``-unit tanh layers over four catalog sets, exported."""
    import gymnasium as gym
    from stable_baselines3 import PPO

    from wmpc_fmi.rl import EnvOptions
    from wmpc_fmi.rl.onnx_export import export_onnx
    from wmpc_fmi.rl.policy import SB3Policy

    th = np.tile(THETA_EXPERT, (4, 1))
    th[:, 0] = [3.0, 5.0, 8.0, 12.0]
    catalog = Catalog(th, 1, ("test",) * 4)

    class _Spaces(gym.Env):
        observation_space = gym.spaces.Box(-1.0, 1.0, (23,), np.float32)
        action_space = gym.spaces.Discrete(4)

    model = PPO("MlpPolicy", _Spaces(), n_steps=8, batch_size=8, seed=1, device="cpu",
                policy_kwargs={"net_arch": [width, width]})
    return export_onnx(SB3Policy(model, catalog), out, catalog=catalog, env_options=EnvOptions())


def _compare(onnx_path: Path, policy: CompiledPolicy, obs: np.ndarray) -> tuple[int, float]:
    a_ort, l_ort = OnnxPolicy(onnx_path).run(obs)
    a_c, l_c = policy.run(obs)
    np.testing.assert_array_equal(a_c, a_ort)
    err = float(np.max(np.abs(l_c - l_ort)))
    assert err <= LOGIT_TOL, f"{onnx_path.name}: logits differ by {err:.2e} > {LOGIT_TOL}"
    return len(np.unique(a_ort)), err


def test_fitted_q_matches_onnxruntime_on_10000_random_observations(tmp_path):
    assert read_policy_graph(SHIPPED).learner == "fitted-q"
    policy = _compiled(SHIPPED, tmp_path)
    n_distinct, _ = _compare(SHIPPED, policy, random_observations(10_000))
    assert n_distinct > 1  # the comparison covers more than one answer


def test_fitted_q_matches_onnxruntime_on_lap_observations(tmp_path, lap_observations):
    assert len(lap_observations) > 3000
    _compare(SHIPPED, _compiled(SHIPPED, tmp_path), lap_observations)


@pytest.mark.skipif(not PPO_RUN.is_file(), reason="runs/rl_paper_default/policy.onnx not in this tree")
def test_trained_ppo_matches_onnxruntime(tmp_path, lap_observations):
    graph = read_policy_graph(PPO_RUN)
    assert graph.learner == "ppo" and "Tanh" in graph.ops
    policy = _compiled(PPO_RUN, tmp_path)
    _compare(PPO_RUN, policy, random_observations(10_000, seed=1))
    _compare(PPO_RUN, policy, lap_observations)


@pytest.mark.parametrize("width", [16])
def test_tiny_ppo_matches_onnxruntime(tmp_path, width):
    path = _tiny_ppo_onnx(tmp_path / "tiny.onnx", width)
    policy = _compiled(path, tmp_path / "c")
    assert policy.n_actions == 4 and policy.catalog_hash == read_policy_graph(path).catalog_hash
    n_distinct, _ = _compare(path, policy, random_observations(10_000, seed=2))
    assert n_distinct > 1


def test_catalog_hash_and_size_are_compiled_in(tmp_path):
    graph = read_policy_graph(SHIPPED)
    policy = _compiled(SHIPPED, tmp_path)
    assert policy.catalog_hash == graph.metadata["wmpc.catalog_hash"]
    assert policy.hash32 == int(graph.metadata["wmpc.catalog_hash"][:8], 16)
    assert policy.n_actions == int(graph.metadata["wmpc.n_actions"]) == N_SHIPPED
    header = (tmp_path / "wmpc_policy_net.h").read_text()
    assert f'#define WMPC_POLICY_CATALOG_HASH "{graph.catalog_hash}"' in header
    assert graph.sha256 in header and str(tmp_path) not in header  # no machine path in the artefact


def test_non_finite_observation_is_refused(tmp_path):
    policy = _compiled(SHIPPED, tmp_path)
    obs = random_observations(4, seed=5)
    obs[1, 7] = np.nan
    obs[3, 0] = np.inf
    actions, logits = policy.run(obs)
    assert actions[1] == REFUSED and actions[3] == REFUSED and actions[0] >= 0 and actions[2] >= 0
    assert not np.any(logits[1])
    with pytest.raises(ObservationError, match="not finite"):
        policy.step(obs[1])
    assert policy.step(obs[0]) == actions[0]


def _edited(tmp_path: Path, edit) -> Path:
    model = onnx.load(str(SHIPPED))
    edit(model)
    out = tmp_path / "edited.onnx"
    onnx.save(model, str(out))
    return out


def test_unsupported_op_is_named(tmp_path):
    def to_elu(m):
        node = next(n for n in m.graph.node if n.op_type == "Relu")
        node.op_type = "Elu"

    path = _edited(tmp_path, to_elu)
    with pytest.raises(PolicyCompileError, match=r"edited\.onnx: node .*Relu.*\(Elu\): op Elu is not supported"):
        read_policy_graph(path)


def test_metadata_contradicting_the_graph_is_refused(tmp_path):
    def bad_count(m):
        next(p for p in m.metadata_props if p.key == "wmpc.n_actions").value = str(N_SHIPPED - 1)

    with pytest.raises(PolicyCompileError, match=f"wmpc.n_actions={N_SHIPPED - 1} but the graph has {N_SHIPPED}"):
        read_policy_graph(_edited(tmp_path, bad_count))


def test_missing_catalog_hash_and_wrong_catalog_are_refused(tmp_path):
    def drop_hash(m):
        keep = [p for p in m.metadata_props if p.key != "wmpc.catalog_hash"]
        del m.metadata_props[:]
        m.metadata_props.extend(keep)

    path = _edited(tmp_path, drop_hash)
    with pytest.raises(PolicyCompileError, match="wmpc.catalog_hash=None"):
        read_policy_graph(path)
    shipped = Catalog.load(ROOT / "src" / "wmpc_fmi" / "data" / "catalog_default.json")
    assert len(shipped) == N_SHIPPED  # the shipped catalog supplies the hash the file lacks
    assert read_policy_graph(path, shipped).catalog_hash == shipped.content_hash
    four = Catalog(np.tile(THETA_EXPERT, (4, 1)), 0, ("t",) * 4)
    with pytest.raises(PolicyCompileError, match=f"{N_SHIPPED} actions but the catalog"):
        read_policy_graph(SHIPPED, four)


def test_not_an_onnx_file(tmp_path):
    bad = tmp_path / "bad.onnx"
    bad.write_bytes(b"\x00garbage" * 10)
    with pytest.raises(PolicyCompileError, match="bad.onnx: not a readable ONNX file"):
        read_policy_graph(bad)
    with pytest.raises(PolicyCompileError, match="not a readable ONNX file"):
        read_policy_graph(tmp_path / "missing.onnx")


def test_other_supported_ops_match_onnxruntime(tmp_path):
    """A graph with the ops another exporter writes for the same layers (Sub, Div, MatMul + Add, Sigmoid,
    Identity, Constant, Gemm with transB=0, alpha and beta): the same answers as onnxruntime."""
    from onnx import TensorProto, helper, numpy_helper

    rng = np.random.default_rng(7)
    f32 = np.float32

    def const(name, a):
        return numpy_helper.from_array(np.asarray(a, f32), name)

    nodes = [
        helper.make_node("Sub", ["observation", "mean"], ["centred"], name="centre"),
        helper.make_node("Div", ["centred", "std"], ["z"], name="scale"),
        helper.make_node("MatMul", ["z", "w1"], ["h1"], name="dense1"),
        helper.make_node("Add", ["h1", "b1"], ["h1b"], name="bias1"),
        helper.make_node("Sigmoid", ["h1b"], ["s1"], name="act1"),
        helper.make_node("Identity", ["s1"], ["s1i"], name="same"),
        helper.make_node("Constant", [], ["half"], name="half", value=const("half_value", [0.5])),
        helper.make_node("Mul", ["s1i", "half"], ["s1h"], name="halve"),
        helper.make_node("Gemm", ["s1h", "w2", "b2"], ["logits"], name="dense2", transB=0, alpha=0.7, beta=2.0),
        helper.make_node("ArgMax", ["logits"], ["action"], name="pick", axis=1, keepdims=0),
    ]
    inits = [const("mean", rng.normal(size=5)), const("std", rng.uniform(0.5, 2, 5)),
             const("w1", rng.normal(size=(5, 7))), const("b1", rng.normal(size=7)),
             const("w2", rng.normal(size=(7, 3))), const("b2", rng.normal(size=3))]
    graph = helper.make_graph(nodes, "other", [helper.make_tensor_value_info("observation", TensorProto.FLOAT, ["batch", 5])],
                              [helper.make_tensor_value_info("action", TensorProto.INT64, ["batch"]),
                               helper.make_tensor_value_info("logits", TensorProto.FLOAT, ["batch", 3])], inits)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    helper.set_model_props(model, {"wmpc.catalog_hash": "ab" * 32, "wmpc.n_actions": "3"})
    onnx.checker.check_model(model, full_check=True)
    path = tmp_path / "other.onnx"
    onnx.save(model, str(path))
    graph_c = read_policy_graph(path)
    assert graph_c.ops[:3] == ["Sub", "Div", "MatMul"] and graph_c.n_actions == 3 and graph_c.obs_dim == 5
    policy = _compiled(path, tmp_path / "c")
    obs = rng.normal(0, 3, (2000, 5)).astype(np.float32)
    import onnxruntime as ort

    a_ort, l_ort = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"]).run(None, {"observation": obs})
    a_c, l_c = policy.run(obs)
    np.testing.assert_array_equal(a_c, a_ort)
    assert np.max(np.abs(l_c - l_ort)) <= LOGIT_TOL and len(np.unique(a_ort)) > 1


ENSEMBLE = ROOT / "runs" / "fqi_r3_ens5st20_n1000" / "policy.onnx"


def test_fitted_q_ensemble_mean_matches_onnxruntime(tmp_path):
    """An ensemble of fitted Q (5 members, their mean as Unsqueeze/Concat/ReduceMean) lowers to C."""
    graph = read_policy_graph(ENSEMBLE)
    assert {"Unsqueeze", "Concat", "ReduceMean"} <= set(graph.ops)
    n_distinct, err = _compare(ENSEMBLE, _compiled(ENSEMBLE, tmp_path), random_observations(5_000, seed=3))
    assert n_distinct > 1 and err <= LOGIT_TOL


def test_other_uses_of_the_ensemble_ops_are_refused(tmp_path):
    def concat_axis_1(m):
        node = next(n for n in m.graph.node if n.op_type == "Concat")
        next(a for a in node.attribute if a.name == "axis").i = 1

    model = onnx.load(str(ENSEMBLE))
    concat_axis_1(model)
    path = tmp_path / "axis1.onnx"
    onnx.save(model, str(path))
    with pytest.raises(PolicyCompileError, match=r"only Concat\(axis=0\) of Unsqueeze"):
        read_policy_graph(path)
