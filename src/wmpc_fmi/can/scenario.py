"""SIL scenarios as tests: a YAML file names the run (track, duration, policy, bus, faults) and its pass
criteria; :func:`run_scenario` drives it and checks them, :func:`junit_xml` reports a folder of them.

A scenario file (see ``hil_sim/*.yaml``)::

    name: frame_loss                 # default: the file name
    description: 10 % of the state frames lost
    track: oval                      # built-in name or track file
    track_options: catalog           # or {usage_lat: 0.85, usage_lon: 0.85}; catalog = as the catalog was certified
    duration: 20.0                   # simulated seconds (or `laps: 1`)
    policy: auto                     # auto | shipped | untrained | default | constant:K | file.onnx | rule.json
    bus: {interface: virtual, channel: wmpc_sil, bitrate: 500000}
    controller: {select_timeout_s: 3.4, stale_max_s: 0.2}
    secoc: {enabled: true, keys: null, attempts: 1}   # keys: a key file; null: random keys for this run
    compare_in_process: false        # also drive the in-process evaluation and report the differences
    perturb: {mu_scale: 0.8, delay_s: 0.05}   # the plant is not the model (sim.perturb's file format)
    faults:
      - {type: loss, messages: [VehPosition, VehMotion, VehDynamics], rate: 0.1, start: 2.0, seed: 1}
    criteria:                        # required; `criteria: none` for a run with no pass criteria
      max_abs_lat_m: {max: 2.0}      # any summary.json leaf, dotted for nested ones (checked at load)
      safe_stop: {equals: false}
      extrapolated_cycles: {min: 1}
      in_process.rms_lat_m.rel_diff: {abs_max: 0.05}
    attacks:                         # an attacker node on the bus (wmpc_fmi.can.attacks)
      - {type: spoof, messages: [ActuatorCmd, WeightSelect], start: 2.0}
    compare_nominal: true            # also run it without attacks and faults: nominal.<metric>.rel_diff

Every problem of a file is reported at once with the file and field (:class:`~wmpc_fmi.errors.ConfigError`).
"""

from __future__ import annotations

import json
import logging
import math
import re
import time
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field, replace
from functools import lru_cache
from pathlib import Path

from ..common.files import read_yaml_mapping
from ..errors import ConfigError
from ..vehicle import SIM_DT
from .attacks import Attack
from .bus import BusConfig
from .dbc import REQUIRED
from .faults import Fault
from .loop import SilConfig, SilResult, load_reference, run_sil, summary_template
from .nodes import ControllerOptions
from .secoc import SecocConfig

log = logging.getLogger(__name__)

#: top-level keys of a scenario file
SCENARIO_KEYS = {"name", "description", "track", "duration", "laps", "start_index", "policy", "realtime", "bus",
                 "controller", "faults", "criteria", "logs", "compare_in_process", "abort_lat_m", "switching_time",
                 "track_options", "perturb", "secoc", "attacks", "compare_nominal"}
OPS = ("max", "min", "equals", "abs_max")


#: upper bounds of a scenario's numbers (a run longer than 10 h of simulated time would hold the machine for hours)
LIMITS = {"duration": 36000.0, "laps": 100.0, "abort_lat_m": 1e3, "switching_time": 60.0}

#: a scenario that says it has no pass criteria (a run that always passes, on purpose)
NO_CRITERIA = "none"


@lru_cache(maxsize=1)
def metric_template() -> dict:
    """Every metric a scenario's criteria may name: the SIL summary of an empty run
    (:func:`~wmpc_fmi.can.loop.summary_template`, built by the same code as a real run's) with the in-process
    comparison :func:`run_scenario` adds. Treat as read-only."""
    from .compare import COMPARED, compare

    tpl = summary_template()
    one = dict.fromkeys(COMPARED, 1.0)
    tpl["in_process"] = compare(one, one)
    tpl["in_process_completed"] = True
    tpl["nominal"] = {**{m: {"value": 1.0, "nominal": 1.0, "rel_diff": 0.0} for m in NOMINAL_METRICS},
                      "completed": True}
    return tpl


