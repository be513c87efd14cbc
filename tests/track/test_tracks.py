import json
import math

import numpy as np
import pytest

from wmpc_fmi.track import Reference, list_builtin, load_track, reference_from_path, segment_lap, velocity_profile
from wmpc_fmi.track.geometry import self_intersections
from wmpc_fmi.track.segments import merge_wrap
from wmpc_fmi.vehicle import load_vehicle_params

VEH = load_vehicle_params()
RACETRACK_DB = ["BrandsHatch", "Budapest", "Catalunya", "Hockenheim", "Melbourne", "Montreal", "MoscowRaceway",
                "Norisring", "Nuerburgring", "Oschersleben", "Sochi", "Spielberg", "Zandvoort"]


def _check_reference(ref: Reference) -> None:
    assert ref.s[0] == 0 and np.all(np.diff(ref.s) > 0)
    assert ref.length > ref.s[-1]
    for arr in (ref.x, ref.y, ref.psi, ref.kappa, ref.v, ref.a, ref.yaw_rate):
        assert arr.shape == ref.s.shape and np.all(np.isfinite(arr))
    assert np.max(np.abs(np.diff(ref.psi))) < 0.5  # unwrapped
    assert set(np.unique(ref.group)) == {0, 1}
    groups = {seg.group for seg in ref.segments}
    assert groups == {"curve", "straight"}
    assert ref.segments[0].i_start == 0 and ref.segments[-1].i_end == ref.n_points
    for a, b in zip(ref.segments, ref.segments[1:]):
        assert a.i_end == b.i_start and a.group != b.group
    for seg in ref.segments:
        assert np.all(ref.group[seg.i_start:seg.i_end] == (seg.group == "curve"))
    assert math.isfinite(ref.lap_time) and ref.lap_time > 0
    np.testing.assert_allclose(ref.yaw_rate, ref.kappa * ref.v)


@pytest.mark.parametrize("name", list_builtin())
def test_builtin_tracks(name):
    ref = load_track(name)
    _check_reference(ref)
    assert ref.closed and ref.source == f"builtin:{name}"
    assert np.min(1 / np.abs(ref.kappa).max()) >= 15.0
    assert self_intersections(np.asarray(ref.x), np.asarray(ref.y), closed=True) == []
    # closes smoothly: the closing piece is like the others and the heading turns by one full lap
    gap = math.hypot(ref.x[0] - ref.x[-1], ref.y[0] - ref.y[-1])
    assert gap == pytest.approx(ref.length - ref.s[-1], rel=1e-3)
    dpsi = ref.psi[0] + 2 * math.pi - ref.psi[-1]
    assert abs(dpsi) < 0.01
    assert abs(ref.kappa[0] - ref.kappa[-1]) <= 1.01 * np.max(np.abs(np.diff(ref.kappa)))  # continuous
    d = ref.to_dict()
    assert d["segments"]["curve"] >= 2 and d["segments"]["straight"] >= 2


def test_builtin_lengths():
    lengths = {n: load_track(n).length for n in list_builtin()}
    assert lengths["tech"] == pytest.approx(2400, rel=0.05)
    assert lengths["flow"] == pytest.approx(2000, rel=0.05)
    assert lengths["oval"] == pytest.approx(1200, rel=0.05)


def test_builtin_cached():
    ref = load_track("tech")
    assert load_track("tech") is ref
    with pytest.raises(ValueError):
        ref.v[0] = 1.0  # shared cached arrays are read-only


@pytest.mark.parametrize("name", RACETRACK_DB)
def test_racetrack_database(racetrack_db, name):
    for folder in ("tracks", "racelines"):
        path = racetrack_db / folder / f"{name}.csv"
        if not path.is_file():
            pytest.skip(f"{path} missing")
        ref = load_track(path)
        _check_reference(ref)
        assert ref.closed
        assert np.all(np.diff(ref.s) == pytest.approx(1.0, abs=0.05))
        if folder == "tracks":
            assert ref.left is not None and ref.right is not None
            # left bound lies left of the path: cross product of heading and offset is positive
            c = np.cos(ref.psi[0]) * (ref.left[0, 1] - ref.y[0]) - np.sin(ref.psi[0]) * (ref.left[0, 0] - ref.x[0])
            assert c > 0


