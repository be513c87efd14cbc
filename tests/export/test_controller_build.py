"""The exported package builds on its own (Makefile and CMake, strict C99) and its replay program works."""

import json
import shutil
import subprocess

import numpy as np
import pytest

from wmpc_fmi.export.controller import (
    ExportedController,
    build_package,
    demo_run,
    export_controller,
    read_commands_csv,
    write_states_csv,
)
from wmpc_fmi.mpc.catalog import Catalog
from wmpc_fmi.mpc.ocp import THETA_EXPERT
from wmpc_fmi.track import load_track

pytestmark = pytest.mark.skipif(shutil.which("make") is None or shutil.which("cc") is None,
                                reason="needs make and a C compiler")

SETS = np.array([THETA_EXPERT, [4.7, 1.2, 11.9, 5.9, 276.6, 630.2, 1555.4]])


def run(cmd, cwd):
    proc = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True)
    assert proc.returncode == 0, f"{' '.join(map(str, cmd))} failed:\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
    return proc


@pytest.fixture(scope="module")
def package(tmp_path_factory):
    d = tmp_path_factory.mktemp("controller_build")
    cat = Catalog(SETS, default=1, source="two sets")
    with pytest.MonkeyPatch.context() as mp:
        # the package links the casadi wheel's BLASFEO: the in-process demo must run on it too to be
        # replayed bit for bit (the AVX2 build that WMPC_BLASFEO=auto takes differs in the last bits)
        mp.setenv("WMPC_BLASFEO", "wheel")
        demo = demo_run(load_track("oval"), cat, duration=3.0)
    return export_controller(cat, d / "pkg", demo=demo), demo


def test_makefile_builds_strict_and_replays_the_demo(package):
    pkg, (_, states, expected) = package
    run(["make", "-s"], pkg)  # -std=c99 -Wall -Wextra -Werror
    for f in ("libwmpc_controller.a", "libwmpc_controller.so", "wmpc_replay"):
        assert (pkg / f).is_file()
    proc = run(["make", "-s", "demo"], pkg)
    assert f"{len(states)} steps" in proc.stderr
    out = read_commands_csv(pkg / "demo" / "commands.csv")
    assert np.array_equal(np.column_stack([out["a"], out["delta_dot"]]), expected)  # the in-process commands
    assert np.all(out["status"] <= 1) and np.all(out["active_set"] == 1)
    out = run(["make", "-s", "check"], pkg).stdout
    assert "0 during" in out and "delay compensation 0.1 s" in out  # no allocation in the control period


def test_a_moved_package_builds_and_names_no_path_of_the_export_machine(tmp_path, machine_paths):
    """The build files and the manifest name the solver libraries by the package's copies (deps/), so the
    package builds wherever it is moved; no file of it holds the exporting machine's absolute paths."""
    cat = Catalog(SETS, default=1, source="two sets")
    pkg = export_controller(cat, tmp_path / "a" / "pkg")
    assert machine_paths(pkg) == []
    man = json.loads((pkg / "manifest.json").read_text())
    assert man["target"]["hpipm_dir"] == "deps/target" and (pkg / "deps" / "target" / "lib" / "libhpipm.so").is_file()
    moved = shutil.move(str(pkg), str(tmp_path / "elsewhere"))
    shutil.rmtree(tmp_path / "a")
    run(["make", "-s", "libwmpc_controller.so", "wmpc_replay"], moved)
    if shutil.which("ldd") is not None:  # the program loads the moved package's copies
        assert f"{moved}/deps/target/lib/libhpipm.so" in run(["ldd", "wmpc_replay"], moved).stdout
    if shutil.which("cmake") is not None:  # configured against the package's copies: the libraries are found
        run(["cmake", "-S", moved, "-B", str(tmp_path / "build-cmake")], tmp_path)


