"""The paper's closed loop against the authors' own per-step logs (sets 0, 7 and 12 on Monteblanco, 110 s)."""

import numpy as np
import pytest

from wmpc_fmi.mpc.catalog import Catalog
from wmpc_fmi.mpc.rti import RtiController
from wmpc_fmi.sim import CasadiPlant, run_lap
from wmpc_fmi.track import load_track, shared_data_dir

DATA = shared_data_dir()
pytestmark = pytest.mark.skipif(DATA is None, reason="needs ../shared/data (the authors' logs and catalog)")


@pytest.fixture(scope="module")
def laps():
    cat = Catalog.load(DATA / "reference" / "paper_catalog_F.csv")
    ref = load_track("monteblanco")
    out = {}
    with RtiController(theta=cat[0], profile="paper") as c:
        for k in (0, 7, 12):
            c.set_theta(cat[k])
            out[k] = run_lap(ref, c, CasadiPlant(), duration=110.0)
    return out


@pytest.mark.parametrize("k", [0, 7, 12])
def test_follows_the_authors_log_step_by_step(laps, k):
    log = laps[k]
    theirs = np.load(DATA / "reference" / "authors_logs_monteblanco" / f"set_{k:02d}.npz")
    assert len(log.t) == len(theirs["dev_lat"]) == 5499
    # their dev_lat is the offset of the point from the car: the opposite sign of ours
    corr = np.corrcoef(log.lat_dev, -theirs["dev_lat"])[0, 1]
    assert corr >= 0.99
    v_ours = np.append(log.x[1:, 3], np.nan)[:-1]  # plant speed after each step, as their plant_x[i + 1]
    dv = v_ours - theirs["plant_x"][1:-1, 3]
    assert np.sqrt(np.mean(dv ** 2)) <= 0.05
    assert np.all(log.status <= 1)


def test_per_set_metrics_within_5_percent(laps):
    base = np.genfromtxt(DATA / "reference" / "paper_baseline_monteblanco.csv", delimiter=",", names=True,
                         dtype=None, encoding=None)
    for k, log in laps.items():
        s = log.summary()
        for key in ("rms_lat_m", "max_abs_lat_m", "rms_vel_mps"):
            assert s[key] == pytest.approx(float(base[key][k]), rel=0.05), (k, key)
