"""``wmpc track``: list, inspect and plot tracks."""

from __future__ import annotations

import argparse
import json

from ..track import list_builtin, shared_data_dir, shared_tracks
from . import checks


def _list(args: argparse.Namespace) -> int:
    print("built-in tracks:")
    for name in list_builtin():
        print(f"  {name}")
    found = shared_tracks()
    root = shared_data_dir()
    if found:
        print(f"shared-data tracks ({root}):")
        for name, path in found.items():
            print(f"  {name:24s} {path}")
    else:
        print("shared-data tracks: none found (set WMPC_SHARED_DATA to the shared data folder)")
    return 0


def _info(args: argparse.Namespace) -> int:
    ref = checks.track(args.track, 'track', regenerate_speed=args.regenerate_speed)
    d = ref.to_dict()
    if args.json:
        d["segment_list"] = [{"group": s.group, "i_start": s.i_start, "i_end": s.i_end, "s_start": round(s.s_start, 3),
                              "s_end": round(s.s_end, 3)} for s in ref.segments]
        print(json.dumps(d, indent=2))
        return 0
    for key in ("name", "length_m", "n_points", "lap_time_s", "v_min_mps", "v_max_mps", "closed", "source"):
        print(f"{key:12s} {d[key]}")
    print(f"{'segments':12s} curve={d['segments']['curve']} straight={d['segments']['straight']}")
    return 0


def _plot(args: argparse.Namespace) -> int:
    from ..track.plot import plot_reference

    ref = checks.track(args.track, 'track', regenerate_speed=args.regenerate_speed)
    out = plot_reference(ref, args.output)
    print(f"wrote {out}")
    return 0


def register(subparsers) -> None:
    """Add the ``track`` command and its sub-commands to the ``wmpc`` parser."""
    p = subparsers.add_parser("track", help="list, inspect and plot tracks",
                              description="Tracks: built-ins, file paths (.csv, reftraj_*.json) or shared-data names.")
    sub = p.add_subparsers(dest="track_command", required=True)
    ls = sub.add_parser("list", help="built-in tracks and the shared-data tracks found")
    ls.set_defaults(func=_list)
    info = sub.add_parser("info", help="summary of a track (length, lap time, speeds, segments)",
                          description="Summary of a track. Speed: the file's own where it has one, else the "
                                      "computed profile at the full g-g-v limits (usage 1.0; `wmpc lap` and the "
                                      "SIL apply a catalog's certified usage).")
    info.add_argument("track", help="built-in name, file path or shared-data name")
    info.add_argument("--json", action="store_true", help="print JSON, with the segment list")
    info.add_argument("--regenerate-speed", action="store_true",
                      help="replace a speed the file carries with the computed profile (full g-g-v limits)")
    info.set_defaults(func=_info)
    plot = sub.add_parser("plot", help="plot a track coloured by reference speed",
                          description="Plot a track coloured by its reference speed (the file's own, else the "
                                      "computed profile at the full g-g-v limits, usage 1.0).")
    plot.add_argument("track", help="built-in name, file path or shared-data name")
    plot.add_argument("-o", "--output", required=True, type=checks.image_file,
                      help="output image, e.g. track.png (an extension matplotlib writes: png, pdf, svg, ...)")
    plot.add_argument("--regenerate-speed", action="store_true",
                      help="replace a speed the file carries with the computed profile")
    plot.set_defaults(func=_plot)
