"""The stages of ``wmpc pipeline run``, built from a pipeline file (``training/pipeline_*.yaml``).

Order: ``mobo`` (run, or adopt an existing run's trial file after a recheck) -> ``reduce`` (Algorithm 2) ->
``certify`` (laps from spread starts with run-in) -> ``rule`` (the group rule on the certified catalog) ->
``learn`` (fitted Q or PPO) -> ``export`` (ONNX, optionally the C package) -> ``evaluate`` (policy, rule,
untrained net and every set from N starts per track) -> ``report``. Each stage calls the library function the
matching ``wmpc`` command calls; the file's sections are those functions' options. Paths in the file are
relative to the file; every artefact records paths relative to the pipeline's output folder.

``vehicle:`` (a vehicle file, default the packaged one) is read and checked before anything else; every
stage runs with it as the vehicle in use (:func:`wmpc_fmi.vehicle.use_vehicle`: MOBO's workers, the
certification, the rule, the learner's environments, the exports and the evaluation all build their plants,
controllers and references from it), and its parameter digest enters every stage's key.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import logging
import shutil
from pathlib import Path

from ..common.files import read_yaml_mapping
from ..errors import ConfigError
from .runner import Stage, StageContext

logger = logging.getLogger(__name__)

SECTIONS = ("name", "out", "vehicle", "mobo", "reduce", "certify", "rule", "learn", "export", "evaluate", "report")


def deep_merge(base: dict, over: dict) -> dict:
    """``base`` with ``over``'s keys replaced, mappings merged key by key (neither is changed)."""
    out = copy.deepcopy(base)
    for k, v in (over or {}).items():
        out[k] = deep_merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else copy.deepcopy(v)
    return out


def _section(raw: dict, name: str, where: str, allowed: tuple) -> dict:
    sec = raw.get(name) or {}
    if not isinstance(sec, dict):
        raise ConfigError(f"{where}: {name} must be a mapping, got {sec!r}")
    unknown = sorted(set(sec) - set(allowed))
    if unknown:
        raise ConfigError(f"{where}: {name}: unknown key(s) {unknown}; valid: {list(allowed)}")
    return sec


def _file_config(sec: dict, base: Path, where: str) -> dict:
    """A section's ``file`` (relative to the pipeline file) with its ``override`` merged in."""
    if "file" not in sec:
        raise ConfigError(f"{where}: 'file' missing (a configuration file relative to the pipeline file)")
    path = (base / sec["file"]).resolve()
    return deep_merge(read_yaml_mapping(path, f"configuration of {where}"), sec.get("override") or {})


def _rel(path: Path, root: Path) -> str:
    return Path(path).resolve().relative_to(Path(root).resolve()).as_posix()


def _json(path: Path, obj) -> Path:
    path.write_text(json.dumps(obj, indent=1, default=float) + "\n")
    return path


def pipeline_vehicle(pipeline_file: str | Path, raw: dict | None = None) -> Path | None:
    """The vehicle file a pipeline file names (``vehicle:``, relative to it), checked; ``None``: the packaged one.

    Raises:
        ConfigError: ``vehicle`` is not a path, the file is missing, or it is malformed (the message names the
            pipeline file, and the vehicle file with its field and value).
    """
    from ..vehicle import load_vehicle_params

    pipeline_file = Path(pipeline_file)
    raw = read_yaml_mapping(pipeline_file, "pipeline file") if raw is None else raw
    given = raw.get("vehicle")
    if given is None:
        return None
    if not isinstance(given, str) or not given.strip():
        raise ConfigError(f"{pipeline_file}: vehicle = {given!r}: must be the path of a vehicle file (relative to "
                          "the pipeline file), e.g. vehicle: ../my_car.yaml")
    path = (pipeline_file.resolve().parent / given).resolve()
    if not path.is_file():
        raise ConfigError(f"{pipeline_file}: vehicle = {given!r}: no such vehicle file ({path})")
    try:
        load_vehicle_params(path)
    except ConfigError as exc:
        raise ConfigError(f"{pipeline_file}: vehicle: {exc}") from exc
    return path


