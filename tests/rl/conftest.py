"""Fixtures of the RL tests: a small catalog (the authors' where the shared data has it), a tiny
untrained PPO model on the oval, and its ONNX export."""

from __future__ import annotations

import numpy as np
import pytest

from wmpc_fmi.mpc.catalog import Catalog
from wmpc_fmi.mpc.ocp import THETA_EXPERT
from wmpc_fmi.rl import EnvOptions, WmpcEnv


@pytest.fixture(scope="session")
def small_catalog() -> Catalog:
    """Four sets around the expert set (inside the bounds)."""
    th = np.tile(THETA_EXPERT, (4, 1))
    th[:, 0] = [3.0, 5.0, 8.0, 12.0]
    th[:, 2] = [10.0, 15.0, 20.0, 8.0]
    return Catalog(th, 1, ("test",) * 4)


@pytest.fixture()
def oval_env(small_catalog):
    env = WmpcEnv(EnvOptions(tracks=("oval",), episode_length=6), small_catalog)
    yield env
    env.close()


@pytest.fixture(scope="session")
def tiny_model(small_catalog, tmp_path_factory):
    """An untrained PPO with 16-unit layers on the oval, saved as a zip (random init, seed 1)."""
    from stable_baselines3 import PPO

    env = WmpcEnv(EnvOptions(tracks=("oval",), episode_length=6), small_catalog)
    model = PPO("MlpPolicy", env, n_steps=8, batch_size=8, policy_kwargs={"net_arch": [16, 16]}, seed=1,
                device="cpu")
    path = tmp_path_factory.mktemp("policy") / "tiny.zip"
    model.save(path)
    env.close()
    return path


@pytest.fixture(scope="session")
def tiny_onnx(tiny_model, small_catalog, tmp_path_factory):
    from wmpc_fmi.rl.onnx_export import export_onnx

    return export_onnx(tiny_model, tmp_path_factory.mktemp("onnx") / "tiny.onnx", catalog=small_catalog,
                       env_options=EnvOptions(tracks=("oval",), episode_length=6))


@pytest.fixture(scope="session")
def random_raw_observations():
    """``f(n, n_preview=10, seed=0)``: random SI observations (see :func:`_random_raw_observations`)."""
    return _random_raw_observations


def _random_raw_observations(n: int, n_preview: int = 10, seed: int = 0) -> np.ndarray:
    """``(n, 3 + 2 n_preview)`` SI observations that also run past every normalisation bound."""
    rng = np.random.default_rng(seed)
    cols = [rng.uniform(-2, 45, n), rng.uniform(0, 0.6, n), rng.uniform(0, 1.5, n)]
    cols += [rng.uniform(-2, 45, n) for _ in range(n_preview)] + [rng.uniform(-1.3, 1.3, n) for _ in range(n_preview)]
    return np.stack(cols, axis=1).astype(np.float32)
