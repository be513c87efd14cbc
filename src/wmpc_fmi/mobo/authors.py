"""``python -m wmpc_fmi.mobo.authors``: this project's segment evaluation against the authors' MOBO trial log.

The authors published the trials of their MOBO run (``Learning_To_Adapt/SafeRL_WMPC/_logs/F/F.csv`` in
bzarr/TUM-CONTROL; not shipped here, pass its path). Each line is
``θ (7 values); θ normalised (7); -J0,-J1 of the curve group; -J0,-J1 of the straight group; feasible (0/1)``,
objectives negated for maximisation, NaN where infeasible. This command evaluates the θ of a catalog (by
default the authors' 26 sets) with a MOBO config's :class:`~wmpc_fmi.mobo.evaluate.SegmentEvaluator`,
finds the same θ in the log, and reports per objective the ratio of this project's value to the log's, and
how many of the θ are feasible in each. It writes ``<out>/authors_mobo_log.json``.

Use it to set the hypervolume reference points of a config to this project's loop (``training/mobo_paper.yaml``
scales J0 of the paper's R0 and R1 by the median ratios) and to see whether an evaluation reproduces theirs.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

import numpy as np

from ..errors import ParameterError
from .evaluate import GROUPS


def read_trial_log(path: str | Path) -> list[dict]:
    """The authors' trial log: one dict per line with ``theta`` (7,), ``J`` ``{group: (J0, J1)}`` and ``feasible``.

    Raises:
        ParameterError: unreadable file, or a line that does not have the five ``;``-separated fields.
    """
    path = Path(path)
    try:
        lines = path.read_text().splitlines()
    except OSError as exc:
        raise ParameterError(f"{path}: cannot read the trial log: {exc}") from exc
    rows = []
    for k, line in enumerate(lines, 1):
        if not line.strip():
            continue
        parts = line.strip().split(";")
        try:
            if len(parts) != 5:
                raise ValueError(f"{len(parts)} fields, expected 5")
            theta = np.array([float(v) for v in parts[0].split(",")])
            jc = [-float(v) for v in parts[2].split(",")]
            js = [-float(v) for v in parts[3].split(",")]
            if len(theta) != 7 or len(jc) != 2 or len(js) != 2 or parts[4].strip() not in ("0", "1"):
                raise ValueError("expected 7 theta values, 2 + 2 objectives and a 0/1 label")
        except ValueError as exc:
            raise ParameterError(f"{path}:{k}: not a trial line ({exc}): {line[:80]!r}") from None
        rows.append({"theta": theta, "J": {"curve": tuple(jc), "straight": tuple(js)}, "feasible": parts[4].strip() == "1"})
    if not rows:
        raise ParameterError(f"{path}: no trials")
    return rows


def match(log: list[dict], theta: np.ndarray, tol: float = 0.051) -> dict | None:
    """The log's trial whose θ equals ``theta`` to ``tol`` in every entry (the log rounds θ to 0.1)."""
    for row in log:
        if np.all(np.abs(row["theta"] - theta) <= tol):
            return row
    return None


def full_lap_segment_maxima(log_dir: str | Path, sets=None) -> dict:
    """Per-group mean of the per-segment max |dev_lat| in the authors' own 110 s Monteblanco laps.

    Reads ``set_KK.npz`` of ``../shared/data/reference/authors_logs_monteblanco`` (their ``dev_lat`` and plant
    states) and assigns each step to the authors' segments (:func:`~wmpc_fmi.track.segments.paper_segments`)
    by the reference point nearest the state before the step; this is what their MOBO's J0 would be on
    Monteblanco if their segment runs drove like their laps.

    Returns:
        ``{set: {"curve": mean max, "straight": mean max}}``.
    """
    from ..track import load_track
    from ..track.segments import paper_segments

    log_dir = Path(log_dir)
    ref = load_track("monteblanco")
    segs = paper_segments(ref.s, ref.psi, ref.v, closed=ref.closed, length=ref.length)
    P = np.c_[ref.x, ref.y]
    files = sorted(log_dir.glob("set_*.npz"))
    if not files:
        raise ParameterError(f"{log_dir}: no set_KK.npz logs")
    out = {}
    for f in files:
        k = int(f.stem.split("_")[1])
        if sets is not None and k not in sets:
            continue
        d = np.load(f)
        x, dl = d["plant_x"], d["dev_lat"]
        near = np.array([int(np.argmin(np.sum((P - x[i, :2]) ** 2, 1))) for i in range(len(dl))])
        res = {g: [] for g in GROUPS}
        for seg in segs:
            m = np.isin(near, np.arange(seg.i_start, seg.i_end) % ref.n_points)
            if m.any():
                res[seg.group].append(float(np.max(np.abs(dl[m]))))
        out[k] = {g: round(float(np.mean(v)), 4) for g, v in res.items()}
    return out


