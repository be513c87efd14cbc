"""Exact two-objective Pareto front and hypervolume (both objectives minimised)."""

from __future__ import annotations

import numpy as np


def pareto_mask(Y: np.ndarray) -> np.ndarray:
    """``(n,)`` bool: True where row ``Y[i]`` of ``(n, 2)`` is not dominated by any other row."""
    Y = np.asarray(Y, float).reshape(-1, 2)
    keep = np.ones(len(Y), bool)
    for i, y in enumerate(Y):
        dominated = np.all(Y <= y, axis=1) & np.any(Y < y, axis=1)
        keep[i] = not np.any(dominated)
    return keep


def dominated_by(y, Y: np.ndarray) -> np.ndarray:
    """Indices of the rows of ``Y (n, 2)`` that dominate point ``y (2,)``."""
    Y = np.asarray(Y, float).reshape(-1, 2)
    y = np.asarray(y, float).reshape(2)
    return np.flatnonzero(np.all(Y <= y, axis=1) & np.any(Y < y, axis=1))


def hypervolume_2d(Y: np.ndarray, ref_point) -> float:
    """Area dominated by the points ``Y (n, 2)`` and bounded by ``ref_point (2,)``.

    Points that do not dominate the reference point strictly add nothing.
    """
    r = np.asarray(ref_point, float).reshape(2)
    Y = np.asarray(Y, float).reshape(-1, 2)
    # 1. keep the points inside the reference box, 2. keep the non-dominated ones
    Y = Y[np.all(Y < r, axis=1) & np.all(np.isfinite(Y), axis=1)]
    if len(Y) == 0:
        return 0.0
    Y = Y[pareto_mask(Y)]
    # 3. sort by the first objective (the second then falls) and 4. add up the vertical slabs
    Y = Y[np.lexsort((Y[:, 1], Y[:, 0]))]
    x_next = np.append(Y[1:, 0], r[0])
    return float(np.sum((x_next - Y[:, 0]) * (r[1] - Y[:, 1])))


def exclusive_hypervolume(y, Y: np.ndarray, ref_point) -> float:
    """Hypervolume that point ``y (2,)`` adds to the set ``Y (n, 2)``: HV(Y ∪ {y}) − HV(Y)."""
    Y = np.asarray(Y, float).reshape(-1, 2)
    return hypervolume_2d(np.vstack([Y, np.reshape(y, (1, 2))]), ref_point) - hypervolume_2d(Y, ref_point)
