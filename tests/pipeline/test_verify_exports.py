"""`wmpc verify --fmu` / `--package`: an exported FMU or package carries the catalog, policy and vehicle hashes of
its set; verified with another catalog, another policy or under another vehicle it exits 1 naming the first
mismatch. The slow test runs the pipeline's export stage (every FMU, the SSP, the aarch64 package) and verifies
what it wrote."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from wmpc_fmi.cli import main
from wmpc_fmi.export.provenance import FMU_RECORD, provenance_record, read_fmu_provenance, stamp_fmu
from wmpc_fmi.mpc.catalog import Catalog
from wmpc_fmi.pipeline.verify import VerifyError, verify
from wmpc_fmi.vehicle import VEHICLE_ENV

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "src" / "wmpc_fmi" / "data"
CATALOG = DATA / "catalog_default.json"
POLICY = DATA / "policy.onnx"


@pytest.fixture(scope="module")
def bus_fmu(tmp_path_factory):
    """A real FMU (the bus FMU, sources only: nothing compiled)."""
    from wmpc_fmi.export.bus_fmu import build_bus_fmu

    return build_bus_fmu(tmp_path_factory.mktemp("bus"), binary=False)


def _stamped(bus_fmu, tmp_path, **record) -> Path:
    fmu = shutil.copyfile(bus_fmu, tmp_path / "Bus.fmu")
    return stamp_fmu(fmu, {**provenance_record(Catalog.load(CATALOG), POLICY), **record})


def _verify_cli(fmu, *extra) -> list[str]:
    return ["verify", "--catalog", str(CATALOG), "--policy", str(POLICY), "--fmu", str(fmu), *extra]


def test_a_stamped_fmu_verifies_with_its_catalog_policy_and_vehicle(bus_fmu, tmp_path, capsys, monkeypatch):
    from fmpy.validation import validate_fmu

    monkeypatch.delenv(VEHICLE_ENV, raising=False)
    fmu = _stamped(bus_fmu, tmp_path)
    assert validate_fmu(str(fmu)) == []  # the record in extra/ leaves the FMU valid
    rec = read_fmu_provenance(fmu)
    assert rec["catalog_hash"] == Catalog.load(CATALOG).content_hash and len(rec["policy_sha256"]) == 64
    stamp_fmu(fmu, rec)  # stamping again replaces the record
    import zipfile

    assert zipfile.ZipFile(fmu).namelist().count(FMU_RECORD) == 1
    assert main(_verify_cli(fmu)) == 0
    assert "carries the hashes of this catalog, policy, vehicle" in capsys.readouterr().out


@pytest.mark.parametrize("record, needle", [
    ({"catalog_hash": "ab" * 32}, f"catalog_hash abababababab…, the catalog is {Catalog.load(CATALOG).content_hash[:12]}"),
    ({"policy_sha256": "cd" * 32}, "policy_sha256 cdcdcdcdcdcd…, not one of the policies given (policy.onnx"),
    ({"vehicle": {"name": "other", "digest": "ef" * 32}}, "vehicle digest efefefefefef… (other), the vehicle in use"),
])
def test_an_fmu_of_another_set_fails_naming_the_mismatch(bus_fmu, tmp_path, capsys, monkeypatch, record, needle):
    monkeypatch.delenv(VEHICLE_ENV, raising=False)
    fmu = _stamped(bus_fmu, tmp_path, **record)
    assert main(_verify_cli(fmu)) == 1
    out = capsys.readouterr().out
    assert f"FAIL fmu {fmu}" in out and needle in out, out


def test_an_fmu_checked_under_another_vehicle_or_without_a_record_fails(bus_fmu, tmp_path, monkeypatch):
    monkeypatch.delenv(VEHICLE_ENV, raising=False)
    fmu = _stamped(bus_fmu, tmp_path)
    car = tmp_path / "car.yaml"
    car.write_text((DATA / "vehicle_edgar.yaml").read_text().replace("m: 2520.0", "m: 2600.0", 1))
    monkeypatch.setenv(VEHICLE_ENV, str(car))
    # the shipped catalog records the vehicle it was scored with: under another one its evaluation version fails
    with pytest.raises(VerifyError, match="vehicle_digest: recorded"):
        verify(CATALOG, fmus=[fmu])
    unversioned = json.loads(CATALOG.read_text())  # a catalog that records no evaluation: the FMU check decides
    unversioned["provenance"] = {k: v for k, v in unversioned["provenance"].items() if k != "evaluation_version"}
    unversioned["provenance"]["certification"] = {k: v for k, v in unversioned["provenance"]["certification"].items()
                                                  if k not in ("evaluation_version", "envelope")}
    (tmp_path / "unversioned.json").write_text(json.dumps(unversioned))
    with pytest.raises(VerifyError, match="vehicle digest .* the vehicle in use is"):
        verify(tmp_path / "unversioned.json", fmus=[fmu])
    monkeypatch.delenv(VEHICLE_ENV)
    with pytest.raises(VerifyError, match="carries no provenance record"):
        verify(CATALOG, fmus=[bus_fmu])
    (tmp_path / "junk.fmu").write_text("not a zip")
    with pytest.raises(VerifyError, match="not a readable FMU"):
        verify(CATALOG, fmus=[tmp_path / "junk.fmu"])


def test_a_package_manifest_carries_its_policy_and_vehicle(tmp_path, monkeypatch):
    monkeypatch.delenv(VEHICLE_ENV, raising=False)
    rec = provenance_record(Catalog.load(CATALOG), POLICY)
    pkg = tmp_path / "pkg"
    pkg.mkdir()
    man = {"catalog_hash": rec["catalog_hash"], "vehicle": rec["vehicle"], "provenance": rec}
    (pkg / "manifest.json").write_text(json.dumps(man))
    checks = verify(CATALOG, policies=[POLICY], packages=[pkg])
    assert checks[-1].ok and "catalog, policy, vehicle" in checks[-1].detail
    (pkg / "manifest.json").write_text(json.dumps({**man, "provenance": {**rec, "policy_sha256": "0" * 64}}))
    with pytest.raises(VerifyError, match="policy_sha256 000000000000…"):
        verify(CATALOG, policies=[POLICY], packages=[pkg])


@pytest.mark.slow
def test_the_export_stage_builds_every_fmu_the_ssp_and_the_aarch64_package(tmp_path, monkeypatch):
    """The export stage on the shipped catalog and a fitted-Q policy of it (runs/fqi22_n500): ~45 s."""
    from fmpy.validation import validate_fmu

    from wmpc_fmi.export.ssp import check_ssp2
    from wmpc_fmi.pipeline.runner import StageContext
    from wmpc_fmi.pipeline.stages import _export, _export_options

    monkeypatch.delenv(VEHICLE_ENV, raising=False)
    opts = _export_options({"controller": True, "fmus": ["plant", "controller", "policy", "bus"], "ssp": True,
                            "aarch64": True}, "oval", "test")
    out = tmp_path / "export"
    out.mkdir()
    ctx = StageContext(out, tmp_path, {"certify": {"catalog": CATALOG},
                                       "learn": {"policy": ROOT / "runs" / "fqi22_n500" / "q_policy.pt"}}, False)
    outs = {k: Path(v) if Path(v).is_absolute() else out / v for k, v in _export(opts)(ctx).items()}
    assert set(outs) == {"onnx", "controller_manifest", "controller_aarch64_manifest", "fmu_plant", "fmu_controller",
                         "fmu_policy", "fmu_bus", "ssp"}
    fmus = [outs[k] for k in outs if k.startswith("fmu_")]
    for f in fmus:
        assert validate_fmu(str(f)) == [], f
    import zipfile

    for k in ("fmu_plant", "fmu_controller", "fmu_policy"):
        assert any(n.startswith("binaries/aarch64-linux/") for n in zipfile.ZipFile(outs[k]).namelist()), k
    assert check_ssp2(outs["ssp"]) == []
    aarch = json.loads(outs["controller_aarch64_manifest"].read_text())
    assert aarch["target"]["name"] == "aarch64-linux-gnu" and aarch["provenance"]["policy_sha256"]
    pkgs = [outs["controller_manifest"].parent, outs["controller_aarch64_manifest"].parent]
    checks = verify(CATALOG, policies=[outs["onnx"]], packages=pkgs, fmus=fmus)
    assert all(c.ok for c in checks[-6:])
    with pytest.raises(VerifyError, match="policy_sha256"):  # the shipped policy is not the one they were made with
        verify(CATALOG, policies=[POLICY], packages=pkgs, fmus=fmus)


@pytest.mark.parametrize("sec, needle", [
    ({"fmus": ["plnat"]}, "export.fmus = ['plnat']; valid: a list of distinct plant, controller, policy, bus"),
    ({"fmus": "plant"}, "export.fmus = 'plant'"),
    ({"fmus": ["bus", "bus"]}, "distinct"),
    ({"fmus": ["plant", "bus"], "ssp": True}, "export.ssp = true wires the plant, controller and policy FMUs"),
    ({"aarch64": "yes"}, "export.aarch64 = 'yes'; valid: true, false"),
    ({"onnx": False}, "export.onnx = false"),
    ({"track": 5}, "export.track = 5"),
])
def test_bad_export_options_are_refused(sec, needle):
    from wmpc_fmi.errors import ConfigError
    from wmpc_fmi.pipeline.stages import _export_options

    with pytest.raises(ConfigError) as err:
        _export_options(sec, "oval", "p.yaml")
    assert needle in str(err.value)


def test_pipeline_verify_checks_the_export_stages_fmus_both_ways(bus_fmu, tmp_path, capsys, monkeypatch,
                                                                pipeline_file):
    """`wmpc pipeline verify` on a pipeline folder whose lock records the shipped catalog, policy and rule and a
    stamped FMU: it passes, names an FMU the folder lacks, and exits 1 naming an FMU of another policy."""
    from wmpc_fmi.common.files import file_sha256
    from wmpc_fmi.pipeline.runner import LOCK, LOCK_FORMAT

    monkeypatch.delenv(VEHICLE_ENV, raising=False)
    out = tmp_path / "out"
    files = {("certify", "catalog"): ("certify/catalog.json", CATALOG), ("export", "onnx"): ("export/policy.onnx", POLICY),
             ("rule", "rule"): ("rule/rule.json", DATA / "rule_default.json"),
             ("export", "fmu_bus"): ("export/fmus/Bus.fmu", bus_fmu), ("export", "fmu_plant"): ("export/fmus/P.fmu", None)}
    stages: dict = {}
    for (stage, name), (rel, src) in files.items():
        if src is not None:
            (out / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(src, out / rel)
        stages.setdefault(stage, {"state": "done", "outputs": {}})["outputs"][name] = {
            "path": rel, "sha256": file_sha256(out / rel) if src is not None else "0" * 64}
    (out / LOCK).write_text(json.dumps({"format": LOCK_FORMAT, "stages": stages}))
    fmu = out / "export" / "fmus" / "Bus.fmu"
    stamp_fmu(fmu, provenance_record(Catalog.load(CATALOG), POLICY))
    pipe = pipeline_file(tmp_path, vehicle=None)
    assert main(["pipeline", "verify", str(pipe)]) == 0
    text = capsys.readouterr().out
    assert f"ok   fmu {fmu}: carries the hashes of this catalog, policy, vehicle" in text
    assert f"skip {out / 'export' / 'fmus' / 'P.fmu'}: recorded in" in text
    stamp_fmu(fmu, {**provenance_record(Catalog.load(CATALOG), POLICY), "policy_sha256": "9" * 64})
    assert main(["pipeline", "verify", str(pipe)]) == 1
    assert f"FAIL fmu {fmu}: {fmu}: policy_sha256 999999999999…, not one of the policies given" in capsys.readouterr().out
