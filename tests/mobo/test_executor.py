"""Errors in evaluation workers reach the caller as the one original error, raised in this process."""

from types import SimpleNamespace

import numpy as np
import pytest

import wmpc_fmi.mobo.executor as ex
from wmpc_fmi.errors import SolverError, WmpcError
from wmpc_fmi.mobo.evaluate import EvalSettings


def test_a_bad_track_fails_in_the_parent_before_the_pool(monkeypatch):
    def never(*a, **k):
        raise AssertionError("the worker pool was started")

    monkeypatch.setattr(ex, "ProcessPoolExecutor", never)
    with pytest.raises(WmpcError, match="no_such_track_xyz"):
        ex.LocalExecutor(EvalSettings(tracks=("oval", "no_such_track_xyz")), {}, workers=2)


def test_ray_task_errors_are_unwrapped_to_the_workers_exception():
    """A Ray actor's exception comes back as itself (``RayTaskError.cause``), not as Ray's wrapper."""

    class RayTaskError(Exception):
        def __init__(self, cause):
            super().__init__(f"ray wrapper of {cause!r}")
            self.cause = cause

    def get(ref):
        if ref == "bad":
            raise RayTaskError(SolverError("status 3 at θ ..."))
        return int(ref[2:]), {}

    fake = SimpleNamespace(exceptions=SimpleNamespace(RayTaskError=RayTaskError), get=get,
                           wait=lambda refs, num_returns: (refs[:num_returns], refs[num_returns:]))
    actor = SimpleNamespace(evaluate=SimpleNamespace(remote=lambda key, theta: "bad" if key == 1 else f"ok{key}"))
    r = object.__new__(ex.RayExecutor)
    r._ray, r._actors = fake, [actor]
    items = [(0, np.zeros(7)), (1, np.zeros(7))]
    gen = r.map_unordered(items)
    assert next(gen) == (0, {})
    with pytest.raises(SolverError, match="status 3"):
        next(gen)
