"""The deployed policy: an ONNX graph run by onnxruntime, with the same ``reset``/``step``/``close``
as the other policies (see :mod:`wmpc_fmi.rl.onnx_export` for the graph's inputs and outputs).

Unlike :class:`~wmpc_fmi.rl.policy.SB3Policy` it takes the observation in SI units (the environment's
``info["raw_observation"]``): the normalisation is part of the graph (:attr:`OnnxPolicy.raw_input`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..mpc.catalog import Catalog
from .observation import PolicyError, check_action_count, check_observation


class OnnxPolicy:
    """Run an exported policy with onnxruntime (CPU, one thread by default).

    Args:
        path: the ``.onnx`` file written by :func:`~wmpc_fmi.rl.onnx_export.export_onnx`.
        catalog: if given, must have as many sets as the policy has actions (and, where the file
            stores one, the same content hash).
        threads: intra-op threads of the session.

    Raises:
        PolicyError: missing/unreadable file, wrong graph signature, or a catalog that does not fit.
    """

    #: ``step`` takes the raw (SI) observation, not the normalised one.
    raw_input = True

    def __init__(self, path: str | Path, catalog: Catalog | None = None, *, threads: int = 1):
        import onnxruntime as ort

        self.path = Path(path)
        if not self.path.is_file():
            raise PolicyError(f"{self.path}: no such ONNX policy")
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = int(threads)
        opts.inter_op_num_threads = 1
        try:
            self._session = ort.InferenceSession(str(self.path), opts, providers=["CPUExecutionProvider"])
        except Exception as exc:  # noqa: BLE001 - onnxruntime raises its own untyped errors
            raise PolicyError(f"{self.path}: onnxruntime cannot load it: {exc}") from exc
        inputs, outputs = self._session.get_inputs(), self._session.get_outputs()
        names = [o.name for o in outputs]
        if len(inputs) != 1 or names[:2] != ["action", "logits"]:
            raise PolicyError(f"{self.path}: expected input 'observation' and outputs ['action', 'logits'], "
                              f"got {[i.name for i in inputs]} -> {names}")
        self._input = inputs[0].name
        self.obs_dim = int(inputs[0].shape[1])
        self.n_actions = int(outputs[1].shape[1])
        self.metadata = dict(self._session.get_modelmeta().custom_metadata_map)
        self.check_catalog(catalog)

    def check_catalog(self, catalog: Catalog | None) -> None:
        """Raise :class:`PolicyError` if ``catalog`` does not fit this policy."""
        check_action_count(self.n_actions, catalog, where=f"OnnxPolicy({self.path.name})")
        stored = self.metadata.get("wmpc.catalog_hash")
        if catalog is not None and stored and stored != catalog.content_hash:
            raise PolicyError(f"OnnxPolicy({self.path.name}): trained for catalog {stored[:12]}…, "
                              f"given {catalog.content_hash[:12]}… ({catalog.source})")

    def reset(self) -> None:
        """Nothing to reset (the policy has no memory)."""

    def run(self, obs) -> tuple[np.ndarray, np.ndarray]:
        """``(actions (batch,) int64, logits (batch, n_actions))`` for SI observations ``(batch, obs_dim)``."""
        a = check_observation(obs, self.obs_dim, where="OnnxPolicy")
        action, logits = self._session.run(None, {self._input: np.atleast_2d(a).astype(np.float32, copy=False)})
        return action.astype(np.int64), logits

    def step(self, obs) -> int:
        """Catalog index for one SI observation ``(obs_dim,)``.

        Raises:
            ObservationError: wrong shape or non-finite values.
        """
        a = check_observation(obs, self.obs_dim, where="OnnxPolicy.step")
        if a.ndim != 1:
            raise PolicyError(f"OnnxPolicy.step takes one observation ({self.obs_dim},), got {a.shape}; use run()")
        return int(self.run(a)[0][0])

    def close(self) -> None:
        self._session = None
