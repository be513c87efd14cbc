"""Catalog reduction and certification from the command line, on a synthetic run folder and short laps."""

import json

import numpy as np
import pytest

from wmpc_fmi.cli import main
from wmpc_fmi.errors import ConfigError
from wmpc_fmi.mobo.certify import CertifyOptions, certify_catalog, nominal_laps
from wmpc_fmi.mpc.catalog import Catalog
from wmpc_fmi.mpc.ocp import THETA_BOUNDS, THETA_EXPERT


def _run_folder(tmp_path, n=30):
    rng = np.random.default_rng(0)
    run = tmp_path / "run"
    run.mkdir()
    lines = []
    for i in range(n):
        x = 0.25 + 0.5 * rng.random(7)
        theta = THETA_BOUNDS[:, 0] + x * (THETA_BOUNDS[:, 1] - THETA_BOUNDS[:, 0])
        a = rng.random()
        rec = {"trial": i, "batch": 0, "x": x.tolist(), "theta": theta.tolist(), "feasible": i % 5 != 0,
               "J": {"curve": [0.1 + 0.3 * a, 0.4 - 0.3 * a], "straight": [0.05 + 0.1 * a, 0.3 - 0.1 * a ** 2]}}
        lines.append(json.dumps(rec))
    (run / "trials.jsonl").write_text("\n".join(lines) + "\n")
    (run / "config.yaml").write_text("name: synthetic\n")
    return run


def test_reduce_certify_show_cli(tmp_path, capsys):
    run = _run_folder(tmp_path)
    cat_path = tmp_path / "catalog.json"
    assert main(["catalog", "reduce", str(run), "--per-group", "3", "-o", str(cat_path)]) == 0
    cat = Catalog.load(cat_path)
    assert 3 <= len(cat) <= 6
    prov = cat.provenance
    assert prov["trials_sha256"] and prov["config"] == {"name": "synthetic"} and prov["per_group"] == 3
    safe_path, report = tmp_path / "safe.json", tmp_path / "report.json"
    assert main(["catalog", "certify", str(cat_path), "--track", "oval", "--duration", "3",
                 "--usage-lat", "0.85", "--usage-lon", "0.85", "-o", str(safe_path), "--report", str(report)]) == 0
    full, safe = Catalog.load(report), Catalog.load(safe_path)
    assert len(full) == len(cat) and all(c is not None for c in full.certified)
    assert len(safe) == sum(full.certified) and all(safe.certified)
    for o in full.objectives:
        r = o["certification"]["oval"]
        assert r["driven_s"] > 0 and np.isfinite(r["rms_lat_m"])
    assert safe.provenance["certification"]["tracks"] == ["oval"]
    assert main(["catalog", "show", str(safe_path)]) == 0
    assert "certified" in capsys.readouterr().out


def test_certify_flags_failing_sets():
    cat = Catalog(np.stack([THETA_EXPERT, THETA_EXPERT]), 0, ("expert", "expert"))
    # a lateral limit no closed loop meets: every set is flagged, none is left for the safe catalog
    with pytest.raises(ConfigError, match="no set of the catalog passes"):
        certify_catalog(cat, CertifyOptions(tracks=("oval",), duration=2.0, max_lat_dev=1e-12))
    rows = nominal_laps(np.stack([THETA_EXPERT, THETA_EXPERT]), "oval", duration=2.0)
    for r in rows:
        r.pop("solve_ms_median")  # timing
    assert rows[0] == rows[1], "a set's lap does not depend on the set before it"


def test_certify_from_several_starts():
    """--starts K: each set drives from K evenly spaced points; every start is a certification case."""
    from wmpc_fmi.mobo.certify import start_index
    from wmpc_fmi.track import load_track

    ref = load_track("oval")
    idx = [start_index(ref, k, 3) for k in range(3)]
    assert idx[0] == 0 and idx == sorted(set(idx)) and idx[-1] < len(ref.s)
    cat = Catalog(THETA_EXPERT[None], 0, ("expert",))
    # the paper loop needs a speed profile below the g-g-v limits (docs/nmpc.md): 0.9 as the authors' references
    full, safe = certify_catalog(cat, CertifyOptions(tracks=("oval",), duration=2.0, starts=3,
                                                     track_options={"usage_lat": 0.9, "usage_lon": 0.9}))
    cert = full.objectives[0]["certification"]
    assert sorted(cert) == ["oval@0", "oval@1", "oval@2"]
    assert [cert[f"oval@{k}"]["start_index"] for k in range(3)] == idx
    assert safe.provenance["certification"]["starts"] == 3


def test_certify_bad_input(tmp_path):
    with pytest.raises(ConfigError, match="--starts must be >= 1"):
        CertifyOptions(starts=0)
    with pytest.raises(ConfigError, match="--duration must be > 0"):
        CertifyOptions(duration=0)
    with pytest.raises(ConfigError, match="at least one --track"):
        CertifyOptions(tracks=())
    with pytest.raises(ConfigError, match="not a MOBO run folder"):
        from wmpc_fmi.mobo.reduce import reduce_run

        reduce_run(tmp_path)


