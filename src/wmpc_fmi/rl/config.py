"""Options of the RL layer (environment, reward, observation, PPO, training run) and their YAML file.

Every option group is a frozen dataclass checked in ``__post_init__``. :func:`load_config` reads a
``training/rl_*.yaml`` file, collects every problem (unknown key, wrong type, bad range) with its
location and raises one :class:`~wmpc_fmi.errors.ConfigError`. With ``SMOKE_TEST=1`` in the
environment the file's ``smoke:`` section is merged over the rest (dozens of steps, 16-unit nets).
"""

from __future__ import annotations

import dataclasses
import math
import os
import re
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from ..common.files import read_yaml_mapping
from ..errors import ConfigError
from ..vehicle import SIM_DT

#: 3.04 s: the NMPC prediction horizon, also the RL look-ahead (paper, Table "WMPC parameters").
LOOKAHEAD_S = 3.04
#: 1.6 s: weight switching time T_sw.
SWITCHING_TIME_S = 1.6


@dataclass(frozen=True)
class RewardOptions:
    """Multi-objective Gaussian reward, paper eq. (reward_func), section V-B.

    ``R = A exp(-sum_k z_k^2 / (2 sigma_k^2))`` with targets ``z_t,k = 0`` and
    ``z_k = (clip(e_k, lo_k, hi_k) - lo_k) / (hi_k - lo_k)`` in [0, 1], where ``e_0`` is the RMS lateral
    deviation [m] and ``e_1`` the RMS velocity deviation [m/s] of the switching interval just driven.
    The widths act on the normalised values, as in the authors' configuration (``rew_sigmas`` next to
    ``rew_lims_*``): σ_lat = 0.1 of the 0.4 m range (0.04 m), σ_vel = 0.5 of the 1 m/s range.

    Attributes:
        amplitude: A, the largest reward.
        sigma_lat: σ of the normalised lateral term.
        sigma_vel: σ of the normalised velocity term.
        lat_bounds: normalisation bounds of the RMS lateral deviation [m].
        vel_bounds: normalisation bounds of the RMS velocity deviation [m/s].
    """

    amplitude: float = 1.0
    sigma_lat: float = 0.1
    sigma_vel: float = 0.5
    lat_bounds: tuple = (0.0, 0.4)
    vel_bounds: tuple = (0.0, 1.0)

    def __post_init__(self):
        problems = []
        if not self.amplitude > 0:
            problems.append(f"amplitude={self.amplitude} must be > 0")
        for name in ("sigma_lat", "sigma_vel"):
            if not getattr(self, name) > 0:
                problems.append(f"{name}={getattr(self, name)} must be > 0")
        for name in ("lat_bounds", "vel_bounds"):
            b = tuple(float(v) for v in getattr(self, name))
            if len(b) != 2 or not (0 <= b[0] < b[1]):
                problems.append(f"{name}={getattr(self, name)} must be [lo, hi] with 0 <= lo < hi")
            else:
                object.__setattr__(self, name, b)
        if problems:
            raise ConfigError("reward: " + "; ".join(problems))


@dataclass(frozen=True)
class ObservationOptions:
    """Observation layout and the bounds each entry is normalised with (values outside are clipped).

    The observation is ``[v, e_lat, e_vel, v_ref(t_0..t_{n-1}), r_ref(t_0..t_{n-1})]`` (``3 + 2 n``
    entries, float32):

    - ``v``: ego speed ``v_lon`` [m/s] over ``[0, v_max]`` -> [0, 1];
    - ``e_lat``, ``e_vel``: RMS lateral [m] and velocity [m/s] deviation of the interval just driven over
      the reward's bounds -> [0, 1] (0 at the start of an episode: the car is placed on the reference);
    - ``v_ref``: reference speed over ``[0, v_max]`` -> [0, 1];
    - ``r_ref``: reference yaw rate ``kappa v`` [rad/s] over ``[-yaw_rate_max, yaw_rate_max]`` -> [-1, 1];

    sampled at ``n_preview`` instants ``t_i = i * lookahead / (n_preview - 1)`` in *time* along the
    reference (each point's time from the reference speed profile) from the car's projection.

    Attributes:
        n_preview: number of preview samples n (the authors: 10).
        lookahead: preview horizon T_la [s] (paper: 3.04 s).
        v_max: speed normalisation bound [m/s].
        yaw_rate_max: yaw-rate normalisation bound [rad/s].
    """

    n_preview: int = 10
    lookahead: float = LOOKAHEAD_S
    v_max: float = 40.0
    yaw_rate_max: float = 1.0

    def __post_init__(self):
        problems = []
        if not (isinstance(self.n_preview, int) and self.n_preview >= 2):
            problems.append(f"n_preview={self.n_preview!r} must be an integer >= 2")
        for name in ("lookahead", "v_max", "yaw_rate_max"):
            if not getattr(self, name) > 0:
                problems.append(f"{name}={getattr(self, name)} must be > 0")
        if problems:
            raise ConfigError("observation: " + "; ".join(problems))

    @property
    def size(self) -> int:
        return 3 + 2 * self.n_preview


