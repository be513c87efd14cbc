"""MOBO run configuration: a YAML file checked into frozen option objects.

Schema (every key optional except ``tracks``; unknown keys are errors)::

    name: quick                 # run name (folder name under --out)
    seed: 0
    tracks: [tech, flow]        # training tracks
    track_options: {usage_lat: 0.85, usage_lon: 0.85}   # speed profile of tracks without speed
    bounds: {q_xy: [1, 30], ...}                          # search box, inside THETA_BOUNDS
    evaluation: {max_lat_dev: 2.0, max_gg_ratio: 1.02, max_segments_per_group: null,
                 max_segment_length: null, time_margin: 1.6, chunk_steps: 25, stop_on_infeasible: true,
                 segmentation: project}
    budget: {n_initial: 50, n_iterations: 400, batch_size: 5}
    strategy: mobo              # or sobol (random-search baseline of the same budget)
    optimizer: {ref_point: {curve: [0.5, 0.75], straight: [0.4, 0.9]}, k: 1.0, epsilon: 0.8, ...}
    workers: null               # default: CPU cores
    pipeline: false             # propose batch b+1 while batch b is evaluated
    worker_nice: 0              # niceness added to the evaluation processes (0-19)
    smoke: {budget: {...}, evaluation: {...}}   # merged over the above when SMOKE_TEST=1

The paper's BO settings are in ``../shared/data/reference/bo_config.yaml`` (reference points written there
negated, for maximisation).
"""

from __future__ import annotations

import copy
import os
import re
import types
import typing
from dataclasses import dataclass, field, fields
from enum import Enum
from pathlib import Path

import numpy as np

from ..errors import ConfigError
from ..mpc.ocp import THETA_BOUNDS, THETA_NAMES
from .evaluate import EvalSettings
from .optimizer import OptimizerSettings

SMOKE_ENV = "SMOKE_TEST"


class Strategy(str, Enum):
    """How batches after the initial design are chosen."""

    MOBO = "mobo"    #: constrained MOBO (Algorithm 1)
    SOBOL = "sobol"  #: more Sobol points (random-search baseline)


@dataclass(frozen=True)
class Budget:
    """Evaluation budget: ``n_initial`` Sobol points, then ``n_iterations`` batches of ``batch_size``."""

    n_initial: int = 50
    n_iterations: int = 400
    batch_size: int = 5

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)):
                raise ConfigError(f"budget.{f.name} must be an integer, got {v!r}")
        if self.n_initial < 1:
            raise ConfigError(f"budget.n_initial must be >= 1, got {self.n_initial}")
        if self.n_iterations < 0:
            raise ConfigError(f"budget.n_iterations must be >= 0, got {self.n_iterations}")
        if self.batch_size < 1:
            raise ConfigError(f"budget.batch_size must be >= 1, got {self.batch_size}")
        if self.total > 10**6:
            raise ConfigError(f"budget: {self.total} evaluations is too many; valid: up to 10**6 (the paper's budget "
                              "is 2050, about 0.9 h here)")

    @property
    def total(self) -> int:
        return self.n_initial + self.n_iterations * self.batch_size


