"""Imports go one way (STYLE.md section 1): vehicle -> track -> mpc -> sim -> {mobo, rl, can} -> export ->
bench -> cli, shared code in ``common``/``errors``. Every ``import`` of the package's own modules is read with
``ast`` (at module level and inside functions alike: a lazy import is still a dependency), and three rules are
checked: no import goes up a layer, no two modules import each other (directly or round a loop), and the
runtime policies (what a controller loads) reach nothing of training or evaluation."""

from __future__ import annotations

import ast
import graphlib
from pathlib import Path

import pytest

import wmpc_fmi

SRC = Path(wmpc_fmi.__file__).resolve().parent

#: layer of each top-level part of the package; a module may import its own layer and those below.
#: ``mobo``, ``rl`` and ``can`` share a layer (siblings; cycles between them are still refused).
LAYERS = {"errors": 0, "common": 0, "data": 0, "": 0, "vehicle": 1, "track": 2, "mpc": 3, "sim": 4, "mobo": 5, "rl": 5,
          "can": 5, "export": 6, "bench": 7, "pipeline": 7, "cli": 8, "demo": 9, "__main__": 9}

#: imports that still go up a layer, each with why; the test fails when one is gone, so the list only shrinks.
KNOWN_UPWARD = {
    # the FMU plant backend opens the plant FMU, whose layout and build cache live with the FMU export
    ("wmpc_fmi.sim.fmu_plant", "wmpc_fmi.export.fmu"),
    # the SIL over CAN runs the exported C controller package and the FMUs on the bus
    ("wmpc_fmi.can.artifacts", "wmpc_fmi.export.controller"),
    ("wmpc_fmi.can.artifacts", "wmpc_fmi.export.fmu"),
    ("wmpc_fmi.can.demo", "wmpc_fmi.export.controller"),
    ("wmpc_fmi.can.loop", "wmpc_fmi.export.controller"),
    ("wmpc_fmi.can.pytest_plugin", "wmpc_fmi.export.controller"),
    ("wmpc_fmi.can.pytest_plugin", "wmpc_fmi.export.fmu"),
    ("wmpc_fmi.can.scenario", "wmpc_fmi.export.controller"),
    # the vECU master sets a perturbation into the plant FMU's parameters, named by the FMU's variable table
    # (fmus/variables.yaml, read by the FMU export)
    ("wmpc_fmi.can.vecu", "wmpc_fmi.export.fmu"),
}

#: the policies a controller runs (ONNX, group rule, constant, fitted Q, PPO) and what they may use of ``rl``
RUNTIME_POLICIES = ("wmpc_fmi.rl.policy", "wmpc_fmi.rl.onnx_policy", "wmpc_fmi.rl.rule", "wmpc_fmi.rl.q_policy")
RUNTIME_RL = {*RUNTIME_POLICIES, "wmpc_fmi.rl.observation", "wmpc_fmi.rl.config"}


def _module_name(path: Path) -> str:
    parts = ["wmpc_fmi", *path.relative_to(SRC).with_suffix("").parts]
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def import_graph() -> dict[str, set[str]]:
    """``{module: {the package's modules it imports}}``; ``from pkg import name`` counts as ``pkg.name`` where
    that is a module, else as ``pkg``."""
    files = {_module_name(p): p for p in SRC.rglob("*.py")}
    graph = {}
    for mod, path in files.items():
        is_pkg = path.name == "__init__.py"
        deps = set()
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                deps |= {a.name for a in node.names if a.name.split(".")[0] == "wmpc_fmi"}
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = mod.split(".") if is_pkg else mod.split(".")[:-1]
                    base = base[:len(base) - (node.level - 1)]
                    target = ".".join(base + ([node.module] if node.module else []))
                else:
                    target = node.module or ""
                if target.split(".")[0] != "wmpc_fmi":
                    continue
                for a in node.names:
                    deps.add(f"{target}.{a.name}" if f"{target}.{a.name}" in files else target)
        deps.discard(mod)
        graph[mod] = {d for d in deps if d in files}
    return graph


def layer(mod: str) -> int:
    parts = mod.split(".")
    return LAYERS[parts[1] if len(parts) > 1 else ""]


@pytest.fixture(scope="module")
def graph():
    return import_graph()


def test_every_part_of_the_package_has_a_layer(graph):
    unknown = sorted({m.split(".")[1] for m in graph if "." in m} - set(LAYERS))
    assert not unknown, f"give these parts of wmpc_fmi a layer in LAYERS: {unknown}"


def test_no_import_goes_up_a_layer(graph):
    upward = {(a, b) for a, deps in graph.items() for b in deps if layer(b) > layer(a)}
    new = sorted(upward - KNOWN_UPWARD)
    assert not new, "imports that go up a layer (STYLE.md section 1):\n" + "\n".join(f"  {a} -> {b}" for a, b in new)
    gone = sorted(KNOWN_UPWARD - upward)
    assert not gone, f"no longer imported, remove from KNOWN_UPWARD: {gone}"


def test_no_modules_import_each_other(graph):
    try:
        tuple(graphlib.TopologicalSorter(graph).static_order())
    except graphlib.CycleError as exc:
        pytest.fail(f"modules that import each other (round a loop): {' -> '.join(exc.args[1])}")


def _reach(graph, start):
    seen, todo = set(), [start]
    while todo:
        for d in graph[todo.pop()] - seen:
            seen.add(d)
            todo.append(d)
    return seen


@pytest.mark.parametrize("policy", RUNTIME_POLICIES)
def test_runtime_policies_reach_nothing_of_training_or_evaluation(graph, policy):
    reach = _reach(graph, policy)
    in_rl = {m for m in reach if m.startswith("wmpc_fmi.rl.")}
    bad = sorted((in_rl - RUNTIME_RL) | {m for m in reach - in_rl if layer(m) >= LAYERS["sim"]})
    assert not bad, f"{policy} imports (directly or through others) {bad}"


def test_the_checker_sees_an_upward_and_a_circular_import():
    """The rules above can fail: a made-up graph with mpc -> sim and a loop is caught by both."""
    fake = {"wmpc_fmi.mpc.rti": {"wmpc_fmi.sim.profile"}, "wmpc_fmi.sim.profile": {"wmpc_fmi.mpc.rti"}}
    assert [(a, b) for a, d in fake.items() for b in d if layer(b) > layer(a)] == [("wmpc_fmi.mpc.rti",
                                                                                    "wmpc_fmi.sim.profile")]
    with pytest.raises(graphlib.CycleError):
        tuple(graphlib.TopologicalSorter(fake).static_order())
    assert "wmpc_fmi.rl.evaluate" in _reach(import_graph(), "wmpc_fmi.rl.rule_fit")