def metric_problem(metric: str) -> str | None:
    """Why ``metric`` (a dotted summary path) names no leaf of :func:`metric_template`, or ``None`` if it does.

    The message lists the valid names at the level where the path leaves the template.
    """
    cur = metric_template()
    parts = str(metric).split(".")
    for i, part in enumerate(parts):
        here = ".".join(parts[:i])
        if not isinstance(cur, dict):
            return (f"unknown metric {metric!r}: {here!r} is a value, not a group (no {part!r} under it)")
        if part not in cur:
            valid = ", ".join(sorted(map(str, cur)))
            return f"unknown metric {metric!r}; valid {'under ' + repr(here) if here else 'metrics'}: {valid}"
        cur = cur[part]
    if isinstance(cur, dict):
        return f"{metric!r} is a group, not a value; name one of: " + ", ".join(f"{metric}.{k}" for k in sorted(cur))
    return None


@dataclass(frozen=True)
class Criterion:
    """One pass criterion: summary value at ``metric`` (dotted path) compared with ``limit`` by ``op``."""

    metric: str
    op: str
    limit: object

    def check(self, summary: dict) -> CriterionResult:
        value = _lookup(summary, self.metric)
        if value is None:
            why = "none (no safe stop, or the car did not come to rest)" if self.metric in (
                "safe_stop_t", "safe_stop_max_lat_m", "rest_lat_m") else "not in the summary"
            return CriterionResult(self, None, False, f"{self.metric}: {why}")
        if self.op == "equals":
            ok = value == self.limit
            text = f"{self.metric} = {value!r}, expected {self.limit!r}"
        else:
            v = float(value)
            lim = float(self.limit)
            if self.op == "max":
                ok = v <= lim
                text = f"{self.metric} = {v:.6g} {'<=' if ok else '>'} max {lim:g}"
            elif self.op == "min":
                ok = v >= lim
                text = f"{self.metric} = {v:.6g} {'>=' if ok else '<'} min {lim:g}"
            else:
                ok = abs(v) <= lim
                text = f"|{self.metric}| = {abs(v):.6g} {'<=' if ok else '>'} {lim:g}"
            ok = ok and math.isfinite(v)
        return CriterionResult(self, value, bool(ok), text)


@dataclass(frozen=True)
class CriterionResult:
    criterion: Criterion
    value: object
    passed: bool
    text: str


def _lookup(d: dict, path: str):
    """The value at dotted ``path`` of ``d``, ``None`` where there is none (the summary lists every counter,
    0 where nothing was counted; a missing leaf fails the criterion, never passes it)."""
    cur = d
    for p in path.split("."):
        if isinstance(cur, dict) and p in cur:
            cur = cur[p]
        else:
            return None
    return cur


@dataclass(frozen=True)
class Scenario:
    """A loaded scenario: the run, its criteria and where it came from."""

    config: SilConfig
    criteria: tuple[Criterion, ...] = ()
    description: str = ""
    source: str = ""
    compare_in_process: bool = False
    raw: dict = field(default_factory=dict)
    compare_nominal: bool = False

    @property
    def name(self) -> str:
        return self.config.name


def load_scenario(path: str | Path, **overrides) -> Scenario:
    """Read a scenario YAML file; ``overrides`` replace top-level keys (e.g. ``duration=5``).

    A file must state its pass criteria, or ``criteria: none`` (a file without them would always pass).

    Raises:
        ConfigError: unreadable YAML, an unknown key, a bad value, fault or criterion (all listed, with the
            file and field), no criteria.
    """
    path = Path(path)
    raw = read_yaml_mapping(path, "scenario")
    over = {k: v for k, v in overrides.items() if v is not None}
    if isinstance(over.get("bus"), dict) and isinstance(raw.get("bus"), dict):
        over["bus"] = {**raw["bus"], **over["bus"]}
    if isinstance(over.get("secoc"), dict) and isinstance(raw.get("secoc"), dict):
        over["secoc"] = {**raw["secoc"], **over["secoc"]}
    raw = {**raw, **over}
    raw.setdefault("name", path.stem)
    return scenario_from_dict(raw, source=str(path), require_criteria=True)