def test_compare_catalogs_cli(tmp_path, capsys):
    a, b = tmp_path / "a.json", tmp_path / "b.csv"
    Catalog(np.stack([THETA_EXPERT, THETA_BOUNDS.mean(1)]), 0, ("expert", "mid")).save(a)
    np.savetxt(b, THETA_EXPERT[None], delimiter=",")
    out = tmp_path / "cmp.json"
    assert main(["catalog", "compare", f"ours={a}", f"paper={b}", "--track", "oval", "--duration", "3",
                 "--usage-lat", "0.9", "--usage-lon", "0.9", "--json", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert set(doc["catalogs"]) == {"ours", "paper"} and len(doc["catalogs"]["ours"]["laps"]) == 2
    # a catalog that holds the other's only set cannot have less hypervolume
    assert doc["catalogs"]["ours"]["hypervolume"] >= doc["catalogs"]["paper"]["hypervolume"] > 0
    assert "hypervolume" in capsys.readouterr().out


def test_certify_again_keeps_the_earlier_certification():
    """A second certification (other tracks, other usage) adds to the first: records kept, failures stick."""
    cat = Catalog(np.stack([THETA_EXPERT, THETA_EXPERT]), 0, ("expert", "expert"))
    opts = {"usage_lat": 0.9, "usage_lon": 0.9}
    _, first = certify_catalog(cat, CertifyOptions(tracks=("oval",), duration=1.0, track_options=opts))
    full, second = certify_catalog(first, CertifyOptions(tracks=("tech",), duration=1.0, track_options=opts))
    assert sorted(full.objectives[0]["certification"]) == ["oval", "tech"]
    assert [c["tracks"] for c in second.provenance["certifications"]] == [["oval"]]
    assert second.provenance["certification"]["tracks"] == ["tech"]
    # a set that failed before stays failed even where it passes now
    failed = Catalog(first.theta, 0, first.origin, first.objectives, first.provenance, (True, False))
    full, _ = certify_catalog(failed, CertifyOptions(tracks=("tech",), duration=1.0, track_options=opts))
    assert full.certified == (True, False)
    # a re-certification that records no usage factors (tracks with their own speed) keeps the earlier ones
    _, third = certify_catalog(second, CertifyOptions(tracks=("oval",), duration=1.0))
    assert third.provenance["certification"]["track_options"] == {}
    assert third.track_options == opts


def test_run_in_before_a_mid_lap_start():
    """--run-in S: a mid-lap start drives from S s of reference time earlier; the labelled part starts at the
    start point (its steps are those of the lap) and the run-in's g-g is not labelled; the start line has none."""
    from wmpc_fmi.mobo.certify import start_index
    from wmpc_fmi.track import load_track

    ref = load_track("oval", usage_lat=0.9, usage_lon=0.9)
    i0 = start_index(ref, 1, 3)
    j = ref.index_before(i0, 2.0)
    t = np.sum(np.diff(ref.s[j:i0 + 1]) / (0.5 * (ref.v[j:i0] + ref.v[j + 1:i0 + 1])))
    assert 2.0 <= t < 2.0 + 0.2 and ref.index_before(5, 3.0) > ref.n_points - 100  # wraps on a closed lap
    rows = nominal_laps(THETA_EXPERT[None], "oval", duration=2.0, track_options={"usage_lat": 0.9, "usage_lon": 0.9},
                        start=(1, 3), start_mode="consistent", run_in_s=2.0)
    assert rows[0]["run_in_from"] == j and rows[0]["start_index"] == i0 and rows[0]["feasible"]
    line = nominal_laps(THETA_EXPERT[None], "oval", duration=2.0, track_options={"usage_lat": 0.9, "usage_lon": 0.9},
                        start=(0, 3), run_in_s=2.0)
    assert line[0]["run_in_from"] == 0
    with pytest.raises(ConfigError, match="--run-in"):
        CertifyOptions(tracks=("oval",), run_in_s=-1)


def test_certify_under_a_perturbation_records_it():
    cat = Catalog(np.stack([THETA_EXPERT]), 0, ("expert",))
    pert = {"mu_scale": 0.3, "delay_s": 0.1}
    topt = {"usage_lat": 0.85, "usage_lon": 0.85}
    full, _ = certify_catalog(cat, CertifyOptions(tracks=("oval",), duration=3.0, track_options=topt))
    with pytest.raises(ConfigError, match="no set of the catalog passes"):  # friction x 0.3: the car slides off
        certify_catalog(cat, CertifyOptions(tracks=("oval",), duration=30.0, perturb=pert, track_options=topt))
    rec = full.provenance["certification"]
    assert "perturbation" not in rec
    full2, _ = certify_catalog(cat, CertifyOptions(tracks=("oval",), duration=3.0, perturb={"mass_scale": 1.1},
                                                   track_options=topt))
    assert full2.provenance["certification"]["perturbation"]["mass_scale"] == 1.1
    nominal, heavy = full.objectives[0]["certification"]["oval"], full2.objectives[0]["certification"]["oval"]
    assert nominal["rms_lat_m"] != heavy["rms_lat_m"]
