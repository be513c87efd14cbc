"""The authors' MOBO segmentation (``paper_segments``): overlap, minimum length, seam, and their indices."""

from __future__ import annotations

import numpy as np
import pytest

from wmpc_fmi.track import load_track
from wmpc_fmi.track.segments import paper_segments


def _lap(n=400, ds=2.0, curves=((50, 110), (200, 260))):
    """A synthetic closed lap: constant speed, heading turning by 0.03 rad a point inside ``curves``."""
    s = np.arange(n) * ds
    dpsi = np.zeros(n)
    for a, b in curves:
        dpsi[a:b] = 0.03
    return s, np.cumsum(dpsi), np.full(n, 20.0), n * ds


def test_paper_segments_overlap_and_wrap():
    s, psi, v, length = _lap()
    segs = paper_segments(s, psi, v, closed=True, length=length)
    assert [g.group for g in segs] == ["curve", "straight", "curve", "straight"]
    # each span runs 10 points past the changes on both sides, so neighbours overlap by 20 points
    assert [(g.i_start, g.i_end) for g in segs[:3]] == [(38, 118), (98, 208), (188, 268)]
    last = segs[-1]  # joined across the start/finish line: from the last change to the first, one lap on
    assert last.group == "straight" and last.i_start == 248 and last.i_end == 400 + 58
    assert last.s_end == pytest.approx(length + s[58])
    assert all(g.length > 0 for g in segs)


def test_paper_segments_drop_short_spans_and_open_paths():
    s, psi, v, length = _lap(curves=((50, 51), (200, 260)))  # a one-point kink: its span is < 20 points
    segs = paper_segments(s, psi, v, closed=False, length=s[-1])
    assert all(g.i_end - g.i_start >= 20 for g in segs)
    assert all(0 <= g.i_start < g.i_end <= len(s) - 1 for g in segs)


def test_paper_segments_scale_with_spacing():
    """Counts refer to the authors' 2 m spacing: on a 1 m grid the same lap gives the same spans in metres."""
    s2, psi2, v2, L = _lap()
    s1 = np.arange(800) * 1.0
    psi1 = np.interp(s1, s2, psi2)
    a = paper_segments(s2, psi2, v2, closed=True, length=L)
    b = paper_segments(s1, psi1, np.full(800, 20.0), closed=True, length=L)
    assert [g.group for g in a] == [g.group for g in b]
    assert np.allclose([g.s_start for g in a], [g.s_start for g in b], atol=2.5)


@pytest.mark.parametrize("name, spans", [
    ("monteblanco", [(189, 303), (283, 341), (321, 430), (410, 662), (642, 697), (677, 737), (717, 817),
                     (797, 882), (862, 951), (931, 1189 + 209)]),
    ("modena", [(45, 236), (216, 250), (230, 453), (433, 508), (488, 591), (571, 601), (581, 748), (728, 774),
                (754, 896), (876, 1001 + 65)]),
])
def test_paper_segments_match_the_authors(tumcontrol, name, spans):
    """The spans of the authors' ``track_segmentation.py`` on their own references (5 curves, 5 straights)."""
    ref = load_track(str(tumcontrol / f"reftraj_{name}_edgar.json"))
    segs = paper_segments(ref.s, ref.psi, ref.v, closed=ref.closed, length=ref.length)
    assert [(g.i_start, g.i_end) for g in segs] == spans
    assert [g.group for g in segs] == ["curve", "straight"] * 5


def test_paper_groups_per_point():
    from wmpc_fmi.track.segments import paper_groups

    s, psi, v, length = _lap()
    g = paper_groups(s, psi, v)
    assert g.shape == s.shape and g.dtype == np.int8
    assert g[:49].sum() == 0 and g[49:109].all() and not g[120:190].any()
