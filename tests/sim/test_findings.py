"""lap_findings: why a lap is not feasible, and where; empty exactly when summarize says feasible."""

import numpy as np
import pytest

from wmpc_fmi.mpc.controller import StepStatus
from wmpc_fmi.sim.lap import LapLog
from wmpc_fmi.sim.metrics import describe_where, lap_findings, summarize
from wmpc_fmi.track import load_track


def _log(n=200, lat=None, gg=None, status=None, stopped=False):
    ref = load_track("oval")
    s = np.linspace(0.0, 300.0, n)
    x = np.zeros((n, 7))
    x[:, 0], x[:, 3] = s, 20.0
    z = np.zeros(n)
    return LapLog(t=0.02 * np.arange(n), x=x, x_seen=np.zeros((n, 8)), cmd=np.zeros((n, 2)), s=s, lat_dev=z.copy() if lat is None else lat,
                  vel_dev=z, v_ref=z + 20.0, gg_ratio=z + 0.5 if gg is None else gg, solve_ms=z + 0.5,
                  qp_iter=z.astype(int), status=np.zeros(n, np.int8) if status is None else status,
                  group=z.astype(np.int8), stopped_early=stopped), ref


def test_a_clean_lap_has_no_findings():
    log, ref = _log()
    assert lap_findings(log, ref) == [] and summarize(log)["feasible"]


def test_corridor_says_where_it_was_first_left():
    lat = np.zeros(200)
    lat[120:] = np.linspace(2.5, 40.0, 80)
    log, ref = _log(lat=lat)
    (f,) = lap_findings(log, ref)
    assert f["kind"] == "corridor" and f["value"] == pytest.approx(2.5) and f["max"] == pytest.approx(40.0)
    w = f["where"]
    assert w["step"] == 120 and w["t_s"] == pytest.approx(2.4) and w["x_m"] == pytest.approx(log.s[120])
    assert w["ref_index"] == int(np.searchsorted(ref.s, log.s[120], side="right") - 1)
    assert f["max_where"]["step"] == 199
    assert "(reference point" in describe_where(w) and "t = 2.40 s" in describe_where(w)
    assert not summarize(log)["feasible"]
    assert lap_findings(log, ref, max_lat_dev=50.0) == [] and summarize(log, max_lat_dev=50.0)["feasible"]


def test_each_reason_is_reported_once_in_order():
    n = 200
    lat = np.zeros(n)
    lat[150] = np.nan
    gg = np.full(n, 0.5)
    gg[40:45] = 1.3
    status = np.zeros(n, np.int8)
    status[60] = StepStatus.MAX_ITER  # not a failure
    status[100:] = StepStatus.QP_FAILED
    status[-20:] = StepStatus.SAFE_STOP
    log, ref = _log(lat=lat, gg=gg, status=status, stopped=True)
    found = lap_findings(log, ref)
    assert [(f["kind"], f["fails"]) for f in found] == [("non_finite", True), ("gg_ratio", False), ("solver", True),
                                                        ("stopped", True)]
    solver = found[2]
    assert solver["value"] == 100 and solver["first_status"] == "QP_FAILED" and solver["last_status"] == "SAFE_STOP"
    assert solver["where"]["step"] == 100 and "ended in SAFE_STOP" in solver["why"]
    assert not summarize(log)["feasible"]


def test_recovered_failures_and_gg_only_warn():
    """The paper's label counts them; the lap itself did not fail (the car stayed on its path)."""
    gg = np.full(200, 0.5)
    gg[10] = 5.9  # e.g. the paper loop's start
    status = np.zeros(200, np.int8)
    status[50:53] = StepStatus.QP_FAILED
    log, ref = _log(gg=gg, status=status)
    found = lap_findings(log, ref)
    assert [(f["kind"], f["fails"]) for f in found] == [("gg_ratio", False), ("solver", False)]
    assert "(recovered)" in found[1]["why"] and not summarize(log)["feasible"]


@pytest.mark.parametrize("seed", range(5))
def test_findings_agree_with_the_feasible_label(seed):
    rng = np.random.default_rng(seed)
    n = 100
    lat = rng.normal(0, 0.8, n)
    gg = rng.uniform(0, 1.03, n)
    status = rng.choice([0, 0, 0, 1, 2], n).astype(np.int8) if seed % 2 else np.zeros(n, np.int8)
    log, ref = _log(n, lat=lat, gg=gg, status=status)
    for lim in (1.0, 2.0, 5.0):
        assert (lap_findings(log, ref, max_lat_dev=lim) == []) == summarize(log, max_lat_dev=lim)["feasible"]