def _with_vehicle(path: Path | None, fn):
    """``fn(ctx)`` run with ``path`` as the vehicle in use (it and the processes it starts)."""
    from ..vehicle import use_vehicle

    def run(ctx: StageContext):
        with use_vehicle(path):
            return fn(ctx)

    return run


def build_stages(pipeline_file: str | Path) -> tuple[list[Stage], Path, dict]:
    """The stages of a pipeline file, its output folder and the raw file.

    The vehicle (``vehicle:``) is checked first, so a malformed vehicle file fails before any stage runs.

    Raises:
        ConfigError: an unknown section or key, a missing file, a bad value (named with file and field).
    """
    from ..sim.version import vehicle_digest
    from ..vehicle import use_vehicle

    pipeline_file = Path(pipeline_file)
    where = str(pipeline_file)
    raw = read_yaml_mapping(pipeline_file, "pipeline file")
    unknown = sorted(set(raw) - set(SECTIONS))
    if unknown:
        raise ConfigError(f"{where}: unknown section(s) {unknown}; valid: {list(SECTIONS)}")
    vehicle = pipeline_vehicle(pipeline_file, raw)
    with use_vehicle(vehicle) as params:  # the evaluation versions below are those of this vehicle
        stages, out = _build(pipeline_file, raw)
    if vehicle is not None:
        # the vehicle keys every stage (its plants, controllers, references); without ``vehicle:`` the keys
        # are those of pipelines made before it was an input (the packaged vehicle's digest is in the
        # evaluation version of every stage that scores laps, and so in the trials everything else reads)
        vrec = {"digest": vehicle_digest(params), "name": params.name}
        stages = [dataclasses.replace(s, params={**s.params, "vehicle": vrec}) for s in stages]
    return [dataclasses.replace(s, run=_with_vehicle(vehicle, s.run)) for s in stages], out, raw


