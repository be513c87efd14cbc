"""Which BLASFEO the RTI solver links (``WMPC_BLASFEO``), and that the process really runs that one."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from wmpc_fmi.common import build as B
from wmpc_fmi.errors import ConfigError
from wmpc_fmi.mpc.codegen import build
from wmpc_fmi.mpc.ocp import OcpSpec
from wmpc_fmi.mpc.rti import RtiController
from wmpc_fmi.sim import CasadiPlant, run_lap
from wmpc_fmi.track import load_track

AVX2_FLAGS = frozenset({"avx2", "fma", "sse2"})


def _avx2_usable() -> bool:
    try:
        return B.blasfeo_choice("auto").kind == "avx2"
    except ConfigError:
        return False


needs_avx2 = pytest.mark.skipif(not _avx2_usable(), reason="no AVX2 BLASFEO here (make installs it in .deps/acados) "
                                "or the CPU lacks avx2/fma")


@pytest.mark.parametrize("value", ["bogus", "AVX2", "/no/such/folder"])
def test_bad_env_value_names_variable_and_value(monkeypatch, value):
    monkeypatch.setenv(B.BLASFEO_ENV, value)
    with pytest.raises(ConfigError, match=rf"WMPC_BLASFEO='{value}'"):
        B.blasfeo_choice()


def test_folder_without_library_is_refused(tmp_path):
    with pytest.raises(ConfigError, match=r"blasfeo=.*no libblasfeo.so"):
        B.blasfeo_choice(tmp_path)


def test_wheel_value(monkeypatch):
    monkeypatch.setenv(B.BLASFEO_ENV, "wheel")
    c = B.blasfeo_choice()
    assert c.kind == "wheel" and c.target == "GENERIC"
    assert c.lib.parent == B.CASADI_DIR


def test_auto_falls_back_with_a_reason(monkeypatch, tmp_path):
    assert B._resolve("auto", "x", frozenset({"sse2", "avx"})).kind == "wheel"
    assert "lacks avx2, fma" in B._resolve("auto", "x", frozenset({"sse2"})).reason
    monkeypatch.setattr(B, "ACADOS_DEPS_DIR", tmp_path)
    c = B._resolve("auto", "x", AVX2_FLAGS)
    assert c.kind == "wheel" and "no AVX2 build" in c.reason


def test_target_needing_missing_cpu_features_is_refused(tmp_path):
    (tmp_path / "lib").mkdir()
    (tmp_path / "include").mkdir()
    (tmp_path / "lib" / "libblasfeo.so").write_bytes(b"\x7fELF")
    (tmp_path / "include" / "blasfeo_target.h").write_text(
        "#define TARGET_X64_INTEL_HASWELL\n#define TARGET_NEED_FEATURE_AVX2 1\n#define TARGET_NEED_FEATURE_FMA 1\n")
    with pytest.raises(ConfigError, match=r"X64_INTEL_HASWELL.*\['AVX2', 'FMA'\]"):
        B._resolve(str(tmp_path), "WMPC_BLASFEO='d'", frozenset({"sse2"}))


def test_blasfeo_with_other_structs_is_refused(tmp_path):
    (tmp_path / "lib").mkdir()
    (tmp_path / "include").mkdir()
    (tmp_path / "lib" / "libblasfeo.so").write_bytes(b"\x7fELF")
    (tmp_path / "include" / "blasfeo_target.h").write_text("#define TARGET_GENERIC\n")
    (tmp_path / "include" / "blasfeo_common.h").write_text("struct blasfeo_dmat { int m; };\n")
    with pytest.raises(ConfigError, match=r"blasfeo_common.h differs"):
        B._resolve(str(tmp_path), "WMPC_BLASFEO='d'", AVX2_FLAGS)


@pytest.mark.skipif(B.patchelf() is None, reason="patchelf not installed (make puts it in .deps/patchelf)")
def test_blasfeo_folder_is_taken(tmp_path):
    (tmp_path / "lib").mkdir()
    lib = tmp_path / "lib" / "libblasfeo.so"
    lib.write_bytes((B.CASADI_DIR / "libblasfeo.so").read_bytes())
    c = B.blasfeo_choice(tmp_path)
    assert c.kind == "dir" and c.lib == lib.resolve() and c.target == "unknown"
    assert c.lib_dir == lib.parent.resolve() and str(lib.resolve()) in c.identity()


def test_wheel_build_runs(monkeypatch):
    monkeypatch.setenv(B.BLASFEO_ENV, "wheel")
    lib = build(OcpSpec())
    assert "wheel" in (lib.parent / "blasfeo.txt").read_text()
    with RtiController(OcpSpec(), library=lib) as c:
        log = run_lap(load_track("oval"), c, CasadiPlant(), duration=2.0)
    assert log.summary()["solver_failures"] == 0


@needs_avx2
def test_avx2_and_wheel_laps_agree():
    """Same lap on both BLASFEOs, both loaded in this process: metrics equal to 1e-6."""
    libs = {k: build(OcpSpec(), blasfeo=k) for k in ("wheel", "auto")}
    assert libs["wheel"] != libs["auto"]  # the BLASFEO is part of the cache key
    ref = load_track("oval")
    out = {}
    for k, lib in libs.items():
        with RtiController(OcpSpec(), library=lib) as c:
            out[k] = run_lap(ref, c, CasadiPlant(), duration=15.0)
    a, b = out["wheel"].summary(), out["auto"].summary()
    for m in ("rms_lat_m", "rms_vel_mps", "max_abs_lat_m", "max_gg_ratio"):
        assert a[m] == pytest.approx(b[m], rel=1e-6, abs=1e-9), m
    np.testing.assert_allclose(out["wheel"].cmd, out["auto"].cmd, rtol=0, atol=1e-5)
    maps = Path("/proc/self/maps").read_text()
    avx2_dir = B.solver_libs(B.blasfeo_choice("auto"))[0]
    assert str(avx2_dir) in maps  # the renamed AVX2 copy is mapped in this process


_BINDINGS_SCRIPT = """
import casadi as ca, json, sys
from wmpc_fmi.mpc.codegen import build
from wmpc_fmi.mpc.ocp import OcpSpec
from wmpc_fmi.mpc.rti import RtiController
from wmpc_fmi.sim import CasadiPlant, run_lap
from wmpc_fmi.track import load_track
# casadi's own HPIPM plugin (wheel HPIPM + wheel BLASFEO) and the wheel-linked RTI first
ca.load_conic("hpipm")
assert "casadi/libhpipm.so" in open("/proc/self/maps").read()
libs = [build(OcpSpec(), blasfeo="wheel"), build(OcpSpec(), blasfeo="auto")]
for lib in libs:
    with RtiController(OcpSpec(), library=lib) as c:
        run_lap(load_track("oval"), c, CasadiPlant(), duration=0.2)
