"""`wmpc mobo recheck`: a run evaluated again under today's evaluation is consistent; a run whose recorded J
differs from what the evaluation now gives (an older evaluation) is reported, with the drift per group."""

import json
from pathlib import Path

import numpy as np
import pytest

from wmpc_fmi.errors import ConfigError
from wmpc_fmi.mobo.config import load_config
from wmpc_fmi.mobo.recheck import recheck
from wmpc_fmi.mobo.run import TRIALS, read_jsonl, run_mobo

QUICK = Path(__file__).resolve().parents[2] / "training" / "mobo_quick.yaml"


@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory):
    mp = pytest.MonkeyPatch()
    mp.setenv("SMOKE_TEST", "1")
    cfg = load_config(QUICK)
    mp.undo()
    run = tmp_path_factory.mktemp("recheck")
    run_mobo(cfg, run, workers=1, progress=False, stop_after=4)
    return cfg, run


def test_same_evaluation_is_consistent(smoke_run):
    cfg, run = smoke_run
    res = recheck(run, cfg, n=3, feasible_only=False)
    assert res["n"] == 3 and res["labels_changed"] == 0 and res["consistent"]
    for r in res["rows"]:
        for g in r["recorded"]:
            np.testing.assert_allclose(r["now"][g], r["recorded"][g], rtol=1e-9)


def test_an_older_evaluation_is_reported(smoke_run, tmp_path):
    cfg, run = smoke_run
    rows = read_jsonl(run / TRIALS)
    for r in rows:  # as if an older evaluation had scored every J 20 % higher
        r["J"] = {g: [1.2 * v for v in j] for g, j in r["J"].items()}
    (tmp_path / TRIALS).write_text("".join(json.dumps(r) + "\n" for r in rows))
    res = recheck(tmp_path, cfg, n=3, feasible_only=False)
    assert not res["consistent"]
    finite = [v for d in res["drift"].values() for v in d.values() if np.isfinite(v)]
    assert finite and all(v == pytest.approx(1 / 1.2 - 1, abs=1e-6) for v in finite)


def test_no_trials_to_check(smoke_run, tmp_path):
    cfg, run = smoke_run
    rows = [{**r, "feasible": False} for r in read_jsonl(run / TRIALS)]
    (tmp_path / TRIALS).write_text("".join(json.dumps(r) + "\n" for r in rows))
    with pytest.raises(ConfigError, match="no feasible trials"):
        recheck(tmp_path, cfg, n=3)


def test_trials_and_summary_carry_the_evaluation_version(smoke_run, tmp_path):
    from wmpc_fmi.mobo.evaluate import settings_version
    from wmpc_fmi.mobo.run import SUMMARY

    cfg, run = smoke_run
    today = settings_version(cfg.evaluation, cfg.track_options)
    assert {r["eval_version"] for r in read_jsonl(run / TRIALS)} == {today["id"]}
    assert json.loads((run / SUMMARY).read_text())["evaluation_version"] == today
    res = recheck(run, cfg, n=2, feasible_only=False)
    assert res["same_version"] and res["version_differences"] == [] and res["trial_eval_versions"] == {
        today["id"]: len(read_jsonl(run / TRIALS))}
    # trials of another day: no id in the trial file, another profile digest in the summary
    rows = [{k: v for k, v in r.items() if k != "eval_version"} for r in read_jsonl(run / TRIALS)]
    (tmp_path / TRIALS).write_text("".join(json.dumps(r) + "\n" for r in rows))
    (tmp_path / SUMMARY).write_text(json.dumps({"evaluation_version": {**today, "profile_digest": "x" * 64}}))
    old = recheck(tmp_path, cfg, n=2, feasible_only=False)
    assert not old["same_version"] and old["trial_eval_versions"] == {"None": len(rows)}
    assert old["version_differences"][0].startswith("profile_digest: recorded xxxx")


def test_a_catalog_records_its_runs_evaluation_version_and_no_absolute_path(smoke_run, monkeypatch):
    from wmpc_fmi.mobo.evaluate import settings_version
    from wmpc_fmi.mobo.reduce import ReduceOptions, reduce_run

    cfg, run = smoke_run
    monkeypatch.chdir(run.parent)
    rows = read_jsonl(run / TRIALS)
    if not any(r["feasible"] for r in rows):
        pytest.skip("the smoke run has no feasible trial to reduce")
    cat, _ = reduce_run(run, ReduceOptions(per_group=2))
    assert cat.provenance["evaluation_version"] == settings_version(cfg.evaluation, cfg.track_options)
    assert cat.provenance["run"] == run.name