def _build(pipeline_file: Path, raw: dict) -> tuple[list[Stage], Path]:
    from ..mobo.evaluate import settings_version
    from ..mpc.profile import profile_for
    from ..sim.version import evaluation_version

    where = str(pipeline_file)
    base = pipeline_file.resolve().parent
    out = (base / raw.get("out", f"../runs/pipeline_{raw.get('name', pipeline_file.stem)}")).resolve()
    stages: list[Stage] = []

    # 1. MOBO
    sec = _section(raw, "mobo", where, ("file", "override", "workers", "run", "recheck", "max_label_changes"))
    mobo_raw = _file_config(sec, base, f"{where}: mobo")
    mobo_raw.pop("smoke", None)
    mcfg = _LightMobo(mobo_raw, f"{where}: mobo")
    mversion = settings_version(mcfg.evaluation, mcfg.track_options)
    workers = int(sec.get("workers", mobo_raw.get("workers") or 1))
    adopt = sec.get("run")
    if adopt is not None:
        adopt = (base / adopt).resolve()
        if not (adopt / "trials.jsonl").is_file():
            raise ConfigError(f"{where}: mobo.run = {sec['run']!r}: no trials.jsonl in {adopt}")
        from ..common.files import file_sha256

        params = {"adopt_trials_sha256": file_sha256(adopt / "trials.jsonl"), "config": mobo_raw,
                  "recheck": int(sec.get("recheck", 10)), "max_label_changes": int(sec.get("max_label_changes", 0))}
        stages.append(Stage("mobo", _adopt_run(mcfg.full, adopt, int(sec.get("recheck", 10)), mversion,
                                               int(sec.get("max_label_changes", 0))), params,
                            evaluation=mversion))
    else:
        stages.append(Stage("mobo", _run_mobo(mcfg.full, workers), {"config": mobo_raw}, evaluation=mversion,
                            resumable=True))

    # 2. reduce
    sec = _section(raw, "reduce", where, ("per_group", "seed"))
    stages.append(Stage("reduce", _reduce(int(sec.get("per_group", 15)), int(sec.get("seed", 0))), dict(sec),
                        ("mobo",)))

    # 3. certify
    from ..mobo.certify import CertifyOptions

    sec = _section(raw, "certify", where, ("tracks", "duration", "starts", "start", "run_in_s", "track_options",
                                           "workers", "profile", "max_lat_dev", "max_gg_ratio", "executor", "address"))
    try:
        copts = CertifyOptions(tracks=tuple(sec.get("tracks", mcfg.evaluation.tracks)), duration=sec.get("duration"),
                               max_lat_dev=float(sec.get("max_lat_dev", 2.0)),
                               max_gg_ratio=float(sec.get("max_gg_ratio", 1.02)),
                               track_options=tuple(sorted((sec.get("track_options") or mcfg.track_options).items())),
                               workers=int(sec.get("workers", workers)), starts=int(sec.get("starts", 1)),
                               profile=sec.get("profile", mcfg.evaluation.profile), start=sec.get("start"),
                               run_in_s=float(sec.get("run_in_s", 0.0)), executor=sec.get("executor", "local"),
                               address=sec.get("address"))
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{where}: certify: {exc}") from exc
    cparams = {k: v for k, v in dataclasses.asdict(copts).items() if k not in ("workers", "executor", "address")}
    cversion = evaluation_version(copts.profile, copts.tracks, track_options=dict(copts.track_options))
    stages.append(Stage("certify", _certify(copts), cparams, ("reduce",), cversion))

    # 4. learn (the RL environment's settings come from the learner's file)
    from ..rl.config import config_from_dict as rl_config

    sec = _section(raw, "learn", where, ("learner", "file", "override", "fqi", "workers", "executor", "address"))
    learner = sec.get("learner", "fqi")
    if learner not in ("fqi", "ppo"):
        raise ConfigError(f"{where}: learn.learner = {learner!r}; valid: fqi, ppo")
    rl_raw = _file_config(sec, base, f"{where}: learn")
    rl_raw.pop("smoke", None)
    rcfg = rl_config({**rl_raw, "catalog": None}, source=f"{where}: learn", smoke=False)
    env = rcfg.env
    eversion = evaluation_version(profile_for(None, env.profile), env.tracks,
                                  track_options={"usage_lat": env.usage_lat, "usage_lon": env.usage_lon})

    # 4a. the group rule on the certified catalog (the baseline of the evaluation)
    rsec = _section(raw, "rule", where, ("w", "duration", "tracks"))
    rule_tracks = tuple(rsec.get("tracks", env.tracks))
    rversion = evaluation_version(profile_for(None, env.profile), rule_tracks,
                                  track_options={"usage_lat": env.usage_lat, "usage_lon": env.usage_lon})
    stages.append(Stage("rule", _rule(rule_tracks, float(rsec.get("w", 0.35)), float(rsec.get("duration", 110.0)),
                                      env), {**rsec, "env": _plain_env(env)}, ("certify",), rversion))
    if learner == "fqi":
        from ..rl.fqi import FqiOptions

        fq = sec.get("fqi") or {}
        try:
            fopts = FqiOptions(**{k: (tuple(v) if isinstance(v, list) else v) for k, v in fq.items()})
        except TypeError as exc:
            raise ConfigError(f"{where}: learn.fqi: {exc}") from exc
        lparams = {"learner": "fqi", "config": rl_raw, "fqi": dataclasses.asdict(fopts)}
        # where the collection runs is not in the key: workers give the data of one process (rl.fqi.collect)
        where_run = {"executor": sec.get("executor", "local"), "workers": int(sec.get("workers", 1)),
                     "address": sec.get("address")}
        stages.append(Stage("learn", _fqi(rl_raw, fopts, where, where_run), lparams, ("certify",), eversion,
                            resumable=True))
    else:
        stages.append(Stage("learn", _ppo(rl_raw, where), {"learner": "ppo", "config": rl_raw}, ("certify",),
                            eversion, resumable=True))

    # 5. export
    sec = _section(raw, "export", where, ("onnx", "controller", "fmus", "aarch64", "ssp", "track"))
    stages.append(Stage("export", _export(_export_options(sec, env.tracks[0], where)), dict(sec),
                        ("certify", "learn")))

    # 6. evaluate
    from ..rl.spread import DEFAULT_RUN_IN_S, START_SETS

    sec = _section(raw, "evaluate", where, ("tracks", "starts", "duration", "run_in_s", "start_set", "executor",
                                            "workers", "address"))
    etracks = tuple(sec.get("tracks", env.tracks))
    eopts = dataclasses.replace(env, tracks=etracks)
    vversion = evaluation_version(profile_for(None, env.profile), etracks,
                                  track_options={"usage_lat": env.usage_lat, "usage_lon": env.usage_lon})
    try:
        estarts, eduration = int(sec.get("starts", 1)), float(sec.get("duration", 110.0))
        erun_in = float(sec.get("run_in_s", DEFAULT_RUN_IN_S if estarts > 1 else 0.0))
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{where}: evaluate: {exc}") from exc
    estart_set = sec.get("start_set", "report")
    if estart_set not in START_SETS or not 0 <= erun_in < 60:
        raise ConfigError(f"{where}: evaluate: start_set {estart_set!r} (valid: {', '.join(START_SETS)}), "
                          f"run_in_s {erun_in!r} (valid: seconds in [0, 60))")
    from ..mobo.executor import EXECUTORS

    eexec = {"executor": sec.get("executor", "local"), "workers": int(sec.get("workers", workers)),
             "address": sec.get("address")}
    if eexec["executor"] not in EXECUTORS or eexec["workers"] < 1:
        raise ConfigError(f"{where}: evaluate: executor {eexec['executor']!r} (valid: {', '.join(sorted(EXECUTORS))}), "
                          f"workers {eexec['workers']} (valid: >= 1)")
    # where the laps run does not change them: executor, workers and address do not key the stage (as certify)
    eparams = {**{k: v for k, v in sec.items() if k not in eexec}, "starts": estarts, "duration": eduration,
               "run_in_s": erun_in, "start_set": estart_set}
    stages.append(Stage("evaluate", _evaluate(eopts, estarts, eduration, erun_in, estart_set, eexec),
                        {**eparams, "env": _plain_env(eopts)}, ("certify", "rule", "export"), vversion))

    # 7. report
    stages.append(Stage("report", _report(pipeline_file), {"format": 1},
                        ("mobo", "reduce", "certify", "rule", "learn", "export", "evaluate")))
    return stages, out


