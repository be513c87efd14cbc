"""Parallel evaluation of θ: a local process pool (default) or a Ray cluster.

Each worker builds one :class:`~wmpc_fmi.mobo.evaluate.SegmentEvaluator` (one NMPC, one plant, the training
references) when it starts and reuses it for every θ. Backends are named in :data:`EXECUTORS` and imported
only when asked for, so the local pool works without Ray.
"""

from __future__ import annotations

import importlib
import logging
import multiprocessing
import os
from collections.abc import Iterator
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

import numpy as np

from ..errors import ConfigError
from .evaluate import EvalSettings, Evaluation

logger = logging.getLogger(__name__)

#: executor name -> (module, class)
EXECUTORS = {
    "local": ("wmpc_fmi.mobo.executor", "LocalExecutor"),
    "ray": ("wmpc_fmi.mobo.executor", "RayExecutor"),
}


def evaluation_record(ev: Evaluation) -> dict:
    """The JSON-friendly part of an :class:`Evaluation` that goes into the trial file."""
    return {"J": {g: [float(v) for v in j] for g, j in ev.J.items()}, "feasible": bool(ev.feasible),
            "reason": ev.reason, "eval_s": round(float(ev.wall_s), 4), "steps": int(ev.steps),
            "segments": len(ev.segments), "worker": os.getpid()}


def load_refs(settings: EvalSettings, track_options: dict):
    """The training references of ``settings.tracks`` loaded with ``track_options``."""
    from ..track import load_track

    return tuple(load_track(t, **track_options) for t in settings.tracks)


def _vehicle_runtime_env() -> dict:
    """``ray.init`` keywords that hand the vehicle in use (``$WMPC_VEHICLE``) to the cluster's workers (local
    pools inherit it with the environment)."""
    from ..vehicle import VEHICLE_ENV

    path = os.environ.get(VEHICLE_ENV)
    return {"runtime_env": {"env_vars": {VEHICLE_ENV: path}}} if path else {}


# ------------------------------------------------------------------------------------------ local pool
_EVALUATOR = None


def _init_worker(settings: EvalSettings, track_options: dict, threads: int, nice: int = 0) -> None:
    global _EVALUATOR
    import torch

    if nice:
        os.nice(int(nice))

    torch.set_num_threads(max(1, int(threads)))
    from .evaluate import SegmentEvaluator

    _EVALUATOR = SegmentEvaluator(settings, load_refs(settings, track_options))


def _evaluate_in_worker(key: int, theta: np.ndarray) -> tuple[int, dict]:
    return key, evaluation_record(_EVALUATOR.evaluate(theta))


class LocalExecutor:
    """Evaluates θ in ``workers`` processes of this machine (``workers=1``: in this process, no pool).

    Args:
        settings: evaluation settings.
        track_options: keyword arguments of :func:`wmpc_fmi.track.load_track`.
        workers: processes (default: CPU cores).
        nice: niceness added to the worker processes (``MoboConfig.worker_nice``); not applied with
            ``workers=1``, where θ is evaluated in this process beside the optimiser.
    """

    def __init__(self, settings: EvalSettings, track_options: dict, workers: int | None = None, nice: int = 0,
                 **_):
        self.workers = int(workers or os.cpu_count() or 1)
        self.settings, self.track_options = settings, dict(track_options)
        self._pool = None
        self._inline = None
        if self.workers == 1:
            from .evaluate import SegmentEvaluator

            self._inline = SegmentEvaluator(settings, load_refs(settings, track_options))
        else:
            load_refs(settings, self.track_options)  # a bad track is one error here, not one per worker
            self._pool = ProcessPoolExecutor(self.workers, initializer=_init_worker,
                                             initargs=(settings, self.track_options, 1, int(nice)))

    def map_unordered(self, items: list[tuple[int, np.ndarray]]) -> Iterator[tuple[int, dict]]:
        """Evaluate ``(key, θ)`` items; yield ``(key, record)`` as each finishes."""
        if self._inline is not None:
            for key, theta in items:
                yield key, evaluation_record(self._inline.evaluate(theta))
            return
        pending = {self._pool.submit(_evaluate_in_worker, k, th) for k, th in items}
        try:
            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for fut in done:
                    yield fut.result()
        finally:
            for fut in pending:
                fut.cancel()

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None
        if self._inline is not None:
            self._inline.close()
            self._inline = None