print(json.dumps([str(p) for p in libs]))
"""


@needs_avx2
def test_hpipm_binds_the_avx2_blasfeo_even_after_the_wheel_one(tmp_path):
    """The dynamic loader's own account (LD_DEBUG=bindings): with casadi's HPIPM plugin and the wheel-linked
    solver loaded first, every BLASFEO call of the AVX2 solver's HPIPM goes to the AVX2 copy."""
    env = dict(os.environ, LD_DEBUG="bindings", LD_DEBUG_OUTPUT=str(tmp_path / "ld"),
               PYTHONPATH=os.pathsep.join([str(Path(B.__file__).parents[2]), os.environ.get("PYTHONPATH", "")]))
    proc = subprocess.run([sys.executable, "-c", _BINDINGS_SCRIPT], env=env, capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    json.loads(proc.stdout.strip().splitlines()[-1])
    folder = B.solver_libs(B.blasfeo_choice("auto"))[0]
    hp = next(folder.glob("libhpipm_wmpc_*.so")).name
    bl = next(folder.glob("libblasfeo_wmpc_*.so")).name
    lines = [ln for f in tmp_path.glob("ld.*") for ln in f.read_text(errors="replace").splitlines()
             if "binding file" in ln and f"{hp} [0] to" in ln and "`blasfeo_" in ln]
    assert len(lines) > 50, "no BLASFEO bindings of the AVX2 solver's HPIPM seen"
    wrong = [ln for ln in lines if f"to {folder}/{bl}" not in ln and f"/{bl} [0]" not in ln]
    assert not wrong, wrong[:5]


def _run_at_once(fn, n: int, timeout: float) -> list:
    """``fn()`` in ``n`` forked processes released together by a barrier; their results (or ``error: ...``)."""
    import multiprocessing as mp

    ctx = mp.get_context("fork")
    barrier, out = ctx.Barrier(n), ctx.Queue()

    def worker():
        barrier.wait()
        try:
            out.put(fn())
        except Exception as exc:  # noqa: BLE001 - reported to the test
            out.put(f"error: {exc!r}")

    procs = [ctx.Process(target=worker) for _ in range(n)]
    for p in procs:
        p.start()
    got = [out.get(timeout=timeout) for _ in procs]
    for p in procs:
        p.join(timeout=60)
    return got


@needs_avx2
def test_concurrent_first_builds_of_the_solver_libs_agree(tmp_path):
    """Eight processes on a fresh cache at once (a vector env's first reset): every one gets the same complete
    folder, and no half-made folder is left beside it (a race here once stopped PPO at its first reset)."""

    def libs():
        folder, names = B.solver_libs(B.blasfeo_choice("auto"), str(tmp_path))
        return "|".join([str(folder), *names])

    got = _run_at_once(libs, 8, timeout=120)
    assert len(set(got)) == 1, got
    folder, *names = got[0].split("|")
    assert all((Path(folder) / f"lib{n}.so").is_file() for n in names)
    assert not [p.name for p in tmp_path.glob(".blasfeo_*") if p.is_dir()]


def test_concurrent_first_builds_of_the_rti_solver_agree(tmp_path):
    """Four processes build the same solver on a fresh cache at once: one compiles, all load the same library."""
    import logging

    def build_one():
        built = []
        handler = logging.Handler()
        handler.emit = lambda rec: built.append(rec.getMessage().startswith("building the RTI solver"))
        logging.getLogger("wmpc_fmi.mpc.codegen").addHandler(handler)
        logging.getLogger("wmpc_fmi.mpc.codegen").setLevel(logging.INFO)
        os.environ[B.CACHE_ENV] = str(tmp_path)
        lib = build(OcpSpec())
        with RtiController(OcpSpec(), library=lib):
            pass
        return str(lib), any(built)

    got = _run_at_once(build_one, 4, timeout=600)
    libs = {g[0] for g in got}
    assert len(libs) == 1 and Path(libs.pop()).is_file(), got
    assert sum(g[1] for g in got) == 1, got  # one compiled
    assert not [p.name for p in tmp_path.glob(".rti_*") if p.is_dir()]
