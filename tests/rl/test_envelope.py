"""wmpc catalog envelope: the bisection finds a boundary, the run resumes from its cells, the record is additive."""

import json

import numpy as np
import pytest

from wmpc_fmi.cli import main
from wmpc_fmi.errors import ConfigError
from wmpc_fmi.rl import envelope as envmod
from wmpc_fmi.rl.envelope import EnvelopeOptions, EnvelopeRun, Factor, store_in_catalog


@pytest.fixture()
def tiny_factor(monkeypatch):
    monkeypatch.setitem(envmod.FACTORS, "delay_s", Factor("delay_s", 0.0, (0.1, 0.8), 0.35, "s"))


def test_envelope_bisects_resumes_and_stores(tmp_path, small_catalog, tiny_factor):
    opts = EnvelopeOptions(tracks=("oval",), sets=(0,), factors=("delay_s",), duration=8.0, starts=2, run_in_s=1.0)
    run = EnvelopeRun(small_catalog, opts, tmp_path / "env", progress=False)
    env = run.run()
    b = env["boundaries"]["delay_s"]
    assert b["holds_to"] == 0.1 and b["fails_at"] == pytest.approx(0.45)  # 0.8 fails, the bisection's 0.45 too
    assert [lv["value"] for lv in b["levels"]] == [0.1, 0.8, 0.45] and b["first_departures"]
    dep = b["first_departures"][0]["departure"]
    assert dep["t_s"] > 0 and dep["side"] in ("left", "right")
    rows = [json.loads(line) for line in (tmp_path / "env" / "cells.jsonl").read_text().splitlines()]
    assert any("vs_nominal" in r for r in rows)
    assert (tmp_path / "env" / "envelope.md").is_file() and (tmp_path / "env" / "envelope_boundaries.png").is_file()
    again = EnvelopeRun(small_catalog, opts, tmp_path / "env", progress=False)
    assert again.run()["summary"] == env["summary"] and again._driven == 0  # all from cells.jsonl
    import dataclasses

    for change, field in (({"run_in_s": 0.5}, "run_in_s"), ({"estimate_friction": True}, "estimate_friction")):
        with pytest.raises(ConfigError, match=f"driven under other settings.*{field}"):
            EnvelopeRun(small_catalog, dataclasses.replace(opts, **change), tmp_path / "env", progress=False)
    cat = store_in_catalog(small_catalog, env)
    assert cat.provenance["certification"]["envelope"]["summary"]["delay_s"]["holds_to"] == 0.1
    assert np.array_equal(cat.theta, small_catalog.theta) and cat.content_hash == small_catalog.content_hash
    rec = cat.provenance["certification"]["envelope"]
    assert set(rec["set_hashes"]) == {"0"} and rec["envelope_version"] == envmod.ENVELOPE_VERSION
    assert set(rec["evaluation_version"]["tracks"]) == {"oval"} and rec["policy_sha256"] is None
    from wmpc_fmi.pipeline.verify import verify

    cat.save(tmp_path / "cat.json")
    checks = verify(tmp_path / "cat.json", require_envelope=True)  # what wmpc verify checks of it
    assert next(c for c in checks if c.name == "certification envelope").ok is True


def test_envelope_options_refuse_bad_values(small_catalog, tmp_path):
    with pytest.raises(ConfigError, match="factors"):
        EnvelopeOptions(factors=("friction",))
    with pytest.raises(ConfigError, match="not in the catalog"):
        EnvelopeRun(small_catalog, EnvelopeOptions(tracks=("oval",), sets=(9,)), tmp_path)
    assert main(["catalog", "envelope", "--track", "oval", "--duration", "-1", "--out", str(tmp_path)]) == 2


def test_combine_takes_the_boundary_nearest_the_model():
    from wmpc_fmi.rl.envelope import combine

    def env(mu, delay):
        return {"summary": {"mu_scale": {"holds_to": mu[0], "fails_at": mu[1]},
                            "delay_s": {"holds_to": delay[0], "fails_at": delay[1]}},
                "options": {"tracks": ["x"]}, "catalog_hash": "h", "corners": [], "nominal_failures": []}

    c = combine({"a": env((0.7, 0.65), (0.1, 0.11)), "b": env((0.8, 0.75), (0.15, None))})
    assert c["summary"]["mu_scale"] == {"holds_to": 0.8, "fails_at": 0.75, "decided_by": ["b"]}
    assert c["summary"]["delay_s"] == {"holds_to": 0.1, "fails_at": 0.11, "decided_by": ["a"]}


def test_cells_of_an_older_friction_estimator_are_not_resumed(tmp_path, small_catalog):
    """With the estimate on, the estimator's version is part of a folder's identity (``friction_estimator``)."""
    from wmpc_fmi.mpc.assumptions import FRICTION_ESTIMATOR_VERSION

    opts = EnvelopeOptions(tracks=("oval",), sets=(0,), duration=8.0, starts=2, estimate_friction=True)
    run = EnvelopeRun(small_catalog, opts, tmp_path / "env", progress=False)
    assert run.cells_identity()["friction_estimator"] == FRICTION_ESTIMATOR_VERSION
    f = tmp_path / "env" / "cells_identity.json"
    old = json.loads(f.read_text())
    del old["friction_estimator"]  # a folder driven before the version was recorded
    f.write_text(json.dumps(old))
    with pytest.raises(ConfigError, match=f"friction_estimator None -> {FRICTION_ESTIMATOR_VERSION}"):
        EnvelopeRun(small_catalog, opts, tmp_path / "env", progress=False)
    plain = EnvelopeRun(small_catalog, EnvelopeOptions(tracks=("oval",), sets=(0,), duration=8.0, starts=2),
                        tmp_path / "plain", progress=False)
    assert "friction_estimator" not in plain.cells_identity()  # without the estimate older folders still resume


def test_default_sets_are_the_catalogs_first_middle_and_last():
    from wmpc_fmi.errors import ConfigError
    from wmpc_fmi.rl.envelope import default_sets

    assert default_sets(17) == (0, 8, 16) and default_sets(22) == (0, 11, 21)
    assert default_sets(2) == (0, 1) and default_sets(1) == (0,)
    with pytest.raises(ConfigError, match="no sets"):
        default_sets(0)
