"""Export a trained PPO policy to ONNX: the observation in SI units ``(batch, obs_dim)`` float32 in,
deterministic action ``(batch,)`` int64 and logits ``(batch, n_actions)`` float32 out (opset >= 17).

The observation normalisation (:class:`~wmpc_fmi.rl.observation.Normalisation`, an affine map and a
clip) is the first layer of the graph, so a deployment feeds ``[v, rms_lat, rms_vel, v_ref(n),
yaw_rate_ref(n)]`` in m/s, m, m/s, m/s and rad/s. The map, the entry names, the action count, the
preview and switching times and the catalog hash are stored as metadata (``wmpc.*`` keys) so a
deployment can check that policy, observation and catalog belong together.
"""

from __future__ import annotations

import logging
import warnings
from pathlib import Path

from ..common.files import file_sha256
from ..mpc.catalog import Catalog
from .config import EnvOptions, run_config, run_record
from .observation import Normalisation, PolicyError
from .policy import SB3Policy, check_action_count

logger = logging.getLogger(__name__)

OPSET = 17
INPUT_NAME = "observation"
OUTPUT_NAMES = ("action", "logits")


def export_onnx(policy: str | Path | SB3Policy, out: str | Path, *, catalog: Catalog | None = None,
                env_options: EnvOptions | None = None, opset: int = OPSET) -> Path:
    """Write ``policy`` as an ONNX graph (normalisation, actor, argmax) and check it with ``onnx.checker``.

    Args:
        policy: an :class:`SB3Policy`, a :class:`~wmpc_fmi.rl.q_policy.QPolicy` (its Q-values are the logits), or
            the path of a PPO ``.zip`` or a fitted-Q ``.pt``.
        out: the ``.onnx`` file to write.
        catalog: if given, its size must match the action count (and its hash the training run's, where
            the run's ``config.yaml`` is found); its hash goes into the metadata.
        env_options: the observation and reward options the policy was trained with; default: the
            training run's ``config.yaml`` next to a policy file, else :class:`EnvOptions` defaults.
        opset: ONNX opset (>= 17).

    Returns:
        The written path.

    Raises:
        PolicyError: action count or catalog hash differs from the catalog, the observation size differs
            from the options', or opset < 17.
        ConfigError: the training run's ``config.yaml`` is invalid.
        onnx.checker.ValidationError: the written graph is invalid.
    """
    import onnx
    import torch

    if opset < 17:
        raise PolicyError(f"export_onnx: opset {opset} < 17")
    from .q_policy import QPolicy

    from_file = not isinstance(policy, (SB3Policy, QPolicy))
    if from_file and Path(policy).suffix == ".pt":
        pol = QPolicy.load(policy)
    else:
        pol = SB3Policy.load(policy) if from_file else policy
    check_action_count(pol.n_actions, catalog, where="export_onnx")
    run_hash = None
    if from_file:
        run_env, run_hash = run_config(policy)
        env_options = env_options or run_env
    if catalog is not None and run_hash and run_hash != catalog.content_hash:
        raise PolicyError(f"export_onnx: {policy} was trained on catalog {run_hash[:12]}…, "
                          f"given {catalog.content_hash[:12]}… ({catalog.source})")
    if env_options is None:
        logger.warning("export_onnx: no training config.yaml found; using the default observation options")
        env_options = EnvOptions()
    norm = Normalisation.from_options(env_options.observation, env_options.reward)
    if norm.size != pol.obs_dim:
        raise PolicyError(f"export_onnx: the policy takes {pol.obs_dim} observations, the options give "
                          f"{norm.size} (n_preview={env_options.observation.n_preview})")
    scores = pol.score_module()

    class _Graph(torch.nn.Module):
        def __init__(self, p):
            super().__init__()
            self.p = p
            for name in ("scale", "offset", "low", "high"):
                self.register_buffer(name, torch.as_tensor(getattr(norm, name)))

        def forward(self, obs):
            # 1. normalise (same float32 arithmetic as Normalisation.__call__), 2. actor or Q network, 3. argmax
            x = torch.maximum(torch.minimum(obs * self.scale + self.offset, self.high), self.low)
            logits = self.p(x)
            return torch.argmax(logits, dim=1), logits

    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    dummy = torch.zeros(1, pol.obs_dim, dtype=torch.float32)
    # the TorchScript exporter (dynamo=False): the torch.export one needs onnxscript, not a dependency here
    with torch.no_grad(), warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        torch.onnx.export(_Graph(scores), (dummy,), str(out), input_names=[INPUT_NAME],
                          output_names=list(OUTPUT_NAMES), opset_version=opset, dynamo=False,
                          dynamic_axes={INPUT_NAME: {0: "batch"}, "action": {0: "batch"}, "logits": {0: "batch"}})
    model = onnx.load(str(out))
    o = env_options
    meta = {"wmpc.format": "wmpc-policy/2", "wmpc.learner": "fitted-q" if isinstance(pol, QPolicy) else "ppo", "wmpc.n_actions": str(pol.n_actions), "wmpc.obs_dim": str(pol.obs_dim),
            "wmpc.obs_units": "SI (normalised inside the graph)", **norm.metadata(),
            "wmpc.n_preview": str(o.observation.n_preview), "wmpc.lookahead_s": repr(o.observation.lookahead),
            "wmpc.switching_time_s": repr(o.switching_time)}
    cat_hash = catalog.content_hash if catalog is not None else run_hash
    if cat_hash:
        meta["wmpc.catalog_hash"] = cat_hash
    # the loop profile of the training episodes (the catalog's unless the options named one)
    meta["wmpc.profile"] = o.profile or (getattr(catalog, "profile", None) if catalog is not None else None) or "paper"
    # provenance: the file it was exported from and the evaluation version of its training episodes
    if from_file:
        meta["wmpc.source_sha256"] = file_sha256(policy)
        version = run_record(policy).get("evaluation_version")
        if isinstance(version, dict) and version.get("id"):
            meta["wmpc.evaluation_version"] = str(version["id"])
    for k, v in meta.items():
        entry = model.metadata_props.add()
        entry.key, entry.value = k, v
    onnx.checker.check_model(model, full_check=True)
    onnx.save(model, str(out))
    logger.info("wrote %s (%d actions, %d observations, opset %d)", out, pol.n_actions, pol.obs_dim, opset)
    return out