def scenario_from_dict(raw: dict, source: str = "<scenario>", *, require_criteria: bool = False) -> Scenario:
    """Build a :class:`Scenario` from a mapping (the contents of a scenario file).

    Args:
        require_criteria: refuse a mapping without ``criteria`` (files: :func:`load_scenario`); ``criteria:
            none`` says there are none on purpose.

    Raises:
        ConfigError: as :func:`load_scenario`.
    """
    problems = []
    unknown = set(raw) - SCENARIO_KEYS
    if unknown:
        problems.append(f"unknown keys {sorted(unknown)}; valid: {sorted(SCENARIO_KEYS)}")
    names = set(REQUIRED)
    faults = []
    fl = raw.get("faults") or []
    if not isinstance(fl, list):
        problems.append(f"faults: expected a list, got {fl!r}")
        fl = []
    for i, f in enumerate(fl):
        try:
            faults.append(Fault.from_dict(f, f"faults[{i}]", names))
        except ConfigError as exc:
            problems.append(str(exc))
    attacks = []
    al = raw.get("attacks") or []
    if not isinstance(al, list):
        problems.append(f"attacks: expected a list, got {al!r}")
        al = []
    for i, a in enumerate(al):
        try:
            attacks.append(Attack.from_dict(a, f"attacks[{i}]"))
        except ConfigError as exc:
            problems.append(str(exc))
    criteria = []
    cr = raw.get("criteria")
    if isinstance(cr, str) and cr.strip().lower() == NO_CRITERIA:
        cr = {}
    elif cr is None or cr == {}:
        if require_criteria:
            problems.append(f"criteria: {cr!r}: a scenario without pass criteria always passes; give criteria "
                            f"(e.g. max_abs_lat_m: {{max: 2.0}}) or say 'criteria: {NO_CRITERIA}'")
        cr = {}
    elif not isinstance(cr, dict):
        problems.append(f"criteria: expected a mapping of metric -> {{max|min|equals|abs_max: value}} or "
                        f"'{NO_CRITERIA}', got {cr!r}")
        cr = {}
    for metric, spec in cr.items():
        where = f"criteria.{metric}"
        if why := metric_problem(str(metric)):
            problems.append(f"{where}: {why}")
            continue
        if not isinstance(spec, dict) or not spec:
            problems.append(f"{where}: expected {{max|min|equals|abs_max: value}}, got {spec!r}")
            continue
        for op, lim in spec.items():
            if op not in OPS:
                problems.append(f"{where}: unknown comparison {op!r}; valid: {list(OPS)}")
            elif op != "equals" and (isinstance(lim, bool) or not isinstance(lim, (int, float))):
                problems.append(f"{where}.{op}: {lim!r} must be a number")
            elif op == "equals" and not isinstance(lim, (bool, int, float, str, type(None))):
                problems.append(f"{where}.equals: {lim!r} must be a single value (true/false, a number or a "
                                "string)")
            elif op != "equals" and not math.isfinite(lim):
                problems.append(f"{where}.{op}: {lim!r} must be a finite number")
            elif op == "abs_max" and lim < 0:
                problems.append(f"{where}.{op}: {lim!r} must be >= 0 (a bound on |value|)")
            else:
                criteria.append(Criterion(str(metric), op, lim))
    if root_in := [c.metric for c in criteria if c.metric.startswith("in_process")]:
        if not raw.get("compare_in_process"):
            problems.append(f"criteria {root_in} need compare_in_process: true")
    if root_nom := [c.metric for c in criteria if c.metric.startswith("nominal")]:
        if not raw.get("compare_nominal"):
            problems.append(f"criteria {root_nom} need compare_nominal: true")
    kw = {}
    for key in ("name", "track", "policy"):
        if key in raw:
            if not isinstance(raw[key], str) or not raw[key]:
                problems.append(f"{key}: {raw[key]!r} must be a non-empty string")
            elif key == "name" and not re.fullmatch(r"[A-Za-z0-9_][A-Za-z0-9_.-]*", raw[key]):
                problems.append(f"name: {raw[key]!r} must be a plain file name (letters, digits, _ . -): it names "
                                "the output folder and the logs")
            else:
                kw[key] = raw[key]
    for key in ("duration", "laps", "abort_lat_m", "switching_time"):
        if key in raw:
            v = raw[key]
            if v is None and key == "duration":
                kw[key] = None
            elif isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v > 0):
                problems.append(f"{key}: {v!r} must be a finite number > 0")
            elif key == "duration" and v < SIM_DT:
                problems.append(f"duration: {v!r} is shorter than one {SIM_DT:g} s cycle")
            elif v > LIMITS[key]:
                problems.append(f"{key}: {v!r} is too long a run; valid: up to {LIMITS[key]:g} "
                                f"({'simulated seconds, 1.8 M cycles' if key == 'duration' else 'per run'})")
            else:
                kw[key] = float(v)
    if "laps" in raw and "duration" not in raw:
        kw["duration"] = None
    if "start_index" in raw:
        if not isinstance(raw["start_index"], int) or isinstance(raw["start_index"], bool) or raw["start_index"] < 0:
            problems.append(f"start_index: {raw['start_index']!r} must be an integer >= 0")
        else:
            kw["start_index"] = raw["start_index"]
    for key in ("realtime", "compare_in_process", "compare_nominal"):
        if key in raw and not isinstance(raw[key], bool):
            problems.append(f"{key}: {raw[key]!r} must be true or false")
    if "realtime" in raw and isinstance(raw["realtime"], bool):
        kw["realtime"] = raw["realtime"]
    if "track_options" in raw:
        kw["track_options"] = raw["track_options"]
    if raw.get("perturb") is not None:
        from ..sim.perturb import Perturbation

        try:
            kw["perturb"] = Perturbation.from_dict(raw["perturb"], source=f"{source}: perturb")
        except ConfigError as exc:
            problems.append(str(exc))
    if "logs" in raw:
        lg = raw["logs"]
        if not isinstance(lg, list) or not all(isinstance(x, str) for x in lg):
            problems.append(f"logs: {lg!r} must be a list of formats (blf, asc)")
        else:
            kw["logs"] = tuple(lg)
    try:
        kw["bus"] = BusConfig.from_dict(raw.get("bus"))
    except ConfigError as exc:
        problems.append(str(exc))
    try:
        kw["secoc"] = SecocConfig.from_dict(raw.get("secoc"))
    except ConfigError as exc:
        problems.append(str(exc))
    ctl = raw.get("controller") or {}
    if not isinstance(ctl, dict):
        problems.append(f"controller: expected a mapping, got {ctl!r}")
    else:
        valid = set(ControllerOptions.__dataclass_fields__)
        bad = set(ctl) - valid
        if bad:
            problems.append(f"controller: unknown keys {sorted(bad)}; valid: {sorted(valid)}")
        else:
            try:
                kw["controller"] = ControllerOptions(**ctl)
            except ConfigError as exc:
                problems.append(str(exc))
    if not problems:
        try:
            cfg = SilConfig(faults=tuple(faults), attacks=tuple(attacks), **kw)
        except ConfigError as exc:
            problems.append(str(exc))
    if problems:
        raise ConfigError(f"{source}: invalid scenario:\n  " + "\n  ".join(problems))
    return Scenario(cfg, tuple(criteria), str(raw.get("description", "")), source,
                    bool(raw.get("compare_in_process", False)), dict(raw), bool(raw.get("compare_nominal", False)))


