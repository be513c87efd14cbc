"""Injected QP failures in the closed loop: drive to a site of the track, fail the next k QPs, see where the car goes.

The RTI driver's test hook ``wmpc_inject_qp_failures`` (:meth:`~wmpc_fmi.mpc.rti.RtiController.inject_qp_failures`)
makes the next k controller periods take their QP as failed, so the command comes from the fallback exactly as
after a real failure: the last converged plan, where it has got to in time, for ``WMPC_MAX_FALLBACK`` periods, then
the latched safe stop (braking to standstill, pure pursuit on the reference). :func:`qp_failure_burst` runs one
such burst at a site (``"top speed"``: the reference's fastest point; ``"mid-corner"``: the middle of the curve
with the highest lateral acceleration) and measures it; ``python -m wmpc_fmi.sim.faults`` prints the table of
``docs/nmpc.md`` ("Injected QP failures"). ``tests/sim/test_faults.py`` asserts on the same measurements.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError, WmpcError
from ..mpc.codegen import max_fallback
from ..mpc.controller import StepStatus
from ..vehicle import SIM_DT
from .lap import ClosedLoop, LapLog
from .plant import CasadiPlant

SITES = ("top speed", "mid-corner")
#: the project's corridor: the largest lateral deviation a lap may have (MOBO's and the lap check's max_lat_dev)
MAX_LAT_DEV = 2.0
#: approach: reference time driven before the site [s] (the start is moved back further to a straight)
LEAD_S = 10.0
#: time driven after the burst [s]: long enough to stop from 37.5 m/s at the safe stop's -3 m/s^2
AFTER_S = 15.0
#: a car at rest [m/s]
REST_SPEED = 0.5
#: a steering rate the safe stop exceeds only briefly (the hand-over from the plan) [rad/s]: a chattering
#: steering law exceeds it on most steps
CALM_RATE = 0.1
#: recovery: no farther from the path than the undisturbed run plus this [m] (or within recover_tol)
RECOVER_MARGIN = 0.05


def distance_to_path(ref, xy: np.ndarray) -> np.ndarray:
    """Distance [m] of each point of ``xy`` ``(n, 2)`` from the reference polyline (closing piece included on a
    lap). Plain numpy: point-to-segment distances against every segment (no geometry library is a dependency)."""
    px, py = ref.x, ref.y
    if ref.closed:
        px, py = np.r_[px, px[0]], np.r_[py, py[0]]
    ax, ay, dx, dy = px[:-1], py[:-1], np.diff(px), np.diff(py)
    l2 = np.maximum(dx * dx + dy * dy, 1e-300)
    xy = np.atleast_2d(np.asarray(xy, float))
    out = np.empty(len(xy))
    for i, (x, y) in enumerate(xy):
        t = np.clip(((x - ax) * dx + (y - ay) * dy) / l2, 0.0, 1.0)
        out[i] = math.sqrt(float(np.min((ax + t * dx - x) ** 2 + (ay + t * dy - y) ** 2)))
    return out


def corridor(ref, max_lat_dev: float = MAX_LAT_DEV) -> float:
    """The corridor half width [m]: ``max_lat_dev``, or half the narrowest track width where it is smaller
    (where the reference knows its boundaries)."""
    if ref.left is None or ref.right is None:
        return float(max_lat_dev)
    width = np.hypot(*(np.asarray(ref.left) - np.asarray(ref.right)).T)
    return float(min(max_lat_dev, 0.5 * np.min(width)))


def _runs(group: np.ndarray, value: int, closed: bool) -> list[np.ndarray]:
    """Index runs where ``group == value`` (a run across the seam of a lap joined)."""
    n = len(group)
    edges = np.flatnonzero(np.diff(np.r_[0, group == value, 0]))
    runs = [np.arange(a, b) for a, b in zip(edges[::2], edges[1::2])]
    if closed and len(runs) > 1 and runs[0][0] == 0 and runs[-1][-1] == n - 1:
        runs = [np.r_[runs[-1], runs[0]], *runs[1:-1]]
    return runs


def site_index(ref, site: str) -> int:
    """Reference point of a site: ``"top speed"`` the fastest point, ``"mid-corner"`` the middle (by arc length)
    of the curve holding the highest lateral acceleration ``v^2 |kappa|``.

    Raises:
        ConfigError: an unknown site, or a reference without a curve.
    """
    if site == "top speed":
        return int(np.argmax(ref.v))
    if site != "mid-corner":
        raise ConfigError(f"site {site!r}; valid: {', '.join(SITES)}")
    curves = _runs(np.asarray(ref.group), 1, ref.closed)
    if not curves:
        raise ConfigError(f"reference '{ref.name}' has no curve (segment group 1) for the site 'mid-corner'")
    ay = ref.v ** 2 * np.abs(ref.kappa)
    run = max(curves, key=lambda r: float(np.max(ay[r])))
    s = np.unwrap(ref.s[run], period=ref.length) if ref.closed else ref.s[run]
    return int(run[int(np.argmin(np.abs(s - 0.5 * (s[0] + s[-1]))))])


def approach(ref, index: int, lead_s: float = LEAD_S) -> tuple[int, int]:
    """``(start point, steps)``: a start on a straight at least ``lead_s`` of reference time before point
    ``index``, and the steps the reference takes from there to it."""
    n = ref.n_points
    seg_t = np.r_[np.diff(ref.s), ref.length - ref.s[-1]] / np.maximum(ref.v, 1.0)  # time from point i to i + 1
    i, t = int(index), 0.0
    while (t < lead_s or ref.group[i] == 1) and t < ref.lap_time:
        if not ref.closed and i == 0:
            break
        i = (i - 1) % n
        t += seg_t[i]
    return i, int(round(t / SIM_DT))


@dataclass(frozen=True)
class BurstResult:
    """One injected burst of ``k`` failed QPs at a site and what the car did (distances from the path [m]).

    Attributes:
        track, site, k: the case; ``index``: the site's reference point.
        index_injected: reference point nearest the car when the burst began; ``v_injected`` its speed [m/s].
        corridor: the corridor half width (:func:`corridor`).
        max_dist: largest distance from the path from the burst's start to the end of the run.
        max_dist_before: largest distance on the approach (the undisturbed loop).
        plan_delta_dot_max: largest |steering rate| of the last converged plan before the burst [rad/s].
        fallback_delta_dot_max: largest commanded |steering rate| while the fallback followed that plan.
        stop_delta_dot_max: largest commanded |steering rate| in the safe stop (0 without one).
        stop_fast_steps: safe-stop steps with a commanded |steering rate| above :data:`CALM_RATE`.
        a_range, delta_dot_max_cmd: range of the commanded acceleration, largest commanded |steering rate|.
        delta_max: largest |steering angle| of the plant [rad].
        safe_stop_step: first step (from the burst's start) in SAFE_STOP, or ``None``.
        rest_step: first step the car is slower than :data:`REST_SPEED`, or ``None``; ``rest_dist`` the distance
            from the path there and ``end_dist`` at the end of the run.
        recovered_s: bursts without a safe stop: time after the burst from which, to the end of the run, every
            step's status is OK or MAX_ITER and the car is within ``recover_tol`` of the path or no farther from it
            than the undisturbed run (the same approach without the burst) at the same time plus
            :data:`RECOVER_MARGIN` (``None``: not recovered, or a safe stop).
        max_excess: largest distance from the path beyond the undisturbed run's at the same time (0 with a safe
            stop: no undisturbed run is made).
        statuses_ok: the burst's steps have the documented statuses (QP_FAILED, then SAFE_STOP to the end).
        log: the run from the burst's start (:class:`~wmpc_fmi.sim.lap.LapLog`); ``dist`` its distances.
    """

    track: str
    site: str
    k: int
    index: int
    index_injected: int
    v_injected: float
    corridor: float
    max_dist: float
    max_dist_before: float
    plan_delta_dot_max: float
    fallback_delta_dot_max: float
    stop_delta_dot_max: float
    stop_fast_steps: int
    a_range: tuple[float, float]
    delta_dot_max_cmd: float
    delta_max: float
    safe_stop_step: int | None
    rest_step: int | None
    rest_dist: float | None
    end_dist: float
    recovered_s: float | None
    max_excess: float
    statuses_ok: bool
    log: LapLog
    dist: np.ndarray

    def line(self) -> str:
        if self.rest_step is not None:
            end = f"at rest after {self.rest_step * SIM_DT:.1f} s, {self.rest_dist:.2f} m from the path"
        elif self.recovered_s is not None:
            end = (f"recovered {self.recovered_s:.2f} s after the burst (at most {self.max_excess:+.2f} m beyond "
                   "the undisturbed run)")
        else:
            end = "neither at rest nor recovered"
        return (f"{self.track:<12} {self.site:<10} k={self.k:<4d} v {self.v_injected:4.1f} m/s: max {self.max_dist:.2f} m "
                f"(corridor {self.corridor:.1f}); |ddelta/dt| plan {self.plan_delta_dot_max:.3f}, fallback "
                f"{self.fallback_delta_dot_max:.3f}, stop {self.stop_delta_dot_max:.3f} rad/s ({self.stop_fast_steps} steps > "
                f"{CALM_RATE}); {end}; "
                f"end {self.end_dist:.2f} m")


def qp_failure_burst(ref, controller, site: str, k: int, *, after_s: float = AFTER_S, recover_tol: float = 0.3,
                     max_lat_dev: float = MAX_LAT_DEV) -> BurstResult:
    """Drive ``controller`` (an :class:`~wmpc_fmi.mpc.rti.RtiController` or the exported package's controller,
    on a :class:`~wmpc_fmi.sim.plant.CasadiPlant`) from a straight to ``site``, inject ``k`` failed QPs and run
    ``after_s`` seconds past the burst; measure it (:class:`BurstResult`)."""

    index = site_index(ref, site)
    start, steps = approach(ref, index)
    loop = ClosedLoop(ref, controller, CasadiPlant())
    n_after = int(k) + int(round(after_s / SIM_DT))
    n_fb = min(int(k), max_fallback(controller.spec))

    def drive_to_site():
        loop.reset(start)
        before = loop.run(steps)
        if len(before.t) < steps:
            raise ConfigError(f"{ref.name}: the run ended {len(before.t)} steps into the approach to {site}")
        last = int(before.status[-1])
        for _ in range(50):  # the burst begins after a converged step (so plan() is the last converged plan)
            if last == StepStatus.OK:
                return before
            last = int(loop.run(1).status[-1])
        raise ConfigError(f"{ref.name}: no converged step within 1 s of reaching {site}")

    base = None
    if k <= n_fb:  # no safe stop: the undisturbed run from the same state is the yardstick of the recovery
        drive_to_site()
        base = distance_to_path(ref, loop.run(n_after).x[:, :2])
    before = drive_to_site()
    _, plan_u = controller.plan()  # after an OK step: the last converged plan
    controller.inject_qp_failures(int(k))
    log = loop.run(n_after)
    dist = distance_to_path(ref, log.x[:, :2])
    st = log.status.astype(int)
    fb = st[:n_fb]
    stop = np.flatnonzero(st == StepStatus.SAFE_STOP)
    ss = int(stop[0]) if len(stop) else None
    statuses_ok = bool(np.all(fb == StepStatus.QP_FAILED)) and (
        np.all(st[n_fb:] == StepStatus.SAFE_STOP) if k > n_fb else ss is None)
    rest = np.flatnonzero(log.x[:, 3] < REST_SPEED)
    r = int(rest[0]) if len(rest) else None
    recovered, excess = None, 0.0
    if base is not None and len(base) == len(dist):
        excess = float(np.max(dist - base))
        far = (dist[k:] > recover_tol) & (dist[k:] > base[k:] + RECOVER_MARGIN)
        bad = np.flatnonzero((st[k:] > StepStatus.MAX_ITER) | far)
        first_good = int(bad[-1]) + 1 if len(bad) else 0
        if first_good < len(st) - k:
            recovered = first_good * SIM_DT
    near = int(np.argmin(np.hypot(ref.x - before.x[-1, 0], ref.y - before.x[-1, 1])))
    ddot = np.abs(log.cmd[:, 1])
    return BurstResult(
        track=ref.name, site=site, k=int(k), index=index, index_injected=near, v_injected=float(before.x[-1, 3]),
        corridor=corridor(ref, max_lat_dev), max_dist=float(np.max(dist)),
        max_dist_before=float(np.max(distance_to_path(ref, before.x[:, :2]))),
        plan_delta_dot_max=float(np.max(np.abs(plan_u[:, 1]))),
        fallback_delta_dot_max=float(np.max(ddot[:n_fb])) if n_fb else 0.0,
        stop_delta_dot_max=float(np.max(ddot[stop])) if len(stop) else 0.0,
        stop_fast_steps=int(np.sum(ddot[stop] > CALM_RATE)),
        a_range=(float(np.min(log.cmd[:, 0])), float(np.max(log.cmd[:, 0]))), delta_dot_max_cmd=float(np.max(ddot)),
        delta_max=float(np.max(np.abs(log.x[:, 6]))), safe_stop_step=ss, rest_step=r,
        rest_dist=float(dist[r]) if r is not None else None, end_dist=float(dist[-1]), recovered_s=recovered,
        max_excess=excess,
        statuses_ok=statuses_ok, log=log, dist=dist)


def blind_stop(ref, controller, lead: int, settle: int = 50, max_steps: int = 1500) -> dict:
    """A latched safe stop whose pose is not trusted (``request_safe_stop(pose_known=False)``), requested after
    placing the car ``lead`` reference points before the first curve (``|kappa| > 0.005``) and driving ``settle``
    steps: the speed at the request and the largest |lateral deviation| until standstill."""
    i_curve = int(np.flatnonzero(np.abs(ref.kappa) > 0.005)[0])
    loop = ClosedLoop(ref, controller, CasadiPlant())
    loop.reset((i_curve - lead) % ref.n_points)
    loop.run(settle)
    v0 = float(loop.plant.x[3])
    controller.request_safe_stop(pose_known=False)
    log = loop.run(max_steps)
    rest = np.flatnonzero(log.x[:, 3] < 0.1)
    k = int(rest[0]) if len(rest) else len(log.x) - 1
    return {"lead": lead, "v_request_mps": v0, "max_abs_lat_m": float(np.max(np.abs(log.lat_dev[:k + 1]))),
            "stopped": bool(len(rest))}


def main(argv=None) -> int:
    from ..mpc.ocp import THETA_EXPERT
    from ..mpc.rti import RtiController
    from ..track import load_track

    if argv is None:
        import sys

        argv = sys.argv[1:]
    if argv[:1] == ["blind-stop"]:  # docs/sil.md: the blind safe stop past the last plan
        ref = load_track("oval", usage_lat=0.9, usage_lon=0.9)
        for profile in ("paper", "ideal"):
            for lead in (20, 50, 80, 120):
                with RtiController(theta=THETA_EXPERT, profile=profile) as c:
                    r = blind_stop(ref, c, lead)
                print(f"{profile:6s} lead {lead:4d}: {r['v_request_mps']:.1f} m/s at the request, max |lat| "
                      f"{r['max_abs_lat_m']:.2f} m until standstill{'' if r['stopped'] else ' (did not stop)'}")
        return 0
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--track", action="append", help="track (repeatable; default: the oval at usage 0.9, and "
                    "monteblanco where ../shared has it)")
    ap.add_argument("--k", type=int, action="append", help="failed QPs in a row (repeatable; default 5, 40, 200)")
    ap.add_argument("--profile", default="paper")
    args = ap.parse_args(argv)
    refs = []
    for name in args.track or ["oval", "monteblanco"]:
        try:
            refs.append(load_track(name, usage_lat=0.9, usage_lon=0.9) if name == "oval" else load_track(name))
        except WmpcError as exc:  # a missing optional track is skipped with its reason
            if args.track:
                raise
            print(f"{name}: skipped ({exc})")
    with RtiController(theta=THETA_EXPERT, profile=args.profile) as c:
        print(f"profile {args.profile}, expert set, WMPC_MAX_FALLBACK {max_fallback(c.spec)} steps")
        for ref in refs:
            for site in SITES:
                for k in args.k or [5, 40, 200]:
                    print(qp_failure_burst(ref, c, site, k).line())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
