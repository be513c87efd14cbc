"""Exit codes and messages of the CLI: bad values exit 2 naming option or file and value; a lap that is not
feasible exits 1 and says where and why; every --help states its defaults."""

import argparse
import json
import math

import pytest

from wmpc_fmi.cli import build_parser, main


@pytest.mark.parametrize("argv, needle", [
    (["--duration", "-5"], "--duration -5: must be a finite number of seconds >= 0.02 and <= 36000"),
    (["--duration", "0"], "--duration 0: must be"),
    (["--duration", "nan"], "--duration nan: must be"),
    (["--start-index", "999999"], "--start-index 999999: out of range for track oval (1203 points: 0..1202)"),
    (["--start-index", "-1"], "--start-index -1: must be an integer >= 0"),
    (["--usage-lat", "1.5"], "--usage-lat 1.5: must be a finite number > 0 and <= 1"),
    (["--max-lat-dev", "0"], "--max-lat-dev 0: must be"),
])
def test_lap_bad_values_exit_2(tmp_path, capsys, argv, needle):
    assert main(["lap", "--track", "oval", "--out", str(tmp_path / "o"), *argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith("wmpc lap: error: ") and needle in err and "Traceback" not in err
    assert not (tmp_path / "o" / "summary.json").exists()


def test_lap_within_the_corridor_exits_0_and_says_its_defaults(tmp_path, capsys):
    out = tmp_path / "ok"
    assert main(["lap", "--track", "oval", "--duration", "2", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "expert set (default) 5,1,15,4,300,1000,1000" in text
    assert "speed profile usage lat 0.9 / lon 0.9 (default of the loop profile)" in text
    assert "paper loop (default)" in text
    s = json.loads((out / "summary.json").read_text())
    assert not s["failed"] and s["max_abs_lat_m"] < 2.0
    assert not [f for f in s["findings"] if f["fails"]]  # warnings (a g-g ratio above 1.02) do not fail it


def test_lap_that_leaves_the_corridor_exits_1_and_says_where(tmp_path, capsys):
    """The project's FMU behind a mapping whose steering sign is wrong: the car turns out of the curve."""
    from wmpc_fmi.export.fmu import cached_fmu

    flip = tmp_path / "flip.yaml"
    flip.write_text("inputs: {a: a_req, delta_dot: {name: delta_dot, sign: -1}}\n"
                    "outputs: {x: x, y: y, psi: psi, v_lon: v_lon, v_lat: v_lat, r: r, delta: {name: delta, sign: -1}}\n"
                    "initial: {x: x0, y: y0, psi: psi0, v_lon: v0, v_lat: v_lat0, r: r0, delta: delta0}\n")
    out = tmp_path / "off"
    rc = main(["lap", "--track", "oval", "--start-index", "330", "--duration", "3", "--out", str(out),
               "--plant-fmu", str(cached_fmu()), "--plant-map", str(flip)])
    assert rc == 1
    err = capsys.readouterr().err
    line = next(s for s in err.splitlines() if "left the corridor" in s)
    assert line.startswith("wmpc lap: oval: left the corridor: |lateral| ") and "> 2 m" in line
    assert "at t = " in line and "s = " in line and "(reference point 3" in line and "x = " in line
    s = json.loads((out / "summary.json").read_text())
    assert not s["feasible"] and s["failed"]
    (corr,) = [f for f in s["findings"] if f["kind"] == "corridor"]
    assert corr["fails"]
    w = corr["where"]
    assert corr["value"] > 2.0 and corr["max"] == pytest.approx(s["max_abs_lat_m"])
    assert 0 < w["t_s"] < 3 and 330 <= w["ref_index"] < 600 and math.isfinite(w["x_m"] + w["y_m"])


def test_sil_run_checks_the_track_before_building(tmp_path, capsys, monkeypatch):
    import wmpc_fmi.can.artifacts as artifacts

    def never(*a, **k):
        raise AssertionError("the controller was built before the track was checked")

    monkeypatch.setattr(artifacts, "prepare", never)
    scn = tmp_path / "bad_track.yaml"
    scn.write_text("track: no_such_track_xyz\nduration: 1.0\npolicy: default\ncriteria: none\n")
    assert main(["sil", "run", "--scenario", str(scn), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert f"{scn}: track 'no_such_track_xyz'" in err and "not a built-in" in err
    scn.write_text("track: oval\nstart_index: 999999\nduration: 1.0\npolicy: default\ncriteria: none\n")
    assert main(["sil", "run", "--scenario", str(scn), "--out", str(tmp_path / "o")]) == 2
    assert f"{scn}: start_index 999999: out of range for track oval" in capsys.readouterr().err


def _parsers(parser, prefix="wmpc"):
    yield prefix, parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from _parsers(sub, f"{prefix} {name}")


def test_every_help_states_its_defaults():
    """Every option that has a default says it in --help; those without one say what happens instead."""
    from wmpc_fmi.cli import DefaultsHelpFormatter

    missing = []
    parsers = list(_parsers(build_parser()))
    assert len(parsers) > 20
    for cmd, parser in parsers:
        assert parser.formatter_class is DefaultsHelpFormatter, cmd
        help_text = parser.format_help()
        assert help_text
        for a in parser._actions:
            if not a.option_strings or a.help == argparse.SUPPRESS or isinstance(a, argparse._HelpAction):
                continue
            text = parser.formatter_class(cmd)._get_help_string(a) or ""
            if a.default is not None and a.default is not False and "default" not in text.lower():
                missing.append(f"{cmd} {a.option_strings[-1]}")
            if a.default is None and not a.required and not (a.help and a.help.strip()):
                missing.append(f"{cmd} {a.option_strings[-1]} (no help)")
    assert not missing, missing


@pytest.mark.parametrize("cmd, needles", [
    (["lap"], ["expert set 5,1,15,4,300,1000,1000", "else 0.9 under the paper loop", "(default: 110.0)",
               "(default 2.0"]),
    (["catalog", "certify"], ["usage", "default"]),
    (["sil", "run"], ["shipped", "track_options"]),
    (["rl", "evaluate"], ["shipped", "speed profile"]),
    (["track", "info"], ["full g-g-v"]),
])
def test_help_names_which_set_profile_and_usage(capsys, cmd, needles):
    with pytest.raises(SystemExit) as exc:
        main([*cmd, "--help"])
    assert exc.value.code == 0
    text = " ".join(capsys.readouterr().out.split())
    for n in needles:
        assert n in text, (cmd, n)


@pytest.mark.parametrize("argv, needle", [
    (["catalog", "certify", "c.json", "--track", "oval", "--duration", "inf", "-o", "o.json"], "--duration inf"),
    (["catalog", "compare", "c.json", "--track", "oval", "--duration", "nan"], "--duration nan"),
    (["catalog", "compare", "c.json", "--track", "oval", "--usage-lon", "0"], "--usage-lon 0: must be a finite number > 0"),
    (["rl", "evaluate", "--policy", "p.zip", "--track", "oval", "--duration", "-5"], "--duration -5"),
    (["rl", "evaluate", "--policy", "p.zip", "--track", "oval", "--start-index", "-2"], "--start-index -2"),
])
def test_other_commands_refuse_bad_durations_before_work(tmp_path, capsys, monkeypatch, argv, needle):
    monkeypatch.chdir(tmp_path)  # empty files: the value is refused before any file is read
    (tmp_path / "c.json").write_text("")
    (tmp_path / "p.zip").write_text("")
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert needle in err and "Traceback" not in err
