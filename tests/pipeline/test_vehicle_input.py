"""A vehicle file as a pipeline input: it keys every stage, every stage runs with it, and the paths that build a
plant, a controller or a reference really get it (no silent fallback to the packaged vehicle)."""

from __future__ import annotations

import json
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

from wmpc_fmi.errors import ConfigError
from wmpc_fmi.pipeline import stages as stages_mod
from wmpc_fmi.pipeline.runner import run_pipeline
from wmpc_fmi.sim.version import vehicle_digest
from wmpc_fmi.vehicle import VEHICLE_ENV, load_vehicle_params, use_vehicle

STAGE_FACTORIES = ("_run_mobo", "_adopt_run", "_reduce", "_certify", "_rule", "_fqi", "_ppo", "_export",
                   "_evaluate", "_report")


def _vehicle_text(mass: float = 2600.0, v_max: float = 30.0) -> str:
    text = resources.files("wmpc_fmi.data").joinpath("vehicle_edgar.yaml").read_text()
    lines = []
    for line in text.splitlines():
        key = line.strip().split(":")[0]
        if key == "m" and line.startswith("  "):
            line = f"  m: {mass}"
        elif key == "v_max" and line.startswith("  "):
            line = f"  v_max: {v_max}"
        lines.append(line)
    return "\n".join(lines) + "\n"


@pytest.fixture
def stub_stages(monkeypatch):
    """Every stage's work replaced by one that writes the vehicle it runs with (and its upstream outputs)."""
    def factory(name):
        def make(*_a, **_k):
            def run(ctx):
                up = {d: {n: Path(p).read_text() for n, p in o.items()} for d, o in sorted(ctx.inputs.items())}
                (ctx.out / "out.json").write_text(json.dumps({"stage": name, "vehicle": vehicle_digest(), "up": up}))
                return {"out": "out.json"}
            return run
        return make

    for f in STAGE_FACTORIES:
        monkeypatch.setattr(stages_mod, f, factory(f))


def _outputs(out: Path) -> dict:
    return {p.parent.name: json.loads(p.read_text()) for p in out.glob("*/out.json")}


def test_a_changed_vehicle_reruns_every_stage_and_an_unchanged_one_none(tmp_path, stub_stages, monkeypatch,
                                                                       pipeline_file):
    monkeypatch.delenv(VEHICLE_ENV, raising=False)
    car = tmp_path / "car.yaml"
    car.write_text(_vehicle_text(mass=2600.0))
    pipe = pipeline_file(tmp_path)
    stages, out, _ = stages_mod.build_stages(pipe)
    assert [s.name for s in stages] == ["mobo", "reduce", "certify", "rule", "learn", "export", "evaluate", "report"]
    first = run_pipeline(stages, out, progress=lambda _: None)
    assert [o.status for o in first] == ["ran"] * 8
    want = vehicle_digest(load_vehicle_params(car))
    assert want != vehicle_digest(load_vehicle_params())  # the file is not the packaged car
    assert {s: o["vehicle"] for s, o in _outputs(out).items()} == {s.name: want for s in stages}
    assert all(s.params["vehicle"]["digest"] == want for s in stages)
    assert VEHICLE_ENV not in __import__("os").environ  # set only while a stage runs
    # 1. unchanged: every stage current
    again = run_pipeline(stages_mod.build_stages(pipe)[0], out, progress=lambda _: None)
    assert [o.status for o in again] == ["skipped"] * 8
    # 2. a comment added: the same parameters, nothing reruns
    car.write_text(car.read_text() + "# a note\n")
    assert [o.status for o in run_pipeline(stages_mod.build_stages(pipe)[0], out, progress=lambda _: None)] == \
        ["skipped"] * 8
    # 3. another mass: every stage reruns, with the new vehicle, and the lap stages' evaluation versions change
    versions = {s.name: (s.evaluation or {}).get("id") for s in stages}
    car.write_text(_vehicle_text(mass=2700.0))
    stages2 = stages_mod.build_stages(pipe)[0]
    changed = run_pipeline(stages2, out, progress=lambda _: None)
    assert [o.status for o in changed] == ["ran"] * 8
    assert {o["vehicle"] for o in _outputs(out).values()} == {vehicle_digest(load_vehicle_params(car))}
    for s in stages2:
        if versions[s.name] is not None:
            assert s.evaluation["id"] != versions[s.name], s.name


def test_no_vehicle_keeps_the_keys_of_pipelines_made_before_it_was_an_input(tmp_path, stub_stages, monkeypatch,
                                                                           pipeline_file):
    monkeypatch.delenv(VEHICLE_ENV, raising=False)
    stages, out, _ = stages_mod.build_stages(pipeline_file(tmp_path, vehicle=None))
    assert not any("vehicle" in s.params for s in stages)
    run_pipeline(stages, out, progress=lambda _: None)
    assert {o["vehicle"] for o in _outputs(out).values()} == {vehicle_digest(load_vehicle_params())}