@dataclass(frozen=True)
class MoboConfig:
    """A whole run.

    Attributes:
        name: run name.
        seed: seed of the Sobol design and every proposal.
        evaluation: how θ is evaluated (tracks, limits, segment caps).
        track_options: keyword arguments of :func:`wmpc_fmi.track.load_track` (``usage_lat``, ``usage_lon``).
        bounds: ``(7, 2)`` search box in natural units.
        budget: the evaluation budget.
        strategy: MOBO or Sobol random search.
        optimizer: model and acquisition settings.
        workers: evaluation processes (``None``: CPU cores).
        pipeline: propose batch b+1 while batch b is evaluated (from the trials of batches up to b-1, with
            batch b's points pending), so that the evaluations do not wait for the optimiser; ``False``: one
            after the other (Algorithm 1 as written).
        worker_nice: niceness added to the evaluation processes (``os.nice``; 0 to 19). Pipelined, the
            proposal is one thread that shares the cores with the workers; a lower worker priority lets it
            run at a full core's speed while they take the rest, and the evaluations then wait less for it.
            It matters only while the cores are contended: idle cycles still go to the workers.
        source: the file it was read from.
        raw: the configuration as a plain dict (after the smoke merge), copied into the run folder.
    """

    name: str = "mobo"
    seed: int = 0
    evaluation: EvalSettings = field(default_factory=EvalSettings)
    track_options: dict = field(default_factory=dict)
    bounds: np.ndarray = field(default_factory=lambda: THETA_BOUNDS.copy())
    budget: Budget = field(default_factory=Budget)
    strategy: Strategy = Strategy.MOBO
    optimizer: OptimizerSettings = field(default_factory=OptimizerSettings)
    workers: int | None = None
    pipeline: bool = False
    worker_nice: int = 0
    source: str = ""
    raw: dict = field(default_factory=dict, repr=False)

    def __post_init__(self):
        b = np.asarray(self.bounds, float)
        if b.shape != (7, 2):
            raise ConfigError(f"bounds: expected 7 [lo, hi] pairs {THETA_NAMES}, got shape {b.shape}")
        b.setflags(write=False)
        object.__setattr__(self, "bounds", b)
        if self.workers is not None and int(self.workers) < 1:
            raise ConfigError(f"workers must be >= 1, got {self.workers}")
        if isinstance(self.worker_nice, bool) or not isinstance(self.worker_nice, int) \
                or not 0 <= self.worker_nice <= 19:
            raise ConfigError(f"worker_nice={self.worker_nice!r} must be an integer in 0..19")


_TOP_KEYS = {"name", "seed", "tracks", "track_options", "bounds", "evaluation", "budget", "strategy", "optimizer",
             "workers", "pipeline", "worker_nice", "smoke"}
_TRACK_OPTION_KEYS = {"usage_lat", "usage_lon", "regenerate_speed"}


def _merge(base: dict, over: dict) -> dict:
    out = copy.deepcopy(base)
    for k, v in over.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict) and k != "bounds":
            out[k] = _merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def _type_problem(hint, value) -> str | None:
    """What ``value`` should have been for the field type ``hint`` (``None`` if it fits)."""
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        args = typing.get_args(hint)
        if value is None and type(None) in args:
            return None
        probs = [_type_problem(a, value) for a in args if a is not type(None)]
        if any(p is None for p in probs):
            return None
        return " or ".join(probs) + (" or null" if type(None) in args else "")
    if hint is bool:
        return None if isinstance(value, bool) else "true or false"
    if hint is int:
        return None if isinstance(value, int) and not isinstance(value, bool) else "an integer"
    if hint is float:
        return None if isinstance(value, (int, float)) and not isinstance(value, bool) else "a number"
    if hint is str:
        return None if isinstance(value, str) else "a string"
    if isinstance(hint, type) and issubclass(hint, Enum):
        values = [m.value for m in hint]
        return None if value in values or isinstance(value, hint) else f"one of {values}"
    if hint in (tuple, list) or typing.get_origin(hint) in (tuple, list):
        return None if isinstance(value, (list, tuple)) else "a list"
    if hint is dict or typing.get_origin(hint) is dict:
        return None if isinstance(value, dict) else "a mapping"
    return None


