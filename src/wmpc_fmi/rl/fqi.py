"""A learner that uses the simulator better than PPO's one rollout per state: every catalog set is tried
from each visited state, and a Q-function is fitted to all of those outcomes by fitted Q-iteration.

Collection (:func:`collect`): episodes of :class:`~wmpc_fmi.rl.env.WmpcEnv` as in training (random track,
random start, the options' start state). At each visited state the episode is snapshot
(:meth:`WmpcEnv.snapshot`, bit-exact) and every set is driven for one switching interval from it, which gives
for that state the reward and next observation of *every* action. The episode then carries on from one of
those branches - the one-step best with probability ``1 - explore``, else a random one - without driving it
again. A state costs ``n_actions`` intervals; PPO's rollout costs one, but learns from one action per state.

Fitting (:func:`fit`): fitted Q-iteration (Ernst et al., 2005) with a small torch MLP ``Q(s, ·)``:
``Q_{k+1}(s, a) <- r(s, a) + gamma (1 - terminated(s, a)) max_a' Q_k(s'_a, a')`` over every (s, a) in the
data, each iteration a regression from the previous network's weights. Written here because no well-kept
library does FQI on a dataset that holds every action's outcome per state (d3rlpy's discrete learners take
one action per transition); the regression itself is torch's.

The result is a :class:`~wmpc_fmi.rl.q_policy.QPolicy` (greedy in Q) saved as ``q_policy.pt`` with a ``config.yaml`` like a PPO
run's, so that :func:`~wmpc_fmi.rl.onnx_export.export_onnx` writes it as the same ONNX policy format (the
Q-values in place of the logits) and ``wmpc rl evaluate`` takes it.

Each episode has its own seed (``FqiOptions.seed`` and its index), so the episodes can be split over worker
processes or a Ray cluster (:func:`wmpc_fmi.mobo.executor.map_calls`) with the same data as one process.
Data is written to ``transitions.npz`` after the episodes that bring ``checkpoint_every`` new states;
``resume`` continues from it.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..common.files import portable_path
from ..errors import ConfigError
from ..mpc.catalog import Catalog
from .config import FQI_SECTION, TrainConfig, _plain, check_net_arch, run_record_head
from .q_policy import HEADS, QPolicy
from .switching import env_evaluation_version

logger = logging.getLogger(__name__)

POLICY_FILE = "q_policy.pt"
DATA_FILE = "transitions.npz"


@dataclass(frozen=True)
class FqiOptions:
    """Options of the collection and the fit.

    Attributes:
        states: visited states to collect (each tries every catalog set for one interval).
        explore: probability that the episode carries on along a random branch (else the one-step best).
        gamma: discount per interval (the paper's PPO gamma, 0.8).
        iterations: fitted-Q iterations.
        epochs: passes over the data per iteration.
        batch_size: minibatch size.
        lr: Adam learning rate.
        net_arch: hidden layer sizes of the Q network.
        seed: seed of the episode starts, the exploration and the network.
        checkpoint_every: write the data every this many states.
        loss: ``mse`` (default): plain mean squared error; ``balanced``: the error split into its per-state
            mean over the sets and the rest, each scaled by the targets' own variance of that part, so that the
            differences between sets, which decide the policy, weigh as much as the state's value, which is
            10-100 times larger. Measured on Monteblanco and Modena, ``balanced`` did worse (docs/rl.md).
        members: networks of the ensemble (each on its own bootstrap resample of the states when > 1); the
            policy is greedy in their mean Q. Default 5 (1 before: with ``steps`` 0 the old fit, docs/rl.md
            "More data, over seeds").
        head: ``q``: one MLP ``Q(s, .)``; ``advantage``: a value MLP ``V(s)`` and an advantage MLP ``A(s, .)``
            (centred over the sets), each regressed on its own scale (``rl.q_policy.q_module``).
        target: ``max``: the targets' ``max_a' Q(s', a')`` of the ensemble's mean; ``double``: each member's
            argmax valued by the mean of the others (needs ``members`` >= 2).
        steps: minibatch steps per iteration, whatever the data size (0: ``epochs`` passes over the data, so
            the steps grow with it, which made more data worse). Default 20, the steps 20 epochs of up to 512
            states make.
        reward: what the fit regresses: ``env``: the environment's reward as collected (the paper's Gaussian,
            about 0 for every set in half the visited states, docs/rl.md); ``quadratic``: ``1 - c / c_max``
            with the group rule's cost ``c = w lat^2 / 0.2^2 + (1 - w) vel^2 / 0.6^2`` of the interval's RMS
            deviations (read from the next observation), ``c_max`` its value at the observation's bounds
            (:func:`fit_reward`).
        reward_w: ``w`` of the ``quadratic`` reward (the group rule's default, 0.35).
    """

    states: int = 2000
    explore: float = 0.3
    gamma: float = 0.8
    iterations: int = 25
    epochs: int = 20
    batch_size: int = 512
    lr: float = 1e-3
    net_arch: tuple = (128, 128)
    seed: int = 0
    checkpoint_every: int = 50
    loss: str = "mse"
    members: int = 5
    head: str = "q"
    target: str = "max"
    steps: int = 20
    reward: str = "env"
    reward_w: float = 0.35

    def __post_init__(self):
        problems = []
        if self.loss not in ("balanced", "mse"):
            problems.append(f"loss={self.loss!r} (valid: balanced, mse)")
        if self.head not in HEADS:
            problems.append(f"head={self.head!r} (valid: {', '.join(HEADS)})")
        if self.target not in ("max", "double"):
            problems.append(f"target={self.target!r} (valid: max, double)")
        if not (isinstance(self.members, int) and self.members >= 1):
            problems.append(f"members={self.members!r} must be an integer >= 1")
        elif self.target == "double" and self.members < 2:
            problems.append(f"target=double needs members >= 2 (members={self.members})")
        if self.reward not in ("env", "quadratic"):
            problems.append(f"reward={self.reward!r} (valid: env, quadratic)")
        if not 0 <= self.reward_w <= 1:
            problems.append(f"reward_w={self.reward_w} must be in [0, 1]")
        if not (isinstance(self.steps, int) and self.steps >= 0):
            problems.append(f"steps={self.steps!r} must be an integer >= 0")
        if not (isinstance(self.states, int) and self.states >= 1):
            problems.append(f"states={self.states!r} must be an integer >= 1")
        if not 0 <= self.explore <= 1:
            problems.append(f"explore={self.explore} must be in [0, 1]")
        if not 0 <= self.gamma < 1:
            problems.append(f"gamma={self.gamma} must be in [0, 1)")
        for name in ("iterations", "epochs", "batch_size", "checkpoint_every"):
            v = getattr(self, name)
            if not (isinstance(v, int) and v >= 1):
                problems.append(f"{name}={v!r} must be an integer >= 1")
        if not self.lr > 0:
            problems.append(f"lr={self.lr} must be > 0")
        object.__setattr__(self, "net_arch", check_net_arch(self.net_arch, problems))
        if problems:
            raise ConfigError("fqi: " + "; ".join(problems))


@dataclass
class Transitions:
    """Every action's outcome from each visited state: ``obs (S, d)``, ``reward (S, A)``,
    ``next_obs (S, A, d)``, ``terminated (S, A)``, plus the wall time spent collecting [s], the episode of each
    state ``episode (S,)`` and ``episodes_done``, the number of episodes (0, 1, ...) whose states are all in
    (``None`` for data collected before per-episode seeds)."""

    obs: np.ndarray
    reward: np.ndarray
    next_obs: np.ndarray
    terminated: np.ndarray
    wall_s: float = 0.0
    episode: np.ndarray | None = None
    episodes_done: int | None = None

    @property
    def n_states(self) -> int:
        return int(self.obs.shape[0])

    def head(self, n: int) -> Transitions:
        """The first ``n`` states (the collection time prorated: states cost about the same)."""
        n = min(int(n), self.n_states)
        ep, done = self.episode, self.episodes_done
        if ep is not None:
            done = done if n >= self.n_states else min(int(done), int(ep[n]))
            ep = ep[:n]
        return Transitions(self.obs[:n], self.reward[:n], self.next_obs[:n], self.terminated[:n],
                           self.wall_s * n / max(self.n_states, 1), ep, done)

    @classmethod
    def concatenate(cls, parts: list[Transitions]) -> Transitions:
        """The states of ``parts`` one after the other (pools of several seeds); the episodes are numbered on
        (so the result is for fitting: a collection does not resume from it).

        Raises:
            ConfigError: the parts have other observation sizes or action counts.
        """
        if len(parts) == 1:
            return parts[0]
        shapes = {(p.obs.shape[1], p.reward.shape[1]) for p in parts}
        if len(shapes) > 1:
            raise ConfigError(f"transitions: parts with (observation size, actions) {sorted(shapes)}")
        eps, base = [], 0
        for p in parts:
            ep = p.episode if p.episode is not None else np.zeros(p.n_states, np.int32)
            eps.append(ep + base)
            base += int(ep.max()) + 1 if len(ep) else 0
        cat = {k: np.concatenate([getattr(p, k) for p in parts]) for k in ("obs", "reward", "next_obs", "terminated")}
        return cls(**cat, wall_s=sum(p.wall_s for p in parts), episode=np.concatenate(eps).astype(np.int32),
                   episodes_done=0)

    def select_actions(self, cols) -> Transitions:
        """The outcomes of actions ``cols`` only, in that order (data collected with a larger catalog reused for a
        catalog of some of its sets: the states visited stay those of the larger one's episodes)."""
        cols = np.asarray(cols, dtype=int)
        return Transitions(self.obs, self.reward[:, cols], self.next_obs[:, cols], self.terminated[:, cols],
                           self.wall_s, self.episode, self.episodes_done)

    def digest(self) -> str:
        """sha256 of the data a fit reads (observations, rewards, next observations, terminations)."""
        import hashlib

        h = hashlib.sha256()
        for a in (self.obs, self.reward, self.next_obs, self.terminated):
            a = np.ascontiguousarray(a)
            h.update(f"{a.dtype}{a.shape}".encode())
            h.update(a.tobytes())
        return h.hexdigest()

    def save(self, path: Path) -> None:
        tmp = path.with_suffix(".tmp.npz")
        extra = {} if self.episode is None else {"episode": self.episode, "episodes_done": int(self.episodes_done)}
        np.savez_compressed(tmp, obs=self.obs, reward=self.reward, next_obs=self.next_obs,
                            terminated=self.terminated, wall_s=self.wall_s, **extra)
        tmp.replace(path)

    @classmethod
    def load(cls, path: Path) -> Transitions:
        try:
            with np.load(path) as z:
                ep = (z["episode"].astype(np.int32), int(z["episodes_done"])) if "episode" in z else (None, None)
                return cls(z["obs"], z["reward"], z["next_obs"], z["terminated"], float(z["wall_s"]), *ep)
        except (OSError, KeyError, ValueError) as exc:
            raise ConfigError(f"{path}: not a transitions file of wmpc_fmi.rl.fqi ({exc})") from exc


def _episode_rng(opts: FqiOptions, episode: int) -> np.random.Generator:
    """The random generator of episode ``episode`` (its start and its branch choices): one per episode, so an
    episode's data do not depend on which process collects it or on what it collected before."""
    return np.random.default_rng([int(opts.seed), int(episode)])


def collect_episode(env, opts: FqiOptions, episode: int, max_states: int) -> tuple[dict, bool]:
    """Episode ``episode`` of the collection, at most ``max_states`` visited states: ``(rows, ended)``, the rows
    ``obs (n, d)``, ``reward (n, A)``, ``next_obs (n, A, d)``, ``terminated (n, A)``, and whether the episode
    ended (every branch terminated or truncated) rather than stopped at ``max_states``. Its first ``n`` states
    are the same whatever ``max_states`` is."""
    n_a = env.n_actions
    rng = _episode_rng(opts, episode)
    obs, _ = env.reset(seed=int(rng.integers(2**31)))
    rows = {"obs": [], "reward": [], "next_obs": [], "terminated": []}
    ended = False
    while len(rows["obs"]) < max_states:
        snap = env.snapshot()
        R = np.empty(n_a)
        O2 = np.empty((n_a, obs.shape[0]), np.float32)
        D = np.zeros(n_a, bool)
        posts = []
        for a in range(n_a):
            env.restore(snap)
            o2, r, term, trunc, _ = env.step(a)
            R[a], O2[a], D[a] = r, o2, term
            posts.append(None if term or trunc else env.snapshot())
        rows["obs"].append(obs.copy())
        rows["reward"].append(R)
        rows["next_obs"].append(O2)
        rows["terminated"].append(D)
        alive = np.flatnonzero([p is not None for p in posts])
        if alive.size == 0:
            ended = True
            break
        a = int(rng.choice(alive)) if rng.random() < opts.explore else int(alive[np.argmax(R[alive])])
        env.restore(posts[a])
        obs = O2[a]
    d = obs.shape[0]
    out = {"obs": np.asarray(rows["obs"], np.float32).reshape(-1, d),
           "reward": np.asarray(rows["reward"], np.float64).reshape(-1, n_a),
           "next_obs": np.asarray(rows["next_obs"], np.float32).reshape(-1, n_a, d),
           "terminated": np.asarray(rows["terminated"], bool).reshape(-1, n_a)}
    return out, ended


_WORKER_ENV: dict = {}


def _episode_task(env_options, catalog, perturbation, opts: FqiOptions, episode: int, max_states: int):
    """One episode in a worker process (:func:`wmpc_fmi.mobo.executor.map_calls`); the worker keeps its
    environment for the episodes that follow."""
    from .env import WmpcEnv

    key = (repr(env_options), catalog.content_hash, repr(perturbation))
    if key not in _WORKER_ENV:
        for old in _WORKER_ENV.values():
            old.close()
        _WORKER_ENV.clear()
        _WORKER_ENV[key] = WmpcEnv(env_options, catalog, perturb=perturbation)
    return collect_episode(_WORKER_ENV[key], opts, episode, max_states)


def collect(env, opts: FqiOptions, *, data: Transitions | None = None, out_dir: Path | None = None,
            progress: bool = True, executor: str = "local", workers: int = 1, address: str | None = None) -> Transitions:
    """Visit ``opts.states`` states of ``env`` (a :class:`~wmpc_fmi.rl.env.WmpcEnv`) and try every action
    from each (see the module docstring); continues ``data`` when given.

    Episode ``e`` has its own random generator (seeded by ``opts.seed`` and ``e``), so the episodes can be
    collected anywhere: with ``workers`` > 1 or ``executor="ray"`` they go, ``workers`` at a time (at least
    ``checkpoint_every`` states' worth), through :func:`wmpc_fmi.mobo.executor.map_calls`, each worker with its
    own environment built from ``env``'s options, catalog and perturbation; else they run here on ``env``. The
    data are the same either way. Written after every round of episodes once ``checkpoint_every`` new states
    are in; a resumed collection drops the last episode if it was cut short and collects it again (the same
    states)."""
    from ..mobo.executor import map_calls

    if data is not None and data.episode is None:
        raise ConfigError("the transitions file was collected before per-episode seeds (no 'episode' array); "
                          "collect afresh, or fit on it with --data")
    parts: list[dict] = []
    episode = 0
    if data is not None:
        done = data.episodes_done
        keep = data.episode < done
        parts.append({k: getattr(data, k)[keep] for k in ("obs", "reward", "next_obs", "terminated", "episode")})
        episode = done
    wall0 = data.wall_s if data is not None else 0.0
    t0 = time.perf_counter()
    parallel = executor != "local" or int(workers) > 1
    ep_len = int(env.options.episode_length)
    per_round = max(int(workers), -(-opts.checkpoint_every // ep_len)) if parallel else 1

    def n_have() -> int:
        return sum(len(p["obs"]) for p in parts)

    def snapshot_data(done: int) -> Transitions:
        cat = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
        return Transitions(cat["obs"], cat["reward"], cat["next_obs"], cat["terminated"],
                           wall0 + time.perf_counter() - t0, episode=cat["episode"].astype(np.int32),
                           episodes_done=done)

    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=opts.states, initial=n_have(), desc="FQI states", unit="state")
    last_saved = n_have()
    done = episode
    while n_have() < opts.states:
        need = opts.states - n_have()
        eps = list(range(episode, episode + per_round))
        if parallel:
            results = map_calls(_episode_task, [(env.options, env.catalog, env.perturbation, opts, e, need) for e in eps],
                                executor=executor, workers=workers, address=address)
        else:
            results = [collect_episode(env, opts, e, need) for e in eps]
        for e, (rows, ended) in zip(eps, results):
            if n_have() >= opts.states:
                break
            n_rows = len(rows["obs"])
            rows = {k: v[:opts.states - n_have()] for k, v in rows.items()}
            rows["episode"] = np.full(len(rows["obs"]), e, np.int32)
            parts.append(rows)
            if ended and done == e and len(rows["obs"]) == n_rows:
                done = e + 1
            if bar is not None:
                bar.update(len(rows["obs"]))
        episode += per_round
        if out_dir is not None and n_have() - last_saved >= opts.checkpoint_every:
            snapshot_data(done).save(out_dir / DATA_FILE)
            last_saved = n_have()
    if bar is not None:
        bar.close()
    out = snapshot_data(done)
    if out_dir is not None:
        out.save(out_dir / DATA_FILE)
    return out


def fit_reward(data: Transitions, opts: FqiOptions, normalisation=None) -> np.ndarray:
    """The reward ``(S, A)`` the fit regresses (``opts.reward``): the collected one, or the ``quadratic`` one
    from each interval's RMS lateral and velocity deviation, the next observation's entries 1 and 2 mapped back
    to SI with ``normalisation`` (:class:`~wmpc_fmi.rl.observation.Normalisation` of the run's options).

    Raises:
        ConfigError: ``quadratic`` without a normalisation.
    """
    if opts.reward == "env":
        return data.reward
    if normalisation is None:
        raise ConfigError("fqi: reward=quadratic needs the observation's normalisation (fit(..., normalisation=))")
    from .rule import LAT_SCALE, VEL_SCALE

    sc = normalisation.scale.astype(float)
    off = normalisation.offset.astype(float)

    def raw(k, z):
        return (z - off[k]) / sc[k]

    def cost(lat, vel):
        return opts.reward_w * lat ** 2 / LAT_SCALE ** 2 + (1.0 - opts.reward_w) * vel ** 2 / VEL_SCALE ** 2

    lat, vel = raw(1, data.next_obs[..., 1].astype(float)), raw(2, data.next_obs[..., 2].astype(float))
    c_max = cost(raw(1, float(normalisation.high[1])), raw(2, float(normalisation.high[2])))
    return 1.0 - cost(lat, vel) / c_max


def fit(data: Transitions, opts: FqiOptions, *, progress: bool = True, normalisation=None):
    """Fitted Q-iteration on ``data``; returns ``(network, history)`` (per iteration: the regression's final
    loss, the mean greedy Q of the visited states and how often the greedy action is the one-step best).

    Per iteration the targets ``y(s, a) = r + gamma (1 - terminated) max_a' Q(s'_a, a')`` come from the
    network of the previous iteration (``opts.target``: ``max`` of the ensemble's mean; ``double``: member k's
    own argmax valued by the other members' mean). Each of the ``opts.members`` networks then regresses them
    (members > 1: each on its own bootstrap resample of the states) for ``opts.epochs`` passes, or
    ``opts.steps`` minibatch steps when set. Head ``advantage``: ``V(s)`` regresses the per-state mean of
    ``y`` and ``A(s, a)`` the rest, each error divided by that part's own variance."""
    import torch

    threads = torch.get_num_threads()
    # one thread: these small networks gain nothing from more, and on a loaded machine torch's threads wait
    # for each other (8x slower measured at load 8 on 2 cores)
    torch.set_num_threads(1)
    try:
        return _fit(data, opts, progress, fit_reward(data, opts, normalisation))
    finally:
        torch.set_num_threads(threads)


def _fit(data: Transitions, opts: FqiOptions, progress: bool, reward: np.ndarray):
    import torch

    from .q_policy import q_module

    torch.manual_seed(opts.seed)
    S, A = data.reward.shape
    obs = torch.as_tensor(data.obs, dtype=torch.float32)
    nxt = torch.as_tensor(data.next_obs.reshape(S * A, -1), dtype=torch.float32)
    r = torch.as_tensor(reward, dtype=torch.float32)
    cont = torch.as_tensor(~data.terminated, dtype=torch.float32)
    net = q_module(obs.shape[1], A, opts.net_arch, members=opts.members, head=opts.head)
    members = list(net.members) if hasattr(net, "members") else [net]
    optims = [torch.optim.Adam(m.parameters(), lr=opts.lr) for m in members]
    gen = torch.Generator().manual_seed(opts.seed)
    rows = [torch.arange(S)] if len(members) == 1 else \
        [torch.randint(S, (S,), generator=gen) for _ in members]  # bootstrap resamples of the states
    history = []
    it = range(opts.iterations)
    if progress:
        from tqdm import tqdm

        it = tqdm(it, desc="FQI iterations", unit="it")
    for k in it:
        with torch.no_grad():
            if k == 0:
                targets = [r] * len(members)
            elif opts.target == "double":
                qs = torch.stack([m(nxt) for m in members])  # (K, S*A, A)
                total = qs.sum(dim=0)
                targets = []
                for j in range(len(members)):
                    pick = qs[j].argmax(dim=1, keepdim=True)
                    others = (total - qs[j]) / (len(members) - 1)
                    targets.append(r + opts.gamma * cont * others.gather(1, pick).reshape(S, A))
            else:
                targets = [r + opts.gamma * cont * net(nxt).max(dim=1).values.reshape(S, A)] * len(members)
        loss = torch.tensor(0.0)
        for m, optim, idx_m, target in zip(members, optims, rows, targets):
            with torch.no_grad():
                t_mean = target.mean(dim=1, keepdim=True)
                t_rest = target - t_mean
                w_mean = 1.0 / max(float(t_mean.var()), 1e-12)
                w_rest = 1.0 / max(float((t_rest ** 2).mean()), 1e-12)
                if opts.head == "advantage":
                    m.scale.fill_(max(float(t_rest.std()), 1e-6))
            n_batches = -(-len(idx_m) // opts.batch_size)
            steps = opts.steps if opts.steps else opts.epochs * n_batches
            done = 0
            while done < steps:
                perm = idx_m[torch.randperm(len(idx_m), generator=gen)]
                for i in range(0, len(perm), opts.batch_size):
                    if done >= steps:
                        break
                    idx = perm[i:i + opts.batch_size]
                    if opts.head == "advantage":
                        e_v = m.value(obs[idx]) - t_mean[idx]
                        e_a = m.advantage(obs[idx]) - t_rest[idx] / m.scale
                        loss = w_mean * torch.mean(e_v ** 2) + torch.mean(e_a ** 2) * float(m.scale) ** 2 * w_rest
                    else:
                        err = m(obs[idx]) - target[idx]
                        if opts.loss == "mse":
                            loss = torch.mean(err ** 2)
                        else:  # mean squared error = (mean over sets)^2 + the rest: each part on its own scale
                            e_mean = err.mean(dim=1, keepdim=True)
                            loss = w_mean * torch.mean(e_mean ** 2) + w_rest * torch.mean((err - e_mean) ** 2)
                    optim.zero_grad()
                    loss.backward()
                    optim.step()
                    done += 1
        with torch.no_grad():
            q = net(obs)
            history.append({"iteration": k + 1, "loss": float(loss), "mean_greedy_q": float(q.max(dim=1).values.mean()),
                            "greedy_matches_one_step_best": float((q.argmax(dim=1) == r.argmax(dim=1)).float().mean())})
    return net.eval(), history


def run(cfg: TrainConfig, catalog: Catalog, opts: FqiOptions, out_dir: str | Path, *, resume: bool = False,
        progress: bool = True, data_from: str | Path | None = None, data_catalog: Catalog | None = None,
        executor: str = "local", workers: int = 1, address: str | None = None) -> dict:
    """Collect (or continue collecting) in the environment of ``cfg`` (a PPO training config: both learners
    then see the same episodes), fit, and save ``q_policy.pt``, ``config.yaml`` and ``fqi.json``.

    ``data_from``: fit on the first ``opts.states`` states of another run's ``transitions.npz`` (or of several,
    one after the other: :meth:`Transitions.concatenate`) instead of
    collecting (a learning curve against the states collected). ``data_catalog``: the catalog that data was
    collected with, when it is not ``catalog``: each set of ``catalog`` is found in it by its weights.
    ``executor``, ``workers``, ``address``: where the collection's episodes run (:func:`collect`; the same data).

    Raises:
        ConfigError: ``resume`` without a data file, or a data file of another catalog size.
    """
    import yaml

    from .env import WmpcEnv

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    data = None
    if data_from is not None:
        files = [data_from] if isinstance(data_from, (str, Path)) else list(data_from)
        data = Transitions.concatenate([Transitions.load(Path(f)) for f in files]).head(opts.states)
        data_from = files[0] if len(files) == 1 else files
        if data_catalog is not None:
            if data.reward.shape[1] != len(data_catalog):
                raise ConfigError(f"{data_from}: {data.reward.shape[1]} actions, --data-catalog has {len(data_catalog)}")
            cols = []
            for i, th in enumerate(catalog.theta):
                hit = np.flatnonzero(np.all(data_catalog.theta == th, axis=1))
                if not len(hit):
                    raise ConfigError(f"set {i} of the catalog is not in the data's catalog {data_catalog.source}")
                cols.append(int(hit[0]))
            data = data.select_actions(cols)
        if data.reward.shape[1] != len(catalog):
            raise ConfigError(f"{data_from}: {data.reward.shape[1]} actions, the catalog has {len(catalog)} sets")
    elif resume:
        f = out / DATA_FILE
        if not f.is_file():
            raise ConfigError(f"--resume: no {DATA_FILE} in {out}")
        data = Transitions.load(f)
        if data.reward.shape[1] != len(catalog):
            raise ConfigError(f"{f}: {data.reward.shape[1]} actions, the catalog has {len(catalog)} sets")
        logger.info("resuming from %d states (%.0f s of collection)", data.n_states, data.wall_s)
    (out / "config.yaml").write_text(yaml.safe_dump({**run_record_head(cfg, catalog, out),
                                                     "evaluation_version": env_evaluation_version(cfg.env, catalog),
                                                     FQI_SECTION: _plain(dataclasses.asdict(opts))}, sort_keys=False))
    if data_from is None and (data is None or data.n_states < opts.states):
        env = WmpcEnv(cfg.env, catalog)
        try:
            data = collect(env, opts, data=data, out_dir=out, progress=progress, executor=executor,
                           workers=workers, address=address)
        finally:
            env.close()
    data = data.head(opts.states)
    t0 = time.perf_counter()
    from .observation import Normalisation

    net, history = fit(data, opts, progress=progress,
                       normalisation=Normalisation.from_options(cfg.env.observation, cfg.env.reward))
    fit_s = time.perf_counter() - t0
    pol = QPolicy(net, data.obs.shape[1], data.reward.shape[1], catalog)
    digest = data.digest()
    meta = {"net_arch": list(opts.net_arch), "members": opts.members, "head": opts.head,
            "catalog_hash": catalog.content_hash, "states": data.n_states, "data_digest": digest}
    pol.save(out / POLICY_FILE, meta)
    summary = {"states": data.n_states, "actions": int(data.reward.shape[1]),
               "intervals_driven": int(data.n_states * data.reward.shape[1]),
               "collect_wall_s": data.wall_s, "fit_wall_s": fit_s, "wall_s": data.wall_s + fit_s,
               "terminated_share": float(data.terminated.mean()), "history": history,
               "catalog_hash": catalog.content_hash, "data_digest": digest,
               "data_from": None if data_from is None else portable_path(data_from, base=out)
               if isinstance(data_from, (str, Path)) else [portable_path(f, base=out) for f in data_from],
               "policy": POLICY_FILE}  # paths relative to the run folder
    (out / "fqi.json").write_text(json.dumps(summary, indent=1))
    return summary
