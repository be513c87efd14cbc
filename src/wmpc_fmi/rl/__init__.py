"""Safe RL driven weights-varying NMPC (paper, section V): the gymnasium environment, PPO training,
the paper's evaluation and the ONNX policy.

Importing this package loads only what the core install has (configurations, observation, reward), so
the SIL can use them without the [rl] extra. :data:`ENV_ID` and :class:`WmpcEnv` load
:mod:`wmpc_fmi.rl.env` (gymnasium) on first use, which registers the environment as :data:`ENV_ID`.
Training, evaluation and ONNX export (torch, stable-baselines3) load only when used.
"""

from __future__ import annotations

from .config import EnvOptions, ObservationOptions, PpoOptions, RewardOptions, TrainConfig, load_config
from .observation import ObservationError, PolicyError
from .reward import mog_reward
from .switching import Interval, SwitchingLoop, default_catalog

_FROM_ENV = ("ENV_ID", "WmpcEnv")


def __getattr__(name: str):
    if name in _FROM_ENV:
        from . import env

        return getattr(env, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = ["ENV_ID", "EnvOptions", "Interval", "ObservationError", "ObservationOptions", "PolicyError", "PpoOptions",
           "RewardOptions", "SwitchingLoop", "TrainConfig", "WmpcEnv", "default_catalog", "load_config", "mog_reward"]
