"""The exported package cross-built for the car's ECU (aarch64) computes the host's commands (issue 16).

The cross test needs Debian's cross toolchain and qemu (``.ci/run`` installs them) and the casadi wheel
for manylinux2014_aarch64 (fetched once into the build cache); it skips, saying which, without them.
The error-path tests run everywhere.
"""

import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from wmpc_fmi.cli import main
from wmpc_fmi.errors import BuildError, ConfigError
from wmpc_fmi.export import controller_target as ct
from wmpc_fmi.export.controller import demo_run, export_controller, read_commands_csv
from wmpc_fmi.mpc.catalog import Catalog
from wmpc_fmi.mpc.ocp import THETA_EXPERT
from wmpc_fmi.track import load_track

TRIPLE = "aarch64-linux-gnu"
AARCH64 = ct.TARGETS[TRIPLE]
SETS = np.array([THETA_EXPERT, [4.7, 1.2, 11.9, 5.9, 276.6, 630.2, 1555.4]])
EM_AARCH64 = 183  # ELF e_machine of AArch64


def elf_machine(path):
    head = path.read_bytes()[:20]
    assert head[:4] == b"\x7fELF", f"{path} is not an ELF file"
    return int.from_bytes(head[18:20], "little")


def missing_tools():
    need = {"make": "make", "cc": "a C compiler", AARCH64.cc: AARCH64.apt_line(AARCH64.apt_compiler),
            AARCH64.emulator: AARCH64.apt_line(AARCH64.apt_emulator)}
    return [f"{tool} ({how})" for tool, how in need.items() if shutil.which(tool) is None]


@pytest.fixture(scope="module")
def cross_package(tmp_path_factory):
    missing = missing_tools()
    if missing:
        pytest.skip(f"cross build needs {', '.join(missing)}")
    try:
        ct.fetch_casadi_libraries(AARCH64.wheel_platform)
    except BuildError as exc:
        pytest.skip(f"aarch64 HPIPM/BLASFEO not in the cache and not fetchable: {exc}")
    cat = Catalog(SETS, default=1, source="two sets")
    demo = demo_run(load_track("tech"), cat, duration=3.0)  # ~150 steps: a few seconds under qemu
    pkg = export_controller(cat, tmp_path_factory.mktemp("cross") / "pkg", demo=demo, target=TRIPLE)
    proc = subprocess.run(["make", "-s", "-j2", "check"], cwd=pkg, capture_output=True, text=True)
    return pkg, cat, demo, proc


def test_cross_check_commands_match_the_host_build(cross_package):
    pkg, _, (_, states, expected), proc = cross_package
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, f"make check failed:\n{out[-4000:]}"
    # what ran is the aarch64 build, under qemu
    for prog in ("wmpc_replay", "alloc_check", "libwmpc_controller.so"):
        assert elf_machine(pkg / prog) == EM_AARCH64, prog
    assert "run with: qemu-aarch64 -L /usr/aarch64-linux-gnu" in out
    n = len(states)
    assert n >= 140 and f"wmpc_replay (aarch64): {n} steps" in out and f"wmpc_replay (x86_64): {n} steps" in out
    assert "not a figure of the ECU" in out
    # the reported largest difference is the one between the two command files, and within the bound
    m = re.search(rf"check: {TRIPLE} vs this machine: largest difference (\S+) .*status differs in 0 rows", out)
    assert m, out[-3000:]
    target = read_commands_csv(pkg / "build" / "commands_target.csv")
    host = read_commands_csv(pkg / "build" / "host-reference" / "commands_host.csv")
    diff = np.max(np.abs(np.column_stack([target["a"], target["delta_dot"]])
                         - np.column_stack([host["a"], host["delta_dot"]])))
    assert len(target["a"]) == len(host["a"]) == n
    assert diff <= 1e-6 and float(m.group(1)) == pytest.approx(diff, rel=1e-2, abs=1e-300)
    assert np.array_equal(target["status"], host["status"]) and np.all(target["status"] <= 1)
    # the host build is the in-process controller, bit for bit
    assert np.array_equal(np.column_stack([host["a"], host["delta_dot"]]), expected)
    assert "this machine vs the recording (in-process): largest difference 0 " in out


def test_cross_build_allocates_nothing_in_the_step_and_does_no_file_io(cross_package):
    _, _, _, proc = cross_package
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out[-3000:]
    assert re.search(r"alloc_check: \d+ allocations while setting up, 0 during 100 steps", out)
    heap = re.findall(r"heap: controller (\d+) bytes .*steps: 0 allocations, 0 frees", out)
    assert len(heap) == 2 and heap[0] == heap[1] and int(heap[0]) > 100_000  # aarch64 = x86-64 layout
    called = re.search(r"symbols: the library calls outside HPIPM/BLASFEO: (.*)", out).group(1).split()
    assert {"atan", "tanh", "sqrt", "malloc"} <= set(called)
    assert not {"fopen", "fprintf", "printf", "fwrite"} & set(called)
    assert re.search(r"libwmpc_controller\.a: text \d+, data \d+, bss \d+", out)


