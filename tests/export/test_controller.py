"""The exported C controller package: catalog header, loader, selection, equivalence, bad input."""

import json
import re

import numpy as np
import pytest

from wmpc_fmi.cli import main
from wmpc_fmi.errors import ParameterError, WmpcError
from wmpc_fmi.export.controller import ExportedController, build_package, export_controller
from wmpc_fmi.mpc.catalog import Catalog
from wmpc_fmi.mpc.controller import Controller
from wmpc_fmi.mpc.ocp import THETA_EXPERT
from wmpc_fmi.mpc.rti import RtiController
from wmpc_fmi.sim import CasadiPlant, ClosedLoop
from wmpc_fmi.track import load_track

SETS = np.array([THETA_EXPERT,
                 [4.7, 1.2, 11.9, 5.9, 276.6, 630.2, 1555.4],
                 [5.8, 3.2, 23.1, 5.5, 350.2, 1295.4, 1984.0]])


@pytest.fixture(autouse=True)
def _in_process_on_the_packages_blasfeo(monkeypatch):
    """The package links the casadi wheel's BLASFEO (export.controller); the in-process solver takes the
    AVX2 build where there is one (WMPC_BLASFEO=auto), whose commands differ in the last bits (~5e-8).
    Bit-identical commands need the same BLASFEO on both sides."""
    monkeypatch.setenv("WMPC_BLASFEO", "wheel")


class Lockstep(Controller):
    """Steps controller ``a`` (which drives the plant) and ``b`` on the same state and records how far
    their commands are apart. Set changes go to ``a`` as θ and to ``b`` as a catalog index."""

    def __init__(self, a, b):
        super().__init__(a.theta)
        self.a, self.b, self.spec = a, b, a.spec
        self.max_diff, self.n_compared, self.status, self.loop = 0.0, 0, [], None

    def set_reference(self, ref):
        self.a.set_reference(ref)
        self.b.set_reference(ref)

    def _set_theta(self, theta):
        self.a.set_theta(theta)
        self.b.select(int(np.flatnonzero(np.all(self.b.table == theta, axis=1))[0]))

    def _reset(self):
        self.a.reset()
        self.b.reset()

    def _step(self, x):
        ra, rb = self.a.step(x), self.b.step(x)
        self.max_diff = max(self.max_diff, float(np.max(np.abs(ra.cmd - rb.cmd))))
        self.n_compared += 1
        self.status.append(int(ra.status))
        assert ra.status == rb.status
        return ra


def lockstep_loop(ref, a, b, plant):
    both = Lockstep(a, b)
    both.loop = ClosedLoop(ref, both, plant)
    both.loop.reset(0)
    return both


def write_csv(path, rows):
    path.write_text("\n".join(",".join(str(v) for v in row) for row in rows) + "\n")
    return path


@pytest.fixture(scope="module")
def package(tmp_path_factory):
    d = tmp_path_factory.mktemp("controller")
    cat_file = write_csv(d / "catalog.csv", SETS)
    pkg = export_controller(cat_file, d / "pkg")
    build_package(pkg)
    return pkg, Catalog.load(cat_file)


@pytest.fixture
def controller(package):
    with ExportedController.load(package[0]) as c:
        yield c


def header_hash(pkg):
    text = (pkg / "wmpc_catalog.h").read_text()
    h = re.search(r'#define WMPC_CATALOG_HASH "([0-9a-f]{64})"', text).group(1)
    h32 = int(re.search(r"#define WMPC_CATALOG_HASH32 (\d+)UL", text).group(1))
    return h, h32


def test_header_hash_is_the_catalog_content_hash(package, tmp_path):
    pkg, cat = package
    h, h32 = header_hash(pkg)
    assert h == Catalog.load(pkg / "catalog.json").content_hash == cat.content_hash
    assert h32 == cat.hash32
    assert json.loads((pkg / "manifest.json").read_text())["catalog_hash"] == h
    changed = SETS.copy()
    changed[1, 2] += 0.001
    other = export_controller(write_csv(tmp_path / "changed.csv", changed), tmp_path / "pkg")
    h2, h2_32 = header_hash(other)
    assert h2 == Catalog.load(tmp_path / "changed.csv").content_hash
    assert h2 != h and h2_32 != h32


