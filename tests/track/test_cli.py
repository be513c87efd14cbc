import json

import pytest

from wmpc_fmi.cli import main


def test_list(capsys):
    assert main(["track", "list"]) == 0
    out = capsys.readouterr().out
    for name in ("tech", "flow", "oval"):
        assert name in out


def test_info_builtin(capsys):
    assert main(["track", "info", "oval"]) == 0
    out = capsys.readouterr().out
    for key in ("name", "length_m", "n_points", "lap_time_s", "v_min_mps", "v_max_mps", "curve=", "straight="):
        assert key in out


def test_info_json_reftraj(capsys, tumcontrol):
    path = tumcontrol / "reftraj_monteblanco_edgar.json"
    assert main(["track", "info", str(path), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["lap_time_s"] == pytest.approx(107.84, abs=0.05)  # the speed the file carries
    assert d["n_points"] == 1189 and d["segments"]["curve"] >= 2
    assert main(["track", "info", str(path), "--json", "--regenerate-speed"]) == 0
    assert json.loads(capsys.readouterr().out)["lap_time_s"] < d["lap_time_s"]


def test_plot(tmp_path, capsys):
    out = tmp_path / "oval.png"
    assert main(["track", "plot", "oval", "-o", str(out)]) == 0
    assert out.stat().st_size > 10_000 and out.read_bytes()[:4] == b"\x89PNG"


def test_bad_track(capsys):
    assert main(["track", "info", "no_such_track_xyz"]) == 2
    assert "no_such_track_xyz" in capsys.readouterr().err
