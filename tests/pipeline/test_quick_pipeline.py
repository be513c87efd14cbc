"""training/pipeline_quick.yaml end to end (slow: about 6 min on a loaded 2-core machine, docs/pipeline.md):
its report and artefacts verify, a rerun skips every stage, a changed certification setting reruns
certification and what follows it, nothing before."""

from pathlib import Path

import pytest
import yaml

from wmpc_fmi.cli import main
from wmpc_fmi.pipeline.runner import read_lock

ROOT = Path(__file__).resolve().parents[2]


def _pipeline_file(tmp_path, **certify) -> Path:
    raw = yaml.safe_load((ROOT / "training" / "pipeline_quick.yaml").read_text())
    raw["out"] = str(tmp_path / "out")
    for sec in ("mobo", "learn"):
        raw[sec]["file"] = str(ROOT / "training" / raw[sec]["file"])
    raw["certify"].update(certify)
    path = tmp_path / "pipeline.yaml"
    path.write_text(yaml.safe_dump(raw))
    return path


@pytest.mark.slow
def test_quick_pipeline_end_to_end_rerun_and_invalidation(tmp_path, capsys):
    f = _pipeline_file(tmp_path)
    assert main(["pipeline", "run", str(f)]) == 0
    report = (tmp_path / "out" / "report" / "report.md").read_text()
    for part in ("## MOBO fronts", "## Catalog", "## Policy evaluation", "## Verify", "## Deployment artefacts",
                 "## Artefacts"):
        assert part in report
    assert "FAILED" not in report and "/work/" not in report
    exported = read_lock(tmp_path / "out")["stages"]["export"]["outputs"]
    assert {"fmu_plant", "fmu_controller", "fmu_policy", "fmu_bus", "ssp", "controller_aarch64_manifest"} <= set(exported)
    for name in ("fmu_plant", "fmu_controller", "fmu_policy", "fmu_bus"):
        assert f"fmu {exported[name]['path']}: carries the hashes of this catalog, policy, vehicle" in report
    capsys.readouterr()
    assert main(["pipeline", "verify", str(f)]) == 0
    assert capsys.readouterr().out.count("ok   fmu ") == 4
    keys = {n: s["key"] for n, s in read_lock(tmp_path / "out")["stages"].items()}
    capsys.readouterr()
    assert main(["pipeline", "run", str(f)]) == 0
    assert "ran: none (all current)" in capsys.readouterr().out
    f = _pipeline_file(tmp_path, starts=3)
    assert main(["pipeline", "run", str(f)]) == 0
    after = {n: s["key"] for n, s in read_lock(tmp_path / "out")["stages"].items()}
    assert [n for n in keys if after[n] != keys[n]] == ["certify", "rule", "learn", "export", "evaluate", "report"]