@dataclass(frozen=True)
class EnvOptions:
    """The weights-varying NMPC environment (paper, section V and Table "WMPC parameters").

    Attributes:
        tracks: training tracks (built-in names, files or shared-data names); one is drawn per episode.
        switching_time: T_sw [s]; one env step runs ``switching_time / 0.02`` closed-loop steps.
        episode_length: env steps before truncation (the authors: 128).
        max_lat_dev: |lateral deviation| [m] that ends an episode (terminated).
        random_start: start at a random reference point (else point ``start_index``).
        start_index: start point when ``random_start`` is False.
        usage_lat, usage_lon: fractions of the lateral and longitudinal g-g-v limits for computed speed
            profiles (built-in and racetrack-database tracks; files with a speed keep theirs). 0.85 is
            what MOBO optimises the catalog on (``training/mobo_*.yaml`` ``track_options``). The full
            profile (1.0) sits on the g-g limit by construction: the expert set then reaches a g-g
            ratio of 1.02 on ``tech`` and 1.01 on ``flow`` in a 110 s lap, against 0.999 at 0.85
            (docs/rl.md).
        observation: observation layout and bounds.
        reward: reward options.
        profile: closed-loop conditions of the episodes (:mod:`wmpc_fmi.mpc.profile`); ``None``: the one the
            catalog was made under, else ``paper``.
        start: how the car is placed at an episode's start point (:func:`wmpc_fmi.sim.lap.start_state`):
            ``paper`` (standing: v_lat = yaw rate = delta = a = 0), ``consistent`` (on the path's own motion,
            the start for mid-lap starts) or ``ideal``; ``None``: the profile's (``paper`` for ``paper``).
    """

    tracks: tuple = ("tech", "flow")
    switching_time: float = SWITCHING_TIME_S
    episode_length: int = 128
    max_lat_dev: float = 2.0
    random_start: bool = True
    start_index: int = 0
    usage_lat: float = 0.85
    usage_lon: float = 0.85
    observation: ObservationOptions = field(default_factory=ObservationOptions)
    reward: RewardOptions = field(default_factory=RewardOptions)
    profile: str | None = None
    start: str | None = None

    def __post_init__(self):
        from ..mpc.profile import CHOICES, PROFILES

        problems = []
        if self.profile is not None and self.profile not in PROFILES:
            problems.append(f"profile={self.profile!r} (valid: {', '.join(PROFILES)})")
        if self.start is not None and self.start not in CHOICES["start"]:
            problems.append(f"start={self.start!r} (valid: {', '.join(CHOICES['start'])}, or null for the profile's)")
        tracks = (self.tracks,) if isinstance(self.tracks, str) else tuple(self.tracks)
        if not tracks:
            problems.append("tracks must name at least one track")
        object.__setattr__(self, "tracks", tracks)
        n = self.switching_time / SIM_DT
        if not (self.switching_time > 0 and abs(n - round(n)) < 1e-6):
            problems.append(f"switching_time={self.switching_time} must be a positive multiple of {SIM_DT} s")
        if not (isinstance(self.episode_length, int) and self.episode_length >= 1):
            problems.append(f"episode_length={self.episode_length!r} must be an integer >= 1")
        if not self.max_lat_dev > 0:
            problems.append(f"max_lat_dev={self.max_lat_dev} must be > 0")
        for name in ("usage_lat", "usage_lon"):
            if not 0 < getattr(self, name) <= 1:
                problems.append(f"{name}={getattr(self, name)} must be in (0, 1]")
        if problems:
            raise ConfigError("env: " + "; ".join(problems))

    @property
    def steps_per_switch(self) -> int:
        return int(round(self.switching_time / SIM_DT))


