"""Certification of a catalog and nominal laps: every set driven as a fixed-weight (nominal) NMPC for a lap.

:func:`nominal_laps` drives weight sets for ``duration`` seconds from the start of a track and returns the
lap metrics; :func:`certify_catalog` does it on every certification track and keeps only the sets that are
feasible everywhere (the paper's label: lateral deviation within 2.0 m, combined-acceleration ratio within
1.02, no solver failure, not stopped early).
"""

from __future__ import annotations

import logging
import os
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class CertifyOptions:
    """Options of :func:`certify_catalog`.

    Attributes:
        tracks: certification tracks.
        duration: lap time driven [s] (``None``: one lap of each track at reference speed, plus 2 %).
        max_lat_dev: lateral deviation limit [m].
        max_gg_ratio: combined-acceleration ratio limit.
        track_options: keyword arguments of :func:`wmpc_fmi.track.load_track`.
        workers: processes (1: in this process).
        starts: laps per track, from this many evenly spaced reference points (1: the lap start only).
            A set must pass from every start: RL episodes and a car joining the loop mid-lap start anywhere,
            and a set can fail from a start at speed that a lap from the start line never meets.
        profile: closed-loop conditions of the laps (:mod:`wmpc_fmi.mpc.profile`; default ``paper``).
        start: how the car is placed at a start (:func:`wmpc_fmi.sim.lap.start_state`: ``paper``,
            ``consistent``, ``ideal``; ``None``: the profile's). Mid-track starts want ``consistent`` (the car on
            the reference's own motion): the standing start leaves from mid-curve starts no weight set can
            save (docs/nmpc.md, "Starts").
        run_in_s: a mid-lap start places the car this much reference time before its start point and drives
            there unlabelled for the g-g limit (the lateral corridor is checked from the first step), as MOBO's
            ``evaluation.run_in_s`` does for segments: a car placed at the limit mid-corner meets a start-up
            transient that no lap meets. The start line keeps the profile's start.
        executor: where the laps run, ``"local"`` (``workers`` processes) or ``"ray"`` (one task per set and
            start on the cluster at ``address``); the results are the same.
        address: Ray cluster address (``None``/``"local"``: a single-node Ray on this machine).
        perturb: the plant's perturbation (:class:`~wmpc_fmi.sim.perturb.Perturbation`, a mapping or a file; ``None``:
            the plant is the model), recorded in the certification record.
    """

    tracks: tuple = ("tech", "flow", "oval")
    duration: float | None = None
    max_lat_dev: float = 2.0
    max_gg_ratio: float = 1.02
    track_options: tuple = ()
    workers: int = 1
    starts: int = 1
    profile: str = "paper"
    start: str | None = None
    run_in_s: float = 0.0
    executor: str = "local"
    address: str | None = None
    perturb: object = None

    def __post_init__(self):
        from ..mpc.profile import CHOICES, get_profile
        from ..sim.perturb import as_perturbation
        from .executor import EXECUTORS

        object.__setattr__(self, "perturb", as_perturbation(self.perturb))
        if self.executor not in EXECUTORS:
            raise ConfigError(f"certify: --executor {self.executor!r}; valid: {', '.join(sorted(EXECUTORS))}")

        if not (isinstance(self.run_in_s, (int, float)) and 0 <= self.run_in_s < 60):
            raise ConfigError(f"certify: --run-in {self.run_in_s!r}; valid: seconds in [0, 60)")
        get_profile(self.profile)
        if self.start is not None and self.start not in CHOICES["start"]:
            raise ConfigError(f"certify: --start {self.start!r}; valid: {', '.join(CHOICES['start'])}")
        if not self.tracks:
            raise ConfigError("certify: at least one --track is needed")
        object.__setattr__(self, "tracks", tuple(self.tracks))
        object.__setattr__(self, "track_options", tuple(sorted(dict(self.track_options).items())))
        if self.duration is not None and not self.duration > 0:
            raise ConfigError(f"certify: --duration must be > 0 s, got {self.duration}")
        if int(self.workers) < 1:
            raise ConfigError(f"certify: --workers must be >= 1, got {self.workers}")
        if int(self.starts) < 1:
            raise ConfigError(f"certify: --starts must be >= 1, got {self.starts}")

    def cases(self) -> list[tuple[str, int]]:
        """``(track, k)`` for each certification lap, ``k`` the start's number of ``starts``."""
        return [(t, k) for t in self.tracks for k in range(int(self.starts))]


