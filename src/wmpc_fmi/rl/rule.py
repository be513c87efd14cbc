"""The group rule: a switching policy with two picks, one catalog set for the curves and one for the straights.

At each switching time the rule looks at the reference point that a car on the speed profile reaches
``lookahead`` seconds (1 s) after the car's own place, takes that point's segment group by the authors'
indicator (:func:`~wmpc_fmi.track.segments.paper_groups`: 1 curve, 0 straight) and applies the set picked
for that group. The picks come from fixed-set laps (:mod:`wmpc_fmi.rl.rule_fit` drives them; this module is the runtime
rule and imports nothing of the evaluation) (every catalog set driven as a nominal NMPC, 110 s from
point 0 of each *training* track, under the catalog's loop profile): per group, the set with the least mean
weighted cost ``w lat^2 / 0.2^2 + (1 - w) vel^2 / 0.6^2`` over the samples of that group, pooled over the
training tracks (DESIGN.md, "MOBO and RL"). A set that leaves the corridor on any training lap is never
picked.

Why a JSON file and not an ONNX graph: the group of a point is the state of a hysteresis on the heading
change per point (enter above 1e-3, leave below 2e-5), so it depends on the road back to the last threshold
crossing, which may lie behind the car, and not on the observation's 10-sample speed / yaw-rate preview
alone. The rule therefore needs the car's place on the reference, which every driver of a policy has: it
sets :attr:`GroupRulePolicy.needs_position`, and :func:`wmpc_fmi.rl.evaluate.drive` calls
``policy.locate(reference, s)`` before each ``step``. The shipped form is the rule file (picks, w,
lookahead, the catalog's content hash, the profile, the training tracks and the lap statistics behind the
picks); a controller ECU that holds the planner's reference runs the same lookup (group table of the
reference, point ``lookahead`` ahead, pick) as :meth:`GroupRulePolicy.group_ahead`.
"""

from __future__ import annotations

import json
import logging
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..mpc.catalog import Catalog
from ..track.segments import CURVE, GROUP_NAMES, STRAIGHT, paper_groups
from .config import ObservationOptions
from .observation import PolicyError, ReferencePreview

logger = logging.getLogger(__name__)

RULE_FORMAT = "wmpc-group-rule/1"
#: seconds along the reference (at reference speed) from the car to the point whose group decides
LOOKAHEAD_S = 1.0
#: normalisation of the weighted cost w lat^2 / LAT_SCALE^2 + (1 - w) vel^2 / VEL_SCALE^2 [m, m/s]
LAT_SCALE = 0.2
VEL_SCALE = 0.6
#: group codes in the order of the statistics' columns
GROUPS = (STRAIGHT, CURVE)