def check_net_arch(value, problems: list[str]) -> tuple:
    """``value`` as a tuple of hidden layer sizes; a problem is appended where it is not positive integers."""
    arch = tuple(value)
    if not arch or not all(isinstance(u, int) and u >= 1 for u in arch):
        problems.append(f"net_arch={value!r} must be a list of positive integers")
    return arch


@dataclass(frozen=True)
class PpoOptions:
    """PPO hyper-parameters (paper, Table "PPO hyperparameters"; defaults are the paper's).

    The learning rate follows :class:`~wmpc_fmi.rl.schedule.AdaptiveSchedule` from ``lr_initial`` to
    ``lr_final`` with ``lr_decay``.
    """

    lr_initial: float = 0.005
    lr_final: float = 0.0001
    lr_decay: float = 0.4
    n_steps: int = 512
    batch_size: int = 4096
    n_epochs: int = 5
    gamma: float = 0.8
    gae_lambda: float = 0.98
    clip_range: float = 0.2
    ent_coef: float = 0.006
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    net_arch: tuple = (128, 256, 128)

    def __post_init__(self):
        problems = []
        if not 0 < self.lr_final <= self.lr_initial:
            problems.append(f"need 0 < lr_final ({self.lr_final}) <= lr_initial ({self.lr_initial})")
        if not self.lr_decay > 0:
            problems.append(f"lr_decay={self.lr_decay} must be > 0")
        for name in ("n_steps", "batch_size", "n_epochs"):
            v = getattr(self, name)
            if not (isinstance(v, int) and v >= 1):
                problems.append(f"{name}={v!r} must be an integer >= 1")
        for name in ("gamma", "gae_lambda"):
            if not 0 < getattr(self, name) <= 1:
                problems.append(f"{name}={getattr(self, name)} must be in (0, 1]")
        for name in ("clip_range", "vf_coef", "max_grad_norm"):
            if not getattr(self, name) > 0:
                problems.append(f"{name}={getattr(self, name)} must be > 0")
        if not self.ent_coef >= 0:
            problems.append(f"ent_coef={self.ent_coef} must be >= 0")
        object.__setattr__(self, "net_arch", check_net_arch(self.net_arch, problems))
        if problems:
            raise ConfigError("ppo: " + "; ".join(problems))


@dataclass(frozen=True)
class TrainConfig:
    """One training run.

    Attributes:
        name: run name (default output folder ``out/rl/<name>``).
        out_dir: output folder; relative paths are relative to the config file's folder's parent.
        catalog: catalog file; ``None``: :func:`wmpc_fmi.rl.switching.default_catalog`.
        n_envs: parallel environments (SubprocVecEnv above 1).
        total_timesteps: env steps of the run (a target count; ``--resume`` continues up to it).
        seed: RNG seed of PPO and the environments.
        checkpoint_every: env steps between checkpoints (over all envs).
        eval_every: env steps between evaluations of the best-model callback (0: off).
        eval_episodes: episodes per evaluation.
        env: environment options.
        ppo: PPO options.
    """

    name: str = "rl"
    out_dir: str | None = None
    catalog: str | None = None
    n_envs: int = 16
    total_timesteps: int = 1_500_000
    seed: int = 0
    checkpoint_every: int = 50_000
    eval_every: int = 50_000
    eval_episodes: int = 2
    env: EnvOptions = field(default_factory=EnvOptions)
    ppo: PpoOptions = field(default_factory=PpoOptions)
    source: str = ""

    def __post_init__(self):
        problems = []
        for name in ("n_envs", "total_timesteps", "checkpoint_every", "eval_episodes"):
            v = getattr(self, name)
            if not (isinstance(v, int) and v >= 1):
                problems.append(f"{name}={v!r} must be an integer >= 1")
        if not (isinstance(self.eval_every, int) and self.eval_every >= 0):
            problems.append(f"eval_every={self.eval_every!r} must be an integer >= 0")
        # bounds on what would hold the machine (processes, years of training) or crash numpy (seed)
        for name, hi, why in (("n_envs", 256, "processes"), ("total_timesteps", 10**9, "env steps, about 6 years "
                                                                                 "of PPO at 5 steps/s")):
            v = getattr(self, name)
            if isinstance(v, int) and v > hi:
                problems.append(f"{name}={v!r} is too large; valid: 1..{hi} ({why})")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or not 0 <= self.seed < 2**32:
            problems.append(f"seed={self.seed!r} must be an integer in 0..2**32-1")
        if problems:
            raise ConfigError("; ".join(problems))

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d.pop("source")
        return _plain(d)


