"""The surrogate models and the acquisition of the constrained MOBO (section IV of the paper), on BoTorch.

Models, on θ normalised to the unit cube:

- per segment group, two :class:`~botorch.models.SingleTaskGP` objective models (constant mean, RBF kernel,
  standardised outcomes) of ``-J0`` and ``-J1`` in a :class:`~botorch.models.ModelListGP`, fitted to the
  feasible trials (BoTorch maximises, so objectives are negated);
- one Dirichlet GP classifier of feasibility (gpytorch's
  :class:`~gpytorch.likelihoods.DirichletClassificationLikelihood`), shared by both groups.

Acquisition: ``log qLogEHVI(θ) + log min(μ_feas(θ)^k + ε σ_feas(θ), 1)`` — the paper's product
``EHVI · α_feas`` in log space (:class:`FeasibilityWeightedEHVI`), maximised point by point for a batch of
``q`` points (:class:`BatchMode`):

- ``believer`` (default): each point is chosen with a one-point EHVI, then the objective GPs are conditioned
  on the posterior mean there (Kriging believer, ``condition_on_observations``) and that mean joins the
  front of the partitioning before the next point is chosen;
- ``joint``: BoTorch's sequential greedy ``optimize_acqf(sequential=True)``, the earlier points of the batch
  as pending points of a joint qLogEHVI. Its cost grows with the ``2^q - 1`` subsets of the pending points:
  measured here at q = 5, 30 trials, it spent 85 s in the acquisition per batch against a few seconds for
  ``believer`` (docs/mobo.md).

The cost is engineered (DESIGN.md measured about 60 s per iteration for stock settings on this machine):
the believer batch, hyper-parameters warm-started from the previous fit of the same model and re-optimised
for at most ``fit_maxiter`` L-BFGS steps (or only every ``refit_every`` iterations), only the active group's
objective models fitted, and few restarts, raw samples and QMC samples. Every phase is timed.
"""

from __future__ import annotations

import logging
import time
import warnings
from dataclasses import dataclass, field
from enum import Enum

import gpytorch
import torch
from gpytorch.distributions import MultivariateNormal
from gpytorch.kernels import RBFKernel, ScaleKernel
from gpytorch.likelihoods import DirichletClassificationLikelihood
from gpytorch.means import ConstantMean
from gpytorch.models import ExactGP

from ..errors import ConfigError
from .evaluate import GROUPS

logger = logging.getLogger(__name__)

#: the paper's hypervolume reference points R0 (curve) and R1 (straight), objective units, minimisation.
PAPER_REF_POINTS = {"curve": (0.5, 0.75), "straight": (0.4, 0.9)}

DTYPE = torch.double


class BatchMode(str, Enum):
    """How the ``q`` points of a batch are chosen (see the module docstring)."""

    BELIEVER = "believer"  #: one-point EHVI, Kriging believer between points
    JOINT = "joint"        #: BoTorch's sequential greedy joint qLogEHVI with pending points


