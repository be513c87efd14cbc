"""acados side by side: the bench says why where acados is missing, and its OCP drives like the project's."""

import json

import numpy as np
import pytest

from wmpc_fmi.bench import nmpc_acados as A
from wmpc_fmi.mpc.ocp import THETA_EXPERT


def test_missing_acados_is_skipped_with_the_reason(monkeypatch, tmp_path):
    monkeypatch.setattr(A, "ACADOS_INSTALL", tmp_path / "install")
    r = A.bench_acados(duration=1.0, rounds=1)
    assert "no acados" in r["skipped"] and "make" in r["skipped"]
    assert A.summary_line(r).startswith("acados: skipped: no acados")


def test_weights_follow_theta():
    W, We = A.weights(THETA_EXPERT)
    np.testing.assert_array_equal(np.diag(W), [5, 5, 1, 15, 4, 300])
    np.testing.assert_array_equal(np.diag(We), [5, 5, 1, 15])


@pytest.mark.slow
@pytest.mark.skipif(A.unavailable() is not None, reason=str(A.unavailable()))
def test_acados_laps_match_the_project_rti(tmp_path, monkeypatch):
    """Short Monteblanco lap in the worker: acados (both condensings) on the shipped controller's OCP tracks
    like the project's RTI."""
    pytest.importorskip("wmpc_fmi.track").shared_data_dir() or pytest.skip("needs ../shared/data")
    r = A.bench_acados(duration=20.0, rounds=1)
    assert "skipped" not in r, r.get("skipped")
    for name in A.VARIANTS:
        a = r[f"acados_{name}"]
        assert a["solver_failures"] == 0
        # the shipped OCP (paper profile): QP tolerance 1e-3, x0 as acados' bounds, the cold plans differ
        # slightly (acados' heading straight from the window): within 1.3 % on 20 s of Monteblanco
        for k, v in a["metric_ratio_over_rti"].items():
            assert v == pytest.approx(1.0, abs=0.02), (name, k)
        assert a["median_ms"] > 0 and a["python_step_median_ms"] > a["median_ms"]
    json.dumps(r)