@dataclass
class LapStatistics:
    """Per set and group, what the fixed-set laps on the training tracks give.

    Attributes:
        tracks: the training tracks. profile: the loop profile of the laps. duration: lap time [s].
        start_index: the laps' start point. catalog_hash: content hash of the catalog driven.
        count: ``(n_sets, 2)`` samples per group (columns: straight, curve), pooled over the tracks.
        mean_lat2: ``(n_sets, 2)`` mean squared lateral deviation [m^2] of those samples.
        mean_vel2: ``(n_sets, 2)`` mean squared velocity deviation [m^2/s^2].
        completed: ``(n_sets,)`` the set completed the lap on every training track.
        laps: per track, one row per set (``rms_lat_m``, ``rms_vel_mps``, ``completed``, ...: the
            :func:`~wmpc_fmi.rl.evaluate.summarize_run` keys).
    """

    tracks: tuple
    profile: str
    duration: float
    start_index: int
    catalog_hash: str
    count: np.ndarray
    mean_lat2: np.ndarray
    mean_vel2: np.ndarray
    completed: np.ndarray
    laps: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"tracks": list(self.tracks), "profile": self.profile, "duration_s": self.duration,
                "start_index": self.start_index, "catalog_hash": self.catalog_hash,
                "groups": [GROUP_NAMES[g] for g in GROUPS], "count": self.count.astype(int).tolist(),
                "mean_lat2": self.mean_lat2.tolist(), "mean_vel2": self.mean_vel2.tolist(),
                "completed": [bool(c) for c in self.completed],
                "laps": {t: [{k: r[k] for k in ("name", "rms_lat_m", "rms_vel_mps", "max_abs_lat_m", "completed")}
                             for r in rows] for t, rows in self.laps.items()}}

    @classmethod
    def from_dict(cls, d: Mapping, *, where: str = "statistics") -> LapStatistics:
        try:
            count = np.asarray(d["count"], float)
            lat2, vel2 = np.asarray(d["mean_lat2"], float), np.asarray(d["mean_vel2"], float)
            completed = np.asarray(d["completed"], bool)
            stats = cls(tuple(d["tracks"]), str(d["profile"]), float(d["duration_s"]), int(d["start_index"]),
                        str(d["catalog_hash"]), count, lat2, vel2, completed, dict(d.get("laps", {})))
        except (KeyError, TypeError, ValueError) as exc:
            raise PolicyError(f"{where}: invalid lap statistics ({type(exc).__name__}: {exc})") from exc
        n = len(completed)
        for name in ("count", "mean_lat2", "mean_vel2"):
            if getattr(stats, name).shape != (n, 2):
                raise PolicyError(f"{where}.{name}: expected shape ({n}, 2), got {getattr(stats, name).shape}")
        return stats


def cost_table(stats: LapStatistics, w: float) -> np.ndarray:
    """``(n_sets, 2)`` mean weighted cost per set and group (columns: straight, curve); ``inf`` for a set that
    did not complete every training lap or a group it has no samples in."""
    check_weight(w)
    cost = w * stats.mean_lat2 / LAT_SCALE ** 2 + (1.0 - w) * stats.mean_vel2 / VEL_SCALE ** 2
    cost = np.where((stats.count > 0) & stats.completed[:, None] & np.isfinite(cost), cost, np.inf)
    return cost


def pick_sets(cost: np.ndarray) -> dict[str, int]:
    """``{"curve": i, "straight": j}``: the set of least cost in each group's column.

    Raises:
        PolicyError: a group in which no set has a finite cost.
    """
    picks = {}
    for col, code in enumerate(GROUPS):
        if not np.any(np.isfinite(cost[:, col])):
            raise PolicyError(f"group rule: no set completed every training lap with samples in the "
                              f"{GROUP_NAMES[code]} group; nothing to pick")
        picks[GROUP_NAMES[code]] = int(np.argmin(cost[:, col]))
    return picks


def check_weight(w, where: str = "w") -> float:
    """``w`` as a float in [0, 1], else :class:`PolicyError` naming ``where`` and the value."""
    try:
        v = float(w)
    except (TypeError, ValueError):
        raise PolicyError(f"{where} {w!r}: must be a number in [0, 1]") from None
    if not (math.isfinite(v) and 0.0 <= v <= 1.0):
        raise PolicyError(f"{where} {w!r}: must be a number in [0, 1]")
    return v


