"""Figures of a SIL run: the lap figure of :func:`wmpc_fmi.sim.plot.plot_lap` and a timeline of the nodes
(lateral deviation with the fault windows, active weight set, node and selection state, rejected frames)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..common.figures import save_figure


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_timeline(trace: dict, lat_dev, path: str | Path, *, title: str = "", faults=()) -> Path:
    """Write the node timeline of a run (``trace`` of :class:`~wmpc_fmi.can.loop.SilResult`) to ``path``."""
    plt = _plt()
    t = trace["t"]
    fig, ax = plt.subplots(4, 1, figsize=(11, 9), sharex=True)
    ax[0].plot(t, lat_dev, lw=1)
    ax[0].set_ylabel("lateral dev. [m]")
    top = ax[0].get_ylim()[1]
    span = top - ax[0].get_ylim()[0]
    for i, f in enumerate(faults):
        end = min(f.end, float(t[-1]) if len(t) else f.end) if not math.isinf(f.end) else (t[-1] if len(t) else 0)
        for a in ax:
            a.axvspan(f.start, end, color="red", alpha=0.06)
        ax[0].text(f.start, top - 0.09 * i * span, f" {f.kind.value} {'/'.join(f.messages)}", va="top", fontsize=7,
                   color="darkred")
    ax[1].step(t, trace["active_set"], where="post")
    ax[1].set_ylabel("active set")
    ax[2].step(t, trace["node_state"], where="post", label="node (0 normal, 1 extrapolating, 2 safe stop)")
    ax[2].step(t, trace["select_state"], where="post", label="selection (0 default, 1 valid, 2 hold, 3 fallback)",
               alpha=0.8)
    ax[2].set_yticks([0, 1, 2, 3])
    ax[2].legend(loc="upper left", fontsize=8)
    ax[3].plot(t, trace["rejected"], label="rejected frames (cumulative)")
    ax[3].plot(t, trace["stale_cycles"], label="stale cycles", alpha=0.8)
    ax[3].legend(loc="upper left", fontsize=8)
    ax[3].set_xlabel("t [s]")
    return save_figure(fig, path, title=title, dpi=100)


def plot_sil(result, out: str | Path, *, title: str = "", faults=()) -> list[Path]:
    """Write ``lap.png`` (path, speed, deviations, g-g) and ``timeline.png`` of a SIL result into ``out``."""
    from ..sim.plot import plot_lap

    out = Path(out)
    p1 = plot_lap(result.log, result.reference, out / "lap.png", title=title)
    p2 = plot_timeline(result.trace, result.log.lat_dev, out / "timeline.png", title=title, faults=faults)
    return [p1, p2]


def plot_replay(decoded: dict, path: str | Path, *, title: str = "") -> Path:
    """Figure of a decoded log (:func:`wmpc_fmi.can.replay.read_log`): path, speed, commands, NMPC status."""
    plt = _plt()
    sig = decoded["signals"]
    fig, ax = plt.subplots(2, 3, figsize=(15, 8))

    def series(msg, name):
        d = sig.get(msg)
        if d is None or name not in d:
            return np.zeros(0), np.zeros(0)
        return d["t"], d[name]

    _, x = series("VehPosition", "PosX")
    _, y = series("VehPosition", "PosY")
    ax[0, 0].plot(x, y, lw=1)
    ax[0, 0].set_aspect("equal")
    ax[0, 0].set_title("VehPosition")
    ax[0, 0].set_xlabel("PosX [m]")
    ax[0, 0].set_ylabel("PosY [m]")
    ax[0, 1].plot(*series("VehMotion", "VLon"), label="VLon [m/s]")
    ax[0, 1].plot(*series("VehDynamics", "YawRate"), label="YawRate [rad/s]")
    ax[0, 1].legend()
    ax[0, 1].set_title("vehicle state")
    ax[0, 2].plot(*series("ActuatorCmd", "AccelReq"), label="AccelReq [m/s^2]")
    t, sr = series("ActuatorCmd", "SteerRateReq")
    ax[0, 2].plot(t, sr * 10, label="SteerRateReq x10 [rad/s]")
    ax[0, 2].legend()
    ax[0, 2].set_title("ActuatorCmd")
    ax[1, 0].plot(*series("NmpcStatus", "LatDev"), label="LatDev [m]")
    ax[1, 0].plot(*series("NmpcStatus", "VelDev"), label="VelDev [m/s]", alpha=0.7)
    ax[1, 0].legend()
    ax[1, 0].set_title("NmpcStatus deviations")
    ax[1, 1].step(*series("NmpcStatus", "ActiveSet"), where="post", label="ActiveSet")
    ax[1, 1].plot(*series("WeightSelect", "SetIndex"), "o", ms=4, label="WeightSelect.SetIndex")
    ax[1, 1].legend()
    ax[1, 1].set_title("weight set")
    ax[1, 2].plot(*series("NmpcDiag", "RejectedFrames"), label="RejectedFrames")
    ax[1, 2].plot(*series("NmpcDiag", "StaleCycles"), label="StaleCycles")
    ax[1, 2].step(*series("NmpcDiag", "NodeState"), where="post", label="NodeState")
    ax[1, 2].legend()
    ax[1, 2].set_title("NmpcDiag")
    for a in ax.flat[1:]:
        a.set_xlabel("t [s]")
    return save_figure(fig, path, title=title, dpi=100)
