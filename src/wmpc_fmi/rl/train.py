"""PPO training of the weight-set policy (paper, section VI-A and the PPO table) with stable-baselines3.

A run writes into one folder: ``config.yaml`` (what it ran with), ``checkpoints/`` (every
``checkpoint_every`` steps), ``best/best_model.zip`` (best mean evaluation return), ``final_model.zip``,
``progress.csv`` (one :class:`TrainStep` per rollout), ``terminations.csv`` (where episodes left the
corridor), ``tb/`` (TensorBoard,
when installed), ``reward_curve.png`` and ``summary.json``. :func:`train` with ``resume=True``
continues from the latest checkpoint, also on another track list (generalisation fine-tuning).
"""

from __future__ import annotations

import csv
import dataclasses
import importlib.util
import json
import logging
import os
import re
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from ..errors import ConfigError
from ..mpc.catalog import Catalog
from .config import TrainConfig, run_record_head
from .env import WmpcEnv, resolve_catalog
from .policy import check_action_count
from .schedule import AdaptiveSchedule
from .switching import env_evaluation_version

logger = logging.getLogger(__name__)

CHECKPOINT_PREFIX = "rl_model"


@dataclass(frozen=True)
class TrainStep:
    """Progress after one PPO rollout (what :class:`ProgressCallback` hands its listeners).

    Attributes:
        num_timesteps: env steps so far (all envs). episodes: episodes finished so far.
        mean_reward: mean per-step reward of the episodes in SB3's info buffer (last 100).
        mean_return: their mean return. mean_length: their mean length [env steps].
        learning_rate: the current learning rate. wall_s: seconds since this ``learn`` call began.
        steps_per_s: env steps per second over the last rollout.
        terminations: episodes so far (this ``learn`` call) that ended by leaving the corridor or a
            non-finite state rather than by the time limit (each is a row of ``terminations.csv``).
    """

    num_timesteps: int
    episodes: int
    mean_reward: float
    mean_return: float
    mean_length: float
    learning_rate: float
    wall_s: float
    steps_per_s: float
    terminations: int = 0


def _base_callback():
    from stable_baselines3.common.callbacks import BaseCallback

    return BaseCallback


def _drop_rows_after(path: Path, num_timesteps: int) -> int:
    """Remove the rows of a run's CSV (first column ``num_timesteps``) after ``num_timesteps``; returns how many."""
    if not path.exists():
        return 0
    with path.open(newline="") as fh:
        rows = list(csv.reader(fh))
    if not rows:
        return 0
    keep = [rows[0]] + [r for r in rows[1:] if r and int(float(r[0])) <= num_timesteps]
    dropped = len(rows) - len(keep)
    if dropped:
        tmp = path.with_suffix(path.suffix + ".tmp")
        with tmp.open("w", newline="") as fh:
            csv.writer(fh).writerows(keep)
        os.replace(tmp, path)
        logger.info("%s: %d rows after step %d dropped (trained again from the checkpoint)", path.name, dropped,
                    num_timesteps)
    return dropped


