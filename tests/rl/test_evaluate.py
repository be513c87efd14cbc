"""The paper's evaluation on a short lap: runs, results.csv, front analysis, figures, bad input."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from wmpc_fmi.cli import main
from wmpc_fmi.rl import EnvOptions, PolicyError
from wmpc_fmi.rl.evaluate import REF_POINT_FACTOR, evaluate
from wmpc_fmi.rl.pareto import exclusive_hypervolume, hypervolume_2d

FIGURES = ("scatter", "boxplots", "heatmap", "over_distance", "gg")


@pytest.fixture(scope="module")
def short_eval(tiny_model, tiny_onnx, small_catalog, tmp_path_factory):
    """The zip and its ONNX export against one set of nominal runs."""
    out = tmp_path_factory.mktemp("eval")
    summary = evaluate({"trained": tiny_model, "onnx": tiny_onnx}, catalog=small_catalog, track="oval", out_dir=out, duration=6.4,
                       env_options=EnvOptions(tracks=("oval",)), start_index=50)
    return out, summary


def test_every_run_is_in_results(short_eval, small_catalog):
    out, summary = short_eval
    with (out / "results.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    names = [r["name"] for r in rows]
    assert names == ["trained", "onnx", "untrained", *(f"set_{k:02d}" for k in range(len(small_catalog))), "expert"]
    for r in rows:
        assert float(r["duration_s"]) == pytest.approx(6.4)
        assert r["completed"] == "True"
    # a nominal run never switches, and uses one set
    nom = [r for r in rows if r["kind"] == "nominal"]
    assert all(r["switches"] == "0" and r["sets_used"] == "1" for r in nom)
    assert json.loads((out / "summary.json").read_text())["catalog_hash"] == small_catalog.content_hash


def test_front_analysis_matches_the_points(short_eval):
    out, summary = short_eval
    with (out / "results.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    Y = np.array([[float(r["rms_lat_m"]), float(r["rms_vel_mps"])] for r in rows if r["kind"] == "nominal"])
    ref = REF_POINT_FACTOR * Y.max(axis=0)
    np.testing.assert_allclose(summary["ref_point"], ref, rtol=1e-5)
    assert summary["hv_front"] == pytest.approx(hypervolume_2d(Y, ref), rel=1e-4)
    for name in ("trained", "onnx", "untrained", "expert"):
        p = summary["policies"][name]
        ex = exclusive_hypervolume([p["rms_lat_m"], p["rms_vel_mps"]], Y, ref)
        assert p["exclusive_hv"] == pytest.approx(ex, rel=1e-3, abs=1e-7)  # the CSV holds rounded metrics
        assert p["dominated"] == bool(p["dominated_by"])
        # a dominated point adds nothing
        if p["dominated"]:
            assert p["exclusive_hv"] == 0.0


def test_figures_written(short_eval):
    out, summary = short_eval
    for name in FIGURES:
        f = out / f"rl_{name}.png"
        assert f.is_file() and f.stat().st_size > 10_000, name
    assert len(summary["figures"]) == len(FIGURES)


def test_onnx_policy_drives_like_its_zip(short_eval):
    """The ONNX policy (fed SI observations) drives the same lap as the SB3 zip."""
    out, summary = short_eval
    a, b = summary["policies"]["onnx"], summary["policies"]["trained"]
    assert a["rms_lat_m"] == pytest.approx(b["rms_lat_m"], rel=1e-9)
    assert a["rms_vel_mps"] == pytest.approx(b["rms_vel_mps"], rel=1e-9)
    traces = np.load(out / "traces.npz")
    np.testing.assert_array_equal(traces["onnx__action"], traces["trained__action"])


def test_catalog_mismatch(tiny_model, small_catalog, tmp_path):
    with pytest.raises(PolicyError, match="4 actions but the catalog"):
        evaluate(tiny_model, catalog=small_catalog.subset([0, 1]), track="oval", out_dir=tmp_path, duration=1.6)
    cat = small_catalog.subset([0, 1, 2]).save(tmp_path / "c3.json")
    assert main(["rl", "evaluate", "--policy", str(tiny_model), "--catalog", str(cat), "--track", "oval",
                 "--out", str(tmp_path / "e"), "--duration", "1.6"]) == 2
    with pytest.raises(PolicyError, match="reserved"):
        evaluate({"expert": tiny_model}, catalog=small_catalog, track="oval", out_dir=tmp_path, duration=1.6)


def test_run_catalog_hash_is_checked(tiny_model, small_catalog, tmp_path):
    """A zip next to its run's config.yaml is refused with a same-size catalog of other sets."""
    import shutil

    import yaml

    from wmpc_fmi.mpc.catalog import Catalog
    from wmpc_fmi.rl.config import TrainConfig

    shutil.copy(tiny_model, tmp_path / "final_model.zip")
    (tmp_path / "config.yaml").write_text(yaml.safe_dump({**TrainConfig().to_dict(),
                                                          "catalog_hash": small_catalog.content_hash}))
    other = Catalog(small_catalog.theta[::-1].copy(), 0)
    with pytest.raises(PolicyError, match="trained on catalog"):
        evaluate(tmp_path / "final_model.zip", catalog=other, track="oval", out_dir=tmp_path / "e", duration=1.6)


