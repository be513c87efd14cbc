"""A SIL scenario's bus loop as one FMU: plant, policy and NMPC vECUs and the bus-simulation FMU wired in an SSP
2.0 (:func:`wmpc_fmi.export.ssp.write_bus_loop_ssp`), assembled into a container FMU by fmu-manipulation-toolbox's
builder (``fmu_manipulation_toolbox.assembly.Assembly``: it reads the SSP, embeds the FMUs and its linux64 runtime)
and run by ``fmpy.simulate_fmu``, a tool no one here wrote.

:func:`scenario_loop` builds what the master's ``wmpc sil run --backend fmu`` builds for the same scenario (the
controller exported with the shipped catalog, its controller FMU, the CAN plant FMU of its loop profile, the policy
vECU FMU of the scenario's ONNX policy) and gives the FMUs the scenario's reference (their
``resources/reference.csv``, written as the master writes the files it sets as ``reference_file``) and the plant its
start state (the SSP's ``start.ssv``, the container's start values).

Order matters to the container's runtime: it sweeps its FMUs in their SSD order in each event iteration, setting
an FMU's clocked inputs only from output clocks read before it in the sweep. With the bus first, the frames the
nodes sent at the end of a step reach the bus in the next pass and the bus's deliveries reach the nodes in that
same pass (docs/vecu.md, "The loop as an SSP 2.0 and a container FMU").
"""

from __future__ import annotations

import json
import logging
import shutil
import tempfile
import time
import zipfile
from dataclasses import dataclass
from pathlib import Path

from ..errors import ConfigError, FmuError

log = logging.getLogger(__name__)

PLANT_INITIAL = ("x0", "y0", "psi0", "v0", "v_lat0", "r0", "delta0")
#: container outputs read after a run: container name -> (component, variable)
OUTPUTS = {"controller.lat_dev": ("controller", "lat_dev"), "controller.vel_dev": ("controller", "vel_dev"),
           "controller.path_s": ("controller", "path_s"), "controller.node_state": ("controller", "node_state"),
           "controller.fallbacks": ("controller", "fallbacks"),
           "controller.rejected_frames": ("controller", "rejected_frames"),
           "controller.safe_stop": ("controller", "safe_stop"), "bus.frames_routed": ("bus", "frames_routed"),
           "bus.format_errors": ("bus", "format_errors"), "controller.near_index": ("controller", "near_index"),
           **{f"plant.{k}": ("plant", k) for k in ("x", "y", "psi", "v_lon")}}


@dataclass(frozen=True)
class LoopSetup:
    """The FMUs of a scenario's bus loop and the plant's start state."""

    nodes: dict  # bus port -> node FMU
    bus: Path
    x0: dict
    scenario: str
    ref: object  # the scenario's Reference (the metrics are computed on it as the master computes them)
    metric: str  # the loop profile's metric
    secoc: dict  # component -> its secoc_key_* String parameters (the scenario's SecOC session; empty: off)


def with_reference(fmu: Path, csv: Path, out: Path) -> Path:
    """A copy of ``fmu`` at ``out`` whose ``resources/reference.csv`` is ``csv`` (the node reads it by default)."""
    out.parent.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(fmu) as zin, zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            data = csv.read_bytes() if item.filename == "resources/reference.csv" else zin.read(item.filename)
            zout.writestr(item, data)
    return out