def compare(config: str, trials: str, catalog: str, full_lap_logs: str | None = None) -> dict:
    """Evaluate the catalog's θ under ``config`` and set them against the log (see the module docstring)."""
    from ..mpc.catalog import Catalog
    from .config import load_config
    from .evaluate import SegmentEvaluator
    from .executor import load_refs

    cfg = load_config(config, smoke=False)
    log = read_trial_log(trials)
    cat = Catalog.load(catalog)
    ev = SegmentEvaluator(dataclasses.replace(cfg.evaluation, stop_on_infeasible=False),
                          load_refs(cfg.evaluation, cfg.track_options))
    rows = []
    try:
        for i, th in enumerate(cat.theta):
            theirs = match(log, th)
            e = ev.evaluate(th)
            rows.append({"set": i, "ours": {g: list(e.J[g]) for g in GROUPS}, "ours_feasible": e.feasible,
                         "ours_reason": e.reason, "theirs": {g: list(theirs["J"][g]) for g in GROUPS} if theirs else None,
                         "theirs_feasible": theirs["feasible"] if theirs else None})
    finally:
        ev.close()
    found = [r for r in rows if r["theirs"] is not None]
    ratios = {}
    for g in GROUPS:
        for k, name in enumerate(("J0", "J1")):
            r = np.array([r["ours"][g][k] / r["theirs"][g][k] for r in found if r["theirs"][g][k] > 0])
            if len(r):
                ratios[f"{g}_{name}"] = {"median": round(float(np.median(r)), 3), "min": round(float(r.min()), 3),
                                         "max": round(float(r.max()), 3)}
    laps = full_lap_segment_maxima(full_lap_logs) if full_lap_logs else None
    if laps:
        for r in rows:
            r["theirs_full_lap_monteblanco"] = laps.get(r["set"])
        for g in GROUPS:
            q = [laps[r["set"]][g] / r["theirs"][g][0] for r in found if r["set"] in laps and r["theirs"][g][0] > 0]
            if q:
                ratios[f"{g}_J0_their_laps_to_their_mobo"] = {"median": round(float(np.median(q)), 3),
                                                              "min": round(float(min(q)), 3), "max": round(float(max(q)), 3)}
    return {"config": config, "trials": str(trials), "catalog": str(catalog), "log_trials": len(log),
            "log_feasible": int(sum(r["feasible"] for r in log)), "sets": len(rows), "found_in_log": len(found),
            "feasible_ours": int(sum(r["ours_feasible"] for r in rows)),
            "feasible_theirs": int(sum(bool(r["theirs_feasible"]) for r in found)),
            "ratio_ours_to_theirs": ratios, "rows": rows}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", required=True, help="the authors' trial log (their _logs/F/F.csv)")
    ap.add_argument("--config", default="training/mobo_paper.yaml", help="MOBO config whose evaluation is used")
    ap.add_argument("--catalog", default=None,
                    help="θ to compare (default: ../shared/data/reference/paper_catalog_F.csv)")
    ap.add_argument("--full-lap-logs", default=None,
                    help="the authors' per-step lap logs (../shared/data/reference/authors_logs_monteblanco): adds "
                         "their own laps' per-segment maxima")
    ap.add_argument("--out", type=Path, default=Path("docs/bench"))
    args = ap.parse_args(argv)
    from ..track import shared_data_dir

    data = shared_data_dir()
    if args.catalog is None and data is None:
        print("error: no --catalog and no shared data folder for the authors' catalog (set WMPC_SHARED_DATA)")
        return 2
    catalog = args.catalog or str(data / "reference" / "paper_catalog_F.csv")
    try:
        res = compare(args.config, args.trials, catalog, args.full_lap_logs)
    except ParameterError as exc:
        print(f"error: {exc}")
        return 2
    from ..common.files import file_sha256, portable_path

    res.update({"trials": portable_path(args.trials), "trials_sha256": file_sha256(args.trials),
                "catalog": portable_path(catalog)})
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / "authors_mobo_log.json"
    path.write_text(json.dumps(res, indent=1))
    print(json.dumps({k: v for k, v in res.items() if k != "rows"}, indent=1))
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
