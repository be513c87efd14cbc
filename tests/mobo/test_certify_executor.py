"""Certification on either executor: local processes and a local Ray cluster of two workers give the same laps."""

import numpy as np
import pytest

from wmpc_fmi.errors import ConfigError
from wmpc_fmi.mobo.certify import CertifyOptions, nominal_laps
from wmpc_fmi.mobo.executor import map_calls
from wmpc_fmi.mpc.ocp import THETA_EXPERT


def _cube(x, y=1):
    return x ** 3 * y


def test_map_calls_keeps_order_and_refuses_unknown_executors():
    assert map_calls(_cube, [(1,), (2,), (3, 2)]) == [1, 8, 54]
    assert map_calls(_cube, [(1,), (2,), (3, 2)], workers=2) == [1, 8, 54]
    with pytest.raises(ConfigError, match="executor 'dask' unknown"):
        map_calls(_cube, [(1,)], executor="dask")
    with pytest.raises(ConfigError, match="--executor 'dask'"):
        CertifyOptions(tracks=("oval",), executor="dask")


def _strip(rows):
    return [{k: v for k, v in r.items() if k != "solve_ms_median"} for r in rows]  # a timing, not a result


@pytest.mark.slow  # a Ray instance takes 10-80 s to start on this 2-core machine
def test_ray_certification_laps_equal_local():
    pytest.importorskip("ray")
    th = np.tile(THETA_EXPERT, (3, 1))
    th[:, 0] = [3.0, 5.0, 8.0]
    kw = dict(duration=6.0, start=(1, 2), start_mode="consistent", run_in_s=1.0,
              track_options={"usage_lat": 0.85, "usage_lon": 0.85})
    local = nominal_laps(th, "oval", workers=1, **kw)
    ray = nominal_laps(th, "oval", workers=2, executor="ray", address="local", **kw)
    assert len(local) == 3 and _strip(ray) == _strip(local)
