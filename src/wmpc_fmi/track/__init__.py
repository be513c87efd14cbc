"""Tracks and reference trajectories: loading, geometry, velocity profiles and curve/straight segments.

Example:
    >>> from wmpc_fmi.track import load_track
    >>> ref = load_track("tech")
    >>> round(ref.length)
    2405

See ``docs/tracks.md`` for the formats, the built-in tracks and the measured figures.
"""

from .io import list_builtin, load_track, shared_data_dir, shared_tracks
from .reference import Reference, reference_from_path
from .segments import Segment, segment_lap
from .velocity import velocity_profile

__all__ = [
    "Reference", "Segment", "list_builtin", "load_track", "reference_from_path", "segment_lap", "shared_data_dir",
    "shared_tracks", "velocity_profile",
]
