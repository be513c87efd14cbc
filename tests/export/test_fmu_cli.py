import json

from wmpc_fmi.cli import main
from wmpc_fmi.export.fmu import fmus_dir


def test_fmu_build_and_check(tmp_path, capsys):
    assert main(["fmu", "build", "-o", str(tmp_path), "--variant", "kmh_deg", "--name", "MyPlant"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["fmus"] == [str(tmp_path / "MyPlant.fmu")]
    assert main(["fmu", "check", str(tmp_path / "MyPlant.fmu")]) == 0
    assert main(["fmu", "check", str(tmp_path / "MyPlant.fmu"), "--plant-map", str(fmus_dir() / "maps" / "kmh_deg.yaml")]) == 0


def test_fmu_build_rejects_unknown_variant(tmp_path, capsys):
    assert main(["fmu", "build", "-o", str(tmp_path), "--variant", "nope"]) == 2
    assert "unknown FMU variant 'nope'" in capsys.readouterr().err
