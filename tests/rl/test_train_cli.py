"""Training (SMOKE_TEST budget), config validation, resume, and the ``wmpc rl`` commands."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from wmpc_fmi.cli import main
from wmpc_fmi.errors import ConfigError
from wmpc_fmi.rl.config import config_from_dict, load_config

TRAINING = Path(__file__).resolve().parents[2] / "training"


@pytest.mark.parametrize("name", ["rl_paper.yaml", "rl_quick.yaml"])
def test_configs_load(name):
    cfg = load_config(TRAINING / name, smoke=False)
    assert cfg.ppo.gamma == 0.8 and cfg.ppo.gae_lambda == 0.98 and cfg.ppo.ent_coef == 0.006
    assert cfg.ppo.lr_initial == 0.005 and cfg.ppo.lr_final == 0.0001 and cfg.ppo.lr_decay == 0.4
    smoke = load_config(TRAINING / name, smoke=True)
    assert smoke.total_timesteps < 100 and smoke.ppo.net_arch == (16, 16)


def test_paper_config_has_the_paper_numbers():
    cfg = load_config(TRAINING / "rl_paper.yaml", smoke=False)
    p = cfg.ppo
    assert (p.n_steps, p.batch_size, p.n_epochs, p.clip_range, p.net_arch) == (512, 4096, 5, 0.2, (128, 256, 128))
    assert (cfg.n_envs, cfg.total_timesteps, cfg.env.episode_length) == (16, 1_500_000, 128)
    assert cfg.env.switching_time == 1.6 and cfg.env.max_lat_dev == 2.0


def test_config_errors_collected():
    with pytest.raises(ConfigError) as err:
        config_from_dict({"n_envs": 0, "bogus": 1, "ppo": {"gamma": 2.0, "net_arch": "big"},
                          "env": {"reward": {"sigma_vel": -1}}}, source="x.yaml", smoke=False)
    msg = str(err.value)
    for part in ("unknown key 'bogus'", "gamma=2.0", "net_arch", "sigma_vel", "n_envs=0"):
        assert part in msg, part


def test_batch_larger_than_rollout(tmp_path):
    from wmpc_fmi.rl.train import train

    cfg = config_from_dict({"n_envs": 1, "ppo": {"n_steps": 8, "batch_size": 16}}, smoke=False)
    with pytest.raises(ConfigError, match="exceeds one rollout"):
        train(cfg, tmp_path)


def test_smoke_training_and_resume(tmp_path, monkeypatch):
    monkeypatch.setenv("SMOKE_TEST", "1")
    out = tmp_path / "run"
    assert main(["rl", "train", "--config", str(TRAINING / "rl_quick.yaml"), "--out", str(out), "--no-progress"]) == 0
    for name in ("final_model.zip", "progress.csv", "summary.json", "config.yaml", "best/best_model.zip",
                 "reward_curve.png"):
        assert (out / name).exists(), name
    assert list((out / "checkpoints").glob("rl_model_*_steps.zip"))
    s = json.loads((out / "summary.json").read_text())
    assert s["num_timesteps"] >= 48
    # a row past the last checkpoint (steps trained after it, then lost with the process) leaves the curve
    with (out / "progress.csv").open("a") as fh:
        fh.write("999999" + ",0" * 8 + "\n")
    # resume on another track up to a higher target
    assert main(["rl", "train", "--config", str(TRAINING / "rl_quick.yaml"), "--out", str(out), "--resume",
                 "--tracks", "flow", "--steps", "72", "--no-progress"]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["num_timesteps"] >= 72 and s["tracks"] == ["flow"] and s["resumed_from"]
    steps = [int(r.split(",")[0]) for r in (out / "progress.csv").read_text().splitlines()[1:]]
    assert steps == sorted(steps) and max(steps) == s["num_timesteps"], steps


def test_resume_without_checkpoint(tmp_path, monkeypatch):
    monkeypatch.setenv("SMOKE_TEST", "1")
    rc = main(["rl", "train", "--config", str(TRAINING / "rl_quick.yaml"), "--out", str(tmp_path), "--resume",
               "--no-progress"])
    assert rc == 2


def test_cli_export_and_bench(tiny_model, small_catalog, tmp_path, capsys):
    cat = small_catalog.save(tmp_path / "cat.json")
    assert main(["rl", "export-onnx", str(tiny_model), "-o", str(tmp_path / "p.onnx"), "--catalog", str(cat)]) == 0
    assert (tmp_path / "p.onnx").is_file()
    assert main(["rl", "bench", "--steps", "3", "--tracks", "oval", "--catalog", str(cat)]) == 0
    out = capsys.readouterr().out
    assert "sim_steps_per_s" in out


def test_cli_export_mismatch(tiny_model, small_catalog, tmp_path):
    cat = small_catalog.subset([0, 1]).save(tmp_path / "cat2.json")
    assert main(["rl", "export-onnx", str(tiny_model), "-o", str(tmp_path / "p.onnx"), "--catalog", str(cat)]) == 2


def test_interrupt_saves_the_model(tmp_path, monkeypatch):
    """Ctrl-C during training ends the run with the model so far saved and the summary marked."""
    from wmpc_fmi.rl.train import train

    monkeypatch.setenv("SMOKE_TEST", "1")
    cfg = load_config(TRAINING / "rl_quick.yaml", eval_every=0)

    def stop(step):
        raise KeyboardInterrupt

    res = train(cfg, tmp_path, progress_bar=False, listeners=[stop])
    assert res.interrupted and res.num_timesteps == 24
    assert (tmp_path / "final_model.zip").is_file()
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["interrupted"] is True and s["num_timesteps"] == 24


def test_terminations_are_recorded(tmp_path, monkeypatch):
    """Episodes that leave the corridor are counted and located in terminations.csv."""
    import csv
    import dataclasses

    from wmpc_fmi.rl.train import train

    monkeypatch.setenv("SMOKE_TEST", "1")
    cfg = load_config(TRAINING / "rl_quick.yaml", eval_every=0)
    cfg = dataclasses.replace(cfg, env=dataclasses.replace(cfg.env, max_lat_dev=0.002))
    train(cfg, tmp_path, progress_bar=False)
    with (tmp_path / "terminations.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert rows and all(float(r["max_abs_lat"]) > 0.002 and r["track"] == "oval" for r in rows)
    with (tmp_path / "progress.csv").open() as fh:
        prog = list(csv.DictReader(fh))
    assert int(prog[-1]["terminations"]) == len(rows)


def test_sigterm_saves_the_model_and_handlers_are_restored(tmp_path, monkeypatch):
    """SIGTERM (a scheduler's stop; background jobs ignore SIGINT) ends training like Ctrl-C, with the model
    saved; the signal handlers are the caller's again afterwards."""
    import os
    import signal

    from wmpc_fmi.rl.train import train

    monkeypatch.setenv("SMOKE_TEST", "1")
    cfg = load_config(TRAINING / "rl_quick.yaml", eval_every=0)
    before = signal.getsignal(signal.SIGTERM)

    def stop(step):
        os.kill(os.getpid(), signal.SIGTERM)

    res = train(cfg, tmp_path, progress_bar=False, listeners=[stop])
    assert res.interrupted and (tmp_path / "final_model.zip").is_file()
    assert signal.getsignal(signal.SIGTERM) is before