@pytest.mark.parametrize("track", ["monteblanco", "modena"])
def test_reftraj_uses_file_speed(tumcontrol, track):
    path = tumcontrol / f"reftraj_{track}_edgar.json"
    raw = json.loads(path.read_text())
    x, y, v = (np.asarray(raw[k], float) for k in ("pos_x", "pos_y", "ref_v"))
    # independent lap time: the file repeats its first point at the end, so the pieces close the lap
    ds = np.hypot(np.diff(x), np.diff(y))
    expected = float(np.sum(2 * ds / (v[:-1] + v[1:])))
    ref = load_track(path)
    _check_reference(ref)
    assert ref.n_points == len(x) - 1
    changed = np.flatnonzero(ref.v != v[:-1])
    if track == "modena":  # the file drops 10 m/s at its seam: its last points brake into it (brake_into_seam)
        assert 0 < len(changed) < 100 and changed.min() == ref.n_points - len(changed)
        assert np.all(ref.v[changed] < v[:-1][changed])
        assert expected < ref.lap_time < 1.01 * expected
    else:
        assert len(changed) == 0
        assert ref.lap_time == pytest.approx(expected, rel=1e-9)
    np.testing.assert_array_equal(ref.x, x[:-1])
    assert ref.length == pytest.approx(ds.sum(), rel=1e-9)
    assert ref.left is not None and ref.right is not None
    # heading from the geometry agrees with the authors' ref_yaw
    yaw = np.asarray(raw["ref_yaw"], float)[:-1]
    assert np.max(np.abs(np.angle(np.exp(1j * (ref.psi - yaw))))) < 0.01
    # regenerated: faster than the authors' speed, which is information, not a target
    fast = load_track(path, regenerate_speed=True)
    assert fast.lap_time < ref.lap_time
    assert 1.0 < float(np.sqrt(np.mean((fast.v - ref.v) ** 2))) < 4.0


def _assert_within_limits(s, kappa, v, a, vehicle, usage_lat=1.0):
    assert np.all(v <= vehicle.limits.v_max + 1e-9)
    assert np.all(v > 0)
    assert np.all(v ** 2 * np.abs(kappa) <= usage_lat * vehicle.ggv.ay_max_at(v) * (1 + 1e-6))
    assert np.all(a <= vehicle.ggv.ax_max_at(v) * 1.02 + 1e-6)
    assert np.all(a >= vehicle.ggv.ax_min_at(v) * 1.02 - 1e-6)


@pytest.mark.parametrize("name", list_builtin())
def test_velocity_profile_limits(name):
    ref = load_track(name)
    _assert_within_limits(ref.s, ref.kappa, ref.v, ref.a, VEH)
    assert ref.v.max() == pytest.approx(VEH.limits.v_max)
    # closed lap: the step from the last point back to the first is within the limits too
    v_end, v0 = ref.v[-1], ref.v[0]
    ds_close = ref.length - ref.s[-1]
    assert (v0 ** 2 - v_end ** 2) / (2 * ds_close) <= VEH.ggv.ax_max_at(v_end) + 1e-6
    assert (v0 ** 2 - v_end ** 2) / (2 * ds_close) >= VEH.ggv.ax_min_at(v_end) - 1e-6


def test_velocity_profile_usage():
    ref = load_track("tech")
    v, a = velocity_profile(ref.s, ref.kappa, VEH, closed=True, length=ref.length)
    np.testing.assert_allclose(v, ref.v)
    v2, a2 = velocity_profile(ref.s, ref.kappa, VEH, closed=True, usage_lat=0.8, usage_lon=0.8, v_max=30.0)
    _assert_within_limits(ref.s, ref.kappa, v2, a2, VEH, usage_lat=0.8)
    assert v2.max() <= 30.0 + 1e-9 and np.all(v2 <= v + 1e-9)
    assert load_track("tech", usage_lat=0.8).lap_time > ref.lap_time


