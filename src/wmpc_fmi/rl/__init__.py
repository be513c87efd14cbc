"""Safe RL driven weights-varying NMPC (paper, section V): the gymnasium environment, PPO training,
the paper's evaluation and the ONNX policy.

Importing this package registers the environment as :data:`ENV_ID` with gymnasium. Training,
evaluation and ONNX modules (which import torch and stable-baselines3) load only when used.
"""

from __future__ import annotations

import gymnasium as gym

from .config import EnvOptions, ObservationOptions, PpoOptions, RewardOptions, TrainConfig, load_config
from .env import ENV_ID, Interval, WmpcEnv, default_catalog
from .observation import ObservationError, PolicyError
from .reward import mog_reward

if ENV_ID not in gym.registry:
    gym.register(id=ENV_ID, entry_point="wmpc_fmi.rl.env:WmpcEnv")

__all__ = ["ENV_ID", "EnvOptions", "Interval", "ObservationError", "ObservationOptions", "PolicyError", "PpoOptions",
           "RewardOptions", "TrainConfig", "WmpcEnv", "default_catalog", "load_config", "mog_reward"]
