"""The pipeline's ``mobo: {run: ...}`` mode: an adopted run's folder is one the later stages and the report can use."""

from pathlib import Path

from wmpc_fmi.mobo.config import load_config
from wmpc_fmi.mobo.plots import plot_run
from wmpc_fmi.mobo.run import hypervolumes, load_trials
from wmpc_fmi.pipeline.runner import StageContext
from wmpc_fmi.pipeline.stages import _adopt_run

ROOT = Path(__file__).resolve().parents[2]


def test_adopted_run_has_what_the_plots_and_report_read(tmp_path):
    """The adopted summary carries the reference point and hypervolumes (a KeyError in the reduce stage's plots
    stopped the paper pipeline on adopting runs/mobo_paper_r3)."""
    cfg = load_config(ROOT / "training" / "mobo_paper.yaml")
    out = tmp_path / "mobo"
    out.mkdir()
    stage = _adopt_run(lambda: cfg, ROOT / "runs" / "mobo_paper_r3", 0, {"id": "x"})  # no recheck: no laps here
    produced = stage(StageContext(out, tmp_path, {}, False))
    import json

    summary = json.loads((out / produced["summary"]).read_text())
    ref = {g: list(v) for g, v in cfg.optimizer.ref_point.items()}
    assert summary["ref_point"] == ref
    assert summary["hypervolume"] == hypervolumes(load_trials(out), ref)
    assert summary["hypervolume"]["curve"] > 0.1
    figs = plot_run(out, tmp_path / "fig")
    assert figs and all(Path(f).is_file() for f in figs)
