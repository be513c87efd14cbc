"""The pipeline runner on tiny stages: a rerun skips what is current, a changed setting reruns that stage and
what reads its (changed) outputs, nothing before; a new evaluation version re-keys the lap stages; a stage
killed mid-way resumes when it can."""

import json

import pytest

from wmpc_fmi.errors import ConfigError
from wmpc_fmi.pipeline.runner import LOCK, Stage, read_lock, run_pipeline


def _stages(calls, *, b_param=1, c_param="x", version="v1", fail_b=False):
    def a(ctx):
        calls.append("a")
        (ctx.out / "a.txt").write_text("a")
        return {"a": "a.txt"}

    def b(ctx):
        calls.append("b" + ("+resume" if ctx.resume else ""))
        if ctx.resume:
            assert (ctx.out / "partial").read_text() == "half"
        (ctx.out / "partial").write_text("half")
        if fail_b:
            raise RuntimeError("killed")
        (ctx.out / "b.txt").write_text(ctx.inputs["a"]["a"].read_text() + f"b{b_param}")
        return {"b": "b.txt"}

    def c(ctx):
        calls.append("c")
        (ctx.out / "c.txt").write_text(ctx.inputs["b"]["b"].read_text() + c_param)
        return {"c": "c.txt"}

    return [Stage("a", a, {"n": 1}), Stage("b", b, {"p": b_param}, ("a",), {"id": version}, resumable=True),
            Stage("c", c, {"q": c_param}, ("b",))]


def test_rerun_skips_and_a_change_reruns_exactly_what_it_invalidates(tmp_path):
    calls = []
    run_pipeline(_stages(calls), tmp_path)
    assert calls == ["a", "b", "c"]
    calls.clear()
    outcome = run_pipeline(_stages(calls), tmp_path)
    assert calls == [] and [o.status for o in outcome] == ["skipped"] * 3
    run_pipeline(_stages(calls, c_param="y"), tmp_path)  # the last stage's setting: only it reruns
    assert calls == ["c"]
    calls.clear()
    run_pipeline(_stages(calls, b_param=2, c_param="y"), tmp_path)  # b's setting: b and what reads it
    assert calls == ["b", "c"] and (tmp_path / "c" / "c.txt").read_text() == "ab2y"
    calls.clear()
    run_pipeline(_stages(calls, b_param=2, c_param="y", version="v2"), tmp_path)  # a new evaluation version
    assert calls == ["b"]  # b's output is the same bytes, so c is still current
    lock = read_lock(tmp_path)
    assert lock["stages"]["b"]["evaluation_version"] == "v2" and lock["stages"]["c"]["state"] == "done"


def test_an_edited_output_is_rebuilt(tmp_path):
    calls = []
    run_pipeline(_stages(calls), tmp_path)
    (tmp_path / "b" / "b.txt").write_text("edited by hand")
    calls.clear()
    run_pipeline(_stages(calls), tmp_path)
    assert calls == ["b"]  # rebuilt to the same bytes: c stays current


def test_a_killed_stage_resumes_and_only_runs_what_is_asked(tmp_path):
    calls = []
    with pytest.raises(RuntimeError, match="killed"):
        run_pipeline(_stages(calls, fail_b=True), tmp_path)
    assert json.loads((tmp_path / LOCK).read_text())["stages"]["b"]["state"] == "running"
    calls.clear()
    run_pipeline(_stages(calls), tmp_path, only=["b"])
    assert calls == ["b+resume"]
    calls.clear()
    run_pipeline(_stages(calls), tmp_path)
    assert calls == ["c"]


def test_bad_pipelines_are_refused(tmp_path):
    st = _stages([])
    with pytest.raises(ConfigError, match="needs \\['a'\\], which do not come before it"):
        run_pipeline(st[1:] + st[:1], tmp_path)
    with pytest.raises(ConfigError, match="unknown stage"):
        run_pipeline(st, tmp_path, only=["nope"])
    (tmp_path / LOCK).write_text("{}")
    with pytest.raises(ConfigError, match="not a pipeline lock file|expected 'wmpc-pipeline-lock/1'"):
        run_pipeline(st, tmp_path)