def _section(raw, name: str, cls, where: str, extra: dict | None = None):
    if raw is None:
        raw = {}
    if not isinstance(raw, dict):
        raise ConfigError(f"{where}: '{name}' must be a mapping, got {type(raw).__name__}")
    valid = {f.name for f in fields(cls)} - set(extra or {})
    unknown = sorted(set(raw) - valid)
    if unknown:
        raise ConfigError(f"{where}: unknown key(s) {', '.join(f'{name}.{k}' for k in unknown)}; "
                          f"valid keys of '{name}': {sorted(valid)}")
    # 1. types, every field at once, with file, field and value (before the options check ranges)
    hints = typing.get_type_hints(cls)
    problems = [f"{name}.{k} = {v!r}: must be {want}" for k, v in raw.items()
                if (want := _type_problem(hints.get(k), v)) is not None]
    if problems:
        raise ConfigError(f"{where}: " + "; ".join(problems))
    try:
        return cls(**raw, **(extra or {}))
    except ConfigError as exc:
        raise ConfigError(f"{where}: {exc}") from None
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{where}: section '{name}': {exc}") from None


def _bounds(raw, where: str) -> np.ndarray:
    b = THETA_BOUNDS.copy()
    if raw is None:
        return b
    if not isinstance(raw, dict):
        raise ConfigError(f"{where}: 'bounds' must map θ names {list(THETA_NAMES)} to [lo, hi]")
    problems = []
    for name, val in raw.items():
        if name not in THETA_NAMES:
            problems.append(f"unknown key bounds.{name} (valid: {list(THETA_NAMES)})")
            continue
        i = THETA_NAMES.index(name)
        try:
            lo, hi = (float(v) for v in val)
        except (TypeError, ValueError):
            problems.append(f"bounds.{name}={val!r} is not [lo, hi]")
            continue
        if not lo < hi:
            problems.append(f"bounds.{name}=[{lo:g}, {hi:g}] is inverted or empty (need lo < hi)")
        elif lo < THETA_BOUNDS[i, 0] - 1e-12 or hi > THETA_BOUNDS[i, 1] + 1e-12:
            problems.append(f"bounds.{name}=[{lo:g}, {hi:g}] leaves the NMPC's range "
                            f"[{THETA_BOUNDS[i, 0]:g}, {THETA_BOUNDS[i, 1]:g}]")
        else:
            b[i] = (lo, hi)
    if problems:
        raise ConfigError(f"{where}: " + "; ".join(problems))
    return b


