"""Evaluation of a weight set θ for MOBO: every training segment driven on its own (section IV of the paper).

For each segment of each training track the car is placed on the reference at the segment's start (at
reference speed, NMPC reset) and driven until it has covered the segment's length, or stopped early when a
limit is crossed. Per segment: ``J0 = max |e_lat|`` [m] and ``J1 = RMS(v - v_ref)`` [m/s]; per group the
objectives are the means over the group's segments. The feasibility label is shared by both groups: one
infeasible segment (lateral deviation above ``max_lat_dev``, combined-acceleration ratio above
``max_gg_ratio``, a solver failure, or the segment not covered in time) makes θ infeasible.

A segment that crosses the start/finish line is simulated once (:func:`wmpc_fmi.track.segments.merge_wrap`).

Use :class:`SegmentEvaluator` once per worker process and call :meth:`SegmentEvaluator.evaluate` for each
θ: it loads the references and the plant once and gives every θ a new
:class:`~wmpc_fmi.mpc.rti.RtiController` (about 65 ms) loaded from one library built per evaluator. Until
commit f0f4dcb ``RtiController.reset`` left solver state behind (a θ driven after another differed from the
same θ driven first by about 1e-9 m per step, which the closed loop grew to 1e-4 m); the fresh controller
keeps an evaluation independent of the worker's history whatever the reset does: the same θ gives the same
objectives in any worker, in any order, before and after ``--resume``.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field

import numpy as np

from ..errors import ConfigError
from ..vehicle import SIM_DT

logger = logging.getLogger(__name__)

#: segment groups in the order MOBO uses them (group index 0 = curve, 1 = straight).
GROUPS = ("curve", "straight")
#: objective names, in column order of ``J``.
OBJECTIVES = ("J0_max_lat_m", "J1_rms_vel_mps")
#: how a training track is split into segments (:attr:`EvalSettings.segmentation`).
SEGMENTATIONS = ("project", "paper")


@dataclass(frozen=True)
class EvalSettings:
    """How a θ is evaluated.

    Attributes:
        tracks: training tracks (built-in names, shared-data names or file paths).
        max_lat_dev: lateral deviation limit [m] of the feasibility label (paper: 2.0).
        max_gg_ratio: combined-acceleration limit of the label (paper: 1.02, on the norm under the ``paper``
            profile, the authors' measure; on the squared ratio under ``ideal``).
        max_segments_per_group: use only the first ``n`` segments of each group over all tracks (``None``:
            all). For quick configs and tests.
        max_segment_length: drive at most this many metres of each segment (``None``: the whole segment).
        time_margin: a segment is abandoned (infeasible) after ``time_margin`` times its reference time.
        chunk_steps: steps simulated between checks of the distance covered and of solver failures.
        stop_on_infeasible: skip the remaining segments of θ once one is infeasible (its objectives are
            not used by the objective models anyway); ``False`` drives every segment.
        profile: the closed-loop conditions (:mod:`wmpc_fmi.mpc.profile`; default ``paper``).
        run_in_s: seconds of reference time driven before each segment, unscored: the car is placed that far
            ahead of the segment (with ``start``) and reaches the segment on its own motion, past the start
            transient of a cold NMPC (0: placed at the segment's start).
        start: how the car is placed at a segment's start (:func:`wmpc_fmi.sim.lap.start_state`); ``None``: the
            profile's (the authors' segments start that way; their 10 points of overlap are the run-in).
            Mid-track, ``consistent`` (a = a_ref, delta from the curvature, yaw rate v kappa, the NMPC's first
            solve on the reference's motion) leaves the corridor from 0 of 208 racetrack-database spread
            starts, the standing start from 7 (docs/nmpc.md, "Starts").
    """

    tracks: tuple = ("tech", "flow")
    max_lat_dev: float = 2.0
    max_gg_ratio: float = 1.02
    max_segments_per_group: int | None = None
    max_segment_length: float | None = None
    time_margin: float = 1.6
    chunk_steps: int = 25
    stop_on_infeasible: bool = True
    profile: str = "paper"
    start: str | None = None
    run_in_s: float = 0.0
    segmentation: str = "project"

    def __post_init__(self):
        from ..mpc.profile import CHOICES, get_profile

        get_profile(self.profile)  # a clear error for an unknown name
        if not (isinstance(self.run_in_s, (int, float)) and 0 <= self.run_in_s < 60):
            raise ConfigError(f"evaluation.run_in_s={self.run_in_s!r}; valid: seconds in [0, 60)")
        if self.start is not None and self.start not in CHOICES["start"]:
            raise ConfigError(f"evaluation.start={self.start!r}; valid: {', '.join(CHOICES['start'])}")
        if self.segmentation not in SEGMENTATIONS:
            raise ConfigError(f"evaluation.segmentation={self.segmentation!r}; valid: {', '.join(SEGMENTATIONS)}")
        if not self.tracks:
            raise ConfigError("evaluation.tracks: at least one training track is needed")
        object.__setattr__(self, "tracks", tuple(str(t) for t in self.tracks))
        if not self.max_lat_dev > 0:
            raise ConfigError(f"evaluation.max_lat_dev must be > 0 m, got {self.max_lat_dev}")
        if not self.max_gg_ratio > 0:
            raise ConfigError(f"evaluation.max_gg_ratio must be > 0, got {self.max_gg_ratio}")
        if self.max_segments_per_group is not None and int(self.max_segments_per_group) < 1:
            raise ConfigError(f"evaluation.max_segments_per_group must be >= 1 or null, got {self.max_segments_per_group}")
        if self.max_segment_length is not None and not self.max_segment_length > 0:
            raise ConfigError(f"evaluation.max_segment_length must be > 0 m or null, got {self.max_segment_length}")
        if not self.time_margin > 1.0:
            raise ConfigError(f"evaluation.time_margin must be > 1, got {self.time_margin}")
        if int(self.chunk_steps) < 1:
            raise ConfigError(f"evaluation.chunk_steps must be >= 1, got {self.chunk_steps}")


def settings_version(settings: EvalSettings, track_options=None) -> dict:
    """The evaluation version (:func:`wmpc_fmi.sim.version.evaluation_version`) of θ evaluations under
    ``settings`` on its training tracks: what MOBO trial files, summaries and catalogs record."""
    from ..sim.version import evaluation_version

    return evaluation_version(settings.profile, settings.tracks, track_options=track_options)


@dataclass(frozen=True)
class SegmentTask:
    """One segment to drive.

    Attributes:
        track: index into :attr:`EvalSettings.tracks`.
        group: ``"curve"`` or ``"straight"``.
        i_start: reference point where the car is placed.
        s_start: arc length of the start [m].
        length: distance to cover [m].
        t_ref: time to drive it at reference speed [s].
    """

    track: int
    group: str
    i_start: int
    s_start: float
    length: float
    t_ref: float


@dataclass(frozen=True)
class SegmentResult:
    """Outcome of one segment: objectives, label and why it failed (``""`` if feasible)."""

    task: SegmentTask
    J0: float
    J1: float
    feasible: bool
    reason: str
    steps: int
    max_gg: float


@dataclass(frozen=True)
class Evaluation:
    """Outcome of one θ.

    Attributes:
        J: ``{group: (J0, J1)}`` mean objectives per group (minimise).
        feasible: the shared feasibility label.
        reason: first failure (track, group, segment and cause), ``""`` if feasible.
        wall_s: wall time of the evaluation [s].
        steps: simulation steps driven.
        segments: per-segment results.
    """

    J: dict
    feasible: bool
    reason: str
    wall_s: float
    steps: int
    segments: tuple = field(default=(), repr=False)


def _reference_time(ref, i0: int, length: float) -> float:
    """Time [s] to drive ``length`` metres from point ``i0`` at reference speed (wrapping on a closed lap)."""
    n = ref.n_points
    ds = ref.ds
    t, covered, i = 0.0, 0.0, i0
    while covered < length - 1e-9:
        j = (i + 1) % n if ref.closed else min(i + 1, n - 1)
        step = float(ds[i % len(ds)])
        v = max(0.5 * (ref.v[i % n] + ref.v[j]), 1.0)
        take = min(step, length - covered)
        t += take / v
        covered += take
        i = j
        if not ref.closed and i == n - 1:
            break
    return t


def build_tasks(refs, settings: EvalSettings) -> tuple[SegmentTask, ...]:
    """The segments to drive for each θ, in a fixed order (track, then along the lap).

    Args:
        refs: one :class:`~wmpc_fmi.track.Reference` per entry of ``settings.tracks``.
        settings: evaluation settings (segment caps).

    Returns:
        The tasks; wrap-split segments joined, caps applied per group over all tracks.

    Raises:
        ConfigError: a group ends up with no segment.
    """
    from ..track.segments import merge_wrap, paper_segments

    tasks, count = [], {g: 0 for g in GROUPS}
    for k, ref in enumerate(refs):
        if settings.segmentation == "paper":
            segs = paper_segments(ref.s, ref.psi, ref.v, closed=ref.closed, length=ref.length)
        else:
            segs = merge_wrap(ref.segments, ref.n_points, ref.length) if ref.closed else ref.segments
        for seg in segs:
            cap = settings.max_segments_per_group
            if cap is not None and count[seg.group] >= int(cap):
                continue
            length = seg.s_end - seg.s_start
            if settings.max_segment_length is not None:
                length = min(length, float(settings.max_segment_length))
            i0 = seg.i_start % ref.n_points
            tasks.append(SegmentTask(k, seg.group, i0, float(ref.s[i0]), float(length),
                                     _reference_time(ref, i0, length)))
            count[seg.group] += 1
    missing = [g for g in GROUPS if count[g] == 0]
    if missing:
        raise ConfigError(f"evaluation.tracks {list(settings.tracks)}: no {' or '.join(missing)} segment to optimise on")
    return tuple(tasks)


class SegmentEvaluator:
    """Drives θ over the training segments with one cached NMPC and plant (one per process).

    Args:
        settings: what to drive and the limits.
        refs: the references of ``settings.tracks`` (loaded when ``None``).

    Raises:
        TrackFormatError: a training track cannot be loaded.
        BuildError: the NMPC cannot be built.
    """

    def __init__(self, settings: EvalSettings, refs=None):
        from ..mpc.codegen import build
        from ..mpc.profile import get_profile
        from ..mpc.rti import RtiController
        from ..sim import CasadiPlant, ClosedLoop
        from ..track import load_track

        self.settings = settings
        self.refs = tuple(refs) if refs is not None else tuple(load_track(t) for t in settings.tracks)
        self.tasks = build_tasks(self.refs, settings)
        self._RtiController = RtiController
        # build (or take from the cache) once: every later controller of this evaluator loads this library,
        # so a source edit in the tree during a run cannot change or break the run's NMPC halfway
        self.profile = get_profile(settings.profile)
        self.library = build(self.profile.ocp_spec())
        self.controller = RtiController(library=self.library, profile=self.profile)
        self.plant = CasadiPlant()
        self._loops = [None] * len(self.refs)
        self._ClosedLoop = ClosedLoop
        self._active = None

    def _fresh_controller(self) -> None:
        """A new NMPC (see the module docstring: independent of the worker's history by construction)."""
        self.controller.close()
        self.controller = self._RtiController(library=self.library, profile=self.profile)
        self._loops = [None] * len(self.refs)
        self._active = None

    def _loop(self, k: int):
        if self._loops[k] is None:
            self._loops[k] = self._ClosedLoop(self.refs[k], self.controller, self.plant)
        elif self._active != k:
            self.controller.set_reference(self.refs[k])
        self._active = k
        return self._loops[k]

    def _gg(self, ratio: float) -> float:
        """A logged (squared) g-g ratio in the measure of the profile's label."""
        return float(np.sqrt(ratio)) if self.profile.gg_label == "norm" else float(ratio)

    def _run_in(self, loop, ref, task: SegmentTask, stop) -> None:
        """Place the car ``run_in_s`` of reference time before the segment and drive it to the segment's start."""
        i = ref.index_before(task.i_start, self.settings.run_in_s)
        loop.reset(i, start=self.settings.start)
        ahead = (task.s_start - float(ref.s[i])) % ref.length if ref.closed else task.s_start - float(ref.s[i])
        s_prev, driven = float(ref.s[i]), 0.0
        for _ in range(int(math.ceil(3 * self.settings.run_in_s / SIM_DT / 10)) + 1):
            log = loop.run(10)
            d = np.diff(np.concatenate(([s_prev], log.s)))
            if ref.closed:
                d = np.where(d < -0.5 * ref.length, d + ref.length, d)
            driven += float(np.sum(d))
            s_prev = float(log.s[-1]) if len(log.s) else s_prev
            if driven >= ahead or len(log.s) < 10:
                return

    def run_segment(self, task: SegmentTask) -> SegmentResult:
        """Drive one segment with the controller's current θ (see the module docstring)."""
        from ..sim import StopRule

        st = self.settings
        ref = self.refs[task.track]
        loop = self._loop(task.track)
        stop = StopRule(max_lat_dev=st.max_lat_dev, max_gg_ratio=st.max_gg_ratio)
        if st.run_in_s > 0:
            self._run_in(loop, ref, task, stop)
        else:
            loop.reset(task.i_start, start=st.start)
        n_max = int(math.ceil(st.time_margin * task.t_ref / SIM_DT)) + 50
        first = min(n_max, max(1, int(math.ceil(task.t_ref / SIM_DT))))
        lat, vel, gg, status = [], [], [], []
        done, n, reason, s_prev, progress = False, 0, "", task.s_start, 0.0
        chunk = first
        while not done:
            log = loop.run(chunk, stop=stop)
            n += len(log.s)
            # 1. progress along the reference, unwrapped across the start/finish line
            d = np.diff(np.concatenate(([s_prev], log.s)))
            if ref.closed:
                d = np.where(d < -0.5 * ref.length, d + ref.length, d)
                d = np.where(d > 0.5 * ref.length, d - ref.length, d)
            prog = progress + np.cumsum(d)
            s_prev = float(log.s[-1]) if len(log.s) else s_prev
            # 2. keep the steps inside the segment (the first step beyond its end included)
            inside = np.flatnonzero(prog >= task.length)
            cut = int(inside[0]) + 1 if len(inside) else len(log.s)
            lat.append(log.lat_dev[:cut])
            vel.append(log.vel_dev[:cut])
            gg.append(log.gg_ratio[:cut])
            status.append(log.status[:cut])
            progress = float(prog[cut - 1]) if cut else progress
            # 3. stop: limit crossed, solver failure, segment covered, out of time or end of path
            if log.stopped_early:
                reason, done = "limit crossed", True
            elif np.any(log.status[:cut] > 1):
                reason, done = "solver failure", True
            elif len(inside):
                done = True
            elif n >= n_max:
                reason, done = f"segment not covered in {st.time_margin:g}x its reference time", True
            elif len(log.s) < chunk:
                reason, done = "end of the reference path", True
            chunk = min(st.chunk_steps, max(1, n_max - n))
        lat, vel, gg, status = (np.concatenate(a) for a in (lat, vel, gg, status))
        J0 = float(np.max(np.abs(lat))) if len(lat) else float("nan")
        J1 = float(np.sqrt(np.mean(np.square(vel)))) if len(vel) else float("nan")
        max_gg = float(np.max(gg)) if len(gg) else float("nan")
        if not reason:
            if J0 > st.max_lat_dev:
                reason = f"lateral deviation {J0:.3f} m > {st.max_lat_dev:g} m"
            elif max_gg > self.profile.gg_limit(st.max_gg_ratio):
                reason = f"g-g {self.profile.gg_label} {self._gg(max_gg):.3f} > {st.max_gg_ratio:g}"
            elif np.any(status > 1):
                reason = "solver failure"
        if reason == "limit crossed":
            # the stop rule checks the state after each step; the logged ratio is the one before it
            reason = (f"lateral deviation {J0:.3f} m > {st.max_lat_dev:g} m" if J0 > st.max_lat_dev
                      else f"g-g {self.profile.gg_label} above {st.max_gg_ratio:g} after the last step (logged max "
                           f"{self._gg(max_gg):.3f})")
        return SegmentResult(task, J0, J1, not reason, reason, int(len(lat)), max_gg)

    def evaluate(self, theta) -> Evaluation:
        """Drive every segment with θ and return the per-group objectives and the shared label.

        Args:
            theta: ``(7,)`` weight set in natural units, inside :data:`~wmpc_fmi.mpc.ocp.THETA_BOUNDS`.

        Returns:
            The :class:`Evaluation`. A group's objectives are means over the segments driven (NaN when
            ``stop_on_infeasible`` skipped all of them).

        Raises:
            ParameterError: θ has the wrong shape or is out of bounds.
        """
        t0 = time.perf_counter()
        self._fresh_controller()
        self.controller.set_theta(theta)
        results = []
        for task in self.tasks:
            results.append(self.run_segment(task))
            if self.settings.stop_on_infeasible and not results[-1].feasible:
                break
        J, reason = {}, ""
        for g in GROUPS:
            rs = [r for r in results if r.task.group == g]
            J[g] = ((float(np.mean([r.J0 for r in rs])), float(np.mean([r.J1 for r in rs]))) if rs
                    else (float("nan"), float("nan")))
        for r in results:
            if not r.feasible:
                reason = f"{self.settings.tracks[r.task.track]} {r.task.group} @ s={r.task.s_start:.0f} m: {r.reason}"
                break
        return Evaluation(J, not reason, reason, time.perf_counter() - t0, int(sum(r.steps for r in results)),
                          tuple(results))

    def close(self) -> None:
        self.controller.close()
