"""Pareto front and hypervolume of the evaluation (both objectives minimised), on BoTorch.

BoTorch maximises, so every function negates the objectives before calling
:func:`botorch.utils.multi_objective.pareto.is_non_dominated` or
:class:`~botorch.utils.multi_objective.box_decompositions.dominated.DominatedPartitioning`
(exact for two objectives). ``wmpc_fmi.mobo.optimizer`` computes its hypervolume the same way.
"""

from __future__ import annotations

import numpy as np


def _as_points(Y) -> np.ndarray:
    return np.asarray(Y, float).reshape(-1, 2)


def pareto_mask(Y) -> np.ndarray:
    """``(n,)`` bool: True where row ``Y[i]`` of ``(n, 2)`` is not dominated by any other row.

    Duplicate rows are all kept (none dominates the other).
    """
    import torch
    from botorch.utils.multi_objective.pareto import is_non_dominated

    Y = _as_points(Y)
    if len(Y) == 0:
        return np.zeros(0, bool)
    return is_non_dominated(-torch.as_tensor(Y, dtype=torch.float64), deduplicate=False).numpy()


def dominated_by(y, Y) -> np.ndarray:
    """Indices of the rows of ``Y (n, 2)`` that dominate point ``y (2,)`` (no worse in both, better in one)."""
    Y = _as_points(Y)
    y = np.asarray(y, float).reshape(2)
    return np.flatnonzero(np.all(Y <= y, axis=1) & np.any(Y < y, axis=1))


def hypervolume_2d(Y, ref_point) -> float:
    """Area dominated by the points ``Y (n, 2)`` and bounded by ``ref_point (2,)``.

    Rows with NaN and points that do not dominate the reference point strictly add nothing.
    """
    import torch
    from botorch.utils.multi_objective.box_decompositions.dominated import DominatedPartitioning

    r = np.asarray(ref_point, float).reshape(2)
    Y = _as_points(Y)
    # 1. drop non-finite rows and rows outside the reference box
    Y = Y[np.all(np.isfinite(Y), axis=1) & np.all(Y < r, axis=1)]
    if len(Y) == 0:
        return 0.0
    # 2. negate (BoTorch maximises) and 3. let the box decomposition add up the dominated boxes
    part = DominatedPartitioning(ref_point=-torch.as_tensor(r, dtype=torch.float64),
                                 Y=-torch.as_tensor(Y, dtype=torch.float64))
    return float(part.compute_hypervolume())


def exclusive_hypervolume(y, Y, ref_point) -> float:
    """Hypervolume that point ``y (2,)`` adds to the set ``Y (n, 2)``: HV(Y ∪ {y}) − HV(Y) (>= 0)."""
    Y = _as_points(Y)
    gain = hypervolume_2d(np.vstack([Y, np.reshape(y, (1, 2))]), ref_point) - hypervolume_2d(Y, ref_point)
    return gain if gain > 1e-12 else 0.0  # round-off of the two sums is not a gain
