"""Figures of a closed-loop lap: path, velocity, lateral deviation and the g-g diagram."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..common.figures import save_figure


def _span(values) -> str:
    lo, hi = float(np.min(values)), float(np.max(values))
    return f"{lo:g}" if lo == hi else f"{lo:g}…{hi:g}"


def brake_limit_of(log) -> float | None:
    """The constant braking limit the log's g-g ratio used (its loop profile's, e.g. the paper loop's 3.5 m/s^2),
    or ``None`` for the g-g-v table's ``|a_x,min(v)|``."""
    b = (log.meta.get("profile_conditions") or {}).get("brake_limit")
    return None if b is None else float(b)


def gg_points(log, vehicle, brake_limit: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The g-g panel's coordinates: ``(a_y / a_y,max(v), a_x / a_x,lim(v))``, each ``(n,)``.

    ``a_x,lim`` is the limit the combined-acceleration ratio checks against
    (:func:`wmpc_fmi.vehicle.gg_ratio`): ``a_x,max(v)`` when accelerating and, when braking, ``brake_limit``
    or else ``|a_x,min(v)|``. So a point's squared distance from the origin is the step's g-g ratio, and the
    unit circle is the limit on both sides.
    """
    v = log.x[:, 3]
    ax = log.cmd[:, 0]
    brake = -vehicle.ggv.ax_min_at(v) if brake_limit is None else brake_limit
    ax_lim = np.where(ax >= 0, vehicle.ggv.ax_max_at(v), brake)
    return v * log.x[:, 5] / vehicle.ggv.ay_max_at(v), ax / ax_lim


def plot_lap(log, ref, path: str | Path, *, title: str = "") -> Path:
    """Write a 2 x 2 figure of a :class:`~wmpc_fmi.sim.lap.LapLog` on its reference to ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..vehicle import load_vehicle_params

    veh = load_vehicle_params()
    fig, ax = plt.subplots(2, 2, figsize=(12, 9))
    a = ax[0, 0]
    a.plot(ref.x, ref.y, color="0.6", lw=1, label="reference")
    if ref.left is not None:
        a.plot(ref.left[:, 0], ref.left[:, 1], color="0.8", lw=0.7)
        a.plot(ref.right[:, 0], ref.right[:, 1], color="0.8", lw=0.7)
    sc = a.scatter(log.x[:, 0], log.x[:, 1], c=np.abs(log.lat_dev), s=2, cmap="viridis", label="driven")
    fig.colorbar(sc, ax=a, label="|lateral deviation| [m]")
    a.set_aspect("equal")
    a.set_xlabel("x [m]")
    a.set_ylabel("y [m]")
    a.legend(loc="best")
    a = ax[0, 1]
    a.plot(log.t, log.v_ref, label="v_ref")
    a.plot(log.t, log.x[:, 3], label="v_lon")
    a.set_xlabel("t [s]")
    a.set_ylabel("speed [m/s]")
    a.legend()
    a = ax[1, 0]
    a.plot(log.t, log.lat_dev, label="lateral deviation [m]")
    a.plot(log.t, log.vel_dev, label="velocity deviation [m/s]", alpha=0.7)
    curve = log.group == 1
    a.fill_between(log.t, -1, 1, where=curve, color="orange", alpha=0.12, transform=a.get_xaxis_transform(),
                   label="curve segments")
    a.set_xlabel("t [s]")
    a.legend()
    a = ax[1, 1]
    brake = brake_limit_of(log)
    gx, gy = gg_points(log, veh, brake)
    a.scatter(gx, gy, s=2, c=log.gg_ratio, cmap="magma", vmin=0, vmax=1.1)
    # the limit the ratio checks against, drawn per side: a_x,max(v) above, the braking limit below
    th = np.linspace(0, np.pi, 100)
    g = veh.ggv
    a.plot(np.cos(th), np.sin(th), "k--", lw=0.8,
           label=f"accelerating: a_x,max(v) = {_span(g.ax_max)} m/s²")
    a.plot(np.cos(th), -np.sin(th), "b--", lw=0.8,
           label=f"braking: |a_x,min(v)| = {_span(np.abs(g.ax_min))} m/s²" if brake is None else
           f"braking: {brake:g} m/s² ({log.meta.get('profile', 'loop')} profile's constant)")
    a.set_aspect("equal")
    a.set_xlabel(f"a_y / a_y,max(v)  (a_y,max = {_span(g.ay_max)} m/s²)")
    a.set_ylabel("a_x / a_x,lim(v)  (limit 1 = ratio 1)")
    a.legend(loc="lower left", fontsize=7)
    a.set_title(f"g-g, max ratio {np.max(log.gg_ratio):.3f} (the circle is ratio 1)" if len(gx) else "g-g")
    return save_figure(fig, path, title=title or ref.name, dpi=110)