class _LightMobo:
    """What the stage keys need of a MOBO configuration (its evaluation settings and track options), read
    without importing the optimiser (torch): a rerun whose stages are all current stays quick. ``full()``
    checks and builds the whole :class:`~wmpc_fmi.mobo.config.MoboConfig` when a stage runs."""

    def __init__(self, raw: dict, where: str):
        from ..mobo.evaluate import EvalSettings

        self.raw, self.where = raw, where
        tracks = raw.get("tracks")
        if not tracks or not isinstance(tracks, (list, tuple)):
            raise ConfigError(f"{where}: 'tracks' must be a non-empty list of track names, got {tracks!r}")
        ev = raw.get("evaluation") or {}
        if not isinstance(ev, dict):
            raise ConfigError(f"{where}: evaluation must be a mapping, got {ev!r}")
        try:
            self.evaluation = EvalSettings(**{**ev, "tracks": tuple(tracks)})
        except TypeError as exc:
            raise ConfigError(f"{where}: evaluation: {exc}") from exc
        self.track_options = dict(raw.get("track_options") or {})

    def full(self):
        from ..mobo.config import config_from_dict

        return config_from_dict(self.raw, where=self.where, smoke=False)


def _plain_env(env) -> dict:
    from ..rl.config import _plain

    return _plain(dataclasses.asdict(env))


# -- the stage functions (closures over their options)

def _run_mobo(make_cfg, workers: int):
    def run(ctx: StageContext):
        from ..mobo.run import CONFIG, SUMMARY, TRIALS, run_mobo

        run_mobo(make_cfg(), ctx.out, resume=ctx.resume, workers=workers, progress=False)
        return {"trials": TRIALS, "summary": SUMMARY, "config": CONFIG}

    return run


