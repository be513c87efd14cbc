"""The report a pipeline run ends with: ``report/report.md`` (fronts, the catalog, the certification matrix,
the policy evaluation with its intervals, the verify checks, every artefact with its sha256)."""

from __future__ import annotations

import json
import os
from pathlib import Path

from .runner import read_lock


def _fmt(m: dict) -> str:
    if m["low"] is None:
        return f"{m['mean']:+.2f} (n {m['n']}, no interval)"
    return f"{m['mean']:+.2f} [{m['low']:+.2f}, {m['high']:+.2f}]"


def _link(path: Path, out: Path) -> str:
    return Path(os.path.relpath(path, out)).as_posix()


def _deployment(root: Path, st: dict) -> list[str]:
    """The export stage's packages and FMUs with their sha256 and the catalog, policy and vehicle hashes they
    carry (:mod:`wmpc_fmi.export.provenance`)."""
    from ..export.provenance import read_fmu_provenance

    exported = st.get("export", {}).get("outputs", {})
    rows = []
    for name, o in exported.items():
        path = root / o["path"]
        if name.startswith("fmu_"):
            rec = read_fmu_provenance(path) or {}
        elif name.endswith("_manifest"):
            man = json.loads(path.read_text())
            rec = {**(man.get("provenance") or {}), "vehicle": man.get("vehicle")}
        else:
            continue
        short = {k: (v or "—")[:12] for k, v in (("catalog", rec.get("catalog_hash")),
                                                ("policy", rec.get("policy_sha256")),
                                                ("vehicle", (rec.get("vehicle") or {}).get("digest")))}
        rows.append(f"| {name} | `{o['path']}` | `{o['sha256']}` | `{short['catalog']}` | `{short['policy']}` | "
                    f"`{short['vehicle']}` |")
    if "ssp" in exported:
        rows.append(f"| ssp | `{exported['ssp']['path']}` | `{exported['ssp']['sha256']}` | (its FMUs') | | |")
    if not rows:
        return []
    return ["", "## Deployment artefacts", "",
            "Packages and FMUs with the sha256 of the file (a package: its manifest) and the hashes of what made "
            "them (`wmpc pipeline verify` checks them against the catalog, the policy and the vehicle).", "",
            "| output | path | sha256 | catalog | policy | vehicle |", "|---|---|---|---|---|---|", *rows]


