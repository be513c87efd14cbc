"""RL benchmark (``make bench`` runs it): environment throughput on one core, and the policy's inference
latency with onnxruntime against the SB3/torch policy it was exported from, in the same run.

Writes ``rl_env.json`` into ``--out`` (default ``docs/bench``). Read the ratio rather than the absolute
numbers: the machine is shared.

Example:
    python -m wmpc_fmi.bench.rl_env --env-steps 100 --out docs/bench
"""

from __future__ import annotations

import argparse
import json
import platform
import tempfile
import time
from pathlib import Path

import numpy as np


def env_throughput(n_steps: int, tracks=("tech", "flow"), catalog=None, seed: int = 0) -> dict:
    """Env steps (switching intervals) per second with random actions, in this process (one core)."""
    from ..rl.config import EnvOptions
    from ..rl.env import WmpcEnv

    env = WmpcEnv(EnvOptions(tracks=tuple(tracks)), catalog)
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    env.step(0)  # build / load the solver, warm up
    n_env = n_sim = 0
    sim_s = 0.0
    t0 = time.perf_counter()
    while n_env < n_steps:
        _, _, term, trunc, _ = env.step(int(rng.integers(env.action_space.n)))
        n_env += 1
        n_sim += len(env.last_log.s)
        sim_s += env.last_log.wall_s
        if term or trunc:
            env.reset()
    wall = time.perf_counter() - t0
    env.close()
    return {"env_steps": n_env, "sim_steps": n_sim, "wall_s": wall, "env_steps_per_s": n_env / wall,
            "ms_per_env_step": 1e3 * wall / n_env, "sim_steps_per_s": n_sim / wall,
            "closed_loop_sim_steps_per_s": n_sim / sim_s, "tracks": list(tracks), "catalog_size": len(env.catalog)}


def inference_latency(n_calls: int = 2000, n_actions: int = 26, net_arch=(128, 256, 128)) -> dict:
    """Per-call latency [us] of one deterministic action: SB3 ``predict`` vs onnxruntime (1 thread).

    The network is the paper's size with random weights (latency does not depend on the weights).
    """
    import gymnasium as gym
    import torch
    from stable_baselines3 import PPO

    from ..rl.config import ObservationOptions, RewardOptions
    from ..rl.observation import Normalisation, observation_bounds
    from ..rl.onnx_export import export_onnx
    from ..rl.onnx_policy import OnnxPolicy
    from ..rl.policy import SB3Policy

    torch.set_num_threads(1)
    obs_opts = ObservationOptions()
    low, high = observation_bounds(obs_opts)

    class _Spec(gym.Env):  # spaces only: PPO needs an env to size the network
        observation_space = gym.spaces.Box(low, high, dtype=np.float32)
        action_space = gym.spaces.Discrete(n_actions)

        def reset(self, *, seed=None, options=None):
            return self.observation_space.sample(), {}

        def step(self, action):
            return self.observation_space.sample(), 0.0, True, False, {}

    model = PPO("MlpPolicy", _Spec(), policy_kwargs={"net_arch": list(net_arch)}, n_steps=8, batch_size=8,
                device="cpu", seed=0)
    sb3 = SB3Policy(model)
    norm = Normalisation.from_options(obs_opts, RewardOptions())
    rng = np.random.default_rng(0)
    raw = np.concatenate([rng.uniform(0, 40, (n_calls, 1)), rng.uniform(0, 0.4, (n_calls, 1)),
                          rng.uniform(0, 1, (n_calls, 1)), rng.uniform(0, 40, (n_calls, obs_opts.n_preview)),
                          rng.uniform(-1, 1, (n_calls, obs_opts.n_preview))], axis=1).astype(np.float32)
    with tempfile.TemporaryDirectory() as tmp:
        from ..rl.config import EnvOptions

        path = export_onnx(sb3, Path(tmp) / "bench.onnx", env_options=EnvOptions())
        ort = OnnxPolicy(path)
        for i in range(50):  # warm up both
            sb3.step(norm(raw[i]))
            ort.step(raw[i])
        t0 = time.perf_counter()
        a_sb3 = [sb3.step(norm(r)) for r in raw]
        t_sb3 = (time.perf_counter() - t0) / n_calls
        t0 = time.perf_counter()
        a_ort = [ort.step(r) for r in raw]
        t_ort = (time.perf_counter() - t0) / n_calls
    return {"calls": n_calls, "n_actions": n_actions, "net_arch": list(net_arch),
            "sb3_predict_us": 1e6 * t_sb3, "onnxruntime_us": 1e6 * t_ort, "speedup_onnx_vs_sb3": t_sb3 / t_ort,
            "same_actions": bool(np.array_equal(a_sb3, a_ort))}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("docs/bench"))
    ap.add_argument("--env-steps", type=int, default=100)
    ap.add_argument("--calls", type=int, default=2000)
    ap.add_argument("--catalog", help="catalog file (default: the shipped one)")
    args = ap.parse_args(argv)
    res = {"machine": platform.processor() or platform.machine(), "python": platform.python_version(),
           "env": env_throughput(args.env_steps, catalog=args.catalog),
           "inference": inference_latency(args.calls)}
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "rl_env.json").write_text(json.dumps(res, indent=1))
    print(json.dumps(res, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
