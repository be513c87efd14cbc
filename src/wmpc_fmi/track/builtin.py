"""The project's own tracks, generated from straight / clothoid / arc primitives (no data files).

A track is a turtle-graphics sequence of straights and corners. Each corner is a clothoid entry, an
arc and a clothoid exit, so curvature is continuous along the lap (linear ramps, no jumps). The lap
is closed exactly: (1) the last corner's angle is set so all turns sum to +360 degrees
(anticlockwise lap), and (2) the lengths of two straights of different direction are solved from
a 2x2 linear system so the end point meets the start point (a straight adds ``L (cos psi, sin psi)``
and its heading does not depend on any straight length).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import TrackFormatError


@dataclass(frozen=True)
class Straight:
    """A straight of ``length`` metres; ``solve=True`` lets the closure choose its length."""

    length: float
    solve: bool = False


@dataclass(frozen=True)
class Corner:
    """A corner turning ``angle_deg`` (left positive) on radius ``radius`` [m].

    ``transition`` is the length [m] of each clothoid (entry and exit); it must leave a non-negative arc.
    ``angle_deg=None`` marks the closing corner whose angle makes the turns sum to 360 degrees.
    """

    angle_deg: float | None
    radius: float
    transition: float = 20.0


@dataclass(frozen=True)
class Design:
    name: str
    description: str
    pieces: tuple


DESIGNS = {
    "tech": Design("tech", "technical circuit, ~2.4 km: a hairpin, an S-bend, a chicane, slow 90-degree and medium corners", (
        Straight(400.0, solve=True),
        Corner(90, 30, 18),
        Straight(290),
        Corner(60, 50, 18),
        Straight(80),
        Corner(-60, 40, 18),  # S-bend
        Straight(130),
        Corner(90, 25, 15),
        Straight(280),
        Corner(170, 18, 12),  # hairpin
        Straight(120),
        Corner(-100, 30, 18),
        Straight(100),
        Corner(-60, 40, 18),
        Straight(80),
        Corner(80, 35, 18),
        Straight(60, solve=True),
        Corner(-35, 50, 15),
        Corner(35, 50, 15),  # chicane
        Straight(60),
        Corner(None, 30, 18),
    )),
    "flow": Design("flow", "flowing circuit, ~2 km: fast sweepers and medium corners, one slow corner", (
        Straight(350.0, solve=True),
        Corner(70, 120, 40),
        Straight(100),
        Corner(50, 80, 30),
        Straight(80),
        Corner(-40, 110, 30),
        Corner(100, 60, 30),
        Straight(100),
        Corner(60, 90, 30),
        Corner(-50, 120, 35),
        Straight(50),
        Corner(70, 50, 25),
        Straight(150, solve=True),
        Corner(None, 30, 20),
    )),
    "oval": Design("oval", "oval, ~1.2 km: two straights and two 180-degree turns of radius 80 m", (
        Straight(290.0),
        Corner(180, 80, 60),
        Straight(290.0),
        Corner(None, 80, 60),
    )),
}


def _corner_kappa(c: Corner, angle: float) -> tuple[float, float]:
    """Signed arc curvature and arc length of a corner of ``angle`` rad."""
    k = math.copysign(1.0 / c.radius, angle)
    arc = abs(angle) * c.radius - c.transition
    if arc < 0:
        raise TrackFormatError(f"builtin corner {c}: transitions of {c.transition} m leave a negative arc ({arc:.1f} m)")
    return k, arc


def _knots(pieces, lengths: dict[int, float], closing_angle: float) -> tuple[np.ndarray, np.ndarray]:
    """Breakpoints ``(s_k, kappa_k)`` of the piecewise-linear curvature profile."""
    s_k, k_k = [0.0], [0.0]
    for i, p in enumerate(pieces):
        if isinstance(p, Straight):
            s_k.append(s_k[-1] + lengths.get(i, p.length))
            k_k.append(0.0)
        else:
            ang = closing_angle if p.angle_deg is None else math.radians(p.angle_deg)
            k, arc = _corner_kappa(p, ang)
            for ds, kv in ((p.transition, k), (arc, k), (p.transition, 0.0)):
                s_k.append(s_k[-1] + ds)
                k_k.append(kv)
    return np.asarray(s_k), np.asarray(k_k)


def _integrate(s_k: np.ndarray, k_k: np.ndarray, h: float) -> tuple[np.ndarray, ...]:
    """Heading and position on a fine grid of step ~h, trapezoidal in kappa and in (cos psi, sin psi)."""
    length = float(s_k[-1])
    m = int(math.ceil(length / h))
    s = np.linspace(0.0, length, m + 1)
    kappa = np.interp(s, s_k, k_k)
    d = np.diff(s)
    psi = np.concatenate(([0.0], np.cumsum(0.5 * (kappa[1:] + kappa[:-1]) * d)))
    c, sn = np.cos(psi), np.sin(psi)
    x = np.concatenate(([0.0], np.cumsum(0.5 * (c[1:] + c[:-1]) * d)))
    y = np.concatenate(([0.0], np.cumsum(0.5 * (sn[1:] + sn[:-1]) * d)))
    return s, x, y, psi, kappa


def generate(name: str, ds: float = 1.0) -> tuple[np.ndarray, ...]:
    """Generate a built-in track.

    Args:
        name: key of :data:`DESIGNS`.
        ds: sample step [m] (the lap uses ``length / round(length / ds)``).

    Returns:
        ``(s, x, y, psi, kappa, length)``: ``(n,)`` arrays [m, m, m, rad, 1/m] without a repeated end
        point, and the lap length [m].

    Raises:
        TrackFormatError: unknown name or an inconsistent design.
    """
    if name not in DESIGNS:
        raise TrackFormatError(f"unknown built-in track {name!r}; valid: {sorted(DESIGNS)}")
    pieces = DESIGNS[name].pieces
    # 1. closing corner angle: all turns sum to 2 pi
    fixed = sum(math.radians(p.angle_deg) for p in pieces if isinstance(p, Corner) and p.angle_deg is not None)
    closing = 2 * math.pi - fixed
    h = 0.05
    # 2. solve the free straights so the end meets the start
    free = [i for i, p in enumerate(pieces) if isinstance(p, Straight) and p.solve]
    lengths: dict[int, float] = {}
    if free:
        if len(free) != 2:
            raise TrackFormatError(f"builtin {name}: need exactly 0 or 2 straights with solve=True, got {len(free)}")
        lengths = {i: 0.0 for i in free}
        s_k, k_k = _knots(pieces, lengths, closing)
        s, x, y, psi, _ = _integrate(s_k, k_k, h)
        # heading of each free straight = heading at its start knot
        starts = [float(s_k[sum(1 if isinstance(q, Straight) else 3 for q in pieces[:i])]) for i in free]
        u = np.array([[math.cos(np.interp(v, s, psi)), math.sin(np.interp(v, s, psi))] for v in starts]).T
        sol = np.linalg.solve(u, -np.array([x[-1], y[-1]]))
        if np.any(sol <= 0):
            raise TrackFormatError(f"builtin {name}: closure needs straight lengths {sol}, not all positive")
        lengths = dict(zip(free, sol.tolist()))
    s_k, k_k = _knots(pieces, lengths, closing)
    s, x, y, psi, kappa = _integrate(s_k, k_k, h)
    # 3. remove the (tiny) integration residual linearly along s, so the lap closes exactly
    t = s / s[-1]
    x = x - t * x[-1]
    y = y - t * y[-1]
    length = float(s[-1])
    n = max(int(round(length / ds)), 10)
    so = np.arange(n) * (length / n)
    out = [np.interp(so, s, arr) for arr in (x, y, psi, kappa)]
    return (so, *out, length)