def _adopt_run(make_cfg, src: Path, n_recheck: int, version: dict, max_label_changes: int = 0):
    """Take an existing run's trial file: evaluate ``n_recheck`` of its θ again, and only if they hold under
    today's evaluation stamp the copy's trials with today's evaluation version (else the stage fails)."""

    def run(ctx: StageContext):
        import yaml

        from ..mobo.recheck import recheck
        from ..mobo.run import CONFIG, SUMMARY, TRIALS, hypervolumes, read_jsonl

        cfg = make_cfg()
        shutil.copyfile(src / TRIALS, ctx.out / TRIALS)
        (ctx.out / CONFIG).write_text(yaml.safe_dump(cfg.raw, sort_keys=True))
        res = recheck(ctx.out, cfg, n=n_recheck) if n_recheck > 0 else None
        if res is not None:
            import numpy as np

            drifted = any(np.isfinite(v) and abs(v) > res["tolerance"] for d in res["drift"].values()
                          for v in d.values())
            flipped = [f"trial {r['trial']} {r['feasible_recorded']} -> {r['feasible_now']}" for r in res["rows"]
                       if r["feasible_recorded"] != r["feasible_now"]]
            if drifted or len(flipped) > max_label_changes:
                drift = ", ".join(f"{g} J0 {d['J0']:+.2%} J1 {d['J1']:+.2%}" for g, d in res["drift"].items())
                raise ConfigError(f"mobo.run {src}: {res['n']} of its θ evaluated again: median J change {drift} "
                                  f"(tolerance {res['tolerance']:.0%}); feasibility labels changed: "
                                  f"{', '.join(flipped) or 'none'} (mobo.max_label_changes {max_label_changes}): "
                                  "not today's evaluation")
            if flipped:
                logger.warning("mobo.run %s: labels changed within mobo.max_label_changes: %s", src, ", ".join(flipped))
        rows = read_jsonl(ctx.out / TRIALS)
        stamp = version["id"] if res is not None else None
        (ctx.out / TRIALS).write_text("".join(json.dumps({**r, "eval_version": stamp}) + "\n" for r in rows))
        ref = {g: list(v) for g, v in cfg.optimizer.ref_point.items()}  # what the report's plots need (as run.py)
        _json(ctx.out / SUMMARY, {"name": cfg.name, "n_trials": len(rows), "adopted_from": src.name,
                                  "ref_point": ref, "hypervolume": hypervolumes(rows, ref),
                                  "recheck": {k: res[k] for k in ("n", "drift", "labels_changed", "consistent")}
                                  if res else None, "evaluation_version": version if res is not None else None})
        return {"trials": TRIALS, "summary": SUMMARY, "config": CONFIG}

    return run


def _reduce(per_group: int, seed: int):
    def run(ctx: StageContext):
        from ..mobo.plots import plot_run
        from ..mobo.reduce import ReduceOptions, reduce_run

        mobo_dir = ctx.inputs["mobo"]["trials"].parent
        cat, info = reduce_run(mobo_dir, ReduceOptions(per_group=per_group, seed=seed),
                               provenance={"run": _rel(mobo_dir, ctx.root),
                                           "reduce_command": f"wmpc pipeline run (reduce: per_group {per_group}, "
                                                             f"seed {seed})"})
        cat.save(ctx.out / "catalog.json")
        _json(ctx.out / "fronts.json", info)
        figs = plot_run(mobo_dir, ctx.out / "mobo", catalog=ctx.out / "catalog.json")
        return {"catalog": "catalog.json", "fronts": "fronts.json", **{Path(f).stem: f for f in figs}}

    return run


def _certify(opts):
    def run(ctx: StageContext):
        from ..mobo.certify import certify_catalog
        from ..mpc.catalog import Catalog

        cat = Catalog.load(ctx.inputs["reduce"]["catalog"])
        full, safe = certify_catalog(cat, opts, command="wmpc pipeline run (certify)")
        full.save(ctx.out / "certified_full.json")
        safe.save(ctx.out / "catalog.json")
        return {"catalog": "catalog.json", "full": "certified_full.json"}

    return run