@dataclass(frozen=True)
class OptimizerSettings:
    """Settings of the models and the acquisition.

    Attributes:
        ref_point: per group, the hypervolume reference point ``[J0, J1]`` in objective units; trials worse
            than it in any objective add no hypervolume. Defaults: the paper's R0 (curve), R1 (straight).
        k: exponent of the feasibility mean in ``α_feas`` (paper: 1).
        epsilon: weight ε of the feasibility standard deviation (paper text 0.8, its table 0.9).
        num_restarts: L-BFGS restarts of the acquisition optimisation per batch point.
        raw_samples: random points that seed those restarts.
        mc_samples: QMC samples of the qLogEHVI.
        acq_maxiter: L-BFGS iterations per restart.
        fit_maxiter: L-BFGS iterations of a hyper-parameter fit.
        warm_start: start each fit from the previous fit's hyper-parameters.
        refit_every: re-optimise hyper-parameters every ``n`` proposals of a group (warm-started models
            between refits keep their hyper-parameters and only take the new data).
        feasibility_samples: samples of the classifier's latent posterior for ``μ_feas``, ``σ_feas``.
        alpha_epsilon: Dirichlet prior concentration ``α_ε`` of the classifier.
        min_feasible: fewer feasible trials than this and the proposal falls back to Sobol points.
        batch_mode: ``believer`` or ``joint`` (:class:`BatchMode`).
        threads: torch threads of the optimiser process. 1 by default: the evaluation workers keep the
            cores busy, and on this 2-core machine 2 threads under load made a proposal 10x slower.
        cached_variance: the classifier's predictive variance from its cached root (gpytorch's
            ``fast_pred_var``, as BoTorch's ``posterior()`` does for the objective GPs); ``False`` refactorises
            its training covariance at every acquisition call (the same values, 1.75x slower at 1000 trials;
            kept for ``python -m wmpc_fmi.bench.mobo proposal-cost``).
        max_train: at most this many trials train each model (``None``: all). An exact GP costs O(n^3) to
            fit and O(n^2) a prediction, so above a few hundred trials it dominates a proposal (measured: 37 s
            a batch at 1000 trials against 4 s at 250, docs/mobo.md). The objective models keep the feasible
            trials of the best non-dominated layers (the front and what lies just behind it, where EHVI
            decides); the classifier keeps the most recent half of its cap (where the search is now) and
            a seeded random draw of the older trials for the rest.
    """

    ref_point: dict = field(default_factory=lambda: dict(PAPER_REF_POINTS))
    k: float = 1.0
    epsilon: float = 0.8
    num_restarts: int = 2
    raw_samples: int = 128
    mc_samples: int = 32
    acq_maxiter: int = 20
    fit_maxiter: int = 60
    warm_start: bool = True
    refit_every: int = 1
    feasibility_samples: int = 64
    alpha_epsilon: float = 0.01
    min_feasible: int = 3
    batch_mode: BatchMode = BatchMode.BELIEVER
    threads: int = 1
    max_train: int | None = None
    cached_variance: bool = True

    def __post_init__(self):
        try:
            object.__setattr__(self, "batch_mode", BatchMode(self.batch_mode))
        except ValueError:
            raise ConfigError(f"optimizer.batch_mode={self.batch_mode!r}; valid: {[m.value for m in BatchMode]}") \
                from None
        rp = {}
        for g in GROUPS:
            if g not in self.ref_point:
                raise ConfigError(f"optimizer.ref_point: missing group '{g}' (valid groups: {list(GROUPS)})")
        for g, v in self.ref_point.items():
            if g not in GROUPS:
                raise ConfigError(f"optimizer.ref_point: unknown group '{g}' (valid groups: {list(GROUPS)})")
            try:
                t = tuple(float(x) for x in v)
            except (TypeError, ValueError) as exc:
                raise ConfigError(f"optimizer.ref_point.{g}: {v!r} is not two numbers [J0, J1]") from exc
            if len(t) != 2 or not all(x > 0 for x in t):
                raise ConfigError(f"optimizer.ref_point.{g}: {v!r} must be two positive numbers [J0 m, J1 m/s]")
            rp[g] = t
        object.__setattr__(self, "ref_point", rp)
        for name in ("num_restarts", "raw_samples", "mc_samples", "acq_maxiter", "fit_maxiter", "refit_every",
                     "feasibility_samples", "min_feasible", "threads"):
            if int(getattr(self, name)) < 1:
                raise ConfigError(f"optimizer.{name} must be >= 1, got {getattr(self, name)}")
        if not isinstance(self.cached_variance, bool):
            raise ConfigError(f"optimizer.cached_variance must be true or false, got {self.cached_variance!r}")
        if self.max_train is not None and (isinstance(self.max_train, bool) or int(self.max_train) < 20):
            raise ConfigError(f"optimizer.max_train must be >= 20 or null, got {self.max_train!r}")
        if not self.k > 0:
            raise ConfigError(f"optimizer.k must be > 0, got {self.k}")
        if not self.epsilon >= 0:
            raise ConfigError(f"optimizer.epsilon must be >= 0, got {self.epsilon}")
        if not self.alpha_epsilon > 0:
            raise ConfigError(f"optimizer.alpha_epsilon must be > 0, got {self.alpha_epsilon}")