def test_replay_with_set_switches_matches_the_python_loader(package):
    pkg, (ref, states, _) = package
    run(["make", "-s", "wmpc_replay"], pkg)
    sets = (np.arange(len(states)) // 40) % 2
    sets[60] = 5  # no such set: kept, with a warning
    write_states_csv(pkg / "switch.csv", states, sets)
    proc = run(["./wmpc_replay", "demo/reference.csv", "switch.csv", "switch_out.csv"], pkg)
    assert "no set 5, keeping set 1" in proc.stderr
    out = read_commands_csv(pkg / "switch_out.csv")
    with ExportedController.load(build_package(pkg)) as c:
        c.set_reference(ref)
        cmds, active = [], []
        for x, k in zip(states, sets):
            if k != c.active_set and k < c.n_sets:
                c.select(int(k))
            cmds.append(c.step(x).cmd)
            active.append(c.active_set)
    assert np.array_equal(np.column_stack([out["a"], out["delta_dot"]]), np.array(cmds))
    assert np.array_equal(out["active_set"], active)


def test_replay_rejects_bad_states(package, tmp_path):
    pkg, _ = package
    run(["make", "-s", "wmpc_replay"], pkg)
    (tmp_path / "bad.csv").write_text("1,2,3\n")
    proc = subprocess.run([str(pkg / "wmpc_replay"), str(pkg / "demo" / "reference.csv"), str(tmp_path / "bad.csv"),
                           str(tmp_path / "o.csv")], capture_output=True, text=True)
    assert proc.returncode == 1 and "need rows of 8 state values" in proc.stderr


@pytest.mark.skipif(shutil.which("cmake") is None, reason="needs cmake")
def test_cmake_builds_and_replays(package, tmp_path):
    pkg, (_, _, expected) = package
    build = tmp_path / "build-cmake"
    run(["cmake", "-S", str(pkg), "-B", str(build)], tmp_path)
    run(["cmake", "--build", str(build)], tmp_path)
    run(["ctest", "--output-on-failure"], build)  # alloc_check
    run([str(build / "wmpc_replay"), "demo/reference.csv", "demo/states.csv", str(tmp_path / "c.csv")], pkg)
    out = read_commands_csv(tmp_path / "c.csv")
    assert np.array_equal(np.column_stack([out["a"], out["delta_dot"]]), expected)


def test_demo_is_recorded_under_the_catalogs_profile(tmp_path):
    """The package follows the catalog's profile (export_controller); so must its recorded demo, or
    `make demo`/`make check` compare the package with a run of another controller."""
    cat = Catalog(SETS, default=1, source="ideal sets", provenance={"profile": "ideal"})
    ref = load_track("oval")
    _, states, cmds = demo_run(ref, cat, duration=0.5)
    _, states_ideal, cmds_ideal = demo_run(ref, cat, duration=0.5, profile="ideal")
    _, _, cmds_paper = demo_run(ref, cat, duration=0.5, profile="paper")
    assert np.array_equal(states, states_ideal) and np.array_equal(cmds, cmds_ideal)
    assert not np.array_equal(cmds, cmds_paper[: len(cmds)])
    pkg = export_controller(cat, tmp_path / "pkg", demo=(ref, states, cmds))
    assert '"profile": "ideal"' in (pkg / "manifest.json").read_text()


def test_package_with_assumptions_replays_its_demo_and_allocates_nothing(tmp_path):
    """`wmpc export controller --model-delay 0.1 --model-mu-scale 0.8 --track oval`: the manifest records both,
    the model is the one for friction x 0.8 (another OCP digest), and `make check` replays the demo (recorded with
    the compensation, from the measured states) and counts no allocation in the steps."""
    from wmpc_fmi.cli import main
    from wmpc_fmi.mpc.ocp import OcpSpec

    cat = tmp_path / "catalog.csv"
    cat.write_text(",".join(str(v) for v in THETA_EXPERT) + "\n")
    pkg = tmp_path / "pkg"
    assert main(["export", "controller", "--catalog", str(cat), "--allow-uncertified", "-o", str(pkg), "--track",
                 "oval", "--demo-seconds", "2", "--model-delay", "0.1", "--model-mu-scale", "0.8"]) == 0
    manifest = json.loads((pkg / "manifest.json").read_text())
    assert manifest["assumptions"] == {"model_delay_s": 0.1, "model_mu_scale": 0.8}
    assert manifest["ocp_digest"] != OcpSpec().digest()
    assert "#define WMPC_MODEL_DELAY_S 0.1" in (pkg / "wmpc_catalog.h").read_text()
    out = run(["make", "-s", "check"], pkg).stdout
    assert "0 during" in out and "delay compensation 0.1 s" in out
    try:
        rc = main(["export", "controller", "--catalog", str(cat), "--allow-uncertified", "-o", str(tmp_path / "bad"),
                   "--model-delay", "-1"])
    except SystemExit as exc:
        rc = exc.code
    assert rc == 2 and not (tmp_path / "bad" / "manifest.json").exists()
