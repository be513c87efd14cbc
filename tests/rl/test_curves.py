"""Learning curves: budgets read from the run records (a resumed PPO clock added up), one figure and JSON."""

import json

import pytest

from wmpc_fmi.errors import ConfigError
from wmpc_fmi.rl.curves import fqi_budget, learning_curves, ppo_budget


def _ppo_run(tmp_path):
    run = tmp_path / "ppo"
    run.mkdir()
    rows = [(8192, 100.0), (16384, 200.0), (24576, 50.0), (32768, 150.0)]  # resumed after 16384: clock restarts
    (run / "progress.csv").write_text("num_timesteps,wall_s\n" + "".join(f"{n},{w}\n" for n, w in rows))
    return run


def test_budgets_and_figure(tmp_path):
    ppo = _ppo_run(tmp_path)
    assert ppo_budget(ppo, 16384) == {"intervals": 16384, "wall_s": 200.0}
    assert ppo_budget(ppo, 30000)["wall_s"] == pytest.approx(200.0 + 150.0)
    fq = tmp_path / "fqi"
    fq.mkdir()
    (fq / "fqi.json").write_text(json.dumps({"intervals_driven": 2200, "wall_s": 90.0, "states": 100}))
    assert fqi_budget(fq) == {"intervals": 2200, "wall_s": 90.0, "states": 100}
    pol = lambda v: {"exclusive_hv_pct": v, "dominated": False}  # noqa: E731
    summary = tmp_path / "summary.json"
    summary.write_text(json.dumps({"track": "oval", "catalog_size": 4, "catalog_hash": "ab" * 32, "duration_s": 10.0,
                                   "policies": {"q": pol(3.0), "p": pol(1.0), "rule": pol(2.0), "untrained": pol(0.5)}}))
    res = learning_curves(summary, {"q": fq}, {"p": (ppo, 16384)}, tmp_path / "fig.png")
    assert (tmp_path / "fig.png").stat().st_size > 10_000 and (tmp_path / "fig.json").is_file()
    assert {p["policy"]: p["exclusive_hv_pct"] for p in res["points"]} == {"q": 3.0, "p": 1.0}
    assert res["rule_pct"] == 2.0
    with pytest.raises(ConfigError, match="no policy 'x'"):
        learning_curves(summary, {"x": fq}, {}, tmp_path / "f2.png")
    with pytest.raises(ConfigError, match="no fqi.json"):
        fqi_budget(tmp_path)