def test_velocity_profile_open_path():
    s = np.arange(0.0, 500.0, 1.0)
    kappa = np.where((s > 200) & (s < 260), 1 / 30.0, 0.0)
    v, a = velocity_profile(s, kappa, VEH, closed=False)
    _assert_within_limits(s, kappa, v, a, VEH)
    assert v[230] == pytest.approx(math.sqrt(5.886 * 30.0), rel=1e-3)


def test_segment_lap_hysteresis_and_min_length():
    s = np.arange(0.0, 1000.0, 1.0)
    kappa = np.zeros_like(s)
    kappa[100:300] = 0.02
    kappa[500:510] = 0.05  # 10 m blip: shorter than min_length, merged away
    kappa[700:900] = -0.02
    group, segs = segment_lap(s, kappa, closed=True, length=1000.0)
    assert [g.group for g in segs] == ["straight", "curve", "straight", "curve", "straight"]
    assert all(g.length >= 40 for g in segs[1:-1])
    merged = merge_wrap(segs, len(s), 1000.0)
    assert len(merged) == 4 and merged[-1].i_end == len(s) + segs[0].i_end
    assert merged[-1].s_end == pytest.approx(1000.0 + segs[0].s_end)


def test_reference_from_path_circle():
    t = np.linspace(0, 2 * np.pi, 200, endpoint=False)
    ref = reference_from_path(100 * np.cos(t), 100 * np.sin(t), name="circle", ds=2.0)
    assert ref.length == pytest.approx(2 * np.pi * 100, rel=1e-4)
    np.testing.assert_allclose(ref.kappa, 0.01, rtol=1e-3)
    np.testing.assert_allclose(ref.v, math.sqrt(5.886 * 100), rtol=1e-3)


def test_brake_into_seam_continues_the_laps_braking():
    """A lap whose end is faster than its start allows brakes into the seam at the start's deceleration; the
    start is untouched; a lap without a jump is unchanged."""
    from wmpc_fmi.track.velocity import brake_into_seam

    n = 200
    ds = np.full(n, 2.0)
    v = np.full(n, 37.5)
    v[:50] = np.sqrt(np.maximum(28.0 ** 2 - 2 * 2.5 * 2.0 * np.arange(50), 1.0))  # the start brakes at 2.5 m/s^2
    out, changed, decel = brake_into_seam(v, ds)
    assert decel == pytest.approx(2.5, rel=1e-3) and changed > 0
    np.testing.assert_array_equal(out[:100], v[:100])
    assert changed == 62  # (37.5^2 - 28^2) / (2 * 2.5) = 124 m at 2 m a point
    lim = np.sqrt(np.roll(out, -1) ** 2 + 2 * decel * ds)
    assert np.all(out[n - changed:] <= lim[n - changed:] + 1e-9)
    assert out[-1] == pytest.approx(np.sqrt(28.0 ** 2 + 2 * 2.5 * 2.0), rel=1e-6)
    flat = np.full(n, 30.0)
    assert brake_into_seam(flat, ds)[1] == 0


def test_modena_seam_no_longer_stops_a_full_lap():
    """The authors' Modena file drops 10 m/s at its seam; loaded, its last points brake into it, so a set that
    left MOBO's g-g limit there from a mid-lap start (set 4, start 7 of 9: 1.09 after 16 s) completes the lap."""
    from wmpc_fmi.mobo.certify import nominal_laps, start_index
    from wmpc_fmi.mpc.catalog import Catalog
    from wmpc_fmi.track import shared_tracks

    if "modena" not in shared_tracks():
        pytest.skip("needs ../shared/data")
    ref = load_track("modena")
    assert abs(ref.v[-1] - ref.v[0]) < 0.6 and np.all(np.abs(np.diff(ref.v)) < 0.6)
    cat = Catalog.load("src/wmpc_fmi/data/catalog_default.json")
    row = nominal_laps(cat.theta[4:5], "modena", duration=None, start=(7, 9), start_mode="consistent")[0]
    assert start_index(ref, 7, 9) > 0 and row["feasible"], row