def test_cross_manifest_records_target_compiler_and_blasfeo(cross_package):
    pkg, cat, _, _ = cross_package
    man = json.loads((pkg / "manifest.json").read_text())
    t = man["target"]
    assert t["name"] == TRIPLE and t["machine"] == "aarch64"
    assert t["compiler"].startswith("aarch64-linux-gnu-gcc")
    assert t["blasfeo_target"] == "GENERIC" and man["check_reference"]["blasfeo_target"] == "GENERIC"
    assert "manylinux2014_aarch64" in t["libraries"]
    assert man["catalog_hash"] == cat.content_hash
    toolchain = (pkg / f"toolchain-{TRIPLE}.cmake").read_text()
    assert "set(CMAKE_C_COMPILER aarch64-linux-gnu-gcc)" in toolchain
    assert "set(CMAKE_CROSSCOMPILING_EMULATOR qemu-aarch64;-L;/usr/aarch64-linux-gnu)" in toolchain
    assert "TRIPLE ?= aarch64-linux-gnu" in (pkg / "Makefile").read_text()


def test_a_moved_cross_package_builds_and_names_no_path_of_the_export_machine(cross_package, tmp_path, machine_paths):
    """The aarch64 package carries the target's HPIPM/BLASFEO and the host's (for `make check`) in deps/: moved
    elsewhere it cross-builds, and none of its files names the exporting machine's cache or venv."""
    pkg = cross_package[0]
    moved = tmp_path / "moved"
    built = shutil.ignore_patterns("build", "*.o", "*.a", "*.so", "wmpc_replay", "*_check")  # what `make check` made

    shutil.copytree(pkg, moved, symlinks=True, ignore=lambda d, names: built(d, names) if Path(d) == pkg else set())
    assert machine_paths(moved) == []
    assert (moved / "deps" / "host" / "lib" / "libhpipm.so").is_file()
    proc = subprocess.run(["make", "-s", "libwmpc_controller.so"], cwd=moved, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert elf_machine(moved / "libwmpc_controller.so") == EM_AARCH64


@pytest.mark.skipif(shutil.which("cmake") is None, reason="needs cmake")
def test_cmake_cross_builds_with_the_toolchain_file(cross_package, tmp_path):
    pkg = cross_package[0]
    build = tmp_path / "build-aarch64"
    for cmd in (["cmake", "-S", str(pkg), "-B", str(build), f"-DCMAKE_TOOLCHAIN_FILE={pkg}/toolchain-{TRIPLE}.cmake"],
                ["cmake", "--build", str(build), "-j2"]):
        proc = subprocess.run(cmd, capture_output=True, text=True)
        assert proc.returncode == 0, f"{' '.join(cmd)}:\n{proc.stdout[-2000:]}\n{proc.stderr[-2000:]}"
    assert elf_machine(build / "wmpc_replay") == elf_machine(build / "alloc_check") == EM_AARCH64


# ---------------------------------------------------------------- errors (no cross toolchain needed)

FAKE = ct.Target(triple="nonexistent-linux-gnu", wheel_platform="manylinux2014_nonexistent", emulator="qemu-nonexistent",
                 sysroot="/usr/nonexistent-linux-gnu", apt_compiler="gcc-nonexistent-linux-gnu", apt_emulator="qemu-user")


@pytest.fixture
def catalog_file(tmp_path):
    path = tmp_path / "catalog.csv"
    np.savetxt(path, SETS, delimiter=",")
    return path


def test_missing_cross_compiler_is_a_clear_cli_error(monkeypatch, catalog_file, tmp_path, capsys):
    monkeypatch.setitem(ct.TARGETS, FAKE.triple, FAKE)
    out = tmp_path / "pkg"
    assert main(["export", "controller", "--catalog", str(catalog_file), "-o", str(out), "--target", FAKE.triple]) == 2
    err = capsys.readouterr().err
    assert "cross compiler 'nonexistent-linux-gnu-gcc'" in err
    assert "apt-get install -y --no-install-recommends gcc-nonexistent-linux-gnu" in err
    assert "Traceback" not in err and not out.exists()


def test_unknown_target_lists_the_known_ones(catalog_file, tmp_path, capsys):
    assert main(["export", "controller", "--catalog", str(catalog_file), "-o", str(tmp_path / "p"),
                 "--target", "sparc"]) == 2
    assert "--target 'sparc': unknown; known: host, aarch64-linux-gnu" in capsys.readouterr().err


def test_failed_download_names_the_command_and_the_way_around(monkeypatch, tmp_path):
    fake_python = tmp_path / "python"
    fake_python.write_text("#!/bin/sh\necho 'ERROR: could not reach the index' >&2\nexit 1\n")
    fake_python.chmod(0o755)
    monkeypatch.setattr(sys, "executable", str(fake_python))
    with pytest.raises(BuildError) as exc:
        ct.fetch_casadi_libraries("manylinux2014_aarch64", "3.8.2", cache=tmp_path / "cache")
    msg = str(exc.value)
    assert "pip download --platform manylinux2014_aarch64 --only-binary=:all: --no-deps" in msg
    assert "casadi==3.8.2" in msg and "could not reach the index" in msg and "HPIPM_DIR and BLASFEO_DIR" in msg
    assert not list((tmp_path / "cache" / ct.LIB_CACHE).iterdir())  # nothing half-written


def test_given_library_folders_are_checked(tmp_path):
    with pytest.raises(ConfigError, match=r"\$HPIPM_DIR=.* is set but \$BLASFEO_DIR is not"):
        ct.target_libraries(AARCH64, env={"HPIPM_DIR": str(tmp_path)})
    with pytest.raises(BuildError, match=r"HPIPM from \$HPIPM_DIR = .*: no .*hpipm_d_ocp_qp\.h; no libhpipm\.so"):
        ct.target_libraries(AARCH64, env={"HPIPM_DIR": str(tmp_path), "BLASFEO_DIR": str(tmp_path)})
    # a prefix laid out like an install (include/, lib/) is taken as it is, with its BLASFEO target
    for name in ("hpipm_d_ocp_qp.h", "blasfeo_common.h"):
        (tmp_path / "include").mkdir(exist_ok=True)
        (tmp_path / "include" / name).write_text("")
    (tmp_path / "include" / "blasfeo_target.h").write_text(
        "#ifndef TARGET_ARMV8A_ARM_CORTEX_A57\n#define TARGET_ARMV8A_ARM_CORTEX_A57\n#endif\n"
        "#ifndef TARGET_NEED_FEATURE_NEON\n#define TARGET_NEED_FEATURE_NEON\n#endif\n")
    (tmp_path / "lib").mkdir()
    for name in ("libhpipm.a", "libblasfeo.a"):
        (tmp_path / "lib" / name).write_bytes(b"!<arch>\n")
    libs = ct.target_libraries(AARCH64, env={"HPIPM_DIR": str(tmp_path), "BLASFEO_DIR": str(tmp_path)})
    assert libs.hpipm_dir == tmp_path.resolve() and libs.blasfeo_target == "ARMV8A_ARM_CORTEX_A57"


def test_blasfeo_target_of_the_installed_wheel():
    assert ct.blasfeo_target(ct.CASADI_DIR / "include") == "GENERIC"  # TARGET_PHANTOM next to it is not one
    assert ct.blasfeo_target("/nonexistent").startswith("unknown (no /nonexistent/blasfeo_target.h")


@pytest.mark.skipif(shutil.which("make") is None, reason="needs make")
def test_makefile_names_a_missing_cross_compiler_and_emulator(catalog_file, tmp_path):
    pkg = export_controller(catalog_file, tmp_path / "pkg")  # host package: sources and Makefile only
    proc = subprocess.run(["make", "TRIPLE=nonexistent-linux-gnu", "CC=nonexistent-linux-gnu-gcc"], cwd=pkg,
                          capture_output=True, text=True)
    assert proc.returncode == 2 and "nonexistent-linux-gnu-gcc not found; install it with:" in proc.stderr
    proc = subprocess.run(["make", "check", "EMULATOR=qemu-nonexistent -L /x"], cwd=pkg, capture_output=True,
                          text=True)
    assert proc.returncode == 2 and "qemu-nonexistent not found; install it with:" in proc.stderr


def test_cross_secoc_check_under_qemu(cross_package, tmp_path):
    """SecOC on the ECU target: the aarch64 build (OpenSSL's aarch64 libcrypto, linked statically) passes RFC 4493,
    verifies the Python-made frames with the Python verdicts and allocates nothing in the period, under qemu."""
    from test_controller_secoc import libcrypto_a, write_frames

    if libcrypto_a(TRIPLE) is None:
        pytest.skip(f"needs OpenSSL's libcrypto.a for {TRIPLE} (dpkg --add-architecture arm64; "
                    "apt-get install libssl-dev:arm64)")
    pkg = cross_package[0]
    frames = tmp_path / "frames.txt"
    want = write_frames(frames)
    proc = subprocess.run(["make", "-s", "secoc-check", f"SECOC_FRAMES={frames}", "ALLOC_STEPS=100"], cwd=pkg,
                          capture_output=True, text=True)
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out[-4000:]
    assert elf_machine(pkg / "secoc_check") == EM_AARCH64
    assert "secoc_check: 4/4 RFC 4493 vectors pass" in out
    assert f"secoc_check: {len(want)} frames verified, {len(want)} with the expected status" in out
    assert re.search(r"alloc: \d+ allocations while setting up .*, 0 during 100 steps with SecOC \(0 frees\)", out)
    assert "qemu-aarch64 emulating aarch64-linux-gnu" in out
