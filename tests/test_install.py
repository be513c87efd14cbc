"""The package installed as a user installs it: the sdist and the wheel built from it (``python -m build``), the
wheel installed with only the core into a fresh venv, the pipeline run from a folder outside the checkout with
its own build cache; then the same venv with ``[all]`` for a short MOBO run and an RL smoke training.

Measured on the shared 2-core machine (``pytest -m install tests/test_install.py --durations=4``): 1.9 min wall
when it is calm, 3.5-5.3 min under a load average of 3-5 (about 2 min of CPU either way), most of it pip from
its cache (``torch==2.13.0`` first, as the Makefile does, so the CPU build on disk is the one used). ``WMPC_INSTALL_TEST=0`` skips it; it skips by
itself where no package registry answers.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tarfile
import zipfile
from dataclasses import dataclass
from importlib.util import find_spec
from pathlib import Path

import pytest

pytestmark = pytest.mark.install

ROOT = Path(__file__).resolve().parents[1]
#: what only the extras bring
OPTIONAL = ("torch", "botorch", "gpytorch", "gymnasium", "stable_baselines3", "tensorboard", "onnx", "ray")
#: the Makefile's pin: the CPU build on this disk (a looser one pulls a multi-GB CUDA build)
TORCH = "torch==2.13.0"
#: a MOBO run of 5 evaluations on 30 m segments of the oval, one BO proposal (the smallest that fits and
#: acquires); SMOKE_TEST budgets of the shipped configs take a minute
MOBO_TINY = {
    "name": "install_smoke", "seed": 0, "tracks": ["oval"], "track_options": {"usage_lat": 0.85, "usage_lon": 0.85},
    "evaluation": {"max_segments_per_group": 1, "max_segment_length": 30.0},
    "budget": {"n_initial": 4, "n_iterations": 1, "batch_size": 1},
    "optimizer": {"num_restarts": 1, "raw_samples": 16, "mc_samples": 8, "acq_maxiter": 5, "fit_maxiter": 10,
                  "feasibility_samples": 16, "min_feasible": 1},
    "workers": 1,
}
TIMEOUT = 900  # per command [s]


def _run(cmd, *, cwd, env=None, check=True) -> subprocess.CompletedProcess:
    p = subprocess.run([str(c) for c in cmd], cwd=cwd, env=env, capture_output=True, text=True, timeout=TIMEOUT)
    if check and p.returncode != 0:
        pytest.fail(f"{' '.join(map(str, cmd))} exited {p.returncode}:\n{p.stdout[-3000:]}\n{p.stderr[-5000:]}")
    return p


def _tracked(*paths: str) -> list[str]:
    """Files git tracks under ``paths`` (relative to the checkout); skips the test where there is no git."""
    try:
        out = subprocess.run(["git", "ls-files", *paths], cwd=ROOT, capture_output=True, text=True, check=True)
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout: cannot list the files that must ship")
    return out.stdout.split()


@dataclass
class Install:
    wheel: Path
    sdist: Path
    venv: Path
    work: Path  # outside the checkout
    cache: Path  # WMPC_CACHE_DIR of every command
    env: dict

    def python(self, *args, **kw):
        return _run([self.venv / "bin" / "python", *args], cwd=self.work, env=self.env, **kw)

    def pip(self, *args):
        # --no-compile: byte-compiling torch and Ray at install costs more than compiling what gets imported
        return self.python("-m", "pip", "install", "-q", "--no-compile", *args)

    def wmpc(self, *args, env=None, **kw):
        return _run([self.venv / "bin" / "wmpc", *args], cwd=self.work, env={**self.env, **(env or {})}, **kw)


@pytest.fixture(scope="module")
def install(tmp_path_factory):
    if os.environ.get("WMPC_INSTALL_TEST") == "0":
        pytest.skip("WMPC_INSTALL_TEST=0")
    if not (ROOT / "setup.py").is_file():
        pytest.skip("needs the project's checkout (setup.py)")
    if find_spec("build") is None or find_spec("build.__main__") is None:
        pytest.skip("python -m build is not installed (the [dev] extra has it)")
    base = tmp_path_factory.mktemp("install")
    probe = subprocess.run([sys.executable, "-m", "pip", "download", "-q", "--no-deps", "--timeout", "20",
                            "--retries", "1", "--dest", str(base / "probe"), "pyyaml"],
                           capture_output=True, text=True, timeout=300)
    if probe.returncode != 0:
        pytest.skip(f"no package registry reachable: {probe.stderr.strip()[-300:]}")
    dist = base / "dist"
    # the sdist first, then the wheel built from the unpacked sdist (what a release does)
    _run([sys.executable, "-m", "build", "--outdir", dist, ROOT], cwd=base)
    (wheel,), (sdist,) = dist.glob("*.whl"), dist.glob("*.tar.gz")
    venv = base / "venv"
    _run([sys.executable, "-m", "venv", venv], cwd=base)
    work = base / "work"
    work.mkdir()
    env = {k: v for k, v in os.environ.items()
           if not k.startswith(("WMPC_", "PYTHON", "VIRTUAL_ENV")) and k != "SMOKE_TEST"}
    env.update(PATH=f"{venv / 'bin'}{os.pathsep}{env.get('PATH', '')}", WMPC_CACHE_DIR=str(base / "cache"),
               MPLBACKEND="Agg", PIP_DISABLE_PIP_VERSION_CHECK="1")
    yield Install(wheel, sdist, venv, work, base / "cache", env)
    shutil.rmtree(venv, ignore_errors=True)  # 2 GB with [all]; the work folder stays for a look


def test_wheel_and_sdist_carry_what_runs(install):
    wheel = set(zipfile.ZipFile(install.wheel).namelist())
    for f in _tracked("fmus", "controller_export"):
        assert f"wmpc_fmi/_resources/{f}" in wheel, f"{f} is not in the wheel"
    for f in _tracked("src/wmpc_fmi"):  # every file of the package: modules, data, C of the in-process loop
        assert f.removeprefix("src/") in wheel, f"{f} is not in the wheel"
    assert not [n for n in wheel if n.endswith((".so", ".o", ".pyc"))]
    assert all(n.startswith(("wmpc_fmi/", "wmpc_fmi-")) for n in wheel)
    with tarfile.open(install.sdist) as tar:
        top = tar.getnames()[0].split("/")[0]
        sdist = {n.removeprefix(f"{top}/") for n in tar.getnames()}
    for f in _tracked("fmus", "controller_export", "src", "setup.py", "pyproject.toml", "training", "hil_sim"):
        assert f in sdist, f"{f} is not in the sdist"


def test_core_install_runs_the_pipeline_outside_the_checkout(install):
    install.pip(install.wheel)
    p = install.python("-c", f"import importlib.util as u; print([m for m in {OPTIONAL!r} if u.find_spec(m)])")
    assert p.stdout.strip() == "[]", f"the core install brought {p.stdout.strip()}"
    p = install.python("-c", "import json, wmpc_fmi; from importlib.resources import files; "
                             "from wmpc_fmi.common.resources import resource_dir, source_tree; "
                             "print(json.dumps([wmpc_fmi.__file__, str(resource_dir('fmus')), "
                             "str(resource_dir('controller_export')), str(source_tree()), "
                             "str(files('wmpc_fmi.data') / 'catalog_default.json')]))")
    pkg, fmus, ce, tree, catalog = json.loads(p.stdout)
    site = install.venv.resolve()
    assert Path(pkg).resolve().is_relative_to(site) and tree == "None"
    assert Path(fmus).resolve() == Path(pkg).resolve().parent / "_resources" / "fmus"
    assert Path(ce).resolve() == Path(pkg).resolve().parent / "_resources" / "controller_export"

    install.wmpc("fmu", "build", "-o", "fmu")
    assert (install.work / "fmu" / "VehiclePlant.fmu").is_file()
    # at 85 % of the g-g-v limits, as the README's built-in-track laps (the full profile is MOBO's infeasible edge)
    install.wmpc("lap", "--track", "tech", "--duration", "5", "--plant", "fmu", "--usage-lat", "0.85", "--usage-lon",
                 "0.85", "--out", "lap")
    lap = json.loads((install.work / "lap" / "summary.json").read_text())
    assert abs(lap["steps"] * 0.02 - 5.0) <= 0.02 and lap["feasible"]  # the 5 s ran to their end (0.02 s steps)
    install.wmpc("export", "controller", "--catalog", catalog, "-o", "controller", "--build")
    manifest = json.loads((install.work / "controller" / "manifest.json").read_text())
    n_sets = len(json.loads((ROOT / "src" / "wmpc_fmi" / "data" / "catalog_default.json").read_text())["sets"])
    assert manifest["n_sets"] == n_sets and (install.work / "controller" / "libwmpc_controller_py.so").is_file()
    shutil.copy(ROOT / "hil_sim" / "nominal.yaml", install.work)
    install.wmpc("sil", "run", "--scenario", "nominal.yaml", "--duration", "5", "--no-plot", "--out", "sil")
    sil = json.loads((install.work / "sil" / "summary.json").read_text())
    shipped = "shipped" if (ROOT / "src" / "wmpc_fmi" / "data" / "policy.onnx").is_file() else "rule"
    assert sil["passed"] and sil["policy"]["kind"] == shipped and sil["in_process_completed"]  # policy.onnx, else the rule
    # the C was compiled from the installed files into this test's cache, not found in the shared one
    assert list(install.cache.glob("rti_*")) and list(install.cache.glob("fmu/*/VehiclePlant.fmu"))

    shutil.copy(ROOT / "training" / "rl_quick.yaml", install.work)
    p = install.wmpc("rl", "train", "--config", "rl_quick.yaml", check=False)
    assert p.returncode == 2 and "pip install 'wmpc-fmi[rl]'" in p.stderr and "Traceback" not in p.stderr


def test_all_extras_run_mobo_and_rl(install):
    install.pip(TORCH)
    install.pip(f"{install.wheel}[all]")
    p = install.python("-c", f"import importlib.util as u; print([m for m in {OPTIONAL!r} if not u.find_spec(m)])")
    assert p.stdout.strip() == "[]", f"[all] lacks {p.stdout.strip()}"
    (install.work / "mobo_tiny.yaml").write_text(json.dumps(MOBO_TINY))  # JSON is YAML
    install.wmpc("mobo", "run", "--config", "mobo_tiny.yaml", "--out", "mobo", "--no-progress")
    trials = (install.work / "mobo" / "trials.jsonl").read_text().splitlines()
    assert len(trials) == 5
    shutil.copy(ROOT / "training" / "rl_quick.yaml", install.work)
    install.wmpc("rl", "train", "--config", "rl_quick.yaml", "--out", "rl", "--no-progress", env={"SMOKE_TEST": "1"})
    install.wmpc("rl", "export-onnx", "rl/final_model.zip", "-o", "policy.onnx")
    assert (install.work / "policy.onnx").stat().st_size > 1000