def test_loader_reads_the_compiled_table(package, controller):
    _, cat = package
    assert controller.n_sets == len(cat) == 3
    assert np.array_equal(controller.table, cat.theta)  # the same doubles, not just close
    assert controller.catalog_hash == cat.content_hash and controller.hash32 == cat.hash32
    assert controller.active_set == controller.default_set == cat.default
    assert controller.spec.N == 38


def test_select_out_of_range_keeps_the_active_set(controller):
    controller.select(2)
    for bad in (3, -1, 1000):
        assert controller.lib.wmpc_controller_select(controller._ctx, bad) == 7  # WMPC_BAD_ARGUMENT
        with pytest.raises(ParameterError, match=r"select\(.*\): no such set.*valid 0\.\.2; set 2 stays"):
            controller.select(bad)
        assert controller.active_set == 2
    assert np.array_equal(controller.theta, SETS[2])
    with pytest.raises(ParameterError, match="catalog sets only"):
        controller.set_theta([10, 1, 10, 1, 100, 1000, 1000])
    assert controller.active_set == 2 and np.array_equal(controller.theta, SETS[2])
    controller.set_theta(SETS[1])  # a catalog row selects its index
    assert controller.active_set == 1


def test_same_commands_as_in_process_on_oval(package):
    """~12 s on the oval with a set switch every 1.6 s: the exported code gives the in-process commands."""
    pkg, cat = package
    with RtiController(theta=cat[cat.default]) as a, ExportedController.load(pkg) as b:
        both = lockstep_loop(load_track("oval"), a, b, CasadiPlant())
        for k in range(8):
            both.loop.run(80, theta=cat[k % len(cat)])
        assert both.n_compared >= 640
        assert both.max_diff == 0.0, f"commands differ by {both.max_diff}"
        assert b.timing()["n_steps"] == both.n_compared
        assert all(s <= 1 for s in both.status)


def test_exported_package_has_the_fault_injection_hook(package):
    """The package compiles the same driver: its wmpc_inject_qp_failures acts as the in-process one's."""
    from wmpc_fmi.mpc.controller import StepStatus

    pkg, cat = package
    oval = load_track("oval")
    logs = []
    with RtiController(theta=cat[cat.default]) as a, ExportedController.load(pkg) as b:
        for c in (a, b):
            loop = ClosedLoop(oval, c, CasadiPlant())
            loop.reset(0)
            loop.run(20)
            c.inject_qp_failures(4)
            logs.append(loop.run(8))
        with pytest.raises(ParameterError, match="inject_qp_failures"):
            b.inject_qp_failures(-1)
        b.inject_qp_failures(4)
        b.reset()  # clears it
        loop.reset(0)
        assert np.all(loop.run(3).status == StepStatus.OK)
    assert list(logs[1].status[:4]) == [StepStatus.QP_FAILED] * 4 and np.all(logs[1].status[4:] <= 1)
    np.testing.assert_array_equal(logs[0].cmd, logs[1].cmd)
    np.testing.assert_array_equal(logs[0].status, logs[1].status)


def test_exported_package_has_the_cold_start_options(package):
    """reset(cold_plan=..., warm_up_iterations=...) acts in the package as in process (same driver)."""
    pkg, cat = package
    oval = load_track("oval")
    i = int(np.argmax(np.abs(oval.kappa)))
    logs = []
    with RtiController(theta=cat[cat.default]) as a, ExportedController.load(pkg) as b:
        for c in (a, b):
            loop = ClosedLoop(oval, c, CasadiPlant())
            for opts in ({"cold_plan": "reference"}, {"cold_plan": "measured", "warm_up_iterations": 1}):
                loop.reset(i, start="consistent", **opts)
                logs.append(loop.run(10))
        with pytest.raises(ParameterError, match="warm_up_iterations"):
            b.reset(warm_up_iterations=1000)
    assert not np.array_equal(logs[0].cmd, logs[1].cmd)
    for got, want in zip(logs[2:], logs[:2]):
        np.testing.assert_array_equal(got.cmd, want.cmd)


