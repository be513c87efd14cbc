"""The pipeline runner: stages keyed by the hashes of their inputs, a lock file, skip what is current.

A :class:`Stage` declares its parameters, the stages it reads, and (for a stage that scores laps) the
evaluation version (:mod:`wmpc_fmi.sim.version`). Its key is the sha256 of those, with the sha256 of every
output file of the stages it reads: a change anywhere upstream changes the key only where the upstream
*outputs* changed, so a rerun does exactly the work a change invalidates (DVC's ``dvc repro`` with
``dvc.lock``, Snakemake's ``--rerun-triggers params input code``; docs/pipeline.md says why neither is used).

``<out>/pipeline.lock.json`` records per stage its key, its state (``running``/``done``), its outputs with
their sha256 and its wall time; it is written after each transition. A stage is skipped when its key is the
recorded one and every output is there with the recorded hash. A stage found ``running`` with the same key
(killed mid-stage) is continued in its folder when it can resume (MOBO, fitted Q); any other stage is redone
from an empty folder.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import shutil
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from ..common.files import file_sha256
from ..errors import ConfigError

logger = logging.getLogger(__name__)

LOCK = "pipeline.lock.json"
LOCK_FORMAT = "wmpc-pipeline-lock/1"


@dataclass
class StageContext:
    """What a stage's ``run`` gets.

    Attributes:
        out: the stage's own folder (``<pipeline out>/<stage name>``), created.
        root: the pipeline's output folder (artefacts record paths relative to it).
        inputs: ``{upstream stage: {output name: path}}``.
        resume: the folder holds an unfinished run of this same key: continue it.
    """

    out: Path
    root: Path
    inputs: dict
    resume: bool


@dataclass(frozen=True)
class Stage:
    """One step of a pipeline.

    Attributes:
        name: stage name (also its folder).
        run: ``run(ctx) -> {output name: path}`` (files, absolute or relative to ``ctx.out``).
        params: everything the result depends on besides its inputs (JSON-able).
        deps: upstream stage names.
        evaluation: the evaluation version of the laps it scores (its ``id`` enters the key), else ``None``.
        resumable: an unfinished run of the same key is continued (``ctx.resume``) rather than redone.
    """

    name: str
    run: Callable[[StageContext], Mapping[str, str | Path]]
    params: Mapping = field(default_factory=dict)
    deps: tuple = ()
    evaluation: Mapping | None = None
    resumable: bool = False


@dataclass(frozen=True)
class StageOutcome:
    """What happened to a stage: ``status`` ``"skipped"`` (current), ``"ran"``, ``"resumed"``."""

    name: str
    status: str
    key: str
    wall_s: float
    outputs: dict


def stage_key(stage: Stage, upstream: Mapping[str, Mapping[str, Mapping]]) -> str:
    """sha256 of the stage's name, parameters, evaluation version id and its upstream outputs' sha256."""
    ups = {d: {n: o["sha256"] for n, o in upstream[d].items()} for d in stage.deps}
    rec = {"stage": stage.name, "params": stage.params, "deps": ups,
           "evaluation": (stage.evaluation or {}).get("id")}
    return hashlib.sha256(json.dumps(rec, sort_keys=True, default=str).encode()).hexdigest()


def read_lock(out: Path) -> dict:
    """The lock file of a pipeline folder (an empty one if there is none).

    Raises:
        ConfigError: the file is there but not a lock file.
    """
    path = Path(out) / LOCK
    if not path.is_file():
        return {"format": LOCK_FORMAT, "stages": {}}
    try:
        lock = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ConfigError(f"{path}: not a pipeline lock file ({exc}); remove it to rebuild every stage") from exc
    if not isinstance(lock, dict) or lock.get("format") != LOCK_FORMAT or not isinstance(lock.get("stages"), dict):
        raise ConfigError(f"{path}: format {lock.get('format') if isinstance(lock, dict) else None!r}, expected "
                          f"{LOCK_FORMAT!r}; remove it to rebuild every stage")
    return lock


def _write_lock(out: Path, lock: dict) -> None:
    tmp = out / (LOCK + ".tmp")
    tmp.write_text(json.dumps(lock, indent=1) + "\n")
    os.replace(tmp, out / LOCK)


def _current(rec: Mapping | None, key: str, out: Path) -> bool:
    if not rec or rec.get("state") != "done" or rec.get("key") != key:
        return False
    for o in rec.get("outputs", {}).values():
        p = out / o["path"]
        if not p.is_file() or file_sha256(p) != o["sha256"]:
            return False
    return True


def run_pipeline(stages: Sequence[Stage], out: str | Path, *, only: Sequence[str] | None = None,
                 progress: Callable[[str], None] | None = None) -> list[StageOutcome]:
    """Run ``stages`` (in an order where each comes after its deps) into ``out``, skipping current ones.

    Args:
        stages: the stages, upstream first.
        out: the pipeline's output folder (created).
        only: run these stages and what they need, nothing after them (``None``: all).
        progress: called with one line per stage (default: the log).

    Returns:
        One :class:`StageOutcome` per stage run or skipped.

    Raises:
        ConfigError: a stage depends on one that is not before it, or a name repeats.
        Whatever a stage raises (the lock keeps it ``running``; the next run continues or redoes it).
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    say = progress or logger.info
    names = [s.name for s in stages]
    if len(set(names)) != len(names):
        raise ConfigError(f"pipeline: stage names repeat: {names}")
    seen: set[str] = set()
    for s in stages:
        missing = [d for d in s.deps if d not in seen]
        if missing:
            raise ConfigError(f"pipeline: stage {s.name!r} needs {missing}, which do not come before it")
        seen.add(s.name)
    wanted = set(names)
    if only:
        unknown = sorted(set(only) - set(names))
        if unknown:
            raise ConfigError(f"pipeline: unknown stage(s) {unknown}; stages: {names}")
        wanted, todo = set(), list(only)
        by_name = {s.name: s for s in stages}
        while todo:
            n = todo.pop()
            if n not in wanted:
                wanted.add(n)
                todo.extend(by_name[n].deps)
    lock = read_lock(out)
    outputs: dict[str, dict] = {}
    result = []
    for stage in stages:
        if stage.name not in wanted:
            continue
        key = stage_key(stage, outputs)
        rec = lock["stages"].get(stage.name)
        folder = out / stage.name
        if _current(rec, key, out):
            outputs[stage.name] = rec["outputs"]
            result.append(StageOutcome(stage.name, "skipped", key, 0.0, rec["outputs"]))
            say(f"[pipeline] {stage.name}: current ({key[:12]}), skipped")
            continue
        resume = bool(stage.resumable and rec and rec.get("state") == "running" and rec.get("key") == key
                      and folder.is_dir())
        if not resume and folder.exists():
            shutil.rmtree(folder)
        folder.mkdir(parents=True, exist_ok=True)
        why = "resumed (killed mid-stage)" if resume else ("inputs changed" if rec else "new")
        say(f"[pipeline] {stage.name}: {why}, running ({key[:12]})")
        lock["stages"][stage.name] = {"key": key, "state": "running", "started": time.strftime("%Y-%m-%dT%H:%M:%SZ",
                                                                                             time.gmtime())}
        _write_lock(out, lock)
        t0 = time.perf_counter()
        inputs = {d: {n: out / o["path"] for n, o in outputs[d].items()} for d in stage.deps}
        produced = stage.run(StageContext(folder, out, inputs, resume))
        wall = time.perf_counter() - t0
        recorded = {}
        for name, p in produced.items():
            p = Path(p) if Path(p).is_absolute() else folder / p
            if not p.is_file():
                raise ConfigError(f"pipeline: stage {stage.name!r} did not write its output {name!r} ({p})")
            recorded[name] = {"path": p.resolve().relative_to(out.resolve()).as_posix(), "sha256": file_sha256(p)}
        lock["stages"][stage.name] = {**lock["stages"][stage.name], "state": "done", "outputs": recorded,
                                      "wall_s": round(wall, 3), "evaluation_version": (stage.evaluation or {}).get("id")}
        _write_lock(out, lock)
        outputs[stage.name] = recorded
        result.append(StageOutcome(stage.name, "resumed" if resume else "ran", key, wall, recorded))
        say(f"[pipeline] {stage.name}: done in {wall:.1f} s")
    return result
