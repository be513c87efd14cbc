"""`wmpc mobo recheck`: a run evaluated again under today's evaluation is consistent; a run whose recorded J
differs from what the evaluation now gives (an older evaluation) is reported, with the drift per group."""

import json
from pathlib import Path

import numpy as np
import pytest

from wmpc_fmi.errors import ConfigError
from wmpc_fmi.mobo.config import load_config
from wmpc_fmi.mobo.recheck import recheck
from wmpc_fmi.mobo.run import TRIALS, read_jsonl, run_mobo

QUICK = Path(__file__).resolve().parents[2] / "training" / "mobo_quick.yaml"


@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory):
    mp = pytest.MonkeyPatch()
    mp.setenv("SMOKE_TEST", "1")
    cfg = load_config(QUICK)
    mp.undo()
    run = tmp_path_factory.mktemp("recheck")
    run_mobo(cfg, run, workers=1, progress=False, stop_after=4)
    return cfg, run


def test_same_evaluation_is_consistent(smoke_run):
    cfg, run = smoke_run
    res = recheck(run, cfg, n=3, feasible_only=False)
    assert res["n"] == 3 and res["labels_changed"] == 0 and res["consistent"]
    for r in res["rows"]:
        for g in r["recorded"]:
            np.testing.assert_allclose(r["now"][g], r["recorded"][g], rtol=1e-9)


def test_an_older_evaluation_is_reported(smoke_run, tmp_path):
    cfg, run = smoke_run
    rows = read_jsonl(run / TRIALS)
    for r in rows:  # as if an older evaluation had scored every J 20 % higher
        r["J"] = {g: [1.2 * v for v in j] for g, j in r["J"].items()}
    (tmp_path / TRIALS).write_text("".join(json.dumps(r) + "\n" for r in rows))
    res = recheck(tmp_path, cfg, n=3, feasible_only=False)
    assert not res["consistent"]
    finite = [v for d in res["drift"].values() for v in d.values() if np.isfinite(v)]
    assert finite and all(v == pytest.approx(1 / 1.2 - 1, abs=1e-6) for v in finite)


def test_no_trials_to_check(smoke_run, tmp_path):
    cfg, run = smoke_run
    rows = [{**r, "feasible": False} for r in read_jsonl(run / TRIALS)]
    (tmp_path / TRIALS).write_text("".join(json.dumps(r) + "\n" for r in rows))
    with pytest.raises(ConfigError, match="no feasible trials"):
        recheck(tmp_path, cfg, n=3)