class ProgressCallback(_base_callback()):
    """Writes ``progress.csv``, shows a tqdm bar and calls ``listeners(TrainStep)`` after each rollout.

    Args:
        csv_path: the CSV to append to (created with a header).
        target: the step count the bar runs to.
        listeners: callables that get each :class:`TrainStep`.
        progress_bar: show a tqdm bar.
    """

    FIELDS = [f.name for f in dataclasses.fields(TrainStep)]

    def __init__(self, csv_path: Path, target: int, listeners: Sequence[Callable[[TrainStep], None]] = (),
                 progress_bar: bool = True):
        super().__init__(verbose=0)
        self.csv_path = Path(csv_path)
        self.target = int(target)
        self.listeners = list(listeners)
        self.progress_bar = progress_bar
        self.history: list[TrainStep] = []
        self._bar = None
        self._t0 = self._t_roll = 0.0
        self._n_roll = 0
        self._fh = None
        self.terminations = 0

    def _on_training_start(self) -> None:
        self._t0 = self._t_roll = time.perf_counter()
        self._n_roll = self.num_timesteps
        new = not self.csv_path.exists()
        fields = self.FIELDS
        if not new:  # a resumed run appends in the file's own column order
            with self.csv_path.open() as fh:
                fields = next(csv.reader(fh), None) or self.FIELDS
            # rows past the checkpoint resumed from are steps trained again now: they leave the curve
            for path in (self.csv_path, self.csv_path.with_name("terminations.csv")):
                _drop_rows_after(path, self.num_timesteps)
        self._fh = self.csv_path.open("a", newline="")
        self._writer = csv.DictWriter(self._fh, fieldnames=fields, extrasaction="ignore")
        if new:
            self._writer.writeheader()
        if self.progress_bar:
            from tqdm import tqdm

            self._bar = tqdm(total=self.target, initial=self.num_timesteps, unit="step", desc="PPO", dynamic_ncols=True)

    def _on_step(self) -> bool:
        if self._bar is not None:
            self._bar.update(self.num_timesteps - self._bar.n)
        # SB3 hands a callback the rollout loop's locals; a done episode that was not truncated by the
        # time limit was terminated (corridor left or non-finite state): keep where it happened
        for done, info in zip(self.locals.get("dones", ()), self.locals.get("infos", ())):
            if done and not info.get("TimeLimit.truncated", False):
                self.terminations += 1
                iv = info.get("interval")
                if iv is not None:
                    self._write_termination(iv)
        return True

    def _write_termination(self, iv) -> None:
        path = self.csv_path.with_name("terminations.csv")
        new = not path.exists()
        with path.open("a", newline="") as fh:
            w = csv.writer(fh)
            if new:
                w.writerow(["num_timesteps", "track", "action", "s_start", "s_end", "max_abs_lat", "rms_lat",
                            "rms_vel", "steps"])
            w.writerow([self.num_timesteps, iv.track, iv.action, f"{iv.s_start:.1f}", f"{iv.s_end:.1f}",
                        f"{iv.max_abs_lat:.4g}", f"{iv.rms_lat:.4g}", f"{iv.rms_vel:.4g}", iv.steps])

    def _on_rollout_end(self) -> None:
        now = time.perf_counter()
        buf = list(self.model.ep_info_buffer)
        rets = np.array([e["r"] for e in buf], float)
        lens = np.array([e["l"] for e in buf], float)
        rec = TrainStep(
            num_timesteps=int(self.num_timesteps), episodes=int(getattr(self.training_env, "episode_count", 0)),
            mean_reward=float(np.sum(rets) / np.sum(lens)) if len(buf) else float("nan"),
            mean_return=float(np.mean(rets)) if len(buf) else float("nan"),
            mean_length=float(np.mean(lens)) if len(buf) else float("nan"),
            learning_rate=float(self.model.lr_schedule(self.model._current_progress_remaining)),
            wall_s=now - self._t0, steps_per_s=(self.num_timesteps - self._n_roll) / max(now - self._t_roll, 1e-9),
            terminations=self.terminations)
        self._t_roll, self._n_roll = now, self.num_timesteps
        self.history.append(rec)
        self._writer.writerow(dataclasses.asdict(rec))
        self._fh.flush()
        if self._bar is not None:
            self._bar.set_postfix(reward=f"{rec.mean_reward:.3f}", ep_len=f"{rec.mean_length:.0f}")
        for fn in self.listeners:
            fn(rec)

    def _on_training_end(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None
        if self._fh is not None:
            self._fh.close()
            self._fh = None


def make_vec_env(cfg: TrainConfig, catalog: Catalog, *, n_envs: int | None = None, seed: int | None = None):
    """``VecMonitor`` over ``n_envs`` :class:`WmpcEnv` (SubprocVecEnv above 1, else DummyVecEnv)."""
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecMonitor

    n = int(n_envs or cfg.n_envs)
    opts = cfg.env

    def factory(rank: int):
        def _make():
            return WmpcEnv(opts, catalog)
        return _make

    fns = [factory(i) for i in range(n)]
    if n == 1:
        venv = DummyVecEnv(fns)
    else:
        from .switching import load_references

        load_references(opts)  # a bad track is one error here, not one traceback per worker
        try:
            venv = SubprocVecEnv(fns, start_method="forkserver")
        except (EOFError, ConnectionError) as exc:
            # a worker died building its env: build one here, which raises the worker's own error in this process
            fns[0]().close()
            raise ConfigError(f"an environment worker ended while starting ({type(exc).__name__})") from exc
    venv.seed(cfg.seed if seed is None else seed)
    return VecMonitor(venv)


def _interrupt_on_signals():
    """SIGINT and SIGTERM raise KeyboardInterrupt while training (a job started in the background ignores
    SIGINT, and a scheduler sends SIGTERM), so that either ends the run cleanly; returns the undo."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        return lambda: None

    def _raise(signum, frame):
        raise KeyboardInterrupt(signal.Signals(signum).name)

    old = {sig: signal.signal(sig, _raise) for sig in (signal.SIGINT, signal.SIGTERM)}

    def restore():
        for sig, handler in old.items():
            signal.signal(sig, handler)

    return restore


def latest_checkpoint(out_dir: Path) -> Path | None:
    """The checkpoint with the most steps in ``out_dir/checkpoints`` (``None`` if there is none)."""
    best, best_n = None, -1
    for p in (Path(out_dir) / "checkpoints").glob(f"{CHECKPOINT_PREFIX}_*_steps.zip"):
        m = re.search(r"_(\d+)_steps\.zip$", p.name)
        if m and int(m.group(1)) > best_n:
            best, best_n = p, int(m.group(1))
    return best


def default_out_dir(cfg: TrainConfig) -> Path:
    """``cfg.out_dir`` (relative to the config file's folder's parent), else ``out/rl/<name>`` there."""
    base = Path(cfg.source).resolve().parent.parent if cfg.source and Path(cfg.source).exists() else Path.cwd()
    if cfg.out_dir:
        p = Path(cfg.out_dir)
        return p if p.is_absolute() else base / p
    return base / "out" / "rl" / cfg.name


@dataclass(frozen=True)
class TrainResult:
    """What :func:`train` returns (also written to ``summary.json``); ``interrupted``: stopped by Ctrl-C
    before ``total_timesteps`` (the model so far is saved as the final one)."""

    out_dir: Path
    model_path: Path
    num_timesteps: int
    steps_this_run: int
    wall_s: float
    env_steps_per_s: float
    sim_steps_per_s: float
    n_envs: int
    resumed_from: str | None
    tracks: tuple
    interrupted: bool = False


def train(cfg: TrainConfig, out_dir: str | Path | None = None, *, resume: bool = False,
          tracks: Sequence[str] | None = None, progress_bar: bool = True,
          listeners: Sequence[Callable[[TrainStep], None]] = ()) -> TrainResult:
    """Train (or continue training) a PPO policy.

    Args:
        cfg: the run configuration.
        out_dir: output folder (default :func:`default_out_dir`).
        resume: continue from the latest checkpoint in ``out_dir`` up to ``cfg.total_timesteps``.
        tracks: replace ``cfg.env.tracks`` (e.g. fine-tuning on another track).
        progress_bar: show a tqdm bar.
        listeners: callables that get a :class:`TrainStep` after each rollout.

    Returns:
        The :class:`TrainResult`.

    Raises:
        ConfigError: ``resume`` without a checkpoint, a batch larger than a rollout, or a bad track.
        PolicyError: the checkpoint's action count differs from the catalog.
    """
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import CallbackList, CheckpointCallback, EvalCallback

    if tracks:
        cfg = dataclasses.replace(cfg, env=dataclasses.replace(cfg.env, tracks=tuple(tracks)))
    p = cfg.ppo
    if p.batch_size > p.n_steps * cfg.n_envs:
        raise ConfigError(f"{cfg.source}: ppo.batch_size={p.batch_size} exceeds one rollout "
                          f"(n_steps {p.n_steps} x n_envs {cfg.n_envs} = {p.n_steps * cfg.n_envs})")
    out = Path(out_dir) if out_dir else default_out_dir(cfg)
    (out / "checkpoints").mkdir(parents=True, exist_ok=True)
    catalog = resolve_catalog(cfg.catalog)
    ckpt = latest_checkpoint(out) if resume else None
    if resume and ckpt is None:
        raise ConfigError(f"--resume: no checkpoint {CHECKPOINT_PREFIX}_*_steps.zip in {out / 'checkpoints'}")
    (out / "config.yaml").write_text(yaml.safe_dump({**run_record_head(cfg, catalog, out),
                                                     "evaluation_version": env_evaluation_version(cfg.env, catalog)}, sort_keys=False))
    venv = make_vec_env(cfg, catalog)
    eval_env = make_vec_env(cfg, catalog, n_envs=1, seed=cfg.seed + 10_000) if cfg.eval_every else None
    tb = str(out / "tb") if importlib.util.find_spec("tensorboard") else None
    if tb is None:
        logger.info("tensorboard is not installed: no TensorBoard log")
    schedule = AdaptiveSchedule(p.lr_initial, p.lr_final, p.lr_decay)
    try:
        if ckpt is not None:
            model = PPO.load(ckpt, env=venv, device="cpu", tensorboard_log=tb)
            check_action_count(model.action_space.n, catalog, where=f"checkpoint {ckpt.name}")
            logger.info("resuming from %s (%d steps) on tracks %s", ckpt, model.num_timesteps, cfg.env.tracks)
        else:
            model = PPO("MlpPolicy", venv, learning_rate=schedule, n_steps=p.n_steps, batch_size=p.batch_size,
                        n_epochs=p.n_epochs, gamma=p.gamma, gae_lambda=p.gae_lambda, clip_range=p.clip_range,
                        ent_coef=p.ent_coef, vf_coef=p.vf_coef, max_grad_norm=p.max_grad_norm,
                        policy_kwargs={"net_arch": list(p.net_arch)}, tensorboard_log=tb, seed=cfg.seed,
                        device="cpu", verbose=0)
        done0 = int(model.num_timesteps)
        steps = cfg.total_timesteps - done0
        if steps <= 0:
            raise ConfigError(f"nothing to do: the checkpoint has {done0} steps >= total_timesteps "
                              f"{cfg.total_timesteps} (raise it with --steps)")
        model.learning_rate = schedule.segment(done0, cfg.total_timesteps)
        model._setup_lr_schedule()
        progress = ProgressCallback(out / "progress.csv", cfg.total_timesteps, listeners, progress_bar)
        callbacks = [progress, CheckpointCallback(max(cfg.checkpoint_every // cfg.n_envs, 1), str(out / "checkpoints"),
                                                  name_prefix=CHECKPOINT_PREFIX)]
        if eval_env is not None:
            callbacks.append(EvalCallback(eval_env, n_eval_episodes=cfg.eval_episodes,
                                          eval_freq=max(cfg.eval_every // cfg.n_envs, 1),
                                          best_model_save_path=str(out / "best"), log_path=str(out / "eval"),
                                          deterministic=True, verbose=0))
        t0 = time.perf_counter()
        interrupted = False
        restore = _interrupt_on_signals()
        try:
            model.learn(steps, callback=CallbackList(callbacks), reset_num_timesteps=False,
                        tb_log_name="ppo", progress_bar=False)
        except KeyboardInterrupt:
            # Ctrl-C (SIGINT) or SIGTERM ends the run cleanly: the model so far is saved like a finished one
            interrupted = True
            logger.warning("interrupted at %d steps; saving the model so far", model.num_timesteps)
            progress._on_training_end()
        finally:
            restore()
        wall = time.perf_counter() - t0
        model_path = out / "final_model.zip"
        model.save(model_path)
        model.save(out / "checkpoints" / f"{CHECKPOINT_PREFIX}_{model.num_timesteps}_steps.zip")
    finally:
        for v in (venv, eval_env):
            try:
                if v is not None:
                    v.close()
            except (EOFError, BrokenPipeError, ConnectionResetError) as exc:  # workers already gone (Ctrl-C)
                logger.warning("closing the env processes: %s", exc)
    ran = int(model.num_timesteps) - done0
    res = TrainResult(out, model_path, int(model.num_timesteps), ran, wall, ran / wall,
                      ran * cfg.env.steps_per_switch / wall, cfg.n_envs, str(ckpt) if ckpt else None, cfg.env.tracks,
                      interrupted)
    summary = {k: (str(v) if isinstance(v, Path) else v) for k, v in dataclasses.asdict(res).items()}
    summary["tracks"] = list(res.tracks)
    summary["catalog_hash"] = catalog.content_hash
    summary["catalog_size"] = len(catalog)
    runs = []
    if (out / "summary.json").exists():
        try:
            runs = json.loads((out / "summary.json").read_text()).get("runs", [])
        except (json.JSONDecodeError, AttributeError):
            runs = []
    (out / "summary.json").write_text(json.dumps({**summary, "runs": [*runs, summary]}, indent=1))
    try:
        from .plots import plot_reward_curve

        plot_reward_curve(out / "progress.csv", out / "reward_curve.png")
    except (OSError, ValueError) as exc:
        logger.warning("reward curve not drawn: %s", exc)
    logger.info("trained %d steps in %.0f s (%.1f env steps/s); model %s", ran, wall, res.env_steps_per_s, model_path)
    return res