def _plain(obj):
    if isinstance(obj, dict):
        return {k: _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    return obj


_NESTED = {"env": EnvOptions, "ppo": PpoOptions}
_ENV_NESTED = {"observation": ObservationOptions, "reward": RewardOptions}


def _merge(base: dict, over: dict) -> dict:
    out = dict(base)
    for k, v in over.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def _check_keys(cls, raw: dict, where: str, problems: list) -> dict:
    if not isinstance(raw, dict):
        problems.append(f"{where}: expected a mapping, got {type(raw).__name__}")
        return {}
    valid = {f.name for f in fields(cls)} - {"source"}
    for k in raw:
        if k not in valid:
            problems.append(f"{where}: unknown key '{k}' (valid: {', '.join(sorted(valid))})")
    return {k: v for k, v in raw.items() if k in valid}


def _coerce(cls, raw: dict, where: str, problems: list):
    """Type-check scalars against the dataclass defaults, then build (collecting errors)."""
    kw = {}
    for f in fields(cls):
        if f.name not in raw:
            continue
        v = raw[f.name]
        default = f.default if f.default is not dataclasses.MISSING else None
        if isinstance(default, bool):
            if not isinstance(v, bool):
                problems.append(f"{where}.{f.name}: expected true/false, got {v!r}")
                continue
        elif isinstance(default, int) and not isinstance(default, bool):
            if isinstance(v, float) and v.is_integer():
                v = int(v)
            if not isinstance(v, int) or isinstance(v, bool):
                problems.append(f"{where}.{f.name}: expected an integer, got {v!r}")
                continue
        elif isinstance(default, float):
            if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v):
                problems.append(f"{where}.{f.name}: expected a number, got {v!r}")
                continue
            v = float(v)
        elif isinstance(default, tuple) and isinstance(v, list):
            v = tuple(v)
        kw[f.name] = v
    try:
        return cls(**kw)
    except ConfigError as exc:
        msg = str(exc)
        own = where.rsplit(".", 1)[-1] + ": "
        msg = msg[len(own):] if msg.startswith(own) else msg
        problems.append(msg if where == "run" else f"{where}: {msg}")
    except TypeError as exc:
        problems.append(f"{where}: {exc}")
    return None


def config_from_dict(raw: dict, *, source: str = "config", smoke: bool | None = None) -> TrainConfig:
    """Build a :class:`TrainConfig` from a parsed YAML mapping.

    Args:
        raw: the mapping (top-level keys of :class:`TrainConfig` plus an optional ``smoke`` section).
        source: where it came from (for messages).
        smoke: merge the ``smoke`` section; ``None`` reads ``SMOKE_TEST`` from the environment.

    Raises:
        ConfigError: every problem found, with its location, in one message.
    """
    problems: list[str] = []
    if not isinstance(raw, dict):
        raise ConfigError(f"{source}: expected a mapping at the top level, got {type(raw).__name__}")
    raw = dict(raw)
    smoke_section = raw.pop("smoke", None) or {}
    if smoke is None:
        smoke = os.environ.get("SMOKE_TEST", "") not in ("", "0", "false", "False")
    if smoke:
        if not isinstance(smoke_section, dict):
            raise ConfigError(f"{source}: 'smoke' must be a mapping")
        raw = _merge(raw, smoke_section)
    top = _check_keys(TrainConfig, raw, "top level", problems)
    env_raw = _check_keys(EnvOptions, top.pop("env", {}) or {}, "env", problems)
    sub = {}
    for key, cls in _ENV_NESTED.items():
        part = _check_keys(cls, env_raw.pop(key, {}) or {}, f"env.{key}", problems)
        sub[key] = _coerce(cls, part, f"env.{key}", problems)
    env = _coerce(EnvOptions, {**env_raw, **{k: v for k, v in sub.items() if v is not None}}, "env", problems)
    ppo_raw = _check_keys(PpoOptions, top.pop("ppo", {}) or {}, "ppo", problems)
    ppo = _coerce(PpoOptions, ppo_raw, "ppo", problems)
    for k in ("name", "out_dir", "catalog"):
        if k in top and top[k] is not None and not isinstance(top[k], str):
            problems.append(f"{k}: expected a string, got {top[k]!r}")
    if isinstance(top.get("name"), str) and not re.fullmatch(r"[A-Za-z0-9_][A-Za-z0-9_.-]*", top["name"]):
        problems.append(f"name: {top['name']!r} must be a plain file name (letters, digits, _ . -): it names the "
                        "output folder out/rl/<name>")
    # the top-level fields are checked even when a section failed, so one message lists everything
    cfg = _coerce(TrainConfig, {**top, "env": env or EnvOptions(), "ppo": ppo or PpoOptions()}, "run", problems)
    if problems or cfg is None:
        raise ConfigError(f"{source}: " + "; ".join(problems))
    return dataclasses.replace(cfg, source=source)