def scenario_loop(scenario: str | Path, out: str | Path, *, package: str | Path | None = None) -> LoopSetup:
    """Build the node FMUs and the bus FMU of ``scenario`` into ``out`` (cached as the master caches them);
    ``package``: a built controller package (default: exported into ``out`` as ``wmpc sil run`` does).

    Raises:
        ConfigError: a scenario whose policy is not an ONNX file (the loop needs the policy vECU FMU), bad input.
        BuildError: an FMU does not build.
    """
    from ..can.artifacts import prepare
    from ..can.codec import Codec
    from ..can.loop import load_reference, receivers_of, track_options
    from ..can.scenario import load_scenario
    from ..can.secoc import SecocSession
    from ..can.vecu import secoc_parameters
    from ..can.vecu_policy import write_policy_reference_csv
    from ..mpc.profile import get_profile
    from ..sim.lap import start_state
    from ..vehicle import load_vehicle_params
    from .bus_fmu import build_bus_fmu
    from .controller import MANIFEST, write_reference_csv
    from .controller_fmu import cached_controller_fmu
    from .plant_fmu3 import cached_plant_fmu3
    from .policy_fmu import cached_policy_fmu
    from .policy_package import shipped_policy

    scn = load_scenario(scenario)
    cfg = scn.config
    spec = str(cfg.policy)
    if spec in ("auto", "shipped"):
        onnx = shipped_policy()
    elif spec.endswith(".onnx"):
        onnx = Path(spec)
    else:
        raise ConfigError(f"{scn.source}: policy {spec!r}: the container loop runs the policy vECU FMU, built from "
                          "an ONNX file (auto, shipped or FILE.onnx)")
    out = Path(out)
    _, pkg = prepare(out, package=package)
    manifest = json.loads((pkg / MANIFEST).read_text())
    ref = load_reference(cfg.track, track_options(cfg, pkg))
    x = start_state(ref, cfg.start_index, get_profile(manifest.get("profile", "paper")).start,
                    load_vehicle_params())[:7]
    refs = out / "loop"
    refs.mkdir(parents=True, exist_ok=True)
    ctrl = with_reference(cached_controller_fmu(out, pkg), write_reference_csv(refs / "reference.csv", ref),
                          refs / "WmpcController.fmu")
    pol = with_reference(cached_policy_fmu(out, onnx),
                         write_policy_reference_csv(refs / "policy_reference.csv", ref), refs / "WmpcPolicy.fmu")
    plant = cached_plant_fmu3(out, manifest.get("profile", "paper"))
    bus = build_bus_fmu(refs)
    codec = Codec()
    session = SecocSession(cfg.secoc, codec.secured, receivers_of(codec))  # ephemeral keys, as the master's run
    keys = {"controller": secoc_parameters(session, ("ActuatorCmd", "WeightSelect")),
            "plant": secoc_parameters(session, ("ActuatorCmd",)), "policy": secoc_parameters(session, ("WeightSelect",))}
    return LoopSetup({"Plant": plant, "Policy": pol, "Controller": ctrl}, bus,
                     dict(zip(PLANT_INITIAL, map(float, x))), scn.name, ref,
                     get_profile(manifest.get("profile", "paper")).metric, keys)


def write_scenario_ssp(setup: LoopSetup, ssp: str | Path, stop_time: float = 60.0) -> Path:
    """The loop of ``setup`` as an SSP 2.0 package (the plant's start state in ``resources/start.ssv``)."""
    from .ssp import write_bus_loop_ssp

    return write_bus_loop_ssp(ssp, setup.nodes, setup.bus, parameters={"plant": setup.x0}, stop_time=stop_time,
                              outputs={comp: sorted({v for c, v in OUTPUTS.values() if c == comp})
                                       for comp in ("controller", "plant")})


def build_container(ssp: str | Path, out: str | Path, x0: dict, secoc: dict | None = None) -> Path:
    """Assemble the SSP into ``<out>/<ssp stem>.fmu`` with fmu-manipulation-toolbox (an FMI 3.0 container: the
    embedded FMUs are FMI 3.0 LS-BUS nodes), the plant's start state and ``secoc`` (component -> its
    ``secoc_key_*`` parameters; they sit in the container's ``container.txt``: ephemeral keys, for this run only)
    as start values, :data:`OUTPUTS` exposed.

    Raises:
        FmuError: the toolbox refuses the SSP (its message).
    """
    from fmu_manipulation_toolbox.assembly import Assembly, AssemblyError

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    ssp = Path(ssp)
    local = out / ssp.name
    if local.resolve() != ssp.resolve():
        shutil.copyfile(ssp, local)
    try:
        asm = Assembly(local.name, default_step_size=0.02, fmu_directory=out, default_auto_input=False,
                       default_auto_output=False, default_auto_link=False)
        names = {Path(n).name: n for n in asm.root.fmu_names_list}
        comp_file = {"controller": "WmpcController.fmu", "bus": "WmpcCanBus.fmu", "plant": "VehiclePlantCan.fmu"}
        for name, (comp, var) in OUTPUTS.items():
            asm.root.add_output(names[comp_file[comp]], var, name)
        for k, v in x0.items():
            asm.root.add_start_value(names["VehiclePlantCan.fmu"], k, repr(float(v)))
        comp_file.update(policy="WmpcPolicy.fmu")
        for comp, params in (secoc or {}).items():
            for k, v in params.items():
                asm.root.add_start_value(names[comp_file[comp]], k, v)
        asm.make_fmu(fmi_version=3)
    except AssemblyError as exc:
        raise FmuError(f"{ssp}: fmu-manipulation-toolbox cannot assemble it: {exc}") from exc
    return out / f"{local.stem}.fmu"