def write_report(root: Path, out: Path, pipeline_file: Path) -> Path:
    """Write ``out/report.md`` from the pipeline folder ``root`` (its lock file and stage outputs)."""
    from ..mpc.catalog import Catalog
    from ..sim.version import vehicle_digest
    from ..vehicle import load_vehicle_params
    from ..vehicle.params import vehicle_in_use
    from .verify import VerifyError, pipeline_artefacts, verify

    root, out = Path(root), Path(out)
    veh = load_vehicle_params()  # the vehicle in use: the pipeline's (the stage runs under it)
    lock = read_lock(root)
    st = lock["stages"]
    lines = [f"# Pipeline report: {pipeline_file.name}", "",
             f"Pipeline file `{pipeline_file.name}`; output folder `{root.name}`. Every number below is read from "
             "the stage outputs listed at the end with their sha256 (`pipeline.lock.json`).", "",
             f"Vehicle `{veh.name}` (parameter digest `{vehicle_digest(veh)[:16]}`; "
             f"{'file `' + Path(vehicle_in_use()).name + '`' if vehicle_in_use() else 'the packaged vehicle file'}).",
             ""]
    # 1. fronts
    lines += ["## MOBO fronts", ""]
    for name in ("mobo_fronts", "mobo_hypervolume"):
        if name in st.get("reduce", {}).get("outputs", {}):
            lines.append(f"![{name}]({_link(root / st['reduce']['outputs'][name]['path'], out)})")
    summary = json.loads((root / st["mobo"]["outputs"]["summary"]["path"]).read_text())
    if "hypervolume" in summary:
        lines += ["", "Hypervolume: " + ", ".join(f"{g} {v:.4f}" for g, v in summary["hypervolume"].items())
                  + f" ({summary.get('n_trials')} trials, feasible share {summary.get('feasible_share', 0):.0%})."]
    # 2. the catalog and its certification matrix
    full = Catalog.load(root / st["certify"]["outputs"]["full"]["path"])
    safe = Catalog.load(root / st["certify"]["outputs"]["catalog"]["path"])
    cases = sorted({c for o in full.objectives for c in ((o or {}).get("certification") or {})})
    lines += ["", f"## Catalog ({len(full)} sets reduced, {len(safe)} certified; default set {safe.default}, "
              f"content hash `{safe.content_hash[:16]}`)", "",
              "| set | origin | curve J0 / J1 | straight J0 / J1 | certified | " + " | ".join(cases) + " |",
              "|---|---|---|---|---|" + "---|" * len(cases)]
    for i, o in enumerate(full.objectives):
        o = o or {}
        js = [f"{o[g]['J0_max_lat_m']:.3f} / {o[g]['J1_rms_vel_mps']:.3f}" if g in o else "—" for g in ("curve", "straight")]
        cert = o.get("certification") or {}
        cells = [("✓" if cert[c]["feasible"] else "✗") + f" {cert[c]['rms_lat_m']:.3f} m" if c in cert else "—"
                 for c in cases]
        lines.append(f"| {i} | {full.origin[i]} | {js[0]} | {js[1]} | {'yes' if full.certified[i] else 'no'} | "
                     + " | ".join(cells) + " |")
    lines += ["", "Certification matrix cells: passed (✓) or failed (✗) from that start, with the lap's RMS lateral "
              "deviation."]
    # 3. the evaluation with intervals
    ev = json.loads((root / st["evaluate"]["outputs"]["evaluation"]["path"]).read_text())
    lines += ["", f"## Policy evaluation ({ev['starts']} {ev.get('start_set', 'report')} spread starts per track, "
              f"{ev.get('run_in_s', 0.0):g} s run-in, {ev['duration_s']:.0f} s each)", "",
              "Exclusive hypervolume [% of each start's nominal front], mean over starts with a bootstrap 95 % "
              "interval; paired differences start by start.", "", "| track | run | mean [95 % interval] |",
              "|---|---|---|"]
    for t, r in ev["tracks"].items():
        for n, m in {**r["exclusive_hv_pct"], **r["paired_differences"]}.items():
            lines.append(f"| {t} | {n} | {_fmt(m)} |")
    lines += [""] + [f"- {a['line']}" for a in (ev.get("across_tracks") or {}).values()]
    png = root / "evaluate" / "evaluation_intervals.png"
    if png.is_file():
        lines += ["", f"![intervals]({_link(png, out)})"]
    # 4. verify
    lines += ["", "## Verify (`wmpc pipeline verify`)", ""]
    arts = pipeline_artefacts(root, st)
    try:
        checks = verify(arts["catalog"], policies=arts["policies"], packages=arts["packages"], fmus=arts["fmus"],
                        root=root)
        lines += [f"- ok: {c.name}: {c.detail}" if c.ok else f"- skipped: {c.name}: {c.detail}" for c in checks]
    except VerifyError as exc:
        lines += [f"- ok: {c.name}" for c in exc.checks if c.ok] + [f"- **FAILED** {exc}"]
    # 5. deployment artefacts and the hashes they carry
    lines += _deployment(root, st)
    # 6. artefacts
    lines += ["", "## Artefacts", "", "| stage | output | path | sha256 | evaluation version | wall [s] |",
              "|---|---|---|---|---|---|"]
    for name, rec in st.items():
        for o, d in rec.get("outputs", {}).items():
            lines.append(f"| {name} | {o} | `{d['path']}` | `{d['sha256'][:16]}` | {rec.get('evaluation_version') or '—'} | "
                         f"{rec.get('wall_s', 0):.1f} |")
    path = out / "report.md"
    # the verify lines name files by absolute path: the report names them relative to the pipeline folder
    path.write_text("\n".join(lines).replace(str(root.resolve()) + "/", "") + "\n")
    return path
