"""The evaluation version: one identifier of the code and inputs that score a lap.

A lap's numbers (J of a MOBO trial, a certification row, a policy's exclusive hypervolume) depend on more
than its settings: on the loop profile and the controller options it compiles in (integrator, RK4 steps,
window, ...), on the reference built from each track file, on the vehicle, and on how deviations are
measured. :func:`evaluation_version` puts all of them into one record whose ``id`` changes whenever any of
them does, so that an artefact scored under one evaluation is not silently mixed with one scored under
another (``wmpc mobo recheck`` and ``wmpc verify`` compare it; the pipeline keys its stages by it).

- ``metric_version``: :data:`METRIC_VERSION`, bumped by hand when the code that measures a lap changes its
  result for the same inputs (the history below). Everything else is hashed from what is used, so a new
  default (e.g. another integrator in :class:`~wmpc_fmi.mpc.ocp.OcpSpec`) re-keys without anyone bumping it.
- ``profile_digest``: the loop profile's conditions and the full controller spec it compiles
  (``profile.ocp_spec()``, every field of :class:`~wmpc_fmi.mpc.ocp.OcpSpec` including defaults).
- ``tracks``: per track, a digest of the reference it loads to (points, speed, groups, segments): it covers
  the track file and the code that builds the reference (the Modena seam fix changed it).
- ``vehicle_digest``: the vehicle parameters the plant and the NMPC use.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
from collections.abc import Mapping, Sequence

import numpy as np

#: version of the code that scores a lap, bumped when the same inputs give other numbers. History:
#: 1 - the metrics of the first MOBO runs (runs/mobo_paper); 2 - the Modena seam fix of the reference
#: (docs/tracks.md) and the run-in of spread starts (sim/starts.py).
METRIC_VERSION = 2

#: the format of the record (:func:`evaluation_version`)
FORMAT = "wmpc-evaluation-version/1"


def _digest(obj) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=str).encode()).hexdigest()


def _array_digest(h, a) -> None:
    a = np.ascontiguousarray(np.round(np.asarray(a, float), 9))
    h.update(str(a.shape).encode())
    h.update(a.tobytes())


def profile_digest(profile=None) -> str:
    """sha256 of a loop profile's conditions and of the whole controller spec it compiles in.

    Args:
        profile: a name, a :class:`~wmpc_fmi.mpc.profile.LoopProfile` or ``None`` (the default profile).
    """
    from ..mpc.profile import get_profile

    prof = get_profile(profile)
    spec = dataclasses.asdict(prof.ocp_spec())
    return _digest({"profile": prof.to_dict(), "ocp_spec": spec})


def reference_digest(ref) -> str:
    """sha256 of a :class:`~wmpc_fmi.track.reference.Reference`'s points, speed profile, groups and segments."""
    h = hashlib.sha256()
    for name in ("s", "x", "y", "psi", "kappa", "v", "a", "yaw_rate", "group"):
        _array_digest(h, getattr(ref, name))
    for name in ("left", "right"):
        if getattr(ref, name) is not None:
            _array_digest(h, getattr(ref, name))
    h.update(json.dumps([bool(ref.closed), round(float(ref.length), 6), repr(ref.segments)]).encode())
    return h.hexdigest()


@functools.lru_cache(maxsize=64)
def _track_digest(spec: str, options: tuple, vehicle: str) -> str:  # vehicle: the digest of the one in use
    from ..track import load_track

    return reference_digest(load_track(spec, **dict(options)))


def track_digest(spec: str, options: Mapping | None = None) -> str:
    """:func:`reference_digest` of the track ``spec`` loaded with ``options`` for the vehicle in use (cached per
    process and vehicle).

    Raises:
        TrackFormatError: the track cannot be found or read.
    """
    return _track_digest(str(spec), tuple(sorted((options or {}).items())), vehicle_digest())


def vehicle_digest(params=None) -> str:
    """sha256 of the vehicle parameters (default: the shipped vehicle file)."""
    from ..vehicle import load_vehicle_params

    p = params if params is not None else load_vehicle_params()
    return _digest(dataclasses.asdict(p))


def evaluation_version(profile=None, tracks: Sequence[str] = (), *, track_options: Mapping | None = None,
                       vehicle=None) -> dict:
    """The evaluation version of laps on ``tracks`` under ``profile`` (see the module docstring).

    Returns:
        ``{"format", "id", "metric_version", "profile", "profile_digest", "tracks": {name: digest},
        "vehicle_digest"}``; ``id`` is 16 hex digits of the sha256 of all the others.
    """
    from ..mpc.profile import get_profile

    rec = {"format": FORMAT, "metric_version": METRIC_VERSION, "profile": get_profile(profile).name,
           "profile_digest": profile_digest(profile),
           "tracks": {str(t): track_digest(t, track_options) for t in tracks},
           "vehicle_digest": vehicle_digest(vehicle)}
    rec["id"] = _digest({k: v for k, v in rec.items() if k != "profile"})[:16]
    return rec


def compare_versions(recorded: Mapping | None, current: Mapping) -> list[str]:
    """What differs between a recorded evaluation version and ``current`` (empty: the same evaluation).

    Only the tracks both name are compared (an artefact may score on fewer tracks than another).
    """
    if not recorded:
        return ["no evaluation version recorded (made before versions were recorded)"]
    diff = []
    for key in ("metric_version", "profile_digest", "vehicle_digest"):
        if recorded.get(key) != current.get(key):
            diff.append(f"{key}: recorded {str(recorded.get(key))[:16]}, now {str(current.get(key))[:16]}")
    for t, d in (recorded.get("tracks") or {}).items():
        now = (current.get("tracks") or {}).get(t)
        if now is not None and now != d:
            diff.append(f"track {t}: recorded reference {d[:12]}, now {now[:12]}")
    return diff