# ------------------------------------------------------------------------------------------ Ray
class RayExecutor:
    """Evaluates θ on a Ray cluster: one actor per worker, each with its own cached references and plant.

    Args:
        settings: evaluation settings.
        track_options: keyword arguments of :func:`wmpc_fmi.track.load_track`.
        workers: actors (default: the cluster's CPUs).
        address: the cluster (``ray.init(address=...)``, e.g. ``"auto"`` or ``"ray://head:10001"``);
            ``None`` or ``"local"`` start a single-node Ray instance on this machine with ``workers`` CPUs
            (what the tests use: Ray 2.60 has removed ``local_mode``), shut down again by :meth:`close`.

    Raises:
        ConfigError: Ray is not installed (``pip install 'wmpc-fmi[ray]'``) or the cluster cannot be reached.
    """

    def __init__(self, settings: EvalSettings, track_options: dict, workers: int | None = None,
                 address: str | None = None, nice: int = 0, **_):
        try:
            import ray
        except ImportError as exc:
            raise ConfigError("--executor ray needs Ray, which is not installed: pip install 'wmpc-fmi[ray]'") from exc
        self._ray = ray
        self._owned = False
        if not ray.is_initialized():
            kw = {"include_dashboard": False, "log_to_driver": False, **_vehicle_runtime_env()}
            try:
                if address in (None, "local"):
                    ray.init(num_cpus=int(workers or os.cpu_count() or 1), **kw)
                else:
                    ray.init(address=address, **kw)
            except (ConnectionError, RuntimeError, ValueError) as exc:
                raise ConfigError(f"--executor ray --address {address}: cannot start or reach Ray: {exc}") from exc
            self._owned = True
        n = int(workers or ray.cluster_resources().get("CPU", 1))
        load_refs(settings, track_options)  # a bad track is one error here, before any actor starts

        @ray.remote(num_cpus=1)
        class _Worker:
            def __init__(self, settings, track_options, nice):
                _init_worker(settings, track_options, 1, nice)

            def evaluate(self, key, theta):
                return _evaluate_in_worker(key, theta)

        self._actors = [_Worker.remote(settings, dict(track_options), int(nice)) for _ in range(n)]
        self.workers = n

    def map_unordered(self, items: list[tuple[int, np.ndarray]]) -> Iterator[tuple[int, dict]]:
        """Evaluate ``(key, θ)`` items on the actors; yield ``(key, record)`` as each finishes."""
        ray = self._ray
        queue = list(items)
        running = {}
        idle = list(self._actors)
        while queue or running:
            while queue and idle:
                actor = idle.pop()
                key, theta = queue.pop(0)
                running[actor.evaluate.remote(key, np.asarray(theta, float))] = actor
            done, _ = ray.wait(list(running), num_returns=1)
            for ref in done:
                idle.append(running.pop(ref))
                try:
                    result = ray.get(ref)
                except ray.exceptions.RayTaskError as exc:
                    # the actor's own exception, raised here as the one error (not Ray's wrapper around it)
                    cause = getattr(exc, "cause", None)
                    if isinstance(cause, Exception):
                        raise cause from None
                    raise
                yield result

    def close(self) -> None:
        for a in self._actors:
            self._ray.kill(a)
        self._actors = []
        if self._owned:
            self._ray.shutdown()
            self._owned = False


def map_calls(fn, calls: list[tuple], *, executor: str = "local", workers: int = 1,
              address: str | None = None) -> list:
    """``[fn(*args) for args in calls]``, run on ``executor``: lap work other than MOBO's θ evaluations
    (certification, evaluation matrices) goes through here, so ``--executor ray`` reaches it too.

    ``local``: in this process (``workers`` 1) or a pool of ``workers`` spawned processes; ``ray``: one Ray task per
    call (one CPU each) on the cluster at ``address`` (``None``/``"local"``: a single-node instance on this
    machine with ``workers`` CPUs, shut down afterwards). ``fn`` must be a module-level function. The results
    are those of ``fn`` whatever runs it.

    Raises:
        ConfigError: unknown executor, Ray missing or unreachable. Whatever ``fn`` raises (the original error).
    """
    if executor not in EXECUTORS:
        raise ConfigError(f"executor {executor!r} unknown; valid: {sorted(EXECUTORS)}")
    if executor == "local":
        if int(workers) <= 1 or len(calls) <= 1:
            return [fn(*a) for a in calls]
        # spawned, not forked: a fork of a process whose torch (an untrained net, a fitted Q) has started its
        # OpenMP threads hangs in the child's first torch call
        ctx = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(min(int(workers), len(calls)), mp_context=ctx) as pool:
            futures = [pool.submit(fn, *a) for a in calls]
            return [f.result() for f in futures]
    try:
        import ray
    except ImportError as exc:
        raise ConfigError("--executor ray needs Ray, which is not installed: pip install 'wmpc-fmi[ray]'") from exc
    owned = False
    if not ray.is_initialized():
        kw = {"include_dashboard": False, "log_to_driver": False, **_vehicle_runtime_env()}
        try:
            if address in (None, "local"):
                ray.init(num_cpus=int(workers or os.cpu_count() or 1), **kw)
            else:
                ray.init(address=address, **kw)
        except (ConnectionError, RuntimeError, ValueError) as exc:
            raise ConfigError(f"--executor ray --address {address}: cannot start or reach Ray: {exc}") from exc
        owned = True
    try:
        task = ray.remote(num_cpus=1)(fn)
        refs = [task.remote(*a) for a in calls]
        try:
            return ray.get(refs)
        except ray.exceptions.RayTaskError as exc:
            cause = getattr(exc, "cause", None)
            if isinstance(cause, Exception):
                raise cause from None
            raise
    finally:
        if owned:
            ray.shutdown()


def make_executor(name: str, settings: EvalSettings, track_options: dict, *, workers: int | None = None,
                  address: str | None = None, nice: int = 0):
    """Build the executor ``name`` (see :data:`EXECUTORS`).

    Raises:
        ConfigError: unknown name, or the backend's package is missing.
    """
    if name not in EXECUTORS:
        raise ConfigError(f"executor {name!r} unknown; valid: {sorted(EXECUTORS)}")
    module, cls = EXECUTORS[name]
    return getattr(importlib.import_module(module), cls)(settings, track_options, workers=workers, address=address,
                                                                      nice=nice)
