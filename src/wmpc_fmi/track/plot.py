"""Figure of a reference trajectory: path coloured by reference speed, curve segments, bounds."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .reference import Reference


def plot_reference(ref: Reference, path: str | Path, *, dpi: int = 120) -> Path:
    """Save a plot of ``ref`` (matplotlib, Agg backend).

    The path is coloured by ``v`` with a colour bar; curve segments are drawn as a wide grey band under
    the path, the start/finish point and the direction are marked, and the bounds are drawn where known.

    Args:
        ref: the reference trajectory.
        path: output file (``.png``, or any format matplotlib writes).
        dpi: resolution.

    Returns:
        The file written.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(8, 7))
    try:
        for b in (ref.left, ref.right):
            if b is not None:
                bb = np.vstack((b, b[:1])) if ref.closed else b
                ax.plot(bb[:, 0], bb[:, 1], color="0.35", lw=0.7)
        n = ref.n_points
        labelled = False
        for seg in ref.segments:
            if seg.group != "curve":
                continue
            idx = np.arange(seg.i_start, min(seg.i_end + 1, n + 1 if ref.closed else n)) % n
            ax.plot(ref.x[idx], ref.y[idx], color="tab:orange", alpha=0.35, lw=9, solid_capstyle="butt",
                    label=None if labelled else "curve segments")
            labelled = True
        xs = np.append(ref.x, ref.x[0]) if ref.closed else ref.x
        ys = np.append(ref.y, ref.y[0]) if ref.closed else ref.y
        pts = np.column_stack((xs, ys)).reshape(-1, 1, 2)
        lc = LineCollection(np.concatenate((pts[:-1], pts[1:]), axis=1), cmap="viridis", linewidths=2.2)
        lc.set_array(np.asarray(ref.v))
        ax.add_collection(lc)
        cb = fig.colorbar(lc, ax=ax, shrink=0.8)
        cb.set_label("reference speed v [m/s]")
        ax.plot(ref.x[0], ref.y[0], "ko", ms=6, label="start")
        k = min(10, n - 1)
        ax.annotate("", xy=(ref.x[k], ref.y[k]), xytext=(ref.x[0], ref.y[0]),
                    arrowprops={"arrowstyle": "->", "color": "k", "lw": 1.5})
        counts = ref.to_dict()["segments"]
        ax.set_title(f"{ref.name}: {ref.length:.0f} m, lap {ref.lap_time:.1f} s, "
                     f"{counts['curve']} curve / {counts['straight']} straight segments", fontsize=10)
        ax.set_xlabel("x (east) [m]")
        ax.set_ylabel("y (north) [m]")
        ax.set_aspect("equal")
        ax.autoscale_view()
        ax.legend(loc="best", fontsize=8)
        fig.tight_layout()
        fig.savefig(path, dpi=dpi)
    finally:
        plt.close(fig)
    return path
