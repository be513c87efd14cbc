"""`wmpc verify`: the shipped artefacts belong together; a policy of another catalog, a catalog whose run
no longer rechecks, one scored under another evaluation version and a changed trial file are each named."""

import json
from pathlib import Path

import pytest

from wmpc_fmi.cli import main
from wmpc_fmi.mobo.config import load_config
from wmpc_fmi.mobo.reduce import ReduceOptions, reduce_run
from wmpc_fmi.mobo.run import TRIALS, read_jsonl, run_mobo
from wmpc_fmi.mpc.catalog import Catalog
from wmpc_fmi.pipeline.verify import VerifyError, verify

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "src" / "wmpc_fmi" / "data"


def test_the_shipped_artefacts_belong_together(monkeypatch, capsys):
    monkeypatch.chdir(ROOT)  # the shipped catalog's run folder (runs/mobo_paper) is relative to the repository
    assert main(["verify"]) == 0
    out = capsys.readouterr().out
    assert "ok   catalog run: runs/mobo_paper/trials.jsonl: sha256 as recorded" in out
    assert "ok   policy" in out and "policy.onnx" in out and "rule_default.json" in out


def test_a_policy_of_another_catalog_fails(tmp_path, capsys):
    shipped = Catalog.load(DATA / "catalog_default.json")
    other = Catalog(shipped.theta[::-1].copy(), 0).save(tmp_path / "other.json")
    with pytest.raises(VerifyError) as err:
        verify(other, policies=[DATA / "policy.onnx"])
    assert err.value.check == f"policy {DATA / 'policy.onnx'}" and "trained for catalog 2ef896fc462d" in str(err.value)
    assert main(["verify", "--catalog", str(other), "--policy", str(DATA / "rule_default.json")]) == 1
    assert "FAIL policy" in capsys.readouterr().out


@pytest.fixture(scope="module")
def smoke_catalog(tmp_path_factory):
    """A MOBO smoke run (4 evaluations) of training/mobo_quick.yaml and its catalog."""
    mp = pytest.MonkeyPatch()
    mp.setenv("SMOKE_TEST", "1")
    cfg = load_config(ROOT / "training" / "mobo_quick.yaml")
    mp.undo()
    run = tmp_path_factory.mktemp("verify") / "run"
    run_mobo(cfg, run, workers=1, progress=False, stop_after=4)
    if not any(r["feasible"] for r in read_jsonl(run / TRIALS)):
        pytest.skip("the smoke run has no feasible trial")
    cat, _ = reduce_run(run, ReduceOptions(per_group=2))
    return run, cat


def test_a_fresh_catalog_and_its_run_recheck(smoke_catalog, tmp_path):
    run, cat = smoke_catalog
    names = [c.name for c in verify(cat.save(tmp_path / "c.json"), root="/", recheck=2) if c.ok]
    assert names == ["catalog", "catalog evaluation version", "catalog run", "catalog run rechecks"]


def test_a_catalog_whose_run_no_longer_rechecks_fails(smoke_catalog, tmp_path):
    run, _ = smoke_catalog
    old = tmp_path / "run"
    old.mkdir()
    rows = read_jsonl(run / TRIALS)
    for r in rows:  # as if a code change (no version bump) had scored every J 20 % higher back then
        r["J"] = {g: [1.2 * v for v in j] for g, j in r["J"].items()}
    (old / TRIALS).write_text("".join(json.dumps(r) + "\n" for r in rows))
    for f in ("config.yaml", "summary.json"):
        (old / f).write_text((run / f).read_text())
    cat, _ = reduce_run(old, ReduceOptions(per_group=2))
    path = cat.save(tmp_path / "old.json")
    assert verify(path, root="/")  # without laps the records agree
    with pytest.raises(VerifyError, match="evaluated again differ from the recorded J") as err:
        verify(path, root="/", recheck=2)
    assert err.value.check == "catalog run rechecks"


def test_another_evaluation_version_or_a_changed_trial_file_fails(smoke_catalog, tmp_path):
    run, cat = smoke_catalog
    d = json.loads(json.dumps(cat.to_dict()))
    d["provenance"]["evaluation_version"] = {**d["provenance"]["evaluation_version"], "profile_digest": "0" * 64}
    (tmp_path / "v.json").write_text(json.dumps(d))
    with pytest.raises(VerifyError, match="profile_digest: recorded 0000") as err:
        verify(tmp_path / "v.json", root="/")
    assert err.value.check == "catalog evaluation version"
    d = json.loads(json.dumps(cat.to_dict()))
    d["provenance"]["trials_sha256"] = "f" * 64
    (tmp_path / "t.json").write_text(json.dumps(d))
    with pytest.raises(VerifyError, match="the trial file changed since") as err:
        verify(tmp_path / "t.json", root="/")
    assert err.value.check == "catalog run"


R3 = ROOT / "runs" / "pipeline_paper_r3" / "certify" / "catalog_envelope.json"


def _edited(tmp_path, edit, name="cat.json"):
    raw = json.loads(R3.read_text())
    edit(raw)
    out = tmp_path / name
    out.write_text(json.dumps(raw))
    return out


def test_the_envelope_is_checked_against_the_catalog_it_was_measured_on(tmp_path, capsys):
    """The rebuilt catalog's envelope (runs/envelope_r3) passes; a changed set it names, another method version,
    another evaluation and a missing envelope are each named (the last only when it is required)."""
    checks = verify(R3, require_envelope=True)
    env = next(c for c in checks if c.name == "certification envelope")
    assert env.ok is True and "sets [0, 8, 16] and the policy" in env.detail

    def other_set(raw):  # set 8's weights changed after the envelope was measured
        raw["sets"][8]["theta"][0] += 0.5
        raw.pop("content_hash", None)

    def version(raw):
        raw["provenance"]["certification"]["envelope"]["envelope_version"] = 0

    def evaluation(raw):
        raw["provenance"]["certification"]["envelope"]["evaluation_version"]["tracks"]["modena"] = "0" * 64

    def absent(raw):
        raw["provenance"]["certification"].pop("envelope")

    for edit, message in ((other_set, "set 8 was measured with θ hash"), (version, "envelope version 0"),
                          (evaluation, "track modena: recorded reference 000000000000")):
        with pytest.raises(VerifyError) as err:
            verify(_edited(tmp_path, edit))
        assert err.value.check == "certification envelope" and message in str(err.value)
    bare = _edited(tmp_path, absent, "bare.json")
    skipped = next(c for c in verify(bare) if c.name == "certification envelope")
    assert skipped.ok is None and "no envelope" in skipped.detail
    with pytest.raises(VerifyError, match="certification envelope: the certification record has no envelope"):
        verify(bare, require_envelope=True)
    assert main(["verify", "--catalog", str(bare), "--require-envelope"]) == 1
    assert "FAIL certification envelope" in capsys.readouterr().out
    assert main(["verify", "--catalog", str(R3), "--require-envelope"]) == 0