def load_config(path: str | Path, *, smoke: bool | None = None, **overrides: Any) -> TrainConfig:
    """Read a ``training/rl_*.yaml`` file.

    Args:
        path: the YAML file.
        smoke: merge its ``smoke`` section (``None``: from ``SMOKE_TEST``).
        **overrides: top-level fields to replace after loading (e.g. ``total_timesteps``).

    Returns:
        The validated configuration.

    Raises:
        ConfigError: unreadable file, bad YAML, unknown keys, wrong types or ranges.
    """
    path = Path(path)
    cfg = config_from_dict(read_yaml_mapping(path, "RL configuration"), source=str(path), smoke=smoke)
    if overrides:
        try:
            cfg = dataclasses.replace(cfg, **overrides)
        except (TypeError, ConfigError) as exc:
            raise ConfigError(f"{path}: override {overrides}: {exc}") from exc
    return cfg


#: the section of a run's ``config.yaml`` that holds a fitted-Q run's options (:mod:`wmpc_fmi.rl.fqi`)
FQI_SECTION = "fqi"


def run_record_head(cfg: TrainConfig, catalog, out: str | Path) -> dict:
    """The head of a run's ``config.yaml``: ``cfg`` with its catalog and its provenance (``catalog_hash``,
    ``catalog_source``), every path relative to the run folder ``out`` (a packaged file as ``wmpc_fmi/data/...``),
    so the record names no machine's absolute path."""
    from ..common.files import portable_path

    d = cfg.to_dict()
    for k in ("catalog", "out_dir"):
        if d.get(k) is not None:
            d[k] = portable_path(d[k], base=out)
    return {**d, "catalog_hash": catalog.content_hash, "catalog_source": portable_path(catalog.source, base=out)}


def run_record(policy_path: str | Path) -> dict:
    """The raw ``config.yaml`` of the training run a policy file belongs to (next to it or one folder up),
    with its provenance (``catalog_hash``, ``catalog_source``, ``evaluation_version``); ``{}`` if none.

    Raises:
        ConfigError: the file found is not a YAML mapping.
    """
    p = Path(policy_path).resolve()
    for folder in (p.parent, p.parent.parent):
        f = folder / "config.yaml"
        if f.is_file():
            return read_yaml_mapping(f, "RL run configuration")
    return {}


def run_config(policy_path: str | Path) -> tuple[EnvOptions | None, str | None]:
    """``(env options, catalog hash)`` of the training run a policy file belongs to.

    Looks for the ``config.yaml`` that :func:`~wmpc_fmi.rl.train.train` writes, next to the policy and
    one folder up (``best/``, ``checkpoints/``); ``(None, None)`` if there is none.

    Raises:
        ConfigError: the ``config.yaml`` found is not a valid run configuration.
    """
    p = Path(policy_path).resolve()
    for folder in (p.parent, p.parent.parent):
        f = folder / "config.yaml"
        if f.is_file():
            raw = read_yaml_mapping(f, "RL run configuration")
            cat_hash = raw.pop("catalog_hash", None)
            raw.pop("catalog_source", None)
            raw.pop("evaluation_version", None)  # provenance (wmpc_fmi.sim.version), not an option
            raw.pop(FQI_SECTION, None)  # a fitted-Q run's own options (wmpc_fmi.rl.fqi)
            return config_from_dict(raw, source=str(f), smoke=False).env, cat_hash
    return None, None
