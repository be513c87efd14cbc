"""Algorithm 2 on synthetic trials: per-objective minima kept, only feasible evaluated θ, groups merged."""

import numpy as np
import pytest

from wmpc_fmi.errors import ConfigError
from wmpc_fmi.mobo.optimizer import hypervolume
from wmpc_fmi.mobo.reduce import ReduceOptions, pareto_indices, reduce_front, reduce_trials
from wmpc_fmi.mpc.catalog import Catalog
from wmpc_fmi.mpc.ocp import THETA_BOUNDS


def _trials(n=120, seed=0):
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        x = rng.random(7)
        theta = THETA_BOUNDS[:, 0] + x * (THETA_BOUNDS[:, 1] - THETA_BOUNDS[:, 0])
        a = rng.random()
        jc = [0.1 + 0.3 * a + 0.1 * rng.random(), 0.1 + 0.3 * (1 - a) ** 2 + 0.1 * rng.random()]
        js = [0.05 + 0.2 * (1 - a) + 0.1 * rng.random(), 0.3 + 0.2 * a ** 2 + 0.1 * rng.random()]
        feasible = bool(x[0] < 0.8)
        if i in (3, 7):  # infeasible trials that would dominate everything
            jc, js, feasible = [0.0, 0.0], [0.0, 0.0], False
        out.append({"trial": i, "theta": theta.tolist(), "x": x.tolist(), "J": {"curve": jc, "straight": js},
                    "feasible": feasible})
    return out


def test_reduce_keeps_minima_and_only_feasible():
    trials = _trials()
    cat, info = reduce_trials(trials, ReduceOptions(per_group=6))
    assert isinstance(cat, Catalog) and 2 <= len(cat) <= 12
    by_id = {t["trial"]: t for t in trials}
    chosen = [o["trial"] for o in cat.objectives]
    assert all(by_id[i]["feasible"] for i in chosen), "only feasible, evaluated θ"
    for k, o in enumerate(cat.objectives):
        np.testing.assert_allclose(cat.theta[k], by_id[o["trial"]]["theta"])
    feas = [t for t in trials if t["feasible"]]
    for g in ("curve", "straight"):
        J = np.array([t["J"][g] for t in feas])
        for j in range(2):
            best = feas[int(np.argmin(J[:, j]))]["trial"]
            assert best in info[g]["chosen"] and best in chosen, f"{g} minimum of objective {j} kept"
        assert set(info[g]["chosen"]) <= set(info[g]["front"])
        assert len(info[g]["chosen"]) == min(6, len(info[g]["front"]))
    assert len(set(chosen)) == len(chosen), "groups merged without duplicates"
    assert all(o in ("curve", "straight", "curve+straight") for o in cat.origin)
    assert cat.provenance["per_group"] == 6


def test_reduce_front_small_and_deterministic():
    J = np.array([[0.1, 0.9], [0.5, 0.5], [0.9, 0.1]])
    assert reduce_front(J, 5) == [0, 1, 2]
    rng = np.random.default_rng(1)
    a = np.sort(rng.random(40))
    J = np.stack([a, 1 - np.sqrt(a)], 1)
    first, second = reduce_front(J, 8, seed=3), reduce_front(J, 8, seed=3)
    assert first == second and len(set(first)) == 8
    assert first[:2] == [int(np.argmin(J[:, 0])), int(np.argmin(J[:, 1]))]


def test_pareto_and_hypervolume():
    J = np.array([[0.1, 0.9], [0.2, 0.95], [0.5, 0.5], [0.5, 0.5], [0.9, 0.1]])
    assert list(pareto_indices(J)) == [0, 2, 4]
    assert hypervolume([[0.5, 0.5]], (1.0, 1.0)) == pytest.approx(0.25)
    assert hypervolume([[1.5, 0.5]], (1.0, 1.0)) == 0.0
    assert hypervolume(np.zeros((0, 2)), (1.0, 1.0)) == 0.0


def test_no_feasible_trial():
    trials = [dict(t, feasible=False) for t in _trials(10)]
    with pytest.raises(ConfigError, match="no feasible trial"):
        reduce_trials(trials)