# ----------------------------------------------------------------------------------------------- metrics
def hypervolume(J, ref_point) -> float:
    """Hypervolume dominated by the points ``J`` ``(n, 2)`` (minimisation) up to ``ref_point`` ``(2,)``.

    Rows with NaN are ignored; points worse than ``ref_point`` in any objective add nothing.
    """
    from botorch.utils.multi_objective.box_decompositions.dominated import DominatedPartitioning

    Y = -torch.as_tensor(J, dtype=DTYPE).reshape(-1, 2)
    Y = Y[~torch.isnan(Y).any(-1)]
    ref = -torch.as_tensor(ref_point, dtype=DTYPE)
    Y = Y[(Y > ref).all(-1)]
    if len(Y) == 0:
        return 0.0
    return float(DominatedPartitioning(ref_point=ref, Y=Y).compute_hypervolume())


def pareto_mask(J) -> torch.Tensor:
    """``(n,)`` bool: rows of ``J`` ``(n, m)`` (minimisation, no NaN) that no other row dominates."""
    from botorch.utils.multi_objective.pareto import is_non_dominated

    return is_non_dominated(-torch.as_tensor(J, dtype=DTYPE))


def front_layers(J: torch.Tensor, keep: int) -> torch.Tensor:
    """Indices of the first non-dominated layers of ``J`` ``(n, m)`` (minimise) that hold ``keep`` points.

    Layers are peeled off until ``keep`` are taken; the last layer is cut in the order of the sum of the
    objectives scaled to [0, 1]. Returns all indices when ``n <= keep``.
    """
    n = J.shape[0]
    if n <= keep:
        return torch.arange(n)
    span = (J.max(0).values - J.min(0).values).clamp_min(1e-12)
    score = ((J - J.min(0).values) / span).sum(-1)
    left, taken = torch.arange(n), []
    while len(taken) < keep and len(left):
        layer = left[pareto_mask(J[left])]
        room = keep - len(taken)
        if len(layer) > room:
            layer = layer[torch.argsort(score[layer])[:room]]
        taken.extend(layer.tolist())
        left = left[~torch.isin(left, layer)]
    return torch.as_tensor(sorted(taken))


