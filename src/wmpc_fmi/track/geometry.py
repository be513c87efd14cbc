"""Plane-curve geometry: arc length, heading and curvature of point sequences.

All functions take and return SI units in the ENU frame; headings follow ``atan2(dy, dx)`` and are
returned unwrapped (continuous along the path).
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import CubicSpline


def chord_lengths(x: np.ndarray, y: np.ndarray, *, closed: bool) -> np.ndarray:
    """Distances between consecutive points.

    Args:
        x: ``(n,)`` east coordinates [m].
        y: ``(n,)`` north coordinates [m].
        closed: also return the closing piece from the last point back to the first.

    Returns:
        ``(n,)`` distances [m] if ``closed`` (the last one is the closing piece), else ``(n-1,)``.
    """
    if closed:
        return np.hypot(np.roll(x, -1) - x, np.roll(y, -1) - y)
    return np.hypot(np.diff(x), np.diff(y))


def _spline(x: np.ndarray, y: np.ndarray, *, closed: bool) -> tuple[CubicSpline, np.ndarray, float]:
    """Cubic spline through the points, parameterised by cumulative chord length.

    Returns:
        The vector spline ``u -> (x, y)``, the ``(n,)`` parameter value of each point [m] and the
        parameter length of the whole path [m] (including the closing piece for closed paths).
    """
    d = chord_lengths(x, y, closed=closed)
    u = np.concatenate(([0.0], np.cumsum(d)))
    pts = np.column_stack((x, y))
    if closed:
        pts = np.vstack((pts, pts[:1]))
        spl = CubicSpline(u, pts, bc_type="periodic")
        return spl, u[:-1], float(u[-1])
    spl = CubicSpline(u, pts, bc_type="not-a-knot")
    return spl, u, float(u[-1])


def heading_curvature(spl: CubicSpline, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Heading and signed curvature of a vector spline at parameter values ``u``.

    Args:
        spl: spline ``u -> (x, y)``.
        u: ``(n,)`` parameter values [m].

    Returns:
        ``(psi, kappa)``: ``(n,)`` unwrapped heading [rad] and ``(n,)`` curvature [1/m], left turn
        positive.
    """
    d1 = spl(u, 1)
    d2 = spl(u, 2)
    psi = np.unwrap(np.arctan2(d1[:, 1], d1[:, 0]))
    speed2 = d1[:, 0] ** 2 + d1[:, 1] ** 2
    kappa = (d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]) / speed2 ** 1.5
    return psi, kappa