def run_container(fmu: str | Path, stop_time: float, setup: LoopSetup) -> dict:
    """Run the container FMU with ``fmpy.simulate_fmu`` (20 ms steps): the lateral and velocity deviations of the
    plant's state as the master measures them (``true_deviation``, and the authors' nearest-point metric where
    the loop profile says so, on the controller's ``near_index``), the NMPC's own ``lat_dev``, the counters."""
    import numpy as np
    from fmpy import simulate_fmu

    from ..can.loop import true_deviation
    from ..sim.lap import nearest_point_deviation

    t0 = time.perf_counter()
    def on_log(_env, status, _category, message):  # fmi3LogMessageCallback
        # the runtime logs its banner at Error ("Solver configure...."); a failed call still fails simulate_fmu
        log.info("[container %s] %s", status, message.decode("utf-8", "replace") if message else "")

    res = simulate_fmu(str(fmu), stop_time=stop_time, step_size=0.02, output_interval=0.02, output=list(OUTPUTS),
                       logger=on_log)
    wall = time.perf_counter() - t0
    rows = res[1:]  # row 0: before the first step
    lat, vel, s_hint = np.empty(len(rows)), np.empty(len(rows)), 0.0
    for i, r in enumerate(rows):
        x = (r["plant.x"], r["plant.y"], r["plant.psi"], r["plant.v_lon"])
        s_hint, lat[i], vel[i], _ = true_deviation(setup.ref, x[0], x[1], x[3], s_hint)
        if setup.metric == "nearest" and r["controller.near_index"] >= 0:
            lat[i], vel[i] = nearest_point_deviation(setup.ref, int(r["controller.near_index"]), x)
    nmpc_lat = np.asarray(rows["controller.lat_dev"], float)
    if not (np.all(np.isfinite(lat)) and np.all(np.isfinite(nmpc_lat))):
        raise FmuError(f"{fmu}: lateral deviation not finite in the container run")
    return {"sim_s": float(res["time"][-1]), "cycles": int(len(lat)), "wall_s": wall,
            "rms_lat_m": float(np.sqrt(np.mean(lat ** 2))), "max_abs_lat_m": float(np.max(np.abs(lat))),
            "rms_vel_mps": float(np.sqrt(np.mean(vel ** 2))),
            "nmpc_rms_lat_m": float(np.sqrt(np.mean(nmpc_lat ** 2))),
            "nmpc_max_abs_lat_m": float(np.max(np.abs(nmpc_lat))), "path_s_m": float(res["controller.path_s"][-1]),
            "frames_routed": int(res["bus.frames_routed"][-1]), "format_errors": int(res["bus.format_errors"][-1]),
            "fallbacks": int(res["controller.fallbacks"][-1]),
            "rejected_frames": int(res["controller.rejected_frames"][-1]),
            "safe_stop": bool(res["controller.safe_stop"][-1]),
            "node_state_final": int(res["controller.node_state"][-1])}


def run_scenario_container(scenario: str | Path, out: str | Path, stop_time: float = 60.0) -> dict:
    """Build the scenario's FMUs, the SSP 2.0, the container, and run it; the summary (also ``out/loop/
    container.json``)."""
    from .ssp import check_ssp2

    out = Path(out)
    setup = scenario_loop(scenario, out)
    with tempfile.TemporaryDirectory(prefix="wmpc_container_") as tmp:
        ssp = write_scenario_ssp(setup, Path(tmp) / "wmpc_bus_loop.ssp", stop_time)
        problems = check_ssp2(ssp)
        if problems:
            raise FmuError(f"{ssp}: " + "; ".join(problems))
        shutil.copyfile(ssp, out / "loop" / ssp.name)
        fmu = build_container(ssp, Path(tmp) / "container", setup.x0, setup.secoc)
        final = out / "loop" / fmu.name
        shutil.copyfile(fmu, final)
    summary = {"scenario": setup.scenario, "container": str(final), "ssp": str(out / "loop" / ssp.name),
               **run_container(final, stop_time, setup)}
    (out / "loop" / "container.json").write_text(json.dumps(summary, indent=2))
    return summary