def recent_and_random(n: int, keep: int, seed: int) -> torch.Tensor:
    """Indices of the last ``keep // 2`` of ``n`` trials and a seeded random draw of the others (all if ``n <= keep``)."""
    if n <= keep:
        return torch.arange(n)
    recent = torch.arange(n - keep // 2, n)
    older = torch.randperm(n - keep // 2, generator=torch.Generator().manual_seed(int(seed)))[:keep - keep // 2]
    return torch.sort(torch.cat([older, recent])).values


# ----------------------------------------------------------------------------------------------- models
class DirichletClassifier(ExactGP):
    """Two latent GPs (constant mean, scaled RBF kernel, one per class) for gpytorch's Dirichlet
    classification likelihood: classification as heteroscedastic regression on transformed labels.

    Args:
        train_x: ``(n, d)`` inputs in the unit cube.
        likelihood: the :class:`~gpytorch.likelihoods.DirichletClassificationLikelihood` of the labels.
    """

    def __init__(self, train_x: torch.Tensor, likelihood: DirichletClassificationLikelihood):
        super().__init__(train_x, likelihood.transformed_targets, likelihood)
        batch = torch.Size((likelihood.num_classes,))
        self.mean_module = ConstantMean(batch_shape=batch)
        self.covar_module = ScaleKernel(RBFKernel(batch_shape=batch, ard_num_dims=train_x.shape[-1]),
                                        batch_shape=batch)

    def forward(self, x):
        return MultivariateNormal(self.mean_module(x), self.covar_module(x))

    def transform_inputs(self, X: torch.Tensor, input_transform=None) -> torch.Tensor:
        """No input transform (BoTorch's fitting closure asks for one)."""
        return X


def _dirichlet_classifier(X: torch.Tensor, labels: torch.Tensor, alpha_epsilon: float):
    """The classifier of ``labels`` ``(n,)`` (0 infeasible, 1 feasible) on ``X`` and its likelihood.

    At least one feasible label is needed for two classes (:meth:`MoboOptimizer.propose` falls back to Sobol
    points before that)."""
    likelihood = DirichletClassificationLikelihood(labels.long(), alpha_epsilon=alpha_epsilon,
                                                   learn_additional_noise=True, dtype=DTYPE)
    model = DirichletClassifier(X, likelihood).to(DTYPE)
    return model, likelihood


def _warm_state(model: torch.nn.Module, state: dict | None, keep_noise: bool = False) -> None:
    """Load the hyper-parameters of ``state`` into ``model`` (only entries of the same name and shape;
    data-dependent buffers such as outcome-transform statistics are left as built).

    The likelihood's noise is carried only with ``keep_noise`` (a model reused without a refit); a refit
    starts it from its default, as the first fit did."""
    if not state:
        return
    own = model.state_dict()
    keep = {k: v for k, v in state.items()
            if k in own and own[k].shape == v.shape and "outcome_transform" not in k
            and (keep_noise or not k.startswith("likelihood.noise_covar"))}
    model.load_state_dict(keep, strict=False)


def _fit(mll, maxiter: int) -> bool:
    """Fit hyper-parameters by L-BFGS for at most ``maxiter`` steps; ``False`` if BoTorch gave up."""
    from botorch.exceptions.errors import ModelFittingError
    from botorch.fit import fit_gpytorch_mll

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            fit_gpytorch_mll(mll, optimizer_kwargs={"options": {"maxiter": int(maxiter)}},
                             warning_handler=lambda w: True, max_attempts=2)
        return True
    except ModelFittingError as exc:
        logger.warning("hyper-parameter fit failed (%s); keeping the previous values", exc)
        mll.eval()
        return False


# ----------------------------------------------------------------------------------------------- acquisition
def _acquisition_base():
    from botorch.acquisition import AcquisitionFunction

    return AcquisitionFunction


class FeasibilityWeightedEHVI(_acquisition_base()):
    """The paper's acquisition ``EHVI(θ) · min(μ_feas(θ)^k + ε σ_feas(θ), 1)``, returned as its logarithm.

    Composes a BoTorch :class:`~botorch.acquisition.multi_objective.logei.qLogExpectedHypervolumeImprovement`
    (which handles pending points) with the Dirichlet feasibility classifier. ``μ_feas`` and ``σ_feas`` are
    the mean and standard deviation of the feasible-class probability (softmax of the two latent GPs) over
    fixed base samples, so the weight is smooth and deterministic. For ``q > 1`` the log weights of the
    ``q`` points are summed (independent feasibility).

    Args:
        log_ehvi: the qLogEHVI of the active group.
        classifier: the Dirichlet GP classifier in eval mode (latent outputs ``(2, n)``: infeasible, feasible).
        k: exponent on ``μ_feas``.
        epsilon: weight of ``σ_feas``.
        base_samples: ``(S, 2, 1)`` standard normal samples of the two latent functions.
    """

    def __init__(self, log_ehvi, classifier, k: float, epsilon: float, base_samples: torch.Tensor,
                 cached_variance: bool = True):
        super().__init__(model=log_ehvi.model)
        self.cached_variance = bool(cached_variance)
        self.log_ehvi = log_ehvi
        self.classifier = classifier
        self.k = float(k)
        self.epsilon = float(epsilon)
        self.register_buffer("base_samples", base_samples)

    @property
    def X_pending(self):
        return self.log_ehvi.X_pending

    def set_X_pending(self, X_pending=None) -> None:
        """Pending points go to the EHVI (the feasibility weight is per point)."""
        self.log_ehvi.set_X_pending(X_pending)

    def feasibility(self, X: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``μ_feas`` and ``σ_feas`` at ``X`` ``(..., d)``, each of shape ``(...)``."""
        shape = X.shape[:-1]
        # the predictive variance from the model's cached root (gpytorch's fast_pred_var, which BoTorch's
        # posterior() turns on for the objective GPs too); without it gpytorch refactorises the 300-point
        # training covariance at every call: 1.75x the proposal's time at 1000 trials, same candidates
        # (docs/mobo.md). Up to gpytorch's max_cholesky_size (800) the root is a Cholesky factor: exact.
        with gpytorch.settings.fast_pred_var(self.cached_variance):
            post = self.classifier(X.reshape(-1, X.shape[-1]))
        mean, std = post.mean, post.variance.clamp_min(1e-12).sqrt()  # (2, n)
        f = mean.unsqueeze(0) + std.unsqueeze(0) * self.base_samples  # (S, 2, n)
        p = torch.softmax(f, dim=1)[:, 1]  # (S, n) feasible-class probability
        return p.mean(0).reshape(shape), p.std(0).reshape(shape)

    def forward(self, X: torch.Tensor) -> torch.Tensor:
        """Log acquisition value ``(b,)`` of ``X`` ``(b, q, d)``."""
        if X.dim() == 2:
            X = X.unsqueeze(0)
        # 1. log EHVI of the q points (pending points included by the EHVI itself)
        log_a = self.log_ehvi(X)
        # 2. feasibility weight min(mu^k + eps sigma, 1) per point, in log space
        mu, sigma = self.feasibility(X)
        w = torch.clamp(mu.clamp_min(1e-12) ** self.k + self.epsilon * sigma, max=1.0)
        return log_a + torch.log(w.clamp_min(1e-12)).sum(-1)


# ----------------------------------------------------------------------------------------------- optimiser
@dataclass
class Proposal:
    """A batch proposed by :meth:`MoboOptimizer.propose`.

    Attributes:
        X: ``(q, d)`` candidates in the unit cube.
        group: the segment group the batch was chosen for.
        method: ``"ehvi"`` or ``"sobol"`` (fallback).
        timing: seconds spent in ``fit_objectives``, ``fit_feasibility`` and ``acquisition``.
        acq_values: log acquisition value of each candidate (``None`` for Sobol points).
    """

    X: torch.Tensor
    group: str
    method: str
    timing: dict
    acq_values: list | None = None


def sobol_points(n: int, d: int, seed: int) -> torch.Tensor:
    """``(n, d)`` scrambled Sobol points in the unit cube (the initial design and the fallback)."""
    from torch.quasirandom import SobolEngine

    return SobolEngine(d, scramble=True, seed=int(seed)).draw(int(n)).to(DTYPE)


class MoboOptimizer:
    """Fits the surrogate models and proposes batches; keeps hyper-parameters for warm starts.

    Args:
        settings: model and acquisition settings.
        d: dimension of θ.
    """

    def __init__(self, settings: OptimizerSettings, d: int = 7):
        self.settings = settings
        self.d = int(d)
        self._obj_state: dict = {}
        self._clf_state: dict | None = None
        self._n_proposals = {g: 0 for g in GROUPS}

    def fit_objectives(self, X: torch.Tensor, J: torch.Tensor, group: str, refit: bool = True):
        """ModelListGP of ``-J0``, ``-J1`` for ``group`` on the trials ``X`` ``(n, d)``, ``J`` ``(n, 2)``."""
        from botorch.models import ModelListGP, SingleTaskGP
        from botorch.models.transforms.outcome import Standardize
        from gpytorch.kernels import RBFKernel
        from gpytorch.means import ConstantMean
        from gpytorch.mlls import ExactMarginalLogLikelihood

        Y = -J
        models = []
        for i in range(Y.shape[-1]):
            m = SingleTaskGP(X, Y[:, i:i + 1], mean_module=ConstantMean(),
                             covar_module=RBFKernel(ard_num_dims=self.d),
                             outcome_transform=Standardize(m=1))
            key = (group, i)
            if self.settings.warm_start or not refit:
                _warm_state(m, self._obj_state.get(key), keep_noise=not refit)
            if refit or key not in self._obj_state:
                _fit(ExactMarginalLogLikelihood(m.likelihood, m), self.settings.fit_maxiter)
            m.eval()
            self._obj_state[key] = {k: v.detach().clone() for k, v in m.state_dict().items()}
            models.append(m)
        return ModelListGP(*models)

    def fit_feasibility(self, X: torch.Tensor, feasible: torch.Tensor, refit: bool = True):
        """The Dirichlet GP classifier of ``feasible`` ``(n,)`` bool on ``X`` ``(n, d)``, in eval mode."""
        from gpytorch.mlls import ExactMarginalLogLikelihood

        model, likelihood = _dirichlet_classifier(X, feasible.long(), self.settings.alpha_epsilon)
        if self.settings.warm_start or not refit:
            _warm_state(model, self._clf_state, keep_noise=not refit)
        if refit or self._clf_state is None:
            _fit(ExactMarginalLogLikelihood(likelihood, model), self.settings.fit_maxiter)
        model.eval()
        likelihood.eval()
        self._clf_state = {k: v.detach().clone() for k, v in model.state_dict().items()}
        return model

    def propose(self, X, J, feasible, group: str, q: int, seed: int, pending=None) -> Proposal:
        """Propose ``q`` points for ``group`` (Algorithm 1, lines 3-5).

        Args:
            X: ``(n, d)`` evaluated θ in the unit cube.
            J: ``(n, 2)`` objectives of ``group`` [m, m/s] (NaN where infeasible).
            feasible: ``(n,)`` shared feasibility labels.
            group: ``"curve"`` or ``"straight"``.
            q: batch size.
            seed: seeds the QMC sampler, the base samples and the restarts (same seed, same batch).
            pending: ``(m, d)`` points being evaluated (a pipelined run's previous batch): the objective GPs take
                their posterior mean there as observations, like the believer's own picks, so that the batch
                does not repeat them; they do not enter the observed front (their feasibility is unknown).

        Returns:
            The :class:`Proposal`.

        Raises:
            ConfigError: unknown group.
        """
        from botorch.acquisition.multi_objective.logei import qLogExpectedHypervolumeImprovement
        from botorch.models import ModelListGP
        from botorch.optim import optimize_acqf
        from botorch.sampling.normal import SobolQMCNormalSampler
        from botorch.utils.multi_objective.box_decompositions.non_dominated import FastNondominatedPartitioning

        if group not in GROUPS:
            raise ConfigError(f"group {group!r} unknown; valid: {list(GROUPS)}")
        st = self.settings
        X = torch.as_tensor(X, dtype=DTYPE)
        J = torch.as_tensor(J, dtype=DTYPE)
        feas = torch.as_tensor(feasible, dtype=torch.bool)
        ok = feas & ~torch.isnan(J).any(-1)
        timing = {"fit_objectives": 0.0, "fit_feasibility": 0.0, "acquisition": 0.0}
        if int(ok.sum()) < st.min_feasible:
            logger.warning("only %d feasible trials (< %d): proposing Sobol points", int(ok.sum()), st.min_feasible)
            return Proposal(sobol_points(q, self.d, seed), group, "sobol", timing)
        torch.manual_seed(int(seed))
        refit = self._n_proposals[group] % st.refit_every == 0
        self._n_proposals[group] += 1
        # 1. objective models of the active group (feasible trials only; the front's layers past max_train)
        t0 = time.perf_counter()
        Xo, Jo = X[ok], J[ok]
        if st.max_train is not None:
            sel = front_layers(Jo, int(st.max_train))
            Xo, Jo = Xo[sel], Jo[sel]
        model = self.fit_objectives(Xo, Jo, group, refit)
        t1 = time.perf_counter()
        # 2. shared feasibility classifier (all trials; recent and a random draw past max_train)
        Xc, fc = X, feas
        if st.max_train is not None:
            sel = recent_and_random(len(X), int(st.max_train), seed)
            Xc, fc = X[sel], feas[sel]
        classifier = self.fit_feasibility(Xc, fc, refit)
        t2 = time.perf_counter()
        # 3. qLogEHVI on the observed front of the group, weighted by feasibility, q points one at a time
        ref = -torch.as_tensor(st.ref_point[group], dtype=DTYPE)
        g = torch.Generator().manual_seed(int(seed))
        base = torch.randn(st.feasibility_samples, 2, 1, generator=g, dtype=DTYPE)
        bounds = torch.stack([torch.zeros(self.d, dtype=DTYPE), torch.ones(self.d, dtype=DTYPE)])
        Y = -J[ok]  # the observed front is always the whole feasible set's
        if pending is not None and len(pending):
            xp = torch.as_tensor(pending, dtype=DTYPE).reshape(-1, self.d)
            with torch.no_grad():
                yp = model.posterior(xp).mean.reshape(len(xp), -1)
            model = ModelListGP(*[m.condition_on_observations(xp, yp[:, i:i + 1]) for i, m in enumerate(model.models)])

        def acquisition(model, Y):
            partitioning = FastNondominatedPartitioning(ref_point=ref, Y=Y)
            sampler = SobolQMCNormalSampler(sample_shape=torch.Size([st.mc_samples]), seed=int(seed))
            ehvi = qLogExpectedHypervolumeImprovement(model=model, ref_point=ref, partitioning=partitioning,
                                                      sampler=sampler)
            return FeasibilityWeightedEHVI(ehvi, classifier, st.k, st.epsilon, base, st.cached_variance)

        def maximise(acq, n, sequential):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                return optimize_acqf(acq, bounds=bounds, q=int(n), num_restarts=st.num_restarts,
                                     raw_samples=st.raw_samples, sequential=sequential,
                                     options={"maxiter": st.acq_maxiter, "batch_limit": st.num_restarts,
                                              "init_batch_limit": st.raw_samples, "seed": int(seed)})

        if st.batch_mode is BatchMode.JOINT:
            cand, values = maximise(acquisition(model, Y), q, True)
        else:
            picks, vals = [], []
            for j in range(int(q)):
                x, v = maximise(acquisition(model, Y), 1, False)
                picks.append(x.detach())
                vals.append(v.detach().reshape(-1))
                if j + 1 < int(q):
                    # Kriging believer: the GPs take their own posterior mean at x as an observation
                    with torch.no_grad():
                        y = model.posterior(x).mean.reshape(1, -1)
                    model = ModelListGP(*[m.condition_on_observations(x, y[:, i:i + 1])
                                          for i, m in enumerate(model.models)])
                    Y = torch.cat([Y, y])
            cand, values = torch.cat(picks), torch.cat(vals)
        t3 = time.perf_counter()
        timing.update(fit_objectives=t1 - t0, fit_feasibility=t2 - t1, acquisition=t3 - t2)
        vals = values.detach().reshape(-1).tolist() if values is not None else None
        return Proposal(cand.detach().clamp(0.0, 1.0), group, "ehvi", timing, vals)
