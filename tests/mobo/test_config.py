"""Bad configuration input gets a clear ConfigError that names the file, field and value."""

import pytest

from wmpc_fmi.errors import ConfigError
from wmpc_fmi.mobo.config import config_from_dict, load_config

BASE = {"tracks": ["oval"], "budget": {"n_initial": 4, "n_iterations": 1, "batch_size": 2}}


def test_quick_and_paper_configs_load(monkeypatch):
    monkeypatch.delenv("SMOKE_TEST", raising=False)
    cfg = load_config("training/mobo_quick.yaml")
    assert cfg.evaluation.tracks == ("tech", "flow") and cfg.budget.batch_size == 5
    paper = load_config("training/mobo_paper.yaml")
    assert paper.budget.total == 50 + 400 * 5
    # the paper's R0, R1 with J0 scaled to this loop (x1.98 curve, x2.37 straight: docs/mobo.md)
    assert paper.optimizer.ref_point == {"curve": (1.0, 0.75), "straight": (0.95, 0.9)}
    assert paper.evaluation.segmentation == "paper" and paper.optimizer.max_train == 300
    short = load_config("training/mobo_paper_short.yaml")
    assert short.evaluation.tracks == paper.evaluation.tracks and (short.bounds == paper.bounds).all()
    assert short.budget.total == 40
    monkeypatch.setenv("SMOKE_TEST", "1")
    smoke = load_config("training/mobo_quick.yaml")
    assert smoke.budget.total < cfg.budget.total and smoke.raw["smoke_test"]


def test_unknown_key():
    with pytest.raises(ConfigError, match=r"unknown key.*budgett"):
        config_from_dict({**BASE, "budgett": {}}, where="x.yaml")
    with pytest.raises(ConfigError, match=r"x.yaml.*budget.n_init"):
        config_from_dict({**BASE, "budget": {"n_init": 3}}, where="x.yaml")
    with pytest.raises(ConfigError, match=r"bounds.q_foo"):
        config_from_dict({**BASE, "bounds": {"q_foo": [1, 2]}}, where="x.yaml")


def test_inverted_bounds():
    with pytest.raises(ConfigError, match=r"x.yaml.*bounds.q_xy=\[20, 5\] is inverted"):
        config_from_dict({**BASE, "bounds": {"q_xy": [20, 5]}}, where="x.yaml")
    with pytest.raises(ConfigError, match=r"leaves the NMPC's range"):
        config_from_dict({**BASE, "bounds": {"r_w": [10, 500]}}, where="x.yaml")


def test_batch_size_zero():
    with pytest.raises(ConfigError, match=r"x.yaml.*budget.batch_size must be >= 1, got 0"):
        config_from_dict({**BASE, "budget": {"batch_size": 0}}, where="x.yaml")
    with pytest.raises(ConfigError, match=r"x.yaml: budget.n_initial = 'ten': must be an integer"):
        config_from_dict({**BASE, "budget": {"n_initial": "ten"}}, where="x.yaml")


def test_other_bad_values(tmp_path):
    with pytest.raises(ConfigError, match="tracks"):
        config_from_dict({"budget": {}}, where="x.yaml")
    with pytest.raises(ConfigError, match="strategy"):
        config_from_dict({**BASE, "strategy": "grid"}, where="x.yaml")
    with pytest.raises(ConfigError, match="optimizer.ref_point: unknown group 'hairpin'"):
        config_from_dict({**BASE, "optimizer": {"ref_point": {"hairpin": [1, 1]}}}, where="x.yaml")
    with pytest.raises(ConfigError, match="max_lat_dev"):
        config_from_dict({**BASE, "evaluation": {"max_lat_dev": -1}}, where="x.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("tracks: [oval\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_config(bad)
    with pytest.raises(ConfigError, match="cannot read"):
        load_config(tmp_path / "missing.yaml")


def test_wrong_types_name_file_field_and_value(tmp_path, capsys):
    from wmpc_fmi.cli import main

    bad = tmp_path / "typo.yaml"
    bad.write_text("tracks: [oval]\nevaluation: {max_lat_dev: two, stop_on_infeasible: 1, max_segments_per_group: x}\n")
    with pytest.raises(ConfigError) as exc:
        load_config(bad)
    msg = str(exc.value)
    assert msg.startswith(f"{bad}: ")
    assert "evaluation.max_lat_dev = 'two': must be a number" in msg
    assert "evaluation.stop_on_infeasible = 1: must be true or false" in msg
    assert "evaluation.max_segments_per_group = 'x': must be an integer or null" in msg
    with pytest.raises(ConfigError, match=r"optimizer.batch_mode = 'fast': must be one of \['believer', 'joint'\]"):
        config_from_dict({**BASE, "optimizer": {"batch_mode": "fast"}}, where="x.yaml")
    with pytest.raises(ConfigError, match=r"optimizer.epsilon = '0.8': must be a number"):
        config_from_dict({**BASE, "optimizer": {"epsilon": "0.8"}}, where="x.yaml")
    assert main(["mobo", "run", "--config", str(bad), "--out", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err
    assert str(bad) in err and "evaluation.max_lat_dev = 'two'" in err
    assert not (tmp_path / "run").exists()  # refused before anything ran


def test_right_types_still_load():
    cfg = config_from_dict({**BASE, "evaluation": {"max_lat_dev": 2, "max_segments_per_group": None},
                            "optimizer": {"batch_mode": "joint", "warm_start": False, "num_restarts": 3}}, where="x")
    assert cfg.evaluation.max_lat_dev == 2 and cfg.optimizer.num_restarts == 3


def test_evaluation_profile_start_and_run_in_are_checked():
    from wmpc_fmi.errors import ConfigError
    from wmpc_fmi.mobo.evaluate import EvalSettings

    assert EvalSettings().profile == "paper" and EvalSettings().start is None  # the profile's start
    with pytest.raises(ConfigError, match="unknown loop profile 'fast'"):
        EvalSettings(profile="fast")
    with pytest.raises(ConfigError, match="evaluation.start='standing'"):
        EvalSettings(start="standing")
    with pytest.raises(ConfigError, match="evaluation.run_in_s=-1"):
        EvalSettings(run_in_s=-1)
