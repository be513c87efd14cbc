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


def _mutated(src, out, old, new):
    import zipfile

    with zipfile.ZipFile(src) as zi, zipfile.ZipFile(out, "w") as zo:
        for info in zi.infolist():
            data = zi.read(info.filename)
            if info.filename == "modelDescription.xml":
                data = data.decode().replace(old, new, 1).encode()
            zo.writestr(info, data)
    return out


def test_fmu_check_bad_input_exits_2(tmp_path, capsys):
    from wmpc_fmi.export.fmu import cached_fmu

    junk = tmp_path / "junk.fmu"
    junk.write_text("not a zip")
    assert main(["fmu", "check", str(junk)]) == 2
    assert f"{junk}: not a readable FMU: BadZipFile" in capsys.readouterr().err
    assert main(["fmu", "check", str(tmp_path / "missing.fmu")]) == 2
    assert "no such FMU" in capsys.readouterr().err
    fmu = cached_fmu()
    bad = _mutated(fmu, tmp_path / "Bad.fmu", 'unit="kg"', 'unit="furlong"')
    assert main(["fmu", "check", str(bad)]) == 2
    err = capsys.readouterr().err
    assert f"{bad}: 1 problem(s)" in err and 'The unit "furlong" of variable "m"' in err
    assert main(["fmu", "check", str(fmu), "--plant-map", str(fmus_dir() / "maps" / "kmh_deg.yaml")]) == 2
    assert "variable 'accel_cmd' is not in VehiclePlant.fmu" in capsys.readouterr().err
    assert main(["fmu", "check", str(fmu)]) == 0
    assert capsys.readouterr().out.strip().endswith(": OK")
