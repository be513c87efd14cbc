"""Closed-loop conditions: one object that says how the loop around the NMPC is closed.

The authors' results (and any weight trade-off) only appear under the conditions of their simulator
(DESIGN.md, "The authors' closed loop"): a lagging state estimate, the plant fed the planned acceleration
one node ahead, a reference window from a planner that is not time-consistent, and so on. A loop
without them tracks every weight set to millimetres. :class:`LoopProfile` names each condition; two
presets exist:

- ``paper``: all the authors' conditions (the default for everything that compares with the paper or
  makes the project's artefacts);
- ``ideal``: exact state, ``a + dt jerk``, time-resampled window, projection metric, GGN RTI with shift.

Conditions that belong to the controller (window, command timing, yaw cost, Hessian, shift, hard bounds,
braking limit, integrator and its steps) become fields of the :class:`~wmpc_fmi.mpc.ocp.OcpSpec` (``ocp_spec()``), and
so options compiled into the C driver and recorded in an exported package's manifest. The others
(estimation, metric, start, step count) are the loop's: :class:`~wmpc_fmi.sim.lap.ClosedLoop`, the C
loop, the SIL's plant node and the metrics read them from here.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError
from ..mpc.ocp import OPTION_VALUES

log = logging.getLogger(__name__)

#: state components of the NMPC state, in order (for messages and the estimator's windows)
STATE_NAMES = ("x", "y", "psi", "v_lon", "v_lat", "yaw_rate", "delta", "a")

#: valid values of each choice field (the controller's are the OcpSpec's)
CHOICES = {
    **{k: OPTION_VALUES[k] for k in ("window", "command", "yaw_cost", "hessian", "integrator")},
    "metric": ("projection", "nearest"),
    "start": ("ideal", "paper", "consistent"),
    "step_count": ("round", "authors"),
    "gg_label": ("ratio", "norm"),
}
CONTROLLER_FIELDS = ("window", "command", "yaw_cost", "hessian", "shift", "hard_bounds", "brake_limit", "integrator",
                     "integrator_steps")
#: the OcpSpec field of each controller condition (the others have the same name)
_SPEC_FIELD = {"integrator_steps": "substeps"}
#: conditions renamed since records were made: a record with the old key loads as the new one
_RENAMED = {"rk4_steps": "integrator_steps"}


@dataclass(frozen=True)
class LoopProfile:
    """The conditions of a closed loop (see the module docstring).

    Attributes:
        name: preset name, or a name of your own.
        window: reference window, ``"planner"`` (the authors' emulator: nearest point, points while their
            time sums to <= Tp, N+1 nodes uniform in point index) or ``"time"`` (from the projection,
            resampled every Ts along the reference's time).
        command: plant acceleration input, ``"node1"`` (the plan's acceleration at node 1, also the
            acceleration sample fed back) or ``"integrate"`` (``a0 + dt jerk_0``).
        estimator_windows: per NMPC state component, the number of samples of a moving average the
            controller sees instead of the true state (``None``: the exact state).
        yaw_cost: ``"mod2pi"`` (cost on psi mod 2pi against a reference yaw in [0, 2pi)) or ``"unwrapped"``.
        hessian: ``"gn"`` (plain Gauss-Newton) or ``"ggn"`` (with the g-g constraint's curvature).
        shift: shift the previous plan one controller period before linearising (else reuse it as it is).
        hard_bounds: jerk and acceleration bounds hard (else only the soft g-g circle bounds them).
        brake_limit: constant braking limit of the g-g circle [m/s^2], or ``None`` for the g-g-v table.
        integrator: explicit Runge-Kutta method of the prediction model, ``"rk4"`` or ``"rk2"`` (explicit
            midpoint).
        integrator_steps: its steps per prediction interval (``rk4_steps`` in records made before the
            integrator was a condition, which were all RK4).
        metric: deviations ``"nearest"`` (the authors': the state after step i in the car's frame against
            the reference point nearest before step i) or ``"projection"`` (signed, at the projection
            before the step).
        start: start state on the reference, ``"paper"`` (the point with its yaw and speed, all else 0),
            ``"consistent"`` (also a = a_ref, delta from the path curvature, yaw rate v kappa, and the NMPC's
            first solve linearised on that motion: the start for mid-track starts) or
            ``"ideal"`` (speed and yaw rate v kappa, delta = a = 0).
        step_count: steps of a run of T seconds, ``"round"`` (``round(T / dt)``) or ``"authors"`` (one fewer:
            their logs of a 110 s run hold 5499 steps).
        gg_label: what a g-g limit of a feasibility label or stop rule (e.g. MOBO's 1.02) bounds: ``"norm"``
            (the authors': ``sqrt((a/a_x,lim)^2 + (a_y/a_y,max)^2)``) or ``"ratio"`` (its square, the
            constraint's left side). The logged ``gg_ratio`` is always the square.
    """

    name: str
    window: str = "time"
    command: str = "integrate"
    estimator_windows: tuple[int, ...] | None = None
    yaw_cost: str = "unwrapped"
    hessian: str = "ggn"
    shift: bool = True
    hard_bounds: bool = True
    brake_limit: float | None = None
    integrator: str = "rk4"
    integrator_steps: int = 2
    metric: str = "projection"
    start: str = "ideal"
    step_count: str = "round"
    gg_label: str = "ratio"

    def __post_init__(self):
        problems = []
        for key, valid in CHOICES.items():
            if getattr(self, key) not in valid:
                problems.append(f"{key}={getattr(self, key)!r} (valid: {', '.join(valid)})")
        for key in ("shift", "hard_bounds"):
            if not isinstance(getattr(self, key), bool):
                problems.append(f"{key}={getattr(self, key)!r} (valid: true, false)")
        if self.brake_limit is not None and not (isinstance(self.brake_limit, (int, float)) and self.brake_limit > 0):
            problems.append(f"brake_limit={self.brake_limit!r} (valid: a number > 0, or null for the g-g-v table)")
        if not (isinstance(self.integrator_steps, int) and 1 <= self.integrator_steps <= 10):
            problems.append(f"integrator_steps={self.integrator_steps!r} (valid: an integer 1..10)")
        w = self.estimator_windows
        if w is not None:
            if not (isinstance(w, tuple) and len(w) == len(STATE_NAMES)
                    and all(isinstance(k, int) and k >= 1 for k in w)):
                problems.append(f"estimator_windows={w!r} (valid: {len(STATE_NAMES)} integers >= 1 for "
                                f"{', '.join(STATE_NAMES)}, or null)")
        if problems:
            raise ConfigError(f"loop profile '{self.name}': " + "; ".join(problems))

    # -- what the controller and the loop take from it
    def ocp_spec(self, base=None):
        """The :class:`~wmpc_fmi.mpc.ocp.OcpSpec` with this profile's controller conditions (``base``'s others)."""
        from ..mpc.ocp import OcpSpec

        base = base or OcpSpec()
        return dataclasses.replace(base, **{_SPEC_FIELD.get(k, k): getattr(self, k) for k in CONTROLLER_FIELDS})

    def mismatch(self, spec) -> list[str]:
        """The controller conditions in which ``spec`` (an OcpSpec) differs from this profile."""
        want = self.ocp_spec(spec)
        fields = [_SPEC_FIELD.get(k, k) for k in CONTROLLER_FIELDS]
        return [f"{k}: controller {getattr(spec, k)!r}, profile {getattr(want, k)!r}"
                for k in fields if getattr(spec, k) != getattr(want, k)]

    def n_steps(self, duration: float, dt: float) -> int:
        """Steps of a run of ``duration`` seconds."""
        if not (isinstance(duration, (int, float)) and math.isfinite(duration) and duration > 0):
            raise ConfigError(f"duration {duration!r} s: need a finite number > 0")
        n = int(round(duration / dt))
        return max(n - 1, 1) if self.step_count == "authors" else max(n, 1)

    def gg_limit(self, limit: float | None) -> float | None:
        """A g-g label limit (``gg_label``'s measure) as a limit on the logged squared ratio."""
        if limit is None:
            return None
        return float(limit) ** 2 if self.gg_label == "norm" else float(limit)

    def estimator(self) -> MovingAverageEstimator | None:
        return None if self.estimator_windows is None else MovingAverageEstimator(self.estimator_windows)

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        if d["estimator_windows"] is not None:
            d["estimator_windows"] = list(d["estimator_windows"])
        return d

    @classmethod
    def from_dict(cls, d: dict, where: str = "profile") -> LoopProfile:
        if not isinstance(d, dict):
            raise ConfigError(f"{where}: expected a mapping of profile conditions, got {d!r}")
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - known - set(_RENAMED))
        if unknown:
            raise ConfigError(f"{where}: unknown condition(s) {', '.join(unknown)}; valid: {', '.join(sorted(known))}")
        d = dict(d)
        for old, new in _RENAMED.items():
            if old in d and new not in d:
                d[new] = d.pop(old)
                d.setdefault("integrator", "rk4")  # the only integrator before it was a condition
        d.setdefault("name", "custom")
        if isinstance(d.get("estimator_windows"), list):
            d["estimator_windows"] = tuple(d["estimator_windows"])
        prof = cls(**d)
        preset = PROFILES.get(prof.name)
        if preset is not None and prof != preset:
            # e.g. a record of 'paper' made before issue 29 (RK4 x 3): loads as what it was, not as today's preset
            diff = [f"{f.name} {getattr(prof, f.name)!r} (today {getattr(preset, f.name)!r})"
                    for f in dataclasses.fields(cls) if getattr(prof, f.name) != getattr(preset, f.name)]
            log.warning("%s: profile '%s' as recorded differs from today's '%s': %s", where, prof.name, prof.name,
                        ", ".join(diff))
        return prof

    def with_(self, **changes) -> LoopProfile:
        """A copy with some conditions changed (named ``<name>+<changes>`` unless ``name`` is given)."""
        if "name" not in changes:
            changes["name"] = self.name + "+" + ",".join(f"{k}={v}" for k, v in changes.items())
        return dataclasses.replace(self, **changes)


#: the authors' windows of the moving-average state estimate (x, y, psi, v_lon, v_lat, r, delta, a)
PAPER_ESTIMATOR_WINDOWS = (1, 1, 4, 2, 2, 3, 4, 2)

PAPER = LoopProfile(
    name="paper", window="planner", command="node1", estimator_windows=PAPER_ESTIMATOR_WINDOWS,
    yaw_cost="mod2pi", hessian="gn", shift=False, hard_bounds=False, brake_limit=3.5, integrator="rk2",
    integrator_steps=2,
    metric="nearest", start="paper", step_count="authors", gg_label="norm")
IDEAL = LoopProfile(name="ideal")
PROFILES = {"paper": PAPER, "ideal": IDEAL}
#: the profile of everything that compares with the paper or makes the project's artefacts
DEFAULT_PROFILE = "paper"


def get_profile(profile: str | LoopProfile | dict | None = None) -> LoopProfile:
    """A profile by name (``paper``, ``ideal``), a mapping of conditions, or a profile (returned as is).

    Raises:
        ConfigError: an unknown name or condition value (the message names it and lists the valid ones).
    """
    if profile is None:
        profile = DEFAULT_PROFILE
    if isinstance(profile, LoopProfile):
        return profile
    if isinstance(profile, dict):
        return LoopProfile.from_dict(profile)
    if isinstance(profile, str) and profile in PROFILES:
        return PROFILES[profile]
    raise ConfigError(f"unknown loop profile {profile!r}; valid: {', '.join(PROFILES)}")


def warn_if_other_profile(recorded: str | None, used: LoopProfile | str, what: str) -> bool:
    """Log a warning when an artefact made under profile ``recorded`` is used under another one.

    Returns True when they differ (``recorded`` None: unknown, no warning).
    """
    used_name = used.name if isinstance(used, LoopProfile) else str(used)
    if recorded is None or recorded == used_name:
        return False
    log.warning("%s was made under loop profile '%s' and is used under '%s': its figures may not carry over",
                what, recorded, used_name)
    return True


class MovingAverageEstimator:
    """Per-component moving average of the last ``w`` samples (fewer at the start), the authors' state
    estimate. Samples are the plant state after each step with the applied acceleration; the first
    controller step uses the initial state as it is (:meth:`reset` returns it).

    Hand-written: a ring buffer over 8 channels is simpler than any filtering library's API for it.
    """

    def __init__(self, windows):
        self.windows = np.asarray(windows, dtype=int)
        self._cap = int(self.windows.max())
        self._buf = np.zeros((self._cap, len(self.windows)))
        self._n = 0

    def reset(self, x0) -> np.ndarray:
        """Forget all samples; returns the estimate for the first step (``x0`` itself)."""
        self._n = 0
        return np.asarray(x0, float).copy()

    def update(self, sample) -> np.ndarray:
        """Add a sample and return the estimate (same length)."""
        self._buf[self._n % self._cap] = sample
        self._n += 1
        out = np.empty(len(self.windows))
        buf, n, cap = self._buf, self._n, self._cap
        for j, w in enumerate(self.windows.tolist()):
            k = min(w, n)
            s = 0.0
            for i in range(n - k, n):  # oldest first, as the C loop sums
                s += float(buf[i % cap, j])
            out[j] = s / k
        return out



def profile_of_spec(spec) -> LoopProfile:
    """The preset whose controller conditions ``spec`` has, else a profile named ``custom`` with them
    (and the ``ideal`` loop-side conditions)."""
    for p in PROFILES.values():
        if not p.mismatch(spec):
            return p
    return IDEAL.with_(name="custom", **{k: getattr(spec, _SPEC_FIELD.get(k, k)) for k in CONTROLLER_FIELDS})


def resolve(spec=None, profile=None):
    """``(profile, spec)`` for a controller: ``profile``'s controller conditions applied to ``spec``
    (default profile: :data:`DEFAULT_PROFILE`); with only a ``spec`` given, the spec as it is and the
    profile it matches (:func:`profile_of_spec`)."""
    if spec is None or profile is not None:
        prof = get_profile(profile)
        return prof, prof.ocp_spec(spec)
    return profile_of_spec(spec), spec


def profile_for(catalog=None, requested: str | LoopProfile | None = None) -> LoopProfile:
    """The profile to use with ``catalog``: ``requested`` if given, else the one the catalog was made under
    (its provenance), else :data:`DEFAULT_PROFILE`. A catalog is only safe under the conditions it was
    certified in, so artefacts built from it (controller package, SIL, RL) follow it by default."""
    if requested is not None:
        prof = get_profile(requested)
        if catalog is not None:
            warn_if_other_profile(catalog.profile, prof, f"catalog {catalog.source or catalog.content_hash[:12]}")
        return prof
    recorded = getattr(catalog, "profile", None)
    return get_profile(recorded if recorded in PROFILES else None)
