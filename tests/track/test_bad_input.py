"""One clear TrackFormatError per kind of bad input, naming file, field and value."""

import json
import math

import numpy as np
import pytest

from wmpc_fmi.errors import TrackFormatError
from wmpc_fmi.track import load_track, reference_from_path


def _circle(n=60, r=50.0):
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return r * np.cos(t), r * np.sin(t)


def _write_csv(path, x, y, header="# x_m,y_m,w_tr_right_m,w_tr_left_m", widths=True):
    lines = [header]
    for xi, yi in zip(x, y):
        lines.append(f"{xi},{yi},4.0,4.0" if widths else f"{xi},{yi}")
    path.write_text("\n".join(lines) + "\n")
    return path


def _write_json(path, x, y, v=None, repeat=True):
    x, y = list(map(float, x)), list(map(float, y))
    if repeat:
        x, y = x + x[:1], y + y[:1]
    raw = {"pos_x": x, "pos_y": y}
    if v is not None:
        raw["ref_v"] = list(map(float, v))
    path.write_text(json.dumps(raw))
    return path


def _raises(path, *needles):
    with pytest.raises(TrackFormatError) as info:
        load_track(path)
    msg = str(info.value)
    assert str(path) in msg
    for n in needles:
        assert n in msg, msg
    return msg


def test_good_files_load(tmp_path):
    x, y = _circle()
    ref = load_track(_write_csv(tmp_path / "ok.csv", x, y))
    assert ref.length == pytest.approx(2 * math.pi * 50, rel=1e-3)
    assert load_track(_write_json(tmp_path / "reftraj_ok.json", x, y, v=np.full(61, 10.0))).lap_time == pytest.approx(
        ref.length / 10.0, rel=1e-3)


def test_missing_column(tmp_path):
    x, y = _circle()
    _raises(_write_csv(tmp_path / "c.csv", x, y, header="# x_m,w_tr_right_m,w_tr_left_m,other"), "y_m", "missing column")


def test_missing_key(tmp_path):
    p = tmp_path / "reftraj_k.json"
    p.write_text(json.dumps({"pos_x": [1.0, 2.0]}))
    _raises(p, "pos_y", "missing key")


def test_nan_csv(tmp_path):
    x, y = _circle()
    x[5] = np.nan
    _raises(_write_csv(tmp_path / "n.csv", x, y), "line 7", "x_m", "nan")


def test_nan_json(tmp_path):
    x, y = _circle()
    v = np.full(61, 10.0)
    v[3] = np.nan
    p = tmp_path / "reftraj_n.json"
    p.write_text(json.dumps({"pos_x": list(x) + [x[0]], "pos_y": list(y) + [y[0]], "ref_v": [None if math.isnan(q) else q for q in v]}))
    _raises(p, "ref_v", "index 3")


def test_too_few_points(tmp_path):
    x, y = _circle(n=6)
    _raises(_write_csv(tmp_path / "few.csv", x, y), "6 points", "at least 10")


def test_not_closed_csv(tmp_path):
    x, y = _circle(n=60)
    _raises(_write_csv(tmp_path / "open.csv", x[:40], y[:40]), "must be closed", "x_m/y_m")


def test_not_closed_json(tmp_path):
    x, y = _circle(n=60)
    _raises(_write_json(tmp_path / "reftraj_open.json", x[:40], y[:40], repeat=False), "must be closed", "pos_x/pos_y")


def test_duplicate_points(tmp_path):
    x, y = _circle()
    x = np.insert(x, 10, x[10])
    y = np.insert(y, 10, y[10])
    _raises(_write_csv(tmp_path / "dup.csv", x, y), "duplicate consecutive points", "index 10")


def test_curvature_too_tight(tmp_path):
    x, y = _circle(n=40, r=3.0)  # radius 3 m < wheelbase / tan(delta_max) = 4.47 m
    _raises(_write_csv(tmp_path / "tight.csv", x, y, widths=False, header="# x_m,y_m"), "field kappa", "radius 2.9", "can steer")


def test_ref_v_length_mismatch(tmp_path):
    x, y = _circle()
    _raises(_write_json(tmp_path / "reftraj_len.json", x, y, v=np.full(30, 10.0)), "ref_v", "30 values")


def test_negative_speed(tmp_path):
    x, y = _circle()
    v = np.full(61, 10.0)
    v[7] = -1.0
    _raises(_write_json(tmp_path / "reftraj_neg.json", x, y, v=v), "ref_v", "-1.0", "index 7")


def test_not_a_number_and_collects_all(tmp_path):
    x, y = _circle()
    p = _write_csv(tmp_path / "multi.csv", x, y)
    lines = p.read_text().splitlines()
    lines[3] = "abc,1.0,4.0,4.0"
    lines[8] = "1.0,inf,4.0,4.0"
    p.write_text("\n".join(lines) + "\n")
    _raises(p, "line 4", "'abc'", "line 9", "y_m")


def test_unknown_spec_and_format(tmp_path):
    with pytest.raises(TrackFormatError, match="tech"):
        load_track("no_such_track_xyz")
    p = tmp_path / "t.txt"
    p.write_text("x")
    _raises(p, ".txt")


def test_reference_from_path_errors():
    x, y = _circle()
    with pytest.raises(TrackFormatError, match="mine"):
        reference_from_path(x[:5], y[:5], name="mine")


def test_reftraj_without_its_track_file_warns_and_has_no_bounds(tmp_path, caplog):
    """The documented fallback: a reftraj JSON loads without bounds, and says so."""
    x, y = _circle(n=80, r=60.0)
    path = _write_json(tmp_path / "reftraj_lonely_edgar.json", x, y, v=np.full(81, 12.0))
    with caplog.at_level("WARNING", logger="wmpc_fmi.track.io"):
        ref = load_track(path)
    assert ref.left is None and ref.right is None
    (rec,) = [r for r in caplog.records if "track_lonely.json" in r.getMessage()]
    assert str(path) in rec.getMessage() and "no track bounds" in rec.getMessage()
    # with the track file beside it: bounds, no warning
    inner, outer = _circle(n=80, r=55.0), _circle(n=80, r=65.0)
    (tmp_path / "track_lonely.json").write_text(json.dumps({"X_i": list(inner[0]), "Y_i": list(inner[1]),
                                                            "X_o": list(outer[0]), "Y_o": list(outer[1])}))
    path2 = _write_json(tmp_path / "reftraj_lonely.json", x, y, v=np.full(81, 12.0))
    caplog.clear()
    with caplog.at_level("WARNING", logger="wmpc_fmi.track.io"):
        ref = load_track(path2)
    assert ref.left is not None and not caplog.records
    assert np.allclose(np.hypot(*ref.left.T), 55.0)  # anticlockwise circle: the inner bound is on the left
