"""The SIL part of ``make demo``: the plant FMU, the exported controller and the policy on a virtual CAN bus.

Three runs on the demo's track: nominal (checked against the in-process evaluation of the same policy,
catalog and track), state frames lost and corrupted, and the policy ECU going silent. Each writes its
summary, CAN logs (``.blf``, ``.asc``) and figures into ``out/<run>``; the nominal log is decoded back
and plotted as ``wmpc sil replay`` does. Without a shipped ``policy.onnx`` the policy ECU runs an
untrained policy, and every row says so.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

log = logging.getLogger(__name__)

NOMINAL_S = 60.0
FAULT_S = 30.0
SILENT_AT = 10.0
STATE = ["VehPosition", "VehMotion", "VehDynamics"]


def scenarios(track: str) -> list[dict]:
    """The demo's scenarios (as scenario-file mappings)."""
    return [
        {"name": "nominal", "description": "no faults", "track": track, "duration": NOMINAL_S,
         "compare_in_process": True,
         "criteria": {"max_abs_lat_m": {"max": 2.0}, "safe_stop": {"equals": False}, "rejected_total": {"max": 0},
                      "bus.load.total": {"max": 0.5}, "in_process.rms_lat_m.ok": {"equals": True},
                      "in_process.rms_vel_mps.ok": {"equals": True}, "in_process.max_abs_lat_m.ok": {"equals": True}}},
        {"name": "loss_and_crc", "description": "10 % of the state frames lost, 5 % with a corrupted CRC, from 5 s",
         "track": track, "duration": FAULT_S,
         "faults": [{"type": "loss", "messages": STATE, "rate": 0.1, "start": min(5.0, FAULT_S / 2), "seed": 1},
                    {"type": "corrupt", "target": "checksum", "messages": STATE, "rate": 0.05,
                     "start": min(5.0, FAULT_S / 2), "seed": 2}],
         "criteria": {"max_abs_lat_m": {"max": 2.0}, "safe_stop": {"equals": False}, "rejected.crc": {"min": 1},
                      "extrapolated_cycles": {"min": 1}}},
        {"name": "policy_silent", "description": f"the policy ECU goes silent at {SILENT_AT:g} s", "track": track,
         "duration": FAULT_S, "faults": [{"type": "silence", "messages": ["WeightSelect"], "start": SILENT_AT}],
         "criteria": {"max_abs_lat_m": {"max": 2.0}, "safe_stop": {"equals": False}, "fallbacks": {"equals": 1}}},
    ]


def run(out: str | Path, *, fmu, package, track: str = "tech") -> list[tuple[str, str, object]]:
    """Run the demo's SIL scenarios; returns ``(name, what, where)`` rows for the demo's result table.

    Raises:
        WmpcError: the bus, FMU, controller or policy cannot be set up.
    """
    from ..export.controller import ExportedController
    from .loop import SilConfig, load_reference, track_options
    from .plot import plot_replay
    from .policy import resolve_policy
    from .replay import read_log
    from .scenario import run_scenario, scenario_from_dict

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    ref = load_reference(track, track_options(SilConfig(), package))
    with ExportedController.load(package) as ctrl:
        policy = resolve_policy("auto", ctrl, ref, out)
    untrained = policy.kind == "untrained"
    tag = " [UNTRAINED policy: no shipped policy.onnx]" if untrained else ""
    rows = [("SIL policy", policy.label, policy.path or "-")]
    table = {}
    for raw in scenarios(track):
        scn = scenario_from_dict({**raw, "policy": "auto"}, source="wmpc_fmi.can.demo")
        res = run_scenario(scn, fmu=fmu, package=package, out=out / scn.name, policy=policy, plot=True)
        s = res.summary
        table[scn.name] = {k: s.get(k) for k in ("rms_lat_m", "max_abs_lat_m", "rms_vel_mps", "rejected", "fallbacks",
                                                  "safe_stop", "extrapolated_cycles", "step_rate_hz", "passed")}
        table[scn.name]["bus_load"] = s["bus"]["load"]["total"]
        verdict = "pass" if res.passed else "FAIL: " + "; ".join(res.failures)
        what = (f"{scn.description}: rms lat {s['rms_lat_m']:.3f} m, max lat {s['max_abs_lat_m']:.3f} m, rms vel "
                f"{s['rms_vel_mps']:.3f} m/s, rejected {s['rejected_total']}, fallbacks {s['fallbacks']}, "
                f"safe stop {'yes' if s['safe_stop'] else 'no'}; {verdict}")
        if "in_process" in s:
            d = s["in_process"]
            table[scn.name]["in_process"] = d
            what += (f"; in-process rms lat {d['rms_lat_m']['in_process']:.3f} m ({100 * d['rms_lat_m']['rel_diff']:+.1f} %),"
                     f" rms vel {d['rms_vel_mps']['in_process']:.3f} m/s ({100 * d['rms_vel_mps']['rel_diff']:+.1f} %); "
                     f"bus load {100 * s['bus']['load']['total']:.1f} % of {s['bus']['bitrate'] // 1000} kbit/s, "
                     f"{s['step_rate_hz']:.0f} cycles/s")
        rows.append((f"SIL {scn.name}", what + tag, out / scn.name / "timeline.png"))
        if scn.name == "nominal":
            blf = next(p for p in s["logs"] if p.endswith(".blf"))
            d = read_log(blf)
            png = plot_replay(d, out / scn.name / "replay.png", title=f"replay of {Path(blf).name}")
            rows.append(("SIL replay", f"{sum(d['frames'].values())} frames decoded from the BLF log, "
                         f"{sum(d['crc_errors'].values())} CRC errors", png))
    (out / "summary.json").write_text(json.dumps({"policy": policy.info(), "track": ref.name, "runs": table},
                                                 indent=1, default=str))
    return rows
