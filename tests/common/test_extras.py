"""The core installs and runs without the extras; a command that needs a missing extra exits 2 naming it."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from wmpc_fmi.cli import main
from wmpc_fmi.common.extras import EXTRAS, has_extra, missing_modules, require_extra
from wmpc_fmi.errors import MissingExtraError

ROOT = Path(__file__).resolve().parents[2]
#: every import name an extra brings (what the core must never import)
OPTIONAL = sorted({m for mods in EXTRAS.values() for m in mods} | {"tensorboard"})
#: import name -> distribution name where they differ
DIST = {"stable_baselines3": "stable-baselines3"}
#: the modules of the core install, imported as a user of the CLI, the SIL and the library would
CORE_MODULES = ("wmpc_fmi.cli", "wmpc_fmi.vehicle", "wmpc_fmi.track", "wmpc_fmi.mpc.rti", "wmpc_fmi.mpc.reference",
                "wmpc_fmi.sim", "wmpc_fmi.sim.fmu_plant", "wmpc_fmi.export.fmu", "wmpc_fmi.export.controller",
                "wmpc_fmi.can", "wmpc_fmi.can.loop", "wmpc_fmi.can.scenario", "wmpc_fmi.can.policy",
                "wmpc_fmi.can.compare", "wmpc_fmi.can.replay", "wmpc_fmi.can.pytest_plugin", "wmpc_fmi.rl",
                "wmpc_fmi.rl.switching", "wmpc_fmi.rl.onnx_policy", "wmpc_fmi.rl.evaluate", "wmpc_fmi.mobo.certify",
                "wmpc_fmi.demo")


def _python(code: str, **kw) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src"), "MPLBACKEND": "Agg"}
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True, env=env,
                          timeout=600, **kw)


def _block(mods) -> str:
    """Python source that makes ``mods`` unimportable (as if not installed)."""
    return f"import sys\nfor m in {list(mods)!r}:\n    sys.modules[m] = None\n"


def test_extras_match_pyproject():
    tomllib = pytest.importorskip("tomllib")
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    extras = project["optional-dependencies"]

    def names(reqs):
        return {re.split(r"[<>=!\[;~ ]", r, maxsplit=1)[0].lower() for r in reqs}

    core = names(project["dependencies"])
    for extra, mods in EXTRAS.items():
        listed = names(extras[extra])
        for m in mods:
            assert DIST.get(m, m) in listed, f"[{extra}] lacks {m}"
            assert DIST.get(m, m) not in core, f"{m} is in the core dependencies"
    assert not {"torch", "botorch", "gymnasium", "stable-baselines3", "tensorboard", "onnx", "ray"} & core
    assert extras["all"] == ["wmpc-fmi[mobo,rl,ray]"]
    assert "wmpc-fmi[all]" in extras["dev"]
    # the pin that keeps the CPU build on this disk
    assert all("torch>=2.1,<=2.13.0" in extras[e] for e in ("mobo", "rl"))


def test_require_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "gymnasium", None)
    assert "gymnasium" in missing_modules("rl") and not has_extra("rl")
    with pytest.raises(MissingExtraError, match=r"wmpc rl train needs the \[rl\] extra.*gymnasium.*"
                                                r"pip install 'wmpc-fmi\[rl\]'") as err:
        require_extra("rl", "wmpc rl train")
    assert err.value.extra == "rl" and err.value.missing == ("gymnasium",)
    assert isinstance(err.value, ImportError)
    with pytest.raises(ValueError, match="unknown extra"):
        require_extra("gpu", "x")


@pytest.mark.parametrize("argv, extra", [
    (["rl", "train", "--config", "training/rl_quick.yaml"], "rl"),
    (["rl", "export-onnx", "runs/rl_paper_default/final_model.zip", "-o", "out/x.onnx"], "rl"),  # a policy that exists
    (["mobo", "run", "--config", "training/mobo_quick.yaml"], "mobo"),
    (["catalog", "reduce", "runs/x", "-o", "c.json"], "mobo"),
    (["mobo", "run", "--config", "training/mobo_quick.yaml", "--executor", "ray"], "ray"),
])
def test_cli_names_the_missing_extra(monkeypatch, capsys, argv, extra):
    for m in EXTRAS[extra]:
        monkeypatch.setitem(sys.modules, m, None)
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert f"needs the [{extra}] extra" in err and f"pip install 'wmpc-fmi[{extra}]'" in err
    assert "Traceback" not in err


def test_core_imports_no_extra():
    code = f"""
        import importlib, sys
        for m in {CORE_MODULES!r}:
            importlib.import_module(m)
        from wmpc_fmi.cli import build_parser
        build_parser()
        print(sorted({{k.split(".")[0] for k in sys.modules}} & set({OPTIONAL!r})))
    """
    p = _python(code)
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip() == "[]", f"the core imports {p.stdout.strip()}"


def test_sil_with_in_process_check_runs_without_the_extras(tmp_path):
    """The nominal scenario checks the SIL against the in-process loop: no gymnasium, torch or SB3 needed."""
    code = _block(OPTIONAL) + f"""
from wmpc_fmi.cli import main
sys.exit(main(["sil", "run", "--scenario", {str(ROOT / "hil_sim" / "nominal.yaml")!r}, "--duration", "3",
               "--no-plot", "--out", {str(tmp_path)!r}]))
"""
    p = _python(code, cwd=tmp_path)
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    summary = json.loads((tmp_path / "summary.json").read_text())
    # the shipped policy.onnx (onnxruntime is a core dependency), else the shipped group rule
    shipped = "shipped" if (ROOT / "src" / "wmpc_fmi" / "data" / "policy.onnx").is_file() else "rule"
    assert summary["passed"] and summary["in_process_completed"] and summary["policy"]["kind"] == shipped
    assert all(summary["in_process"][k]["ok"] for k in ("rms_lat_m", "rms_vel_mps"))
