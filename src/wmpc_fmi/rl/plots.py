"""Figures of the RL layer: the reward curve of a training run and the paper's evaluation figures
(RMSE scatter with the nominal front, deviation box plots, chosen-set heat map, deviations over
distance, g-g diagram)."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from ..vehicle import load_vehicle_params


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_reward_curve(progress_csv: str | Path, out: str | Path) -> Path:
    """Mean per-step reward and episode length against env steps, from ``progress.csv``.

    Raises:
        ValueError: the file has no rows.
    """
    with Path(progress_csv).open() as fh:
        rows = [r for r in csv.DictReader(fh)]
    if not rows:
        raise ValueError(f"{progress_csv}: no rows")
    steps = np.array([float(r["num_timesteps"]) for r in rows])
    rew = np.array([float(r["mean_reward"]) for r in rows])
    length = np.array([float(r["mean_length"]) for r in rows])
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 3.6))
    ax.plot(steps, rew, "-o", ms=3, color="C0")
    ax.set_xlabel("env steps (switching intervals)")
    ax.set_ylabel("mean reward per step", color="C0")
    ax.grid(alpha=0.3)
    ax2 = ax.twinx()
    ax2.plot(steps, length, "--", color="C1")
    ax2.set_ylabel("mean episode length [steps]", color="C1")
    ax.set_title("PPO training: MOG reward (last 100 episodes)")
    fig.tight_layout()
    out = Path(out)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out


def _staircase(Y: np.ndarray, ref_point) -> tuple[np.ndarray, np.ndarray]:
    Y = Y[np.argsort(Y[:, 0])]
    xs, ys = [Y[0, 0]], [ref_point[1]]
    for i, (x, y) in enumerate(Y):
        xs += [x, x]
        ys += [ys[-1], y]
        if i + 1 < len(Y):
            xs.append(Y[i + 1, 0])
            ys.append(y)
    xs.append(ref_point[0])
    ys.append(Y[-1, 1])
    return np.array(xs), np.array(ys)


def evaluation_figures(runs, rows, summary, ref, out: Path, *, prefix: str = "rl_") -> list[Path]:
    """Draw the five evaluation figures into ``out``; returns their paths."""
    plt = _plt()
    out = Path(out)
    paths = []
    by_name = {r.name: r for r in runs}
    row_by = {r["name"]: r for r in rows}
    trained = [r.name for r in runs if r.kind == "trained"]
    highlights = trained + [n for n in ("untrained", "expert") if n in by_name]
    marks = [("C3", "*", 220), ("C1", "P", 110), ("C4", "X", 110), ("C5", "D", 80), ("C6", "v", 90)]
    style = {n: marks[i % len(marks)] for i, n in enumerate(trained)}
    style.update({"untrained": ("C2", "^", 90), "expert": ("k", "s", 70)})

    # 1. RMSE scatter with the nominal front
    fig, ax = plt.subplots(figsize=(6.4, 5))
    nom = [r for r in rows if r["kind"] == "nominal"]
    ok = [r for r in nom if r["completed"]]
    Y = np.array([[r["rms_lat_m"], r["rms_vel_mps"]] for r in ok]) if ok else np.zeros((0, 2))
    if len(Y):
        ax.scatter(Y[:, 0], Y[:, 1], c="C0", s=28, label="catalog sets (nominal NMPC)")
        for r in ok:
            ax.annotate(r["name"][4:], (r["rms_lat_m"], r["rms_vel_mps"]), fontsize=6, xytext=(2, 2),
                        textcoords="offset points", color="C0")
        front = set(summary["front"])
        F = np.array([[r["rms_lat_m"], r["rms_vel_mps"]] for r in ok if r["name"] in front])
        sx, sy = _staircase(F, summary["ref_point"])
        ax.plot(sx, sy, "-", color="C0", alpha=0.5, lw=1, label="nominal front")
    # the view: the catalog, the policies and the reference point; a far-off expert set is named, not drawn
    reported = [r for r in rows if r["kind"] == "reported"]
    pts = [Y] + [np.array([[row_by[n]["rms_lat_m"], row_by[n]["rms_vel_mps"]]]) for n in highlights if n != "expert"]
    pts += [np.array([[r["rms_lat_m"], r["rms_vel_mps"]]]) for r in reported]
    if summary.get("ref_point"):
        pts.append(np.array([summary["ref_point"]]))
    P = np.vstack(pts)
    lo, hi = P.min(axis=0), P.max(axis=0)
    pad = 0.08 * np.maximum(hi - lo, 1e-6)
    lo, hi = lo - pad, hi + pad
    for n in highlights:
        r = row_by[n]
        c, m, s = style[n]
        pol = summary["policies"].get(n, {})
        lab = f"{'expert set (not in the catalog)' if n == 'expert' else n} (+{pol.get('exclusive_hv_pct', 0):.2f}% HV)"
        if not r["completed"]:
            lab += " [left the corridor]"
        y = np.array([r["rms_lat_m"], r["rms_vel_mps"]])
        if n == "expert" and (np.any(y < lo) or np.any(y > hi)):
            ax.scatter([], [], c=c, marker=m, s=s, label=f"{lab}: off the view at ({y[0]:.3g} m, {y[1]:.3g} m/s)")
            continue
        ax.scatter([y[0]], [y[1]], c=c, marker=m, s=s, label=lab, zorder=5)
    for i, r in enumerate(reported):  # published points, not driven here: hollow markers
        pol = summary["policies"].get(r["name"], {})
        ax.scatter([r["rms_lat_m"]], [r["rms_vel_mps"]], facecolors="none", edgecolors=f"C{7 + i % 3}", marker="o",
                   s=150, lw=1.8, zorder=5, label=f"{r['name']} (reported, +{pol.get('exclusive_hv_pct', 0):.2f}% HV)")
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_xlabel("RMS lateral deviation [m]")
    ax.set_ylabel("RMS velocity deviation [m/s]")
    ax.set_title(f"{ref.name}: {summary['duration_s']:.0f} s lap")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    paths.append(out / f"{prefix}scatter.png")
    fig.savefig(paths[-1], dpi=130)
    plt.close(fig)

    # 2. box plots of |lat| and |vel|
    names = highlights + [r["name"] for r in nom]
    fig, axes = plt.subplots(2, 1, figsize=(11, 5.5), sharex=True)
    for ax, key, lab in zip(axes, ("lat_dev", "vel_dev"), ("|lateral deviation| [m]", "|velocity deviation| [m/s]")):
        data = [np.abs(getattr(by_name[n], key)) for n in names]
        bp = ax.boxplot(data, showfliers=False, patch_artist=True)
        for i, patch in enumerate(bp["boxes"]):
            patch.set_facecolor(style[names[i]][0] if names[i] in style else "C0")
            patch.set_alpha(0.6)
        ax.set_ylabel(lab)
        ax.grid(alpha=0.3, axis="y")
    axes[1].set_xticks(range(1, len(names) + 1))
    axes[1].set_xticklabels([n.replace("set_", "") for n in names], rotation=90, fontsize=7)
    axes[0].set_title(f"{ref.name}: per-step deviations (whiskers 1.5 IQR, no fliers)")
    fig.tight_layout()
    paths.append(out / f"{prefix}boxplots.png")
    fig.savefig(paths[-1], dpi=130)
    plt.close(fig)

    # 3. heat map of the chosen set along the track
    pol_names = trained + [n for n in ("untrained",) if n in by_name]
    fig, axes = plt.subplots(1, len(pol_names), figsize=(5.5 * len(pol_names), 5), squeeze=False)
    n_sets = summary.get("catalog_size", int(max(np.max(by_name[n].action) for n in pol_names) + 1))
    for ax, n in zip(axes[0], pol_names):
        tr = by_name[n]
        ax.plot(ref.x, ref.y, color="0.85", lw=6, zorder=1)
        sc = ax.scatter(tr.x[::5, 0], tr.x[::5, 1], c=tr.action[::5], cmap="viridis", vmin=0, vmax=n_sets - 1, s=6,
                        zorder=2)
        ax.set_aspect("equal")
        ax.set_title(f"{n}: set chosen along {ref.name}")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        fig.colorbar(sc, ax=ax, label="catalog set index", shrink=0.8)
    fig.tight_layout()
    paths.append(out / f"{prefix}heatmap.png")
    fig.savefig(paths[-1], dpi=130)
    plt.close(fig)

    # 4. velocity and lateral deviation over distance
    fig, axes = plt.subplots(3, 1, figsize=(10, 7), sharex=True)
    first = by_name[highlights[0]]
    d0 = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(first.x[:, :2], axis=0).T))])
    axes[0].plot(d0, first.v_ref, color="0.5", lw=1.2, label="reference")
    for n in highlights:
        tr = by_name[n]
        d = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(tr.x[:, :2], axis=0).T))])
        c = style[n][0]
        axes[0].plot(d, tr.x[:, 3], color=c, lw=0.9, label=n)
        axes[1].plot(d, tr.vel_dev, color=c, lw=0.9, label=n)
        axes[2].plot(d, tr.lat_dev, color=c, lw=0.9, label=n)
    axes[0].set_ylabel("v [m/s]")
    axes[1].set_ylabel("velocity dev. [m/s]")
    axes[2].set_ylabel("lateral dev. [m]")
    axes[2].set_xlabel("distance driven [m]")
    for ax in axes:
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7, ncol=4)
    axes[0].set_title(f"{ref.name}: speed and deviations over distance")
    fig.tight_layout()
    paths.append(out / f"{prefix}over_distance.png")
    fig.savefig(paths[-1], dpi=130)
    plt.close(fig)

    # 5. g-g diagram (normalised by the speed-dependent limits, unit circle = the NMPC's g-g constraint)
    veh = load_vehicle_params()
    fig, ax = plt.subplots(figsize=(5.2, 5.2))
    th = np.linspace(0, 2 * np.pi, 200)
    ax.plot(np.cos(th), np.sin(th), "k--", lw=1, label="g-g limit")
    for n in highlights:
        tr = by_name[n]
        v = tr.x[:, 3]
        ay = v * tr.x[:, 5] / veh.ggv.ay_max_at(v)
        acc = tr.cmd[:, 0]
        # the limit brakes against |a_x,min(v)| and accelerates against a_x,max(v) (vehicle.model.gg_ratio)
        ax_ = acc / np.where(acc >= 0, veh.ggv.ax_max_at(v), -veh.ggv.ax_min_at(v))
        ax.scatter(ay, ax_, s=2, alpha=0.4, color=style[n][0], label=f"{n} (max ratio {row_by[n]['max_gg_ratio']:.2f})")
    ax.set_xlabel("a_y / a_y,max(v)")
    ax.set_ylabel("a_x / a_x,lim(v)  (a_x,max accelerating, |a_x,min| braking)")
    ax.set_aspect("equal")
    ax.set_xlim(-1.3, 1.3)
    ax.set_ylim(-1.6, 1.3)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="lower left", markerscale=4)
    ax.set_title(f"{ref.name}: g-g diagram")
    fig.tight_layout()
    paths.append(out / f"{prefix}gg.png")
    fig.savefig(paths[-1], dpi=130)
    plt.close(fig)
    return paths