@pytest.mark.parametrize("rows, match", [
    ([[40.0, 1, 10, 1, 100, 1000, 1000]], r"set 0: q_xy=40 outside \[1, 30\]"),
    ([[5.0, 1, 10, 1, 100, 1000]], r"expected 7 columns"),
    ([[5.0, 1, 10, 1, 100, 1000, 1000], [5.0, "nan", 10, 1, 100, 1000, 1000]], r"set 1: q_psi=nan is not finite"),
])
def test_exporter_refuses_bad_catalog(tmp_path, capsys, rows, match):
    bad = write_csv(tmp_path / "bad.csv", rows)
    out = tmp_path / "pkg"
    assert main(["export", "controller", "--catalog", str(bad), "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("wmpc export: error: ") and str(bad) in err and re.search(match, err), err
    assert "Traceback" not in err and not out.exists()


def test_cli_missing_catalog(tmp_path, capsys):
    assert main(["export", "controller", "--catalog", str(tmp_path / "none.json"), "-o", str(tmp_path)]) == 2
    assert "cannot read catalog" in capsys.readouterr().err


def _progress(s, length):
    ds = np.diff(s)
    return float(np.sum(np.where(ds < -length / 2, ds + length, ds)))


@pytest.fixture(scope="module")
def paper_catalog():
    from wmpc_fmi.track import shared_data_dir

    data = shared_data_dir()
    path = data / "reference" / "paper_catalog_F.csv" if data else None
    if path is None or not path.is_file():
        pytest.skip("shared data (paper_catalog_F.csv) not available")
    return path


def test_same_commands_as_in_process_full_monteblanco_lap(paper_catalog, tmp_path):
    """A full Monteblanco lap with the authors' 26 sets, switching every 1.6 s (the RL switching time).

    About 16 s (two controllers and the plant for ~5000 steps), so it stays in the default suite."""
    try:
        ref = load_track("monteblanco")
    except WmpcError as exc:
        pytest.skip(f"monteblanco not available: {exc}")
    cat = Catalog.load(paper_catalog)
    pkg = export_controller(cat, tmp_path / "pkg")
    build_package(pkg)
    with RtiController(theta=cat[cat.default]) as a, ExportedController.load(pkg) as b:
        both = lockstep_loop(ref, a, b, CasadiPlant())
        k, s = 0, [0.0]
        while (progress := _progress(s, ref.length)) < ref.length and k < 150:
            s.extend(both.loop.run(80, theta=cat[(7 * k) % len(cat)]).s)
            k += 1
        assert progress >= ref.length  # a full lap, every set driven
        assert both.max_diff == 0.0, f"commands differ by {both.max_diff}"
        assert all(st <= 1 for st in both.status)  # no fallback steps either


def test_package_compensates_the_delay_as_the_c_loop_does(tmp_path):
    """A catalog that assumes 0.1 s of actuator delay: its package compensates it in wmpc_controller_step
    (wmpc_delay.c, the C loop's own code), so the package driven by the Python loop on a plant with that delay
    gives the C loop's lap (RtiController, the loop compensating), and its manifest records the assumption."""
    import dataclasses

    from wmpc_fmi.mpc.assumptions import ControllerAssumptions
    from wmpc_fmi.sim.perturb import perturbed_plant

    assume = ControllerAssumptions(model_delay_s=0.1)
    cat = dataclasses.replace(Catalog.load(write_csv(tmp_path / "catalog.csv", SETS)), assumptions=assume)
    cat = Catalog.load(cat.save(tmp_path / "catalog.json"))  # the field survives the file
    assert cat.assumptions == assume
    pkg = export_controller(cat, tmp_path / "pkg")
    manifest = json.loads((pkg / "manifest.json").read_text())
    assert manifest["assumptions"] == {"model_delay_s": 0.1, "model_mu_scale": 1.0}
    ref = load_track("oval", usage_lat=0.85, usage_lon=0.85)
    with RtiController(theta=cat[cat.default]) as a:
        loop = ClosedLoop(ref, a, perturbed_plant({"delay_s": 0.1}), backend="c", assume=assume)
        loop.reset(0)
        want = loop.run(300)
    with ExportedController.load(build_package(pkg)) as b:
        assert b.model_delay == pytest.approx(0.1) and b.model_mu_scale == 1.0
        loop = ClosedLoop(ref, b, perturbed_plant({"delay_s": 0.1}), backend="python")
        loop.reset(0)
        got = loop.run(300)
        with pytest.raises(ParameterError, match="set_model_delay"):
            b.set_model_delay(-0.02)
        assert b.model_delay == pytest.approx(0.1)
        b.set_model_delay(0.0)  # no compensation: another lap
        loop.reset(0)
        plain = loop.run(300)
    assert len(got.cmd) == len(want.cmd) == 300
    np.testing.assert_allclose(got.cmd, want.cmd, rtol=0, atol=1e-9)
    np.testing.assert_allclose(got.x, want.x, rtol=0, atol=1e-9)
    assert np.max(np.abs(plain.cmd - want.cmd)) > 1e-3


def test_catalog_assume_records_the_assumptions_and_keeps_the_hash(tmp_path, capsys):
    from wmpc_fmi.mpc.assumptions import ControllerAssumptions

    src = write_csv(tmp_path / "catalog.csv", SETS)
    out = tmp_path / "assumed.json"
    assert main(["catalog", "assume", str(src), "--model-delay", "0.2", "--model-mu-scale", "0.5", "-o", str(out)]) == 0
    cat = Catalog.load(out)
    assert cat.assumptions == ControllerAssumptions(model_delay_s=0.2, model_mu_scale=0.5)
    assert cat.content_hash == Catalog.load(src).content_hash
    assert main(["catalog", "show", str(out)]) == 0
    assert "'model_delay_s': 0.2" in capsys.readouterr().out
    raw = json.loads(out.read_text())
    raw["assumptions"]["model_delay_s"] = -1
    out.write_text(json.dumps(raw))
    with pytest.raises(ParameterError, match="assumptions.*model-delay"):
        Catalog.load(out)


def test_package_estimates_the_friction_as_the_python_estimator_does(package):
    """The package's online estimate (wmpc_friction.c in wmpc_controller_step) on a plant at friction x 0.6: the
    fit's cost per factor equals FrictionEstimator's on the same measured states and commands (1e-9 relative), and
    the estimate is the plant's 0.6; off, or after a reset, it has no samples."""
    from wmpc_fmi.mpc.assumptions import FrictionEstimator
    from wmpc_fmi.sim.perturb import perturbed_plant

    pkg, cat = package
    ref = load_track("oval", usage_lat=0.85, usage_lon=0.85)
    with ExportedController.load(pkg) as b:
        assert b.friction_estimate()[:2] == (None, 0)
        b.set_friction_estimate(True)
        loop = ClosedLoop(ref, b, perturbed_plant({"mu_scale": 0.6}), backend="python")
        loop.reset(0)
        log = loop.run(600)
        mu, n, cost = b.friction_estimate()
        py = FrictionEstimator(b.spec.vehicle)
        py.update(log.x_seen, log.cmd)
        assert n == py.samples and n >= 50
        np.testing.assert_allclose(cost, py.cost, rtol=1e-9, atol=0)
        assert mu == py.estimate() == pytest.approx(0.6)
        b.reset()
        assert b.friction_estimate()[:2] == (None, 0)


def test_package_rounds_the_delay_as_the_assumptions_do(controller):
    from wmpc_fmi.mpc.assumptions import ControllerAssumptions

    for s in (0.0, 0.01, 0.03, 0.05, 0.099, 0.1, 0.11, 2.5):
        controller.set_model_delay(s)
        assert controller.model_delay == pytest.approx(ControllerAssumptions(model_delay_s=s).delay_steps * 0.02), s
    for bad in (-1e-9, 2.6, float("nan"), float("inf")):
        with pytest.raises(ParameterError, match="set_model_delay"):
            controller.set_model_delay(bad)
    assert controller.model_delay == pytest.approx(2.5)