def _rule(tracks, w: float, duration: float, env):
    def run(ctx: StageContext):
        from ..mpc.catalog import Catalog
        from ..rl.rule_fit import fit_rule

        cat = Catalog.load(ctx.inputs["certify"]["catalog"])
        rule = fit_rule(cat, tracks, w, duration=duration, env_options=env)
        rule.save(ctx.out / "rule.json")
        return {"rule": "rule.json"}

    return run


def _rl_config(raw: dict, catalog: Path, where: str):
    from ..rl.config import config_from_dict

    return config_from_dict({**raw, "catalog": str(catalog)}, source=f"{where}: learn", smoke=False)


def _fqi(raw: dict, opts, where: str, where_run: dict | None = None):
    def run(ctx: StageContext):
        from ..mpc.catalog import Catalog
        from ..rl.fqi import DATA_FILE, POLICY_FILE
        from ..rl.fqi import run as fqi_run

        path = ctx.inputs["certify"]["catalog"]
        fqi_run(_rl_config(raw, path, where), Catalog.load(path), opts, ctx.out, resume=ctx.resume, progress=False,
                **(where_run or {}))
        return {"policy": POLICY_FILE, "config": "config.yaml", "summary": "fqi.json", "data": DATA_FILE}

    return run


def _ppo(raw: dict, where: str):
    def run(ctx: StageContext):
        from ..rl.train import train

        res = train(_rl_config(raw, ctx.inputs["certify"]["catalog"], where), ctx.out, resume=ctx.resume,
                    progress_bar=False)
        return {"policy": res.model_path, "config": "config.yaml"}

    return run


#: the FMUs the export stage can build (``export.fmus``)
FMU_KINDS = ("plant", "controller", "policy", "bus")
#: the cross target of ``export.aarch64``
AARCH64 = "aarch64-linux-gnu"


def _export_options(sec: dict, default_track: str, where: str) -> dict:
    """The export section checked: ``fmus`` a list of :data:`FMU_KINDS`, ``ssp`` with all four, the cross
    compiler there for ``aarch64`` (before any stage runs)."""
    fmus = sec.get("fmus") or []
    if not isinstance(fmus, list) or any(f not in FMU_KINDS for f in fmus) or len(set(fmus)) != len(fmus):
        raise ConfigError(f"{where}: export.fmus = {fmus!r}; valid: a list of distinct {', '.join(FMU_KINDS)}")
    for key in ("onnx", "controller", "aarch64", "ssp"):
        if not isinstance(sec.get(key, False), bool):
            raise ConfigError(f"{where}: export.{key} = {sec[key]!r}; valid: true, false")
    if sec.get("onnx") is False:
        raise ConfigError(f"{where}: export.onnx = false: the policy is exported as ONNX (the evaluation and the "
                          "policy FMU read it); valid: true")
    if sec.get("ssp") and set(fmus) != set(FMU_KINDS):
        raise ConfigError(f"{where}: export.ssp = true wires the plant, controller and policy FMUs to the bus FMU; "
                          f"export.fmus is {fmus}, valid: all of {list(FMU_KINDS)}")
    track = sec.get("track", default_track)
    if not isinstance(track, str):
        raise ConfigError(f"{where}: export.track = {track!r}: must be a track name or file")
    if sec.get("aarch64"):
        from ..export.controller_target import find_compiler, resolve_target

        find_compiler(resolve_target(AARCH64))  # a missing cross compiler fails here, not after MOBO
    return {"controller": bool(sec.get("controller", False)), "fmus": tuple(fmus),
            "aarch64": bool(sec.get("aarch64", False)), "ssp": bool(sec.get("ssp", False)), "track": track}


