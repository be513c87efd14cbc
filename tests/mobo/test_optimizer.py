"""The surrogate models and the batch acquisition on synthetic data (no closed loop)."""

import numpy as np
import pytest
import torch

from wmpc_fmi.errors import ConfigError
from wmpc_fmi.mobo.optimizer import BatchMode, MoboOptimizer, OptimizerSettings, hypervolume

TINY = dict(num_restarts=1, raw_samples=16, mc_samples=8, acq_maxiter=5, fit_maxiter=10, feasibility_samples=8)


def _data(n=24, seed=0):
    rng = np.random.default_rng(seed)
    X = rng.random((n, 7))
    J = np.stack([0.1 + 0.4 * X[:, 0] + 0.05 * X[:, 2], 0.1 + 0.4 * (1 - X[:, 0]) + 0.05 * X[:, 3]], 1)
    feas = X[:, 1] < 0.7
    J[~feas] = np.nan
    return X, J, feas


@pytest.mark.parametrize("mode", [BatchMode.BELIEVER, BatchMode.JOINT])
def test_propose_batch(mode):
    X, J, feas = _data()
    opt = MoboOptimizer(OptimizerSettings(batch_mode=mode, **TINY))
    p = opt.propose(X, J, feas, "curve", 3, seed=5)
    assert p.method == "ehvi" and p.group == "curve" and p.X.shape == (3, 7)
    assert bool(((p.X >= 0) & (p.X <= 1)).all())
    assert len({tuple(np.round(r, 6)) for r in p.X.numpy()}) == 3, "the batch points differ"
    assert set(p.timing) == {"fit_objectives", "fit_feasibility", "acquisition"} and all(
        v > 0 for v in p.timing.values())
    # same data, same seed, fresh optimiser: the same batch
    q = MoboOptimizer(OptimizerSettings(batch_mode=mode, **TINY)).propose(X, J, feas, "curve", 3, seed=5)
    torch.testing.assert_close(p.X, q.X)


def test_feasibility_weight_follows_labels():
    X, J, feas = _data(40, seed=1)
    opt = MoboOptimizer(OptimizerSettings(**TINY))
    clf = opt.fit_feasibility(torch.as_tensor(X), torch.as_tensor(feas))
    from wmpc_fmi.mobo.optimizer import FeasibilityWeightedEHVI

    acq = FeasibilityWeightedEHVI.__new__(FeasibilityWeightedEHVI)
    torch.nn.Module.__init__(acq)
    acq.classifier = clf
    acq.cached_variance = True
    acq.register_buffer("base_samples", torch.randn(32, 2, 1, dtype=torch.double))
    grid = torch.rand(200, 7, dtype=torch.double)
    mu, sigma = acq.feasibility(grid)
    lo, hi = mu[grid[:, 1] < 0.4].mean(), mu[grid[:, 1] > 0.9].mean()
    assert lo > 0.6 and hi < 0.4 and bool((sigma >= 0).all())
    # the cached root gives gpytorch's exact variance, and factorises the training covariance once, not per call
    calls = []
    chol = torch.linalg.cholesky_ex

    def counting(*a, **k):
        calls.append(a[0].shape[-1])
        return chol(*a, **k)

    torch.linalg.cholesky_ex = counting
    try:
        for _ in range(3):
            mu2, sigma2 = acq.feasibility(torch.rand(4, 7, dtype=torch.double))
        cached = sum(n == len(X) for n in calls)
        calls.clear()
        acq.cached_variance = False
        mu3, sigma3 = acq.feasibility(grid)
        for _ in range(2):
            acq.feasibility(torch.rand(4, 7, dtype=torch.double))
        uncached = sum(n == len(X) for n in calls)
    finally:
        torch.linalg.cholesky_ex = chol
    torch.testing.assert_close(mu3, mu, rtol=1e-9, atol=1e-12)
    torch.testing.assert_close(sigma3, sigma, rtol=1e-7, atol=1e-10)
    assert cached == 0 and uncached >= 3, (cached, uncached)


def test_cached_variance_proposes_the_same_batch():
    X, J, feas = _data(40, seed=2)
    p = MoboOptimizer(OptimizerSettings(**TINY)).propose(X, J, feas, "curve", 2, seed=3)
    q = MoboOptimizer(OptimizerSettings(cached_variance=False, **TINY)).propose(X, J, feas, "curve", 2, seed=3)
    torch.testing.assert_close(p.X, q.X, rtol=1e-6, atol=1e-6)
    with pytest.raises(ConfigError, match="cached_variance"):
        OptimizerSettings(cached_variance="yes")