@pytest.mark.parametrize("value, needle", [
    ("missing.yaml", "vehicle = 'missing.yaml': no such vehicle file"),
    ("[1, 2]", "vehicle = [1, 2]: must be the path of a vehicle file"),
])
def test_a_bad_vehicle_entry_is_refused_before_any_stage(tmp_path, value, needle, monkeypatch, pipeline_file):
    monkeypatch.setattr(stages_mod, "_build", lambda *a: pytest.fail("stages built despite a bad vehicle"))
    with pytest.raises(ConfigError, match=needle.replace("[", r"\[").replace("]", r"\]")):
        stages_mod.build_stages(pipeline_file(tmp_path, vehicle=value))


def test_a_malformed_vehicle_file_names_the_field(tmp_path, monkeypatch, pipeline_file):
    monkeypatch.setattr(stages_mod, "_build", lambda *a: pytest.fail("stages built despite a bad vehicle"))
    (tmp_path / "car.yaml").write_text(_vehicle_text().replace("  m: 2600.0", "  m: heavy"))
    with pytest.raises(ConfigError, match=r"pipe.yaml: vehicle: .*car.yaml: chassis.m = 'heavy': must be a number"):
        stages_mod.build_stages(pipeline_file(tmp_path))


def _digest_here() -> str:
    return vehicle_digest()


def test_the_paths_that_build_plants_controllers_and_references_get_the_vehicle_in_use(tmp_path, monkeypatch):
    """Each stage's lap code, run under ``use_vehicle``: MOBO's evaluator, its worker processes, the RL
    environment (learner, rule and evaluation drive it), the plant FMU's parameters and the C package."""
    from wmpc_fmi.export.controller import export_controller
    from wmpc_fmi.export.fmu import fmu_spec
    from wmpc_fmi.mobo.evaluate import EvalSettings, SegmentEvaluator
    from wmpc_fmi.mobo.executor import map_calls
    from wmpc_fmi.rl.config import EnvOptions
    from wmpc_fmi.rl.env import WmpcEnv
    from wmpc_fmi.rl.switching import default_catalog
    from wmpc_fmi.track import load_track

    monkeypatch.delenv(VEHICLE_ENV, raising=False)
    car = tmp_path / "car.yaml"
    car.write_text(_vehicle_text(mass=2600.0, v_max=30.0))
    default = load_vehicle_params()
    with use_vehicle(car) as veh:
        assert veh.chassis.m == 2600.0 and veh.limits.v_max == 30.0
        # references: the speed profile of this car
        assert float(np.max(load_track("oval").v)) <= 30.0 + 1e-9 < float(np.max(load_track("oval", vehicle=default).v))
        # MOBO's evaluator (certification's laps build the same controller and plant)
        ev = SegmentEvaluator(EvalSettings(tracks=("oval",), max_segments_per_group=1, max_segment_length=10.0))
        try:
            assert ev.controller.spec.vehicle == veh and ev.plant.vehicle == veh
        finally:
            ev.close()
        # certification's laps: the plant and the controller library it caches per process are this car's
        from wmpc_fmi.mobo import certify
        from wmpc_fmi.mpc.ocp import THETA_EXPERT

        rows = certify._lap_worker("oval", (), 0.2, (2.0, 1.02), [THETA_EXPERT])
        assert len(rows) == 1 and rows[0]["driven_s"] > 0
        plants = [v for k, v in certify._PLANT.items() if k[0] == "plant" and k[-1] == vehicle_digest(veh)]
        assert plants and plants[0].vehicle == veh
        # worker processes of the executor (MOBO, certification, evaluation matrices)
        assert map_calls(_digest_here, [(), ()], workers=2) == [vehicle_digest(veh)] * 2
        # the RL environment
        env = WmpcEnv(EnvOptions(tracks=("oval",), episode_length=2))
        try:
            env.reset(seed=0)
            assert env._controller.spec.vehicle == veh and env._plant.vehicle == veh
        finally:
            env.close()
        # exports: the plant FMU's parameter start values, the C package's model constants and manifest
        starts = {v.key: v.start_si for v in fmu_spec().variables if v.causality == "parameter"}
        assert starts["m"] == 2600.0
        pkg = export_controller(default_catalog(), tmp_path / "pkg")
        man = json.loads((pkg / "manifest.json").read_text())
        assert man["vehicle"]["digest"] == vehicle_digest(veh) and man["vehicle"]["name"] == veh.name
    assert load_vehicle_params() == default  # restored after the block