def test_an_onnx_policy_alone_still_gets_the_untrained_row(tiny_onnx, small_catalog, tmp_path):
    evaluate({"onnx": tiny_onnx}, catalog=small_catalog, track="oval", out_dir=tmp_path, duration=1.6,
             env_options=EnvOptions(tracks=("oval",)), figures=False)
    with (tmp_path / "results.csv").open() as fh:
        names = [r["name"] for r in csv.DictReader(fh)]
    assert names[:2] == ["onnx", "untrained"] and names[-1] == "expert"


def test_several_tracks_one_command(tiny_model, small_catalog, tmp_path, capsys):
    """`--track A --track B`: one folder per track and a table across them with every non-nominal run."""
    import json

    cat = small_catalog.save(tmp_path / "c.json")
    out = tmp_path / "multi"
    assert main(["rl", "evaluate", "--policy", f"ppo={tiny_model}", "--catalog", str(cat), "--track", "oval",
                 "--track", "tech", "--out", str(out), "--duration", "3.2"]) == 0
    table = json.loads((out / "tracks_summary.json").read_text())
    assert table["tracks"] == ["oval", "tech"]
    for t in ("oval", "tech"):
        assert (out / t / "results.csv").is_file()
        assert set(table["results"][t]["policies"]) == {"ppo", "untrained", "expert"}
    md = (out / "tracks_summary.md").read_text()
    assert md.count("| oval |") == 3 and md.count("| tech |") == 3
    assert "tech: nominal front" in capsys.readouterr().out


def test_reported_point_gets_its_share_of_the_front(tiny_model, small_catalog, tmp_path):
    """A published point (not driven) is scored against the same nominal front: a point that dominates every
    set has a positive exclusive hypervolume, one dominated by a set has none; bad values are refused."""
    s = evaluate(tiny_model, catalog=small_catalog, track="oval", out_dir=tmp_path, duration=3.2, figures=True,
                 reported={"better": (1e-4, 1e-4), "worse": (10.0, 10.0)})
    assert s["policies"]["better"]["exclusive_hv"] > 0 and not s["policies"]["better"]["dominated"]
    assert s["policies"]["worse"]["exclusive_hv"] == 0 and s["policies"]["worse"]["dominated"]
    assert "better" in (tmp_path / "results.csv").read_text()
    with pytest.raises(PolicyError, match="two positive"):
        evaluate(tiny_model, catalog=small_catalog, track="oval", out_dir=tmp_path, duration=1.6,
                 reported={"bad": (float("nan"), 1.0)})
