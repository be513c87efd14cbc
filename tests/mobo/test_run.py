"""A MOBO run killed mid-batch and resumed has every finished evaluation exactly once; same seed, same run."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from wmpc_fmi.errors import ConfigError
from wmpc_fmi.mobo.config import load_config
from wmpc_fmi.mobo.run import PROPOSALS, SUMMARY, TRIALS, load_trials, read_jsonl, run_mobo

ROOT = Path(__file__).resolve().parents[2]
QUICK = ROOT / "training" / "mobo_quick.yaml"


@pytest.fixture(autouse=True)
def smoke(monkeypatch):
    monkeypatch.setenv("SMOKE_TEST", "1")


def _ids(run_dir):
    return [r["trial"] for r in read_jsonl(Path(run_dir) / TRIALS)]


def test_resume_after_stop_mid_batch(tmp_path):
    cfg = load_config(QUICK)
    total = cfg.budget.total
    # stop in the middle of batch 1 (the first BO batch): n_initial + 1 evaluations done
    run_mobo(cfg, tmp_path / "a", workers=1, progress=False, stop_after=cfg.budget.n_initial + 1)
    assert len(_ids(tmp_path / "a")) == cfg.budget.n_initial + 1
    props = read_jsonl(tmp_path / "a" / PROPOSALS)
    assert [p["batch"] for p in props] == [0, 1]
    with pytest.raises(ConfigError, match="--resume"):
        run_mobo(cfg, tmp_path / "a", workers=1, progress=False)
    res = run_mobo(cfg, tmp_path / "a", resume=True, workers=1, progress=False)
    ids = _ids(tmp_path / "a")
    assert sorted(ids) == list(range(total)) and len(ids) == len(set(ids)) == total == res.n_trials
    # the resumed batch 1 kept its proposal
    props2 = read_jsonl(tmp_path / "a" / PROPOSALS)
    assert props2[1] == props[1] and [p["batch"] for p in props2] == list(range(1 + cfg.budget.n_iterations))
    summary = json.loads((tmp_path / "a" / SUMMARY).read_text())
    assert summary["complete"] and set(summary["hypervolume"]) == {"curve", "straight"}
    # an uninterrupted run with the same seed proposes the same θ
    run_mobo(cfg, tmp_path / "b", workers=1, progress=False)
    ta, tb = load_trials(tmp_path / "a"), load_trials(tmp_path / "b")
    for a, b in zip(ta, tb):
        assert a["x"] == pytest.approx(b["x"], abs=1e-9)
        assert a["J"] == b["J"] and a["feasible"] == b["feasible"]
    rec = ta[-1]
    for key in ("theta", "x", "J", "feasible", "eval_s", "seed", "batch", "slot", "t_run", "group"):
        assert key in rec
    # resuming a finished run does nothing
    run_mobo(cfg, tmp_path / "a", resume=True, workers=1, progress=False)
    assert len(_ids(tmp_path / "a")) == total
    # figures of the fronts and the hypervolume history (the second run as the "baseline")
    from wmpc_fmi.mobo.plots import plot_run

    paths = plot_run(tmp_path / "a", tmp_path / "fig" / "smoke", baseline=tmp_path / "b")
    assert [p.name for p in paths] == ["smoke_fronts.png", "smoke_hypervolume.png"]
    assert all(p.stat().st_size > 10_000 for p in paths)


def test_killed_process_resumes(tmp_path):
    """SIGKILL a real ``wmpc mobo run`` in the middle of a batch, then ``--resume`` it."""
    cfg = load_config(QUICK)
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "wmpc_fmi", "mobo", "run", "--config", str(QUICK), "--out", str(out),
           "--workers", "1", "--no-progress"]
    env = dict(os.environ, SMOKE_TEST="1")
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    target = cfg.budget.n_initial + 1
    t0 = time.time()
    try:
        while time.time() - t0 < 120 and proc.poll() is None:
            if (out / TRIALS).exists() and len((out / TRIALS).read_text().splitlines()) >= target:
                break
            time.sleep(0.02)
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGKILL)
        proc.wait()
    n_before = len(_ids(out))
    assert n_before >= 1
    rc = subprocess.run(cmd + ["--resume"], env=env, capture_output=True, text=True, timeout=120)
    assert rc.returncode == 0, rc.stderr
    ids = _ids(out)
    assert sorted(ids) == list(range(cfg.budget.total))


def test_corrupt_trial_file(tmp_path):
    cfg = load_config(QUICK)
    run = tmp_path / "r"
    run_mobo(cfg, run, workers=1, progress=False, stop_after=2)
    lines = (run / TRIALS).read_text().splitlines()
    # a torn last line (killed while writing) is dropped and re-evaluated
    (run / TRIALS).write_text("\n".join(lines) + "\n" + lines[-1][: len(lines[-1]) // 2])
    assert len(load_trials(run)) == 2
    # a corrupt line in the middle is an error that names the file and the line
    (run / TRIALS).write_text(lines[0] + "\n{not json\n" + lines[1] + "\n")
    with pytest.raises(ConfigError, match=r"trials.jsonl:2: not valid JSON"):
        run_mobo(cfg, run, resume=True, workers=1, progress=False)
    bad = json.loads(lines[1])
    del bad["J"]
    (run / TRIALS).write_text(lines[0] + "\n" + json.dumps(bad) + "\n")
    with pytest.raises(ConfigError, match=r"record 2: missing key\(s\) \['J'\]"):
        load_trials(run)
    (run / TRIALS).write_text(lines[0] + "\n" + lines[0] + "\n")
    with pytest.raises(ConfigError, match="trial 0 repeats record 1"):
        load_trials(run)


@pytest.mark.slow  # a Ray instance takes 10-80 s to start on this 2-core machine
def test_ray_executor_matches_local():
    pytest.importorskip("ray")
    from wmpc_fmi.mobo.executor import make_executor
    from wmpc_fmi.mpc.ocp import THETA_BOUNDS, THETA_EXPERT

    cfg = load_config(QUICK)
    items = [(0, THETA_EXPERT), (1, THETA_BOUNDS.mean(1))]
    local = make_executor("local", cfg.evaluation, cfg.track_options, workers=1)
    try:
        want = dict(local.map_unordered(items))
    finally:
        local.close()
    ray_ex = make_executor("ray", cfg.evaluation, cfg.track_options, workers=1, address="local")
    try:
        got = dict(ray_ex.map_unordered(items))
    finally:
        ray_ex.close()
    assert sorted(got) == [0, 1]
    for k in got:
        assert got[k]["J"] == want[k]["J"] and got[k]["feasible"] == want[k]["feasible"]
    with pytest.raises(ConfigError, match="executor 'dask' unknown"):
        make_executor("dask", cfg.evaluation, cfg.track_options)


def test_versus_equal_evaluations_and_wall_time():
    from wmpc_fmi.mobo.run import versus

    def trials(js, dt):
        return [{"trial": i, "x": [0.5] * 7, "feasible": True, "J": {"curve": list(j), "straight": list(j)},
                 "t_run": dt * (i + 1), "eval_s": 2 * dt} for i, j in enumerate(js)]

    ref = {"curve": (1.0, 1.0), "straight": (1.0, 1.0)}
    good = trials([(0.5, 0.5), (0.2, 0.2), (0.1, 0.1)], 1.0)     # improves, 1 s of wall a trial
    slow = trials([(0.5, 0.5), (0.4, 0.4), (0.3, 0.3)], 2.0)     # 4 s of evaluation a trial on 2 workers: 2 s
    res = versus(good, slow, ref, at=(1, 2, 3), workers=2, same_load=False)
    assert [r["n"] for r in res["evaluations"]] == [1, 2, 3]
    assert res["evaluations"][0]["run"] == res["evaluations"][0]["baseline"]
    assert res["evaluations"][2]["run"]["curve"] == pytest.approx(0.81)
    assert res["evaluations"][2]["baseline"]["curve"] == pytest.approx(0.49)
    # at the run's 1 s the baseline has done none, at 2 s one (2 s on 2 workers), at 3 s still one
    assert [(r["n_run"], r["n_baseline"]) for r in res["wall"]] == [(1, 0), (2, 1), (3, 1)]


def test_pipelined_run_resumes_to_the_same_proposals(tmp_path):
    """`pipeline: true` proposes batch b+1 during batch b's evaluations from the trials before b; stopped at any
    point and resumed (the proposal then computed in the main thread) it proposes what an uninterrupted run does."""
    import dataclasses

    cfg = dataclasses.replace(load_config(QUICK), pipeline=True)
    cfg = dataclasses.replace(cfg, budget=dataclasses.replace(cfg.budget, n_iterations=4))
    n0, q = cfg.budget.n_initial, cfg.budget.batch_size
    run_mobo(cfg, tmp_path / "a", workers=1, progress=False, stop_after=n0 + q + 1)  # inside batch 2
    run_mobo(cfg, tmp_path / "a", resume=True, workers=1, progress=False)
    run_mobo(cfg, tmp_path / "b", workers=1, progress=False)
    pa, pb = read_jsonl(tmp_path / "a" / PROPOSALS), read_jsonl(tmp_path / "b" / PROPOSALS)
    assert [p["batch"] for p in pb] == list(range(1 + 4))
    assert [bool(p.get("pipelined")) for p in pb] == [False, False, True, True, True]
    for a, b in zip(pa, pb):
        np.testing.assert_allclose(a["x"], b["x"], atol=1e-9)
    assert all("wait" in p["timing"] for p in pb)
    # a folder holding only the trial file (as a run is committed) resumes pipelined: batch 2's points, pending
    # while batch 3 is proposed, come from its trials
    (tmp_path / "c").mkdir()
    kept = [r for r in read_jsonl(tmp_path / "b" / "trials.jsonl") if r["batch"] <= 2]
    (tmp_path / "c" / "trials.jsonl").write_text("".join(json.dumps(r) + "\n" for r in kept))
    run_mobo(cfg, tmp_path / "c", resume=True, workers=1, progress=False)
    pc = read_jsonl(tmp_path / "c" / PROPOSALS)
    assert [p["batch"] for p in pc] == [3, 4] and all(p.get("pipelined") for p in pc)
    summary = json.loads((tmp_path / "b" / SUMMARY).read_text())
    t = summary["timing"]
    assert t["wait"] <= t["propose"] + 1e-6 and 0 <= t["optimizer_share_of_wall"] <= 1
    with pytest.raises(ConfigError, match="pipeline="):
        from wmpc_fmi.mobo.config import config_from_dict

        config_from_dict({"tracks": ["oval"], "pipeline": "yes"})


def test_worker_nice_lowers_the_evaluation_processes_priority():
    """`worker_nice` is added to each pool worker's niceness (the optimiser's thread keeps its own), and a value
    outside 0..19 is refused by name."""
    from wmpc_fmi.mobo.config import config_from_dict
    from wmpc_fmi.mobo.executor import make_executor

    own = os.nice(0)
    add = min(3, 19 - own)
    if add < 1:
        pytest.skip(f"this process already runs at niceness {own}")
    cfg = load_config(QUICK)
    ex = make_executor("local", cfg.evaluation, cfg.track_options, workers=2, nice=add)
    try:
        assert {ex._pool.submit(os.nice, 0).result() for _ in range(4)} == {own + add}
    finally:
        ex.close()
    assert os.nice(0) == own
    assert config_from_dict({"tracks": ["oval"], "worker_nice": 10}).worker_nice == 10
    for bad in (-1, 20, "low", True):
        with pytest.raises(ConfigError, match=r"worker_nice=.*0\.\.19"):
            config_from_dict({"tracks": ["oval"], "worker_nice": bad})


def test_bench_leg_config_overrides_and_checks():
    """A pipeline-bench leg changes top-level keys and optimizer.<key> entries and is checked as a config."""
    from wmpc_fmi.bench.mobo import leg_config

    base = load_config(QUICK)
    cfg = leg_config(base, {"pipeline": True, "worker_nice": 5, "optimizer.acq_maxiter": 7})
    assert cfg.pipeline and cfg.worker_nice == 5 and cfg.optimizer.acq_maxiter == 7
    assert cfg.optimizer.num_restarts == base.optimizer.num_restarts and not base.pipeline
    with pytest.raises(ConfigError, match="optimizer.acq_maxiterr"):
        leg_config(base, {"optimizer.acq_maxiterr": 7})
    with pytest.raises(ConfigError, match="pipeline="):
        leg_config(base, {"pipeline": "on"})


def test_resume_with_other_run_settings_but_not_another_problem(tmp_path):
    """`pipeline`, `worker_nice` and `workers` say how the loop runs: a run resumes under other values of them,
    but not under a changed optimisation setting."""
    import dataclasses

    cfg = load_config(QUICK)
    run_mobo(cfg, tmp_path, workers=1, progress=False, stop_after=2)
    piped = dataclasses.replace(cfg, pipeline=True, worker_nice=4,
                                raw={**cfg.raw, "pipeline": True, "worker_nice": 4, "workers": 1})
    run_mobo(piped, tmp_path, resume=True, workers=1, progress=False, stop_after=1)
    other = dataclasses.replace(cfg, raw={**cfg.raw, "optimizer": {**cfg.raw.get("optimizer", {}), "k": 2.0}})
    with pytest.raises(ConfigError, match="different configuration"):
        run_mobo(other, tmp_path, resume=True, workers=1, progress=False)


def test_summary_shares_cover_the_recorded_proposals_only(tmp_path):
    """A run resumed from a committed trial file has no proposals of its earlier batches: the optimiser's share
    is taken over the span its recorded proposals cover, not over the whole run's wall time."""
    from wmpc_fmi.mobo.run import _summarise

    cfg = load_config(QUICK)
    old = [{"trial": i, "x": [0.5] * 7, "feasible": False, "J": {"curve": [1.0, 1.0], "straight": [1.0, 1.0]},
            "t_run": 10.0 * (i + 1), "eval_s": 1.0} for i in range(100)]  # 1000 s, no proposals kept
    new = [{**old[0], "trial": 100 + i, "t_run": 1000.0 + 10.0 * (i + 1)} for i in range(10)]  # 100 s more
    props = [{"batch": 50 + b, "method": "ehvi", "t_run": 1000.0 + 20.0 * b + 2.0,
              "timing": {"propose": 4.0, "wait": 2.0}} for b in range(5)]  # the first waited from 1000 s
    res = _summarise(cfg, tmp_path, old + new, props)
    assert res.timing["proposals_span"] == pytest.approx(100.0)
    assert res.timing["optimizer_share_of_wall"] == pytest.approx(10.0 / 100.0)
    assert res.timing["optimizer_compute_share_of_wall"] == pytest.approx(20.0 / 100.0)
