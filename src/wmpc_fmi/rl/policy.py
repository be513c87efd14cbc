"""Policies that pick a catalog index from an observation, all with ``reset`` / ``step`` / ``close``.

:class:`SB3Policy` wraps a stable-baselines3 PPO model (training output); :class:`ConstantPolicy`
is a nominal NMPC (always the same set); :class:`~wmpc_fmi.rl.onnx_policy.OnnxPolicy` is the
deployed form; :class:`~wmpc_fmi.rl.rule.GroupRulePolicy` is the group rule. Use :func:`load_policy` to open a
``.zip``, ``.onnx`` or rule ``.json`` file.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..mpc.catalog import Catalog
from .observation import PolicyError, check_action_count, check_observation

__all__ = ["ConstantPolicy", "SB3Policy", "check_action_count", "load_policy", "policy_logits"]


def policy_logits(policy, obs):
    """Logits of an SB3 ``ActorCriticPolicy`` for a float tensor ``(batch, obs_dim)``: features ->
    actor MLP -> action head (what ``predict(deterministic=True)`` takes the argmax of)."""
    features = policy.extract_features(obs, policy.pi_features_extractor)
    return policy.action_net(policy.mlp_extractor.forward_actor(features))


class SB3Policy:
    """A stable-baselines3 policy (deterministic action = argmax of the logits).

    Args:
        model: a ``stable_baselines3.PPO`` (or any ``BaseAlgorithm`` with a Discrete action space).
        catalog: the catalog it will index; checked against the action count.

    Raises:
        PolicyError: the action count differs from the catalog's size.
    """

    #: ``step`` takes the normalised observation (the environment's observation).
    raw_input = False

    def __init__(self, model, catalog: Catalog | None = None):
        self.model = model
        self.n_actions = int(model.action_space.n)
        self.obs_dim = int(np.prod(model.observation_space.shape))
        check_action_count(self.n_actions, catalog, where="SB3Policy")

    @classmethod
    def load(cls, path: str | Path, catalog: Catalog | None = None) -> SB3Policy:
        """Load a saved PPO ``.zip`` (on the CPU)."""
        from stable_baselines3 import PPO

        path = Path(path)
        if not path.is_file():
            raise PolicyError(f"{path}: no such policy file")
        try:
            model = PPO.load(path, device="cpu")
        except Exception as exc:  # noqa: BLE001 - SB3 raises zipfile, pickle, torch and bare errors for a bad file
            raise PolicyError(f"{path}: not a PPO policy saved by stable-baselines3 "
                              f"({type(exc).__name__}: {str(exc)[:200]})") from exc
        return cls(model, catalog)

    def reset(self) -> None:
        """Nothing to reset (the policy has no memory)."""

    def step(self, obs) -> int:
        """Catalog index for one observation ``(obs_dim,)``.

        Raises:
            ObservationError: wrong shape or non-finite values.
        """
        a = check_observation(obs, self.obs_dim, where="SB3Policy.step")
        if a.ndim != 1:
            raise PolicyError(f"SB3Policy.step takes one observation ({self.obs_dim},), got {a.shape}; use actions()")
        return int(self.actions(a[None])[0])

    def actions(self, obs) -> np.ndarray:
        """Deterministic actions ``(batch,)`` int64 for observations ``(batch, obs_dim)``."""
        a = check_observation(obs, self.obs_dim, where="SB3Policy.actions")
        act, _ = self.model.predict(a, deterministic=True)
        return np.asarray(act, dtype=np.int64).reshape(-1)

    def logits(self, obs) -> np.ndarray:
        """Raw action logits ``(batch, n_actions)`` (the output of the action head, before softmax)."""
        import torch

        a = check_observation(obs, self.obs_dim, where="SB3Policy.logits")
        with torch.no_grad():
            return policy_logits(self.model.policy, torch.as_tensor(np.atleast_2d(a))).numpy()

    def score_module(self):
        """The torch module ``normalised observation -> logits`` (what the ONNX export wraps)."""
        import torch

        class _Logits(torch.nn.Module):
            def __init__(self, p):
                super().__init__()
                self.p = p

            def forward(self, x):
                return policy_logits(self.p, x)

        return _Logits(self.model.policy.to("cpu").eval())

    def close(self) -> None:
        pass


class ConstantPolicy:
    """Always the same catalog index: the nominal NMPC with one weight set."""

    raw_input = False

    def __init__(self, index: int):
        self.index = int(index)

    def reset(self) -> None:
        pass

    def step(self, obs) -> int:
        return self.index

    def close(self) -> None:
        pass


def load_policy(path: str | Path, catalog: Catalog | None = None):
    """Open a policy file: ``.zip`` (SB3), ``.onnx``, ``.json`` (a group rule, :mod:`wmpc_fmi.rl.rule`) or ``.pt``
    (a fitted Q network, :mod:`wmpc_fmi.rl.q_policy`).

    Raises:
        PolicyError: unknown suffix, missing file, or an action count (or, where the file stores one, a
            catalog hash) that differs from ``catalog``.
    """
    path = Path(path)
    if path.suffix == ".zip":
        return SB3Policy.load(path, catalog)
    if path.suffix == ".onnx":
        from .onnx_policy import OnnxPolicy

        return OnnxPolicy(path, catalog=catalog)
    if path.suffix == ".json":
        from .rule import GroupRulePolicy

        return GroupRulePolicy.load(path, catalog)
    if path.suffix == ".pt":
        from .q_policy import QPolicy

        return QPolicy.load(path, catalog)
    raise PolicyError(f"{path}: unknown policy format {path.suffix!r}; valid: .zip (stable-baselines3), .onnx, "
                      f".json (group rule), .pt (fitted Q)")
