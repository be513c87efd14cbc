"""Export a trained PPO policy to ONNX: observation ``(batch, obs_dim)`` float32 in, deterministic
action ``(batch,)`` int64 and logits ``(batch, n_actions)`` float32 out (opset 17).

The environment normalises its observations itself (no ``VecNormalize``), so the graph has no
normalisation layer; the observation bounds, the action count and the catalog hash are stored as
metadata so a deployment can check that policy, observation and catalog belong together.
"""

from __future__ import annotations

import json
import logging
import warnings
from pathlib import Path

import numpy as np

from ..mpc.catalog import Catalog
from .observation import PolicyError
from .policy import SB3Policy, check_action_count, policy_logits

logger = logging.getLogger(__name__)

OPSET = 17
INPUT_NAME = "observation"
OUTPUT_NAMES = ("action", "logits")


def export_onnx(policy: str | Path | SB3Policy, out: str | Path, *, catalog: Catalog | None = None,
                opset: int = OPSET) -> Path:
    """Write ``policy`` as an ONNX graph and check it with ``onnx.checker``.

    Args:
        policy: an :class:`SB3Policy` or the path of a PPO ``.zip``.
        out: the ``.onnx`` file to write.
        catalog: if given, its size must match the action count and its hash goes into the metadata.
        opset: ONNX opset (>= 17).

    Returns:
        The written path.

    Raises:
        PolicyError: action count differs from the catalog, or opset < 17.
        onnx.checker.ValidationError: the written graph is invalid.
    """
    import onnx
    import torch

    if opset < 17:
        raise PolicyError(f"export_onnx: opset {opset} < 17")
    pol = policy if isinstance(policy, SB3Policy) else SB3Policy.load(policy)
    check_action_count(pol.n_actions, catalog, where="export_onnx")
    torch_policy = pol.model.policy.to("cpu").eval()

    class _Graph(torch.nn.Module):
        def __init__(self, p):
            super().__init__()
            self.p = p

        def forward(self, obs):
            logits = policy_logits(self.p, obs)
            return torch.argmax(logits, dim=1), logits

    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    dummy = torch.zeros(1, pol.obs_dim, dtype=torch.float32)
    # the TorchScript exporter (dynamo=False): the torch.export one needs onnxscript, not a dependency here
    with torch.no_grad(), warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        torch.onnx.export(_Graph(torch_policy), (dummy,), str(out), input_names=[INPUT_NAME],
                          output_names=list(OUTPUT_NAMES), opset_version=opset, dynamo=False,
                          dynamic_axes={INPUT_NAME: {0: "batch"}, "action": {0: "batch"}, "logits": {0: "batch"}})
    model = onnx.load(str(out))
    space = pol.model.observation_space
    meta = {"wmpc.n_actions": str(pol.n_actions), "wmpc.obs_dim": str(pol.obs_dim),
            "wmpc.obs_low": json.dumps(np.asarray(space.low, float).round(6).tolist()),
            "wmpc.obs_high": json.dumps(np.asarray(space.high, float).round(6).tolist()),
            "wmpc.format": "wmpc-policy/1"}
    if catalog is not None:
        meta["wmpc.catalog_hash"] = catalog.content_hash
    for k, v in meta.items():
        entry = model.metadata_props.add()
        entry.key, entry.value = k, v
    onnx.checker.check_model(model, full_check=True)
    onnx.save(model, str(out))
    logger.info("wrote %s (%d actions, %d observations, opset %d)", out, pol.n_actions, pol.obs_dim, opset)
    return out