@dataclass
class ScenarioResult:
    """Outcome of one scenario: its summary, each criterion's result, and the files written."""

    scenario: Scenario
    result: SilResult | None
    summary: dict
    checks: list
    files: dict
    error: str | None = None

    @property
    def passed(self) -> bool:
        return self.error is None and all(c.passed for c in self.checks)

    @property
    def failures(self) -> list[str]:
        out = [c.text for c in self.checks if not c.passed]
        return ([self.error] if self.error else []) + out


def run_scenario(scenario: Scenario, *, fmu, package, out: str | Path | None = None, keep_messages: bool = False,
                 plot: bool = True, policy=None, allow_unhashed_policy: bool = False, controller_fmu=None,
                 plant_fmu=None, policy_fmu=None) -> ScenarioResult:
    """Run ``scenario``, check its criteria and write ``summary.json``, the logs and the figures into ``out``.

    ``allow_unhashed_policy``: run an ONNX policy that carries no catalog hash (refused otherwise).

    Raises:
        WmpcError: the run could not start (bus, FMU, controller, policy); criteria failing do not raise.
    """
    from ..export.controller import ExportedController
    from .loop import track_options
    from .policy import catalog_of, resolve_policy

    out = Path(out) if out is not None else None
    cfg = scenario.config
    if policy is None:
        ref = load_reference(cfg.track, track_options(cfg, package))
        with ExportedController.load(package) as ctrl:
            policy = resolve_policy(cfg.policy, ctrl, ref, out, allow_unhashed=allow_unhashed_policy)
            catalog = catalog_of(ctrl)
    else:
        catalog = None
    res = run_sil(cfg, fmu=fmu, package=package, out=out, keep_messages=keep_messages, policy=policy,
                  controller_fmu=controller_fmu, plant_fmu=plant_fmu, policy_fmu=policy_fmu)
    summary = res.summary
    summary["description"] = scenario.description
    if scenario.compare_in_process:
        from .compare import compare, in_process_metrics

        with ExportedController.load(package) as ctrl:
            catalog = catalog if catalog is not None else catalog_of(ctrl)
            prof = ctrl.profile.name
        m = in_process_metrics(res.reference, catalog, policy.policy, duration=summary["sim_s"],
                               start_index=cfg.start_index, env_options=policy.env_options, profile=prof,
                               perturb=cfg.perturb)
        summary["in_process"] = compare(summary, m)
        summary["in_process_completed"] = bool(m["completed"])
    if scenario.compare_nominal:
        summary["nominal"] = nominal_comparison(scenario, summary, fmu=fmu, package=package, policy=policy)
    checks = [c.check(summary) for c in scenario.criteria]
    summary["criteria"] = [{"metric": c.criterion.metric, "op": c.criterion.op, "limit": c.criterion.limit,
                            "value": c.value, "passed": c.passed, "text": c.text} for c in checks]
    summary["passed"] = all(c.passed for c in checks)
    files = {"logs": [str(p) for p in res.logs]}
    if out is not None:
        (out / "summary.json").write_text(json.dumps(summary, indent=1, default=_json_default))
        files["summary"] = str(out / "summary.json")
        if plot:
            from .plot import plot_sil

            files["figures"] = [str(p) for p in plot_sil(res, out, title=f"SIL {cfg.name}: {summary['track']}",
                                                          faults=cfg.faults)]
    return ScenarioResult(scenario, res, summary, checks, files)


