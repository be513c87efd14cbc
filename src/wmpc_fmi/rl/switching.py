"""The weights-varying NMPC as a closed loop that switches weight sets (paper, Algorithm "Safe RL driven
WMPC"), without gymnasium: one step is one switching time T_sw (1.6 s = 80 closed-loop steps of 0.02 s)
with the weight set ``catalog[action]``.

:class:`~wmpc_fmi.rl.env.WmpcEnv` adds gymnasium's spaces and seeding for training ([rl] extra); the
SIL's in-process check (:mod:`wmpc_fmi.can.compare`) and the evaluation drive :class:`SwitchingLoop`
itself. The observation after a step holds the RMS deviations of exactly that interval (the authors'
environment read them one step before they were written, so their policy always saw the normalised mid
value; ``tests/rl/test_env.py`` checks ours). Episodes start at a random point of a random track and end
when ``|lateral deviation| > max_lat_dev`` (terminated) or after ``episode_length`` steps (truncated).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from ..errors import ConfigError
from ..mpc.catalog import Catalog, expert_catalog
from ..mpc.profile import profile_for
from ..track import load_track
from .config import EnvOptions
from .observation import Normalisation, PolicyError, ReferencePreview, project, raw_observation
from .reward import mog_reward

logger = logging.getLogger(__name__)

_PACKAGE_CATALOG = Path(str(resources.files("wmpc_fmi.data").joinpath("catalog_default.json")))


def default_catalog() -> Catalog:
    """The project's shipped catalog, else the authors' 26-set catalog from the shared data, else the
    one-set expert catalog (in that order; the choice is logged)."""
    if _PACKAGE_CATALOG.is_file():
        return Catalog.load(_PACKAGE_CATALOG)
    from ..track import shared_data_dir

    root = shared_data_dir()
    if root is not None and (root / "reference" / "paper_catalog_F.csv").is_file():
        logger.info("no shipped catalog at %s; using the authors' paper_catalog_F.csv", _PACKAGE_CATALOG)
        return Catalog.load(root / "reference" / "paper_catalog_F.csv")
    logger.warning("no catalog found; using the one-set expert catalog")
    return expert_catalog()


def env_evaluation_version(opts, catalog: Catalog) -> dict:
    """The evaluation version (:func:`wmpc_fmi.sim.version.evaluation_version`) of the laps an environment
    with options ``opts`` (:class:`~wmpc_fmi.rl.config.EnvOptions`) drives on ``catalog``: what a policy
    trained or evaluated there records."""
    from ..sim.version import evaluation_version

    usage = {"usage_lat": opts.usage_lat, "usage_lon": opts.usage_lon}
    return evaluation_version(profile_for(catalog, opts.profile), opts.tracks, track_options=usage)


def resolve_catalog(catalog: Catalog | str | Path | None) -> Catalog:
    """A :class:`Catalog` from a catalog, a file path, or ``None`` (:func:`default_catalog`)."""
    if catalog is None:
        return default_catalog()
    if isinstance(catalog, Catalog):
        return catalog
    return Catalog.load(catalog)


def load_references(options) -> list:
    """The reference of each of ``options.tracks`` (an :class:`~wmpc_fmi.rl.config.EnvOptions`), at its usage
    factors. Call it in the parent before environment workers start, so a bad track is one error here.

    Raises:
        ConfigError: a track cannot be loaded (its name and why).
    """
    refs = []
    for name in options.tracks:
        try:
            refs.append(load_track(name, usage_lat=options.usage_lat, usage_lon=options.usage_lon))
        except (ValueError, OSError) as exc:
            raise ConfigError(f"env.tracks: cannot load track {name!r}: {exc}") from exc
    return refs


def _rms(a: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(a)))) if len(a) else 0.0


@dataclass(frozen=True)
class Interval:
    """What happened in one environment step (returned as ``info["interval"]``).

    Attributes:
        track: track name. action: catalog index applied. s_start, s_end: arc length [m] at the first
        step and at the car's projection after the interval. rms_lat [m], rms_vel [m/s], max_abs_lat [m]:
        deviations over the interval. reward: the MOG reward. steps: closed-loop steps run (80 unless
        it stopped early). terminated: the lateral limit was crossed or the state became non-finite.
    """

    track: str
    action: int
    s_start: float
    s_end: float
    rms_lat: float
    rms_vel: float
    max_abs_lat: float
    reward: float
    steps: int
    terminated: bool


class SwitchingLoop:
    """The weights-varying NMPC closed loop, one switching interval a step: ``len(catalog)`` actions,
    observations in [-1, 1]. :class:`~wmpc_fmi.rl.env.WmpcEnv` is this with gymnasium's spaces and seeding;
    this class alone needs no gymnasium (the SIL's in-process check drives it in the core install).

    Args:
        options: environment options (tracks, switching time, episode length, observation, reward).
        catalog: the weight-set catalog (a :class:`Catalog`, a file, or ``None`` for
            :func:`default_catalog`).
        references: already loaded references to use instead of ``options.tracks``.

    Raises:
        ConfigError: a track cannot be loaded.
        ParameterError: the catalog file is invalid.

    Example:
        >>> env = SwitchingLoop(EnvOptions(tracks=("oval",)))
        >>> obs, info = env.reset(seed=0)
        >>> obs, reward, terminated, truncated, info = env.step(0)
    """

    def __init__(self, options: EnvOptions | None = None, catalog: Catalog | str | Path | None = None, *,
                 references=None, perturb=None, assume=None):
        from ..sim.perturb import as_perturbation

        self.options = options or EnvOptions()
        #: the plant's perturbation (:mod:`wmpc_fmi.sim.perturb`: a Perturbation, mapping or file), or None
        self.perturbation = as_perturbation(perturb)
        #: what the controller assumes beyond its model (:class:`~wmpc_fmi.mpc.assumptions.ControllerAssumptions`), or None
        self.assume = assume
        self.catalog = resolve_catalog(catalog)
        certified = self.catalog.track_options
        used = {"usage_lat": self.options.usage_lat, "usage_lon": self.options.usage_lon}
        if certified and any(abs(certified[k] - used[k]) > 1e-9 for k in certified):
            logger.warning("env: speed profiles at %s, but the catalog %s was certified at %s; its sets may "
                           "leave the corridor (docs/rl.md)", used, self.catalog.source or "", certified)
        self.profile = profile_for(self.catalog, self.options.profile)
        if references is None:
            references = load_references(self.options)
        self.references = tuple(references)
        self._previews = tuple(ReferencePreview(r, self.options.observation) for r in self.references)
        self.n_actions = len(self.catalog)
        self.normalisation = Normalisation.from_options(self.options.observation, self.options.reward)
        self._rng = np.random.default_rng()
        self._controller = self._plant = None
        self._loop = None
        self._track = -1
        self._s = 0.0
        self._steps = 0
        self._episode = 0
        self.last_log = None

    # -- construction of the closed loop (once per env)
    def _select_track(self, k: int):
        """Point the closed loop at track ``k`` with a fresh NMPC context.

        The generated library is built (or found in the cache) once per env and the plant is reused.
        The C context (about 15 ms) is recreated on every reset because ``wmpc_reset`` keeps HPIPM's
        warm start from the previous episode, which makes the first QPs of an episode depend on the
        one before (1e-12 differences that fail gymnasium's determinism check).
        """
        from ..mpc.rti import RtiController
        from ..sim import ClosedLoop
        from ..sim.perturb import perturbed_plant

        theta = self.catalog[self.catalog.default]
        if self._controller is None:
            spec = None
            if self.assume is not None and self.assume.model_mu_scale != 1.0:
                from ..mpc.ocp import OcpSpec

                spec = self.assume.spec(OcpSpec())
            self._controller = RtiController(spec, theta=theta, profile=self.profile)
            self._plant = perturbed_plant(self.perturbation)
        else:
            library = self._controller.lib.path
            self._controller.close()
            self._controller = RtiController(self._controller.spec, theta=theta, library=library)
        self._loop = ClosedLoop(self.references[k], self._controller, self._plant, assume=self.assume)
        self._track = k

    def _track_index(self, track) -> int:
        if isinstance(track, (int, np.integer)):
            if not 0 <= int(track) < len(self.references):
                raise ConfigError(f"reset(options={{'track': {track}}}): valid 0..{len(self.references) - 1}")
            return int(track)
        names = [r.name for r in self.references]
        if track in names:
            return names.index(track)
        raise ConfigError(f"reset(options={{'track': {track!r}}}): not one of {names}")

    # -- the environment API (gymnasium's signatures)
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start an episode.

        Args:
            seed: RNG seed (gymnasium semantics).
            options: ``{"track": name or index, "start_index": int}`` to fix the start (both optional).

        Returns:
            ``(observation, info)``; the observation's deviation entries are 0. ``info`` has
            ``track``, ``start_index`` and ``raw_observation`` (the observation in SI units).
        """
        rng = self._seeded(seed)
        opts = options or {}
        k = self._track_index(opts["track"]) if opts.get("track") is not None else \
            int(rng.integers(len(self.references)))
        ref = self.references[k]
        if opts.get("start_index") is not None:
            start = int(opts["start_index"]) % ref.n_points
        elif self.options.random_start:
            hi = ref.n_points if ref.closed else max(1, ref.n_points - 1 - int(ref.n_points // 4))
            start = int(rng.integers(hi))
        else:
            start = int(self.options.start_index) % ref.n_points
        self._select_track(k)
        self._episode += 1
        x0 = self._loop.reset(start, start=self.options.start)
        self._s = float(ref.s[start])
        self._steps = 0
        self.last_log = None
        obs, raw = self._observe(float(x0[3]), 0.0, 0.0)
        return obs, {"track": ref.name, "start_index": start, "raw_observation": raw}

    def step(self, action):
        """Drive one switching interval with ``catalog[action]``.

        Returns:
            ``(observation, reward, terminated, truncated, info)``; ``info["interval"]`` is the
            :class:`Interval` and ``info["raw_observation"]`` the observation in SI units.

        Raises:
            PolicyError: ``action`` is not an integer in ``[0, len(catalog))``.
            RuntimeError: called before ``reset``.
        """
        a = self._check_action(action)
        if self._loop is None:
            raise RuntimeError(f"{type(self).__name__}.step() called before reset()")
        o = self.options
        ref = self.references[self._track]
        log = self._loop.run(o.steps_per_switch, stop=_stop_rule(o.max_lat_dev), theta=self.catalog[a])
        self.last_log = log
        rms_lat, rms_vel = _rms(log.lat_dev), _rms(log.vel_dev)
        x = self._plant.x
        finite = bool(np.all(np.isfinite(x)) and np.isfinite(rms_lat) and np.isfinite(rms_vel))
        terminated = bool(log.stopped_early or not finite)
        self._steps += 1
        reached_end = (not ref.closed) and len(log.s) < o.steps_per_switch and not terminated
        truncated = bool(not terminated and (self._steps >= o.episode_length or reached_end))
        s_start = float(log.s[0]) if len(log.s) else self._s
        if finite and len(log.s):
            self._s = project(ref, float(x[0]), float(x[1]), float(log.s[-1]))
        reward = mog_reward(rms_lat, rms_vel, o.reward)
        obs, raw = self._observe(float(x[3]) if finite else 0.0, rms_lat, rms_vel)
        interval = Interval(ref.name, a, s_start, self._s, rms_lat, rms_vel,
                            float(np.max(np.abs(log.lat_dev))) if len(log.lat_dev) else 0.0, reward,
                            len(log.s), terminated)
        return obs, reward, terminated, truncated, {"interval": interval, "raw_observation": raw}

    def snapshot(self) -> EnvSnapshot:
        """The episode's state (closed loop, position, step count), for :meth:`restore` within the same episode:
        a learner can try every catalog set from one state (:mod:`wmpc_fmi.rl.fqi`).

        Raises:
            RuntimeError: called before ``reset``.
        """
        if self._loop is None:
            raise RuntimeError(f"{type(self).__name__}.snapshot() called before reset()")
        return EnvSnapshot(self._episode, self._loop.snapshot(), self._s, self._steps, self.last_log)

    def restore(self, snap: EnvSnapshot) -> None:
        """Return to the state of :meth:`snapshot`.

        Raises:
            RuntimeError: the snapshot is of another episode (every ``reset`` starts a new closed loop).
        """
        if self._loop is None or snap.episode != self._episode:
            raise RuntimeError(f"{type(self).__name__}.restore(): the snapshot is of another episode")
        self._loop.restore(snap.loop)
        self._s, self._steps, self.last_log = snap.s, snap.steps, snap.last_log

    def close(self):
        if self._controller is not None:
            self._controller.close()
            self._controller = None
        if self._plant is not None and hasattr(self._plant, "close"):
            self._plant.close()
            self._plant = None
        self._loop = None

    # -- helpers
    def _seeded(self, seed: int | None) -> np.random.Generator:
        """The random generator of the episode starts, re-seeded when ``seed`` is given."""
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        return self._rng

    def _check_action(self, action) -> int:
        a = np.asarray(action)
        if a.size != 1 or not np.issubdtype(a.dtype, np.integer):
            raise PolicyError(f"action {action!r}: expected one integer in range({self.n_actions})")
        a = int(a.reshape(()))
        if not 0 <= a < self.n_actions:
            raise PolicyError(f"action {a} out of range: the catalog has {self.n_actions} sets "
                              f"(valid 0..{self.n_actions - 1})")
        return a

    def _observe(self, v: float, rms_lat: float, rms_vel: float) -> tuple[np.ndarray, np.ndarray]:
        """``(normalised, raw)`` observation; the raw one [SI] is what an exported ONNX policy takes."""
        v_prev, r_prev = self._previews[self._track].sample(self._s)
        raw = raw_observation(v, rms_lat, rms_vel, v_prev, r_prev, self.options.reward)
        return self.normalisation(raw), raw

    @property
    def position(self) -> float:
        """Arc length [m] of the car on the current reference (its projection after the last step; the start
        point's after ``reset``)."""
        return self._s

    @property
    def reference(self):
        """The reference of the current episode."""
        return self.references[self._track] if self._track >= 0 else None


@dataclass(frozen=True)
class EnvSnapshot:
    """What :meth:`WmpcEnv.snapshot` copies (opaque; valid within the episode it came from)."""

    episode: int
    loop: object
    s: float
    steps: int
    last_log: object


def _stop_rule(max_lat_dev: float):
    from ..sim import StopRule

    return StopRule(max_lat_dev=max_lat_dev)