def geometry_at_points(x: np.ndarray, y: np.ndarray, *, closed: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Arc length, heading and curvature at the given points, without moving them.

    A cubic spline through the points (periodic for closed paths) gives continuous heading and
    curvature; the points themselves are kept as they are.

    Args:
        x: ``(n,)`` east coordinates [m].
        y: ``(n,)`` north coordinates [m].
        closed: the path is a lap; the last point connects back to the first.

    Returns:
        ``(s, psi, kappa, length)``: ``(n,)`` chord arc length [m] with ``s[0] = 0``, ``(n,)``
        unwrapped heading [rad], ``(n,)`` curvature [1/m] and the path length [m] (with the closing
        piece for closed paths).
    """
    spl, u, length = _spline(x, y, closed=closed)
    psi, kappa = heading_curvature(spl, u)
    return u, psi, kappa, length


def resample(x: np.ndarray, y: np.ndarray, *, closed: bool, ds: float, smoothing: float = 0.0
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]:
    """Resample a path at (nearly) equal arc-length steps on a smooth cubic spline.

    Args:
        x: ``(n,)`` east coordinates [m].
        y: ``(n,)`` north coordinates [m].
        closed: the path is a lap (periodic spline; the first point is not repeated at the end).
        ds: target step [m]; closed paths use ``length / round(length / ds)`` so the lap closes evenly.
        smoothing: width [m] of a periodic Gaussian pre-filter on the input points (0: interpolate the
            points exactly). A filter of a few metres removes survey noise from measured centre lines.

    Returns:
        ``(s, x, y, psi, kappa, length)`` of the resampled path, each ``(m,)`` [m, m, m, rad, 1/m],
        and the path length [m].
    """
    if smoothing > 0:
        x, y = _smooth_points(x, y, closed=closed, width=smoothing)
    spl, u, total = _spline(x, y, closed=closed)
    # 1. true arc length of the spline on a dense parameter grid
    n_dense = max(int(np.ceil(total / (ds / 8))), 64)
    ud = np.linspace(0.0, total, n_dense + 1)
    pd = spl(ud)
    sd = np.concatenate(([0.0], np.cumsum(np.hypot(np.diff(pd[:, 0]), np.diff(pd[:, 1])))))
    length = float(sd[-1])
    # 2. equal arc-length samples, mapped back to the spline parameter
    if closed:
        m = max(int(round(length / ds)), 3)
        s = np.arange(m) * (length / m)
    else:
        m = max(int(round(length / ds)), 1)
        s = np.linspace(0.0, length, m + 1)
    us = np.interp(s, sd, ud)
    p = spl(us)
    psi, kappa = heading_curvature(spl, us)
    return s, p[:, 0].copy(), p[:, 1].copy(), psi, kappa, length


def _smooth_points(x: np.ndarray, y: np.ndarray, *, closed: bool, width: float) -> tuple[np.ndarray, np.ndarray]:
    """Gaussian filter of standard deviation ``width`` metres along the path (periodic when closed)."""
    d = chord_lengths(x, y, closed=closed)
    h = float(np.median(d))
    sigma = width / h
    if sigma < 0.3:
        return x, y
    half = int(np.ceil(3 * sigma))
    k = np.exp(-0.5 * (np.arange(-half, half + 1) / sigma) ** 2)
    k /= k.sum()
    out = []
    for c in (x, y):
        if closed:
            padded = np.concatenate((c[-half:], c, c[:half]))
        else:
            padded = np.concatenate((2 * c[0] - c[half:0:-1], c, 2 * c[-1] - c[-2:-half - 2:-1]))
        out.append(np.convolve(padded, k, mode="valid"))
    return out[0], out[1]


def self_intersections(x: np.ndarray, y: np.ndarray, *, closed: bool) -> list[tuple[int, int]]:
    """Pairs of non-adjacent polyline pieces that cross.

    Args:
        x: ``(n,)`` east coordinates [m].
        y: ``(n,)`` north coordinates [m].
        closed: include the closing piece.

    Returns:
        List of ``(i, j)`` with ``i < j``: piece ``i`` (point ``i`` to ``i+1``) crosses piece ``j``.
    """
    p = np.column_stack((x, y))
    q = np.roll(p, -1, axis=0) if closed else p[1:]
    if not closed:
        p = p[:-1]
    n = len(p)
    hits = []
    lo = np.minimum(p, q)
    hi = np.maximum(p, q)
    for i in range(n):
        j = np.arange(i + 2, n)
        if closed and i == 0:
            j = j[j != n - 1]
        if len(j) == 0:
            continue
        box = (lo[j, 0] <= hi[i, 0]) & (hi[j, 0] >= lo[i, 0]) & (lo[j, 1] <= hi[i, 1]) & (hi[j, 1] >= lo[i, 1])
        j = j[box]
        if len(j) == 0:
            continue
        r = q[i] - p[i]
        sv = q[j] - p[j]
        den = r[0] * sv[:, 1] - r[1] * sv[:, 0]
        qp = p[j] - p[i]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (qp[:, 0] * sv[:, 1] - qp[:, 1] * sv[:, 0]) / den
            w = (qp[:, 0] * r[1] - qp[:, 1] * r[0]) / den
        ok = (den != 0) & (t >= 0) & (t <= 1) & (w >= 0) & (w <= 1)
        hits.extend((i, int(k)) for k in j[ok])
    return hits