#: the metrics ``compare_nominal`` reports
NOMINAL_METRICS = ("rms_lat_m", "max_abs_lat_m", "rms_vel_mps", "max_abs_vel_mps")


def nominal_comparison(scenario: Scenario, summary: dict, *, fmu, package, policy) -> dict:
    """The scenario once more without its attacks and faults (same track, duration, policy, SecOC): per metric of
    :data:`NOMINAL_METRICS` ``{"value", "nominal", "rel_diff"}``, and ``completed`` (the nominal run's lap)."""
    cfg = replace(scenario.config, name=f"{scenario.name}_nominal", attacks=(), faults=(), logs=())
    nom = run_sil(cfg, fmu=fmu, package=package, out=None, policy=policy).summary
    out = {}
    for m in NOMINAL_METRICS:
        v, n = float(summary[m]), float(nom[m])
        out[m] = {"value": v, "nominal": n, "rel_diff": (v - n) / n if n else (0.0 if v == n else math.inf)}
    out["completed"] = not nom["stopped_early"] and not nom["safe_stop"]
    return out


def _json_default(o):
    import numpy as np

    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.floating,)):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)


def scenario_files(folder: str | Path) -> list[Path]:
    """The ``*.yaml``/``*.yml`` scenario files of ``folder``, sorted.

    Raises:
        ConfigError: no such folder, or no scenario in it.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise ConfigError(f"{folder}: no such scenario folder")
    files = sorted([*folder.glob("*.yaml"), *folder.glob("*.yml")])
    if not files:
        raise ConfigError(f"{folder}: no *.yaml scenario files")
    return files


def run_folder(folder: str | Path, *, fmu, package, out: str | Path, overrides: dict | None = None,
               plot: bool = False, allow_unhashed_policy: bool = False, controller_fmu=None,
               plant_fmu=None, policy_fmu=None) -> list[ScenarioResult]:
    """Run every scenario of ``folder`` (each into ``out/<name>``).

    A scenario that cannot be loaded or run becomes a result with ``error`` set (a JUnit error), and the
    next one runs, as a test runner does. ``controller_fmu``, ``plant_fmu``, ``policy_fmu``: the ``fmu`` backend (see :func:`run_sil`).
    """
    import traceback

    from ..errors import WmpcError

    results = []
    for f in scenario_files(folder):
        t0 = time.perf_counter()
        try:
            scn = load_scenario(f, **(overrides or {}))
        except ConfigError as exc:
            dummy = Scenario(replace(SilConfig(), name=f.stem), source=str(f))
            results.append(ScenarioResult(dummy, None, {"wall_s": 0.0}, [], {}, error=str(exc)))
            continue
        try:
            r = run_scenario(scn, fmu=fmu, package=package, out=Path(out) / scn.name, plot=plot,
                             allow_unhashed_policy=allow_unhashed_policy, controller_fmu=controller_fmu,
                             plant_fmu=plant_fmu, policy_fmu=policy_fmu)
        except WmpcError as exc:
            r = ScenarioResult(scn, None, {}, [], {}, error=f"{type(exc).__name__}: {exc}")
        except Exception as exc:  # noqa: BLE001 - a bug in a run is that test case's error, not the suite's end
            log.exception("%s: the run raised", scn.name)
            r = ScenarioResult(scn, None, {}, [], {}, error=f"{type(exc).__name__}: {exc}\n{traceback.format_exc()}")
        r.summary.setdefault("wall_s_total", time.perf_counter() - t0)
        r.summary["wall_s_total"] = time.perf_counter() - t0
        log.info("%s: %s", scn.name, "passed" if r.passed else "FAILED: " + "; ".join(r.failures))
        results.append(r)
    return results


def junit_xml(results: list[ScenarioResult], path: str | Path, *, suite: str = "wmpc_sil") -> Path:
    """Write a JUnit XML report (one ``testcase`` per scenario; failed criteria in its ``failure``)."""
    root = ET.Element("testsuites")
    fails = sum(1 for r in results if not r.passed and r.error is None)
    errors = sum(1 for r in results if r.error is not None)
    total = sum(r.summary.get("wall_s_total", 0.0) for r in results)
    ts = ET.SubElement(root, "testsuite", name=suite, tests=str(len(results)), failures=str(fails),
                       errors=str(errors), time=f"{total:.3f}")
    for r in results:
        tc = ET.SubElement(ts, "testcase", classname=suite, name=r.scenario.name,
                           file=r.scenario.source, time=f"{r.summary.get('wall_s_total', 0.0):.3f}")
        if r.error is not None:
            e = ET.SubElement(tc, "error", message=r.error.splitlines()[0][:200])
            e.text = r.error
        elif not r.passed:
            f = ET.SubElement(tc, "failure", message="; ".join(r.failures)[:500])
            f.text = "\n".join(r.failures)
        out = ET.SubElement(tc, "system-out")
        out.text = "\n".join(c.text for c in r.checks)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    ET.ElementTree(root).write(path, encoding="utf-8", xml_declaration=True)
    return path
