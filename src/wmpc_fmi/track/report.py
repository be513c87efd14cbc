"""Figures of ``docs/tracks.md``: ``python -m wmpc_fmi.track.report [--figures docs/figures]``.

Prints markdown tables: the authors' reference speed against the computed profile on their path
(Monteblanco, Modena), and length, lap time and segment counts of every built-in and shared track.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from ..errors import TrackFormatError
from .io import list_builtin, load_track, shared_tracks


def authors_comparison() -> list[dict]:
    """Authors' ``ref_v`` against :func:`velocity_profile` on the same points, per shared reftraj file."""
    rows = []
    for name, path in shared_tracks().items():
        if path.suffix != ".json":
            continue
        given = load_track(path)
        ours = load_track(path, regenerate_speed=True)
        rows.append({
            "track": name, "n_points": given.n_points, "length_m": given.length,
            "lap_time_authors_s": given.lap_time, "lap_time_profile_s": ours.lap_time,
            "slower_pct": 100.0 * (given.lap_time / ours.lap_time - 1.0),
            "rms_dv_mps": float(np.sqrt(np.mean((given.v - ours.v) ** 2))),
            "mean_dv_mps": float(np.mean(given.v - ours.v)),
        })
    return rows


def track_table() -> list[dict]:
    """Summary of every built-in track, the authors' references and the racetrack-database tracks."""
    names = list_builtin() + [n for n in shared_tracks() if not n.endswith("_raceline")]
    rows = []
    for name in names:
        ref = load_track(name)
        d = ref.to_dict()
        d["r_min_m"] = float(1.0 / np.max(np.abs(ref.kappa)))
        d["speed"] = "file ref_v" if ref.source.endswith(".json") else "profile"
        rows.append(d)
    return rows


def markdown(figures: Path | None = None) -> str:
    """The markdown report; writes ``track_<name>.png`` into ``figures`` when given."""
    out = []
    comp = authors_comparison()
    if comp:
        out.append("| track | points | length [m] | lap time, authors' ref_v [s] | lap time, our profile [s] "
                   "| authors slower | RMS Δv [m/s] | mean Δv [m/s] |")
        out.append("|---|---:|---:|---:|---:|---:|---:|---:|")
        for r in comp:
            out.append(f"| {r['track']} | {r['n_points']} | {r['length_m']:.1f} | {r['lap_time_authors_s']:.2f} | "
                       f"{r['lap_time_profile_s']:.2f} | {r['slower_pct']:.1f}% | {r['rms_dv_mps']:.2f} | "
                       f"{r['mean_dv_mps']:.2f} |")
        out.append("")
    out.append("| track | length [m] | points | lap time [s] | v min [m/s] | v max [m/s] | min radius [m] "
               "| curve segs | straight segs | speed |")
    out.append("|---|---:|---:|---:|---:|---:|---:|---:|---:|---|")
    for d in track_table():
        out.append(f"| {d['name']} | {d['length_m']:.0f} | {d['n_points']} | {d['lap_time_s']:.1f} | "
                   f"{d['v_min_mps']:.1f} | {d['v_max_mps']:.1f} | {d['r_min_m']:.1f} | {d['segments']['curve']} | "
                   f"{d['segments']['straight']} | {d['speed']} |")
    if figures is not None:
        from .plot import plot_reference

        for name in [*list_builtin(), "monteblanco"]:
            try:
                plot_reference(load_track(name), Path(figures) / f"track_{name}.png")
            except TrackFormatError as exc:  # a missing shared track only skips its figure
                out.append(f"\n(figure for {name} skipped: {exc})")
    return "\n".join(out) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--figures", type=Path, default=None, help="folder for track_<name>.png figures")
    args = ap.parse_args(argv)
    sys.stdout.write(markdown(args.figures))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