def _export(opts: dict):
    """ONNX; the C package (host, and ``aarch64``); the FMUs of ``fmus`` (with aarch64 binaries too under
    ``aarch64``) and the SSP of the bus loop; every package and FMU stamped with the catalog, policy and vehicle
    hashes (:mod:`wmpc_fmi.export.provenance`)."""

    def run(ctx: StageContext):
        from ..export.provenance import provenance_record, stamp_fmu
        from ..mpc.catalog import Catalog
        from ..rl.onnx_export import export_onnx

        cat = Catalog.load(ctx.inputs["certify"]["catalog"])
        export_onnx(ctx.inputs["learn"]["policy"], ctx.out / "policy.onnx", catalog=cat)
        outs = {"onnx": "policy.onnx"}
        record = provenance_record(cat, ctx.out / "policy.onnx")
        fmus = opts["fmus"]
        if opts["controller"] or "controller" in fmus:
            from ..export.controller import MANIFEST, export_controller

            outs["controller_manifest"] = export_controller(cat, ctx.out / "controller", provenance=record) / MANIFEST
        if opts["aarch64"]:
            from ..export.controller import MANIFEST, export_controller

            outs["controller_aarch64_manifest"] = export_controller(
                cat, ctx.out / "controller_aarch64", target=AARCH64, provenance=record) / MANIFEST
        targets = (AARCH64,) if opts["aarch64"] else ()
        built = {}
        fdir = ctx.out / "fmus"
        if "plant" in fmus:
            from ..export.plant_fmu3 import PlantFmu3Options, build_plant_fmu3
            from ..mpc.profile import profile_for

            built["plant"] = build_plant_fmu3(fdir, PlantFmu3Options(profile=profile_for(cat).name, targets=targets))
        if "controller" in fmus:
            from ..export.controller_fmu import ControllerFmuOptions, build_controller_fmu

            built["controller"] = build_controller_fmu(cat, fdir, ControllerFmuOptions(track=opts["track"],
                                                                                       targets=targets),
                                                       package=ctx.out / "controller")
        if "policy" in fmus:
            from ..export.policy_fmu import PolicyFmuOptions, build_policy_fmu

            built["policy"] = build_policy_fmu(ctx.out / "policy.onnx", fdir,
                                               PolicyFmuOptions(track=opts["track"], targets=targets), catalog=cat)
        if "bus" in fmus:
            from ..export.bus_fmu import build_bus_fmu

            built["bus"] = build_bus_fmu(fdir)
        for kind, fmu in built.items():
            outs[f"fmu_{kind}"] = stamp_fmu(fmu, record)
        if opts["ssp"]:
            outs["ssp"] = _loop_ssp(ctx.out / "loop.ssp", built, cat, opts["track"])
        return outs

    return run


def _loop_ssp(path: Path, fmus: dict, cat, track: str) -> Path:
    """The bus loop of the exported FMUs as an SSP 2.0, the plant starting on ``track``'s first point."""
    from ..export.loop_container import OUTPUTS, PLANT_INITIAL
    from ..export.ssp import check_ssp2, write_bus_loop_ssp
    from ..mpc.profile import profile_for
    from ..sim.lap import start_state
    from ..track import load_track

    ref = load_track(track, **cat.track_options)
    x0 = dict(zip(PLANT_INITIAL, map(float, start_state(ref, 0, profile_for(cat).start)[:7])))
    ssp = write_bus_loop_ssp(path, {"Plant": fmus["plant"], "Policy": fmus["policy"],
                                    "Controller": fmus["controller"]}, fmus["bus"], parameters={"plant": x0},
                             outputs={c: sorted({v for k, v in OUTPUTS.values() if k == c})
                                      for c in ("controller", "plant")})
    problems = check_ssp2(ssp)
    if problems:
        raise ConfigError(f"export.ssp: {ssp} fails its SSP 2.0 checks: {'; '.join(problems[:5])}")
    return ssp


def _evaluate(env, starts: int, duration: float, run_in_s: float, start_set: str, where: dict):
    def run(ctx: StageContext):
        from ..rl.spread import evaluate_starts

        res = evaluate_starts({"policy": ctx.inputs["export"]["onnx"], "rule": ctx.inputs["rule"]["rule"]},
                              ctx.inputs["certify"]["catalog"], env, starts=starts, duration=duration,
                              out_dir=ctx.out, run_in_s=run_in_s, start_set=start_set, **where)
        return {"evaluation": res}

    return run


def _report(pipeline_file: Path):
    def run(ctx: StageContext):
        from .report import write_report

        return {"report": write_report(ctx.root, ctx.out, pipeline_file)}

    return run