class GroupRulePolicy:
    """Apply ``picks["curve"]`` or ``picks["straight"]`` by the group of the reference ``lookahead`` s ahead.

    A driver calls :meth:`locate` with the current reference and the car's arc length before each
    :meth:`step` (:attr:`needs_position`); :func:`~wmpc_fmi.rl.evaluate.drive` does.

    Args:
        picks: ``{"curve": i, "straight": j}`` catalog indices.
        n_actions: the catalog's size. catalog_hash: its content hash (checked by :meth:`check_catalog`).
        w: the cost weight the picks were made with. lookahead: seconds ahead [s]. profile: the loop
            profile of the fitting laps. tracks: the training tracks. statistics: the laps behind the picks.

    Raises:
        PolicyError: a pick out of range or a missing group.
    """

    raw_input = False
    #: ``step`` needs :meth:`locate` first (the group is not a function of the observation).
    needs_position = True

    def __init__(self, picks: Mapping[str, int], *, n_actions: int, catalog_hash: str = "", w: float | None = None,
                 lookahead: float = LOOKAHEAD_S, profile: str | None = None, tracks: Sequence[str] = (),
                 statistics: LapStatistics | None = None, source: str = "", evaluation_version: dict | None = None):
        self.source = source
        #: the evaluation version of the fitting laps (:mod:`wmpc_fmi.sim.version`), ``None`` if not recorded
        self.evaluation_version = evaluation_version
        where = source or "GroupRulePolicy"
        self.n_actions = int(n_actions)
        self.picks = {}
        for name in ("curve", "straight"):
            if name not in picks:
                raise PolicyError(f"{where}: picks.{name} missing (picks: {dict(picks)})")
            v = picks[name]
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not 0 <= int(v) < self.n_actions:
                raise PolicyError(f"{where}: picks.{name} = {v!r} is not a set index 0..{self.n_actions - 1}")
            self.picks[name] = int(v)
        if not (isinstance(lookahead, (int, float)) and math.isfinite(lookahead) and lookahead >= 0):
            raise PolicyError(f"{where}: lookahead_s = {lookahead!r} must be a finite number >= 0")
        self.lookahead = float(lookahead)
        self.w = None if w is None else check_weight(w, f"{where}: w =")
        self.catalog_hash = str(catalog_hash)
        self.profile = profile
        self.tracks = tuple(tracks)
        self.statistics = statistics
        self._by_code = np.array([self.picks[GROUP_NAMES[STRAIGHT]], self.picks[GROUP_NAMES[CURVE]]])
        assert STRAIGHT == 0 and CURVE == 1
        self._ref = None
        self._next = None

    # -- fitting
    @classmethod
    def from_statistics(cls, stats: LapStatistics, w: float, catalog: Catalog, *,
                        lookahead: float = LOOKAHEAD_S, evaluation_version: dict | None = None) -> GroupRulePolicy:
        """The rule whose picks are the argmin of :func:`cost_table` ``(stats, w)``."""
        if stats.catalog_hash != catalog.content_hash:
            raise PolicyError(f"group rule: the lap statistics are of catalog {stats.catalog_hash[:12]}…, "
                              f"given {catalog.content_hash[:12]}… ({catalog.source})")
        return cls(pick_sets(cost_table(stats, w)), n_actions=len(catalog), catalog_hash=catalog.content_hash, w=w,
                   lookahead=lookahead, profile=stats.profile, tracks=stats.tracks, statistics=stats,
                   evaluation_version=evaluation_version)

    def cost(self) -> dict[str, list] | None:
        """The per-group cost table of the picks' weight (``None`` where no statistics or w are known)."""
        if self.statistics is None or self.w is None:
            return None
        c = cost_table(self.statistics, self.w)
        return {GROUP_NAMES[code]: [None if not np.isfinite(x) else float(x) for x in c[:, col]]
                for col, code in enumerate(GROUPS)}

    # -- the policy interface
    def check_catalog(self, catalog: Catalog | None) -> None:
        """Raise :class:`PolicyError` if ``catalog`` is not the one the rule was fitted on."""
        if catalog is None:
            return
        where = self.source or "GroupRulePolicy"
        if self.catalog_hash and self.catalog_hash != catalog.content_hash:
            raise PolicyError(f"{where}: catalog_hash {self.catalog_hash[:12]}… (the catalog the picks were made "
                              f"on) differs from the catalog in use {catalog.content_hash[:12]}… "
                              f"({catalog.source or 'unnamed'}); refit the rule for this catalog")
        if self.n_actions != len(catalog):
            raise PolicyError(f"{where}: catalog_size {self.n_actions} differs from the catalog in use "
                              f"({len(catalog)} sets, {catalog.source or 'unnamed'})")

    def group_ahead(self, reference, s: float) -> int:
        """Group (1 curve, 0 straight) of the reference point ``lookahead`` seconds ahead of arc length ``s``."""
        if reference is not self._ref:
            self._ref = reference
            self._preview = ReferencePreview(reference, ObservationOptions())
            self._groups = paper_groups(reference.s, reference.psi, reference.v)
        s_ahead = float(self._preview.arc_ahead(float(s), self.lookahead))
        i = int(np.clip(np.searchsorted(reference.s, s_ahead, side="right") - 1, 0, reference.n_points - 1))
        return int(self._groups[i])

    def locate(self, reference, s: float) -> None:
        """Tell the rule where the car is: the next :meth:`step` applies the pick for the group ahead."""
        self._next = int(self._by_code[self.group_ahead(reference, s)])

    def reset(self) -> None:
        self._next = None

    def step(self, obs=None) -> int:
        """The pick for the group found by the last :meth:`locate` (the observation is not used).

        Raises:
            PolicyError: :meth:`locate` was not called since the last step.
        """
        if self._next is None:
            raise PolicyError("GroupRulePolicy.step: the rule needs the car's place on the reference; call "
                              "locate(reference, s) before each step (rl.evaluate.drive does)")
        a, self._next = self._next, None
        return a

    def close(self) -> None:
        pass

    # -- the rule file
    def to_dict(self) -> dict:
        d = {"format": RULE_FORMAT, "picks": dict(self.picks), "w": self.w, "lookahead_s": self.lookahead,
             "lat_scale_m": LAT_SCALE, "vel_scale_mps": VEL_SCALE, "catalog_hash": self.catalog_hash,
             "catalog_size": self.n_actions, "profile": self.profile, "tracks": list(self.tracks),
             "group_indicator": "wmpc_fmi.track.segments.paper_groups"}
        if self.evaluation_version is not None:
            d["evaluation_version"] = self.evaluation_version
        if self.statistics is not None:
            d["cost"] = self.cost()
            d["statistics"] = self.statistics.to_dict()
        return d

    def save(self, path: str | Path) -> Path:
        """Write the rule file (JSON)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(self.to_dict(), indent=1) + "\n")
        return path

    @classmethod
    def load(cls, path: str | Path, catalog: Catalog | None = None) -> GroupRulePolicy:
        """Read a rule file and, given ``catalog``, check it was fitted on that catalog.

        Raises:
            PolicyError: missing or unreadable file, a missing or invalid field (named with its value), or
                a catalog whose content hash or size differs from the file's.
        """
        path = Path(path)
        if not path.is_file():
            raise PolicyError(f"{path}: no such rule file")
        try:
            d = json.loads(path.read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise PolicyError(f"{path}: not a JSON rule file ({exc})") from exc
        if not isinstance(d, dict) or d.get("format") != RULE_FORMAT:
            got = d.get("format") if isinstance(d, dict) else type(d).__name__
            raise PolicyError(f"{path}: format = {got!r}, expected {RULE_FORMAT!r} (written by wmpc rl rule fit)")
        for key in ("picks", "catalog_hash", "catalog_size"):
            if key not in d:
                raise PolicyError(f"{path}: field {key!r} missing")
        if not isinstance(d["picks"], dict):
            raise PolicyError(f"{path}: picks = {d['picks']!r} must be {{'curve': i, 'straight': j}}")
        size = d["catalog_size"]
        if isinstance(size, bool) or not isinstance(size, int) or size < 1:
            raise PolicyError(f"{path}: catalog_size = {size!r} must be an integer >= 1")
        if not isinstance(d["catalog_hash"], str) or not d["catalog_hash"]:
            raise PolicyError(f"{path}: catalog_hash = {d['catalog_hash']!r} must be the catalog's content hash")
        stats = LapStatistics.from_dict(d["statistics"], where=f"{path}: statistics") if d.get("statistics") else None
        rule = cls(d["picks"], n_actions=size, catalog_hash=d["catalog_hash"], w=d.get("w"),
                   lookahead=d.get("lookahead_s", LOOKAHEAD_S), profile=d.get("profile"), tracks=d.get("tracks", ()),
                   statistics=stats, source=str(path), evaluation_version=d.get("evaluation_version"))
        rule.check_catalog(catalog)
        return rule