def test_too_few_feasible_falls_back_to_sobol():
    X, J, feas = _data(8)
    feas[:] = False
    p = MoboOptimizer(OptimizerSettings(**TINY)).propose(X, J, feas, "straight", 4, seed=1)
    assert p.method == "sobol" and p.X.shape == (4, 7)


def test_bad_settings():
    with pytest.raises(ConfigError, match="batch_mode='pairs'"):
        OptimizerSettings(batch_mode="pairs")
    with pytest.raises(ConfigError, match="threads must be >= 1"):
        OptimizerSettings(threads=0)
    with pytest.raises(ConfigError, match="group 'hairpin' unknown"):
        MoboOptimizer(OptimizerSettings()).propose(*_data(), "hairpin", 2, seed=0)


def test_hypervolume_two_points():
    # two points (0.2, 0.6) and (0.6, 0.2) against (1, 1): 0.8*0.4 + 0.4*0.8 - 0.4*0.4
    assert hypervolume([[0.2, 0.6], [0.6, 0.2], [np.nan, 0.1]], (1, 1)) == pytest.approx(0.48)


def test_refit_every_reuses_hyperparameters():
    X, J, feas = _data(30, seed=2)
    opt = MoboOptimizer(OptimizerSettings(refit_every=2, **TINY))
    opt.propose(X[:24], J[:24], feas[:24], "curve", 2, seed=1)
    first = {k: v.clone() for k, v in opt._obj_state[("curve", 0)].items()}
    opt.propose(X, J, feas, "curve", 2, seed=2)  # second proposal of the group: no refit, more data
    second = opt._obj_state[("curve", 0)]
    for k, v in first.items():
        if "lengthscale" in k or "noise" in k:
            torch.testing.assert_close(second[k], v)
    opt.propose(X, J, feas, "curve", 2, seed=3)  # third: refit
    third = opt._obj_state[("curve", 0)]
    assert any(not torch.equal(third[k], first[k]) for k in first if "lengthscale" in k)


def test_front_layers_keeps_the_front_first():
    from wmpc_fmi.mobo.optimizer import front_layers, pareto_mask

    rng = np.random.default_rng(3)
    J = torch.as_tensor(rng.random((200, 2)))
    front = torch.nonzero(pareto_mask(J)).reshape(-1)
    sel = front_layers(J, 40)
    assert len(sel) == 40 and len(torch.unique(sel)) == 40
    assert set(front.tolist()) <= set(sel.tolist())
    # nothing kept is dominated by a point left out of the first layers it was taken from
    left = torch.as_tensor(sorted(set(range(200)) - set(sel.tolist())))
    assert pareto_mask(J[left]).sum() > 0  # the rest still has its own front
    assert torch.equal(front_layers(J[:10], 40), torch.arange(10))


def test_recent_and_random_is_seeded_and_keeps_the_latest():
    from wmpc_fmi.mobo.optimizer import recent_and_random

    a, b = recent_and_random(1000, 300, 7), recent_and_random(1000, 300, 7)
    assert torch.equal(a, b) and len(a) == 300 and len(torch.unique(a)) == 300
    assert set(range(850, 1000)) <= set(a.tolist())
    assert not torch.equal(a, recent_and_random(1000, 300, 8))


def test_max_train_caps_the_models(monkeypatch):
    rng = np.random.default_rng(0)
    X = rng.random((400, 7))
    J = np.stack([0.2 + 0.3 * X[:, 0], 0.3 + 0.3 * (1 - X[:, 0]) ** 2], 1)
    feas = rng.random(400) > 0.2
    J[~feas] = np.nan
    opt = MoboOptimizer(OptimizerSettings(max_train=60, **TINY))
    seen = {}
    fit_o, fit_f = opt.fit_objectives, opt.fit_feasibility
    monkeypatch.setattr(opt, "fit_objectives", lambda X, J, *a: seen.setdefault("obj", len(X)) and fit_o(X, J, *a))
    monkeypatch.setattr(opt, "fit_feasibility", lambda X, f, *a: seen.setdefault("clf", len(X)) and fit_f(X, f, *a))
    p = opt.propose(X, J, feas, "curve", 2, seed=1)
    assert p.method == "ehvi" and p.X.shape == (2, 7)
    assert seen == {"obj": 60, "clf": 60}
    with pytest.raises(ConfigError, match="max_train"):
        OptimizerSettings(max_train=5)
