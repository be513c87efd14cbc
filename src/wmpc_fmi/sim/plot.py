"""Figures of a closed-loop lap: path, velocity, lateral deviation and the g-g diagram."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..common.figures import save_figure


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
    v = log.x[:, 3]
    ay = v * log.x[:, 5]
    ax_ = log.cmd[:, 0]
    a.scatter(ay / veh.ggv.ay_max_at(v), ax_ / veh.ggv.ax_max_at(v), s=2, c=log.gg_ratio, cmap="magma", vmin=0,
              vmax=1.1)
    th = np.linspace(0, 2 * np.pi, 200)
    a.plot(np.cos(th), np.sin(th), "k--", lw=0.8)
    a.set_aspect("equal")
    a.set_xlabel("a_y / a_y,max")
    a.set_ylabel("a_x / a_x,max")
    a.set_title(f"g-g (max ratio {np.max(log.gg_ratio):.3f})")
    return save_figure(fig, path, title=title or ref.name, dpi=110)