_PLANT = {}


def start_index(ref, k: int, starts: int) -> int:
    """Reference point of start ``k`` of ``starts`` evenly spaced along ``ref``."""
    return int(k * len(ref.s) // max(1, int(starts)))


def _tail(log, k: int):
    """``log`` from step ``k`` on (every per-step array sliced)."""
    import dataclasses

    return dataclasses.replace(log, **{f.name: getattr(log, f.name)[k:] for f in dataclasses.fields(log)
                                       if isinstance(getattr(log, f.name), np.ndarray)})


def _lap_worker(track: str, track_options: tuple, duration, limits: tuple, rows: list, start: tuple = (0, 1),
                profile: str = "paper", start_mode: str | None = None, run_in_s: float = 0.0,
                perturb=None) -> list[dict]:
    """Drive each θ of ``rows`` for ``duration`` s from the start of ``track`` (one process's share).

    Every set gets a new :class:`~wmpc_fmi.mpc.rti.RtiController` (belt and braces since f0f4dcb made
    ``reset`` complete, see :mod:`wmpc_fmi.mobo.evaluate`), so a set's result does not depend on the order."""
    from ..mpc.codegen import build
    from ..mpc.profile import get_profile
    from ..mpc.rti import RtiController
    from ..sim import StopRule, run_lap
    from ..sim.lap import run_in_start
    from ..sim.perturb import perturbed_plant
    from ..sim.version import vehicle_digest
    from ..track import load_track
    from ..vehicle import SIM_DT

    ref = load_track(track, **dict(track_options))
    prof = get_profile(profile)
    veh = vehicle_digest()  # the vehicle in use ($WMPC_VEHICLE) keys what is cached per process
    key = ("plant", perturb.content_hash if perturb is not None else None, veh)
    if key not in _PLANT:
        _PLANT[key] = perturbed_plant(perturb)
    lib_key = ("library", prof.name, veh)
    if lib_key not in _PLANT:
        _PLANT[lib_key] = build(prof.ocp_spec())  # once per process, as in SegmentEvaluator
    T = float(duration) if duration is not None else 1.02 * ref.lap_time
    i0 = start_index(ref, *start)
    i_drive, k_run = run_in_start(ref, i0, run_in_s)
    out = []
    for theta in rows:
        ctrl = RtiController(theta=theta, library=_PLANT[lib_key], profile=prof)
        try:
            log = run_lap(ref, ctrl, _PLANT[key], duration=T + k_run * SIM_DT, start_index=i_drive,
                          stop=StopRule(max_lat_dev=limits[0], max_gg_ratio=None if k_run else limits[1]),
                          start=start_mode)
        finally:
            ctrl.close()
        if k_run:  # the corridor over the whole run, the rest of the label from the start point on
            whole = log
            log = _tail(log, min(k_run, len(log.t)))
            if whole.stopped_early or len(log.t) == 0:
                import dataclasses

                log = dataclasses.replace(log, stopped_early=True)
        d = log.summary(max_lat_dev=limits[0], max_gg_ratio=limits[1])
        out.append({"track": track, "start_index": i0, "run_in_from": i_drive, "duration_s": T, "rms_lat_m": d["rms_lat_m"], "max_abs_lat_m": d["max_abs_lat_m"],
                    "rms_vel_mps": d["rms_vel_mps"], "max_gg_ratio": d["max_gg_ratio"],
                    "solver_failures": d["solver_failures"], "stopped_early": d["stopped_early"],
                    "feasible": bool(d["feasible"]), "driven_s": float(len(log.t) * SIM_DT),
                    "solve_ms_median": d["solve_ms"]["median"]})
    return out


def nominal_laps(theta: np.ndarray, track: str, *, duration: float | None = 110.0, track_options: dict | None = None,
                 max_lat_dev: float = 2.0, max_gg_ratio: float = 1.02, workers: int = 1,
                 start: tuple[int, int] = (0, 1), profile: str = "paper", start_mode: str | None = None,
                 run_in_s: float = 0.0, executor: str = "local", address: str | None = None,
                 perturb=None) -> list[dict]:
    """Drive each weight set of ``theta`` ``(n, 7)`` as a nominal NMPC from the start of ``track``.

    Args:
        theta: weight sets in natural units.
        track: track name or path.
        duration: seconds to drive (``None``: one lap at reference speed + 2 %).
        track_options: keyword arguments of :func:`wmpc_fmi.track.load_track`.
        max_lat_dev: stop and label infeasible above this lateral deviation [m].
        max_gg_ratio: stop and label infeasible above this combined-acceleration ratio.
        workers: processes.
        start: ``(k, starts)``: drive from start ``k`` of ``starts`` evenly spaced points (default: point 0).
        profile: loop profile name (default ``paper``).
        start_mode: how the car is placed (:attr:`CertifyOptions.start`; ``None``: the profile's).
        run_in_s: unlabelled run-in before a mid-lap start (:attr:`CertifyOptions.run_in_s`).
        executor: ``"local"`` (processes) or ``"ray"`` (one task per set, :func:`~wmpc_fmi.mobo.executor.map_calls`).
        address: the Ray cluster (with ``executor="ray"``).
        perturb: the plant's perturbation (:mod:`wmpc_fmi.sim.perturb`; ``None``: the plant is the model).

    Returns:
        One metrics dict per set (rms_lat_m, max_abs_lat_m, rms_vel_mps, max_gg_ratio, feasible, ...).

    Raises:
        TrackFormatError: the track cannot be loaded. ParameterError: a θ out of bounds.
    """
    from ..mpc.ocp import validate_theta
    from ..sim.perturb import as_perturbation

    perturb = as_perturbation(perturb)
    rows = [validate_theta(t, where=f"set {i}") for i, t in enumerate(np.asarray(theta, float).reshape(-1, 7))]
    topt = tuple(sorted((track_options or {}).items()))
    limits = (float(max_lat_dev), float(max_gg_ratio))
    workers = max(1, min(int(workers), len(rows)))
    if executor != "local":
        from .executor import map_calls

        args = (topt, duration, limits)
        parts = map_calls(_lap_worker, [(track, *args, [r], start, profile, start_mode, run_in_s, perturb) for r in rows],
                          executor=executor, workers=workers, address=address)
        return [p[0] for p in parts]
    if workers == 1:
        return _lap_worker(track, topt, duration, limits, rows, start, profile, start_mode, run_in_s, perturb)
    chunks = [rows[i::workers] for i in range(workers)]
    with ProcessPoolExecutor(workers) as pool:
        parts = list(pool.map(_lap_worker, [track] * workers, [topt] * workers, [duration] * workers,
                              [limits] * workers, chunks, [start] * workers, [profile] * workers,
                              [start_mode] * workers, [run_in_s] * workers, [perturb] * workers))
    out = [None] * len(rows)
    for w, part in enumerate(parts):
        for j, rec in enumerate(part):
            out[w + j * workers] = rec
    return out


def certify_catalog(catalog, opts: CertifyOptions, *, command: str = ""):
    """Drive every set on every track; flag failing sets and build the safe catalog without them.

    Args:
        catalog: the :class:`~wmpc_fmi.mpc.catalog.Catalog`.
        opts: tracks, duration, limits.
        command: the command line, kept in the provenance.

    Returns:
        ``(full, safe)``: the catalog with ``certified`` flags and per-set certification metrics (in
        ``objectives[i]["certification"]``), and the catalog of the certified sets only.

    Raises:
        ConfigError: no set passes on every track.
    """
    from ..mpc.catalog import Catalog
    from ..sim.version import evaluation_version

    cases = {(t if opts.starts == 1 else f"{t}@{k}"): (t, k) for t, k in opts.cases()}
    results = {name: nominal_laps(catalog.theta, t, duration=opts.duration, track_options=dict(opts.track_options),
                                  max_lat_dev=opts.max_lat_dev, max_gg_ratio=opts.max_gg_ratio, workers=opts.workers,
                                  start=(k, opts.starts), profile=opts.profile, start_mode=opts.start,
                                  run_in_s=opts.run_in_s, executor=opts.executor, address=opts.address,
                                  perturb=opts.perturb)
               for name, (t, k) in cases.items()}
    # a set failed by an earlier certification of this catalog stays failed; its records are kept
    ok = [all(results[c][i]["feasible"] for c in cases) and catalog.certified[i] is not False
          for i in range(len(catalog))]
    objectives = []
    for i in range(len(catalog)):
        base = dict(catalog.objectives[i] or {})
        base["certification"] = {**(base.get("certification") or {}), **{c: results[c][i] for c in cases}}
        objectives.append(base)
    earlier = list(catalog.provenance.get("certifications") or [])
    if catalog.provenance.get("certification"):
        earlier.append(catalog.provenance["certification"])
    prov = {**catalog.provenance, **({"certifications": earlier} if earlier else {}), "certification": {"tracks": list(opts.tracks), "duration_s": opts.duration,
                                                    "max_lat_dev": opts.max_lat_dev, "max_gg_ratio": opts.max_gg_ratio,
                                                    "track_options": dict(opts.track_options),
                                                    "starts": int(opts.starts), "profile": opts.profile,
                                                    "start": opts.start, "run_in_s": opts.run_in_s,
                                                    **({"perturbation": opts.perturb.to_dict()}
                                                       if opts.perturb is not None else {}),
                                                    "evaluation_version": evaluation_version(
                                                        opts.profile, opts.tracks, track_options=dict(opts.track_options)),
                                                    "passed": int(sum(ok)), "failed": int(len(ok) - sum(ok)),
                                                    "command": command, "catalog_hash": catalog.content_hash}}
    full = Catalog(catalog.theta, catalog.default, catalog.origin, tuple(objectives), prov, tuple(ok), catalog.source)
    keep = [i for i, good in enumerate(ok) if good]
    for i, good in enumerate(ok):
        if not good:
            bad = [f"{c}: {_why(results[c][i])}" for c in cases if not results[c][i]["feasible"]]
            logger.warning("set %d fails: %s", i, "; ".join(bad) or "failed an earlier certification")
    if not keep:
        raise CertificationError(f"certify: no set of the catalog passes on {list(opts.tracks)}", full)
    safe = full.subset(keep)
    if catalog.default not in keep:
        # the default failed: the best remaining trade-off on the certification laps
        m = np.array([[results[c][i]["rms_lat_m"] / 0.4 + results[c][i]["rms_vel_mps"] / 1.0 for c in cases]
                      for i in keep]).mean(1)
        safe = Catalog(safe.theta, int(np.argmin(m)), safe.origin, safe.objectives, safe.provenance, safe.certified)
        logger.warning("the default set %d failed certification; new default: set %d of the safe catalog",
                       catalog.default, safe.default)
    return full, safe


class CertificationError(ConfigError):
    """No set passed: ``full`` is the catalog with every set's flags and per-case results (for a report)."""

    def __init__(self, message: str, full):
        super().__init__(message)
        self.full = full


def _why(r: dict) -> str:
    if r["solver_failures"]:
        return f"{r['solver_failures']} solver failures"
    if r["max_abs_lat_m"] > 2.0:
        return f"lateral deviation {r['max_abs_lat_m']:.2f} m"
    if r["stopped_early"] or r["max_gg_ratio"] > 1.02:
        return f"g-g ratio {r['max_gg_ratio']:.3f} (stopped after {r['driven_s']:.1f} s)"
    return "infeasible"


def default_workers() -> int:
    return max(1, (os.cpu_count() or 1))
