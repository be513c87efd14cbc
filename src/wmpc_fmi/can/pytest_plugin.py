"""pytest fixtures for writing SIL tests in Python.

Enable them in a ``conftest.py``::

    pytest_plugins = ["wmpc_fmi.can.pytest_plugin"]

and write tests such as::

    def test_my_fault(sil):
        res = sil.run({"track": "oval", "duration": 8.0,
                       "faults": [{"type": "loss", "messages": ["VehPosition"], "rate": 0.2, "start": 2.0}],
                       "criteria": {"max_abs_lat_m": {"max": 2.0}, "safe_stop": {"equals": False}}})
        sil.check(res)                       # fails the test naming every failed criterion
        assert res.summary["extrapolated_cycles"] > 0

Fixtures:
    sil_fmu (session): the plant FMU (built once and cached).
    sil_catalog (session): the catalog of the controller (``--sil-catalog FILE``, else the default catalog).
    sil_package (session): a built controller package for it (``--sil-controller DIR`` to use your own).
    sil (function): a :class:`SilRunner` writing into the test's ``tmp_path``.
"""

from __future__ import annotations

from pathlib import Path

import pytest


def pytest_addoption(parser):
    g = parser.getgroup("wmpc-sil")
    g.addoption("--sil-catalog", default=None, help="catalog file of the SIL controller (default: shipped)")
    g.addoption("--sil-controller", default=None, help="built controller package for SIL tests")


class SilRunner:
    """Runs scenarios (a file or a mapping) against the session's FMU and controller.

    Args:
        fmu: plant FMU. package: built controller package. out: output root (one folder per run).
    """

    def __init__(self, fmu, package, out):
        self.fmu, self.package, self.out = Path(fmu), Path(package), Path(out)
        self.n = 0

    def run(self, scenario, *, keep_messages: bool = False, plot: bool = False, **overrides):
        """Run ``scenario`` (a YAML path, a mapping, or a :class:`~wmpc_fmi.can.scenario.Scenario`) and return
        its :class:`~wmpc_fmi.can.scenario.ScenarioResult`; ``overrides`` replace top-level keys."""
        from .scenario import Scenario, load_scenario, run_scenario, scenario_from_dict

        if isinstance(scenario, Scenario):
            scn = scenario
        elif isinstance(scenario, dict):
            raw = {"name": f"run{self.n}", **scenario, **{k: v for k, v in overrides.items() if v is not None}}
            scn = scenario_from_dict(raw, source="<test>")
        else:
            scn = load_scenario(scenario, **overrides)
        self.n += 1
        return run_scenario(scn, fmu=self.fmu, package=self.package, out=self.out / f"{self.n:02d}_{scn.name}",
                            keep_messages=keep_messages, plot=plot)

    @staticmethod
    def check(result) -> None:
        """Fail the calling test with every failed criterion of ``result``."""
        if not result.passed:
            pytest.fail(f"SIL scenario {result.scenario.name}: " + "; ".join(result.failures), pytrace=False)


@pytest.fixture(scope="session")
def sil_fmu():
    from ..export.fmu import cached_fmu

    return cached_fmu()


@pytest.fixture(scope="session")
def sil_catalog(request):
    from ..mpc.catalog import Catalog
    from ..rl.switching import default_catalog

    path = request.config.getoption("--sil-catalog", default=None)
    return Catalog.load(path) if path else default_catalog()


@pytest.fixture(scope="session")
def sil_package(request, sil_catalog, tmp_path_factory):
    from ..export.controller import build_package, export_controller

    given = request.config.getoption("--sil-controller", default=None)
    if given:
        return Path(given)
    pkg = export_controller(sil_catalog, tmp_path_factory.mktemp("sil") / "controller")
    build_package(pkg)
    return pkg


@pytest.fixture
def sil(sil_fmu, sil_package, tmp_path) -> SilRunner:
    return SilRunner(sil_fmu, sil_package, tmp_path)