def config_from_dict(raw: dict, *, where: str = "config", smoke: bool | None = None) -> MoboConfig:
    """Check a configuration mapping and build the :class:`MoboConfig`.

    Args:
        raw: the mapping (as read from YAML).
        where: name of the source for messages (the file path).
        smoke: merge the ``smoke`` section over the rest (default: environment ``SMOKE_TEST=1``).

    Returns:
        The configuration.

    Raises:
        ConfigError: unknown key, wrong type, bad value; the message names file, field and value. Every
            problem of the top level is listed at once.
    """
    if not isinstance(raw, dict):
        raise ConfigError(f"{where}: expected a mapping at the top level, got {type(raw).__name__}")
    unknown = sorted(set(raw) - _TOP_KEYS)
    if unknown:
        raise ConfigError(f"{where}: unknown key(s) {unknown}; valid keys: {sorted(_TOP_KEYS)}")
    if smoke is None:
        smoke = os.environ.get(SMOKE_ENV, "") not in ("", "0", "false", "False")
    over = raw.get("smoke") or {}
    if not isinstance(over, dict):
        raise ConfigError(f"{where}: 'smoke' must be a mapping of overrides")
    if "smoke" in over:
        raise ConfigError(f"{where}: 'smoke' cannot contain 'smoke'")
    merged = _merge({k: v for k, v in raw.items() if k != "smoke"}, over) if smoke else \
        {k: v for k, v in raw.items() if k != "smoke"}
    if smoke:
        bad = sorted(set(over) - _TOP_KEYS)
        if bad:
            raise ConfigError(f"{where}: unknown key(s) in 'smoke': {bad}")
    tracks = merged.get("tracks")
    if not tracks or not isinstance(tracks, (list, tuple)) or not all(isinstance(t, str) for t in tracks):
        raise ConfigError(f"{where}: 'tracks' must be a non-empty list of track names or paths, got {tracks!r}")
    ev = _section(merged.get("evaluation"), "evaluation", EvalSettings, where, {"tracks": tuple(tracks)})
    topt = merged.get("track_options") or {}
    if not isinstance(topt, dict) or set(topt) - _TRACK_OPTION_KEYS:
        raise ConfigError(f"{where}: track_options {topt!r}: valid keys {sorted(_TRACK_OPTION_KEYS)}")
    for k in ("usage_lat", "usage_lon"):
        if k in topt and not (isinstance(topt[k], (int, float)) and 0 < float(topt[k]) <= 1):
            raise ConfigError(f"{where}: track_options.{k}={topt[k]!r} must be in (0, 1]")
    budget = _section(merged.get("budget"), "budget", Budget, where)
    opt_raw = dict(merged.get("optimizer") or {})
    if "ref_point" in opt_raw and isinstance(opt_raw["ref_point"], dict):
        opt_raw["ref_point"] = {**OptimizerSettings().ref_point, **opt_raw["ref_point"]}
    opt = _section(opt_raw, "optimizer", OptimizerSettings, where)
    try:
        strategy = Strategy(merged.get("strategy", "mobo"))
    except ValueError:
        raise ConfigError(f"{where}: strategy={merged.get('strategy')!r}; valid: {[s.value for s in Strategy]}") from None
    seed = merged.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError(f"{where}: seed={seed!r} must be a non-negative integer")
    workers = merged.get("workers")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise ConfigError(f"{where}: workers={workers!r} must be a positive integer or null")
    pipeline = merged.get("pipeline", False)
    if not isinstance(pipeline, bool):
        raise ConfigError(f"{where}: pipeline={pipeline!r} must be true or false")
    worker_nice = merged.get("worker_nice", 0)
    if isinstance(worker_nice, bool) or not isinstance(worker_nice, int) or not 0 <= worker_nice <= 19:
        raise ConfigError(f"{where}: worker_nice={worker_nice!r} must be an integer in 0..19")
    name = str(merged.get("name", Path(where).stem if where != "config" else "mobo"))
    if not re.fullmatch(r"[A-Za-z0-9_][A-Za-z0-9_.-]*", name):
        raise ConfigError(f"{where}: name={name!r} must be a plain file name (letters, digits, _ . -): it names the "
                          "run folder runs/mobo_<name>")
    return MoboConfig(name=name, seed=seed, evaluation=ev, track_options=dict(topt),
                      bounds=_bounds(merged.get("bounds"), where), budget=budget, strategy=strategy, optimizer=opt,
                      workers=workers, pipeline=pipeline, worker_nice=worker_nice,
                      source=where, raw={**merged, "smoke_test": bool(smoke)})


def with_strategy(cfg: MoboConfig, strategy: str) -> MoboConfig:
    """The same run with another strategy and the name ``<name>_<strategy>`` (the Sobol baseline of a config).

    Raises:
        ConfigError: unknown strategy.
    """
    import dataclasses

    try:
        st = Strategy(strategy)
    except ValueError:
        raise ConfigError(f"strategy={strategy!r}; valid: {[s.value for s in Strategy]}") from None
    if st is cfg.strategy:
        return cfg
    name = f"{cfg.name}_{st.value}"
    return dataclasses.replace(cfg, strategy=st, name=name, raw={**cfg.raw, "strategy": st.value, "name": name})


def load_config(path: str | Path, *, smoke: bool | None = None) -> MoboConfig:
    """Read and check a MOBO configuration YAML (see the module docstring).

    Raises:
        ConfigError: unreadable file, invalid YAML, or an invalid configuration.
    """
    from ..common.files import read_yaml_mapping

    return config_from_dict(read_yaml_mapping(path, "MOBO configuration"), where=str(path), smoke=smoke)
