"""The pipeline's ``evaluate`` stage: its options (run-in, start set) key it; bad values are refused."""

from pathlib import Path

import pytest
import yaml

from wmpc_fmi.errors import ConfigError
from wmpc_fmi.pipeline.runner import stage_key
from wmpc_fmi.pipeline.stages import build_stages

QUICK = Path(__file__).resolve().parents[2] / "training" / "pipeline_quick.yaml"


UPSTREAM = {d: {"out": {"sha256": "0" * 64}} for d in ("certify", "rule", "export")}


def _evaluate_stage(tmp_path, **evaluate):
    raw = yaml.safe_load(QUICK.read_text())
    for sec in ("mobo", "learn"):
        raw[sec]["file"] = str(QUICK.parent / raw[sec]["file"])
    raw["evaluate"] = {**raw["evaluate"], **evaluate}
    path = tmp_path / f"p{len(list(tmp_path.iterdir()))}.yaml"
    path.write_text(yaml.safe_dump(raw))
    return next(s for s in build_stages(path)[0] if s.name == "evaluate")


def test_evaluate_stage_run_in_and_start_set_key_it(tmp_path):
    default = _evaluate_stage(tmp_path)
    assert default.params["run_in_s"] == 2.0 and default.params["start_set"] == "report"  # 3 starts: the default
    assert _evaluate_stage(tmp_path, starts=1).params["run_in_s"] == 0.0
    same = _evaluate_stage(tmp_path, run_in_s=2.0)
    other = _evaluate_stage(tmp_path, run_in_s=1.0)
    val = _evaluate_stage(tmp_path, start_set="validation")
    assert stage_key(same, UPSTREAM) == stage_key(default, UPSTREAM)  # the default written out is the same stage
    assert len({stage_key(s, UPSTREAM) for s in (default, other, val)}) == 3
    with pytest.raises(ConfigError, match="start_set 'train'"):
        _evaluate_stage(tmp_path, start_set="train")
    with pytest.raises(ConfigError, match="run_in_s"):
        _evaluate_stage(tmp_path, run_in_s=-1.0)


def test_evaluate_stage_executor_and_workers_do_not_key_it(tmp_path):
    """Where the laps run does not change them (as for certify): executor, workers and address leave the key."""
    default = _evaluate_stage(tmp_path)
    elsewhere = _evaluate_stage(tmp_path, executor="ray", workers=4, address="auto")
    assert stage_key(elsewhere, UPSTREAM) == stage_key(default, UPSTREAM)
    assert "executor" not in elsewhere.params and "workers" not in elsewhere.params
    with pytest.raises(ConfigError, match="executor 'dask'"):
        _evaluate_stage(tmp_path, executor="dask")
    with pytest.raises(ConfigError, match="workers 0"):
        _evaluate_stage(tmp_path, workers=0)
