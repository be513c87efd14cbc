"""An independent importer: the Open Simulation Platform's libcosim (``libcosimpy``) runs the plant FMU."""

import numpy as np
import pytest

from wmpc_fmi.bench.fmu_plant import synthetic_lap_inputs
from wmpc_fmi.export.fmu import FmuBuildOptions, cached_fmu
from wmpc_fmi.sim.fmu_plant import FmuPlant

libcosimpy = pytest.importorskip("libcosimpy", reason="libcosimpy not installed (pip install libcosimpy)")
from libcosimpy.CosimExecution import CosimExecution  # noqa: E402
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level  # noqa: E402
from libcosimpy.CosimManipulator import CosimManipulator  # noqa: E402
from libcosimpy.CosimObserver import CosimObserver  # noqa: E402
from libcosimpy.CosimSlave import CosimLocalSlave  # noqa: E402

N_STEPS = 500
STATES = ("x", "y", "psi", "v_lon", "v_lat", "r", "delta")
OUTPUTS = STATES + ("speed", "a_lat", "alpha_f", "alpha_r", "F_yf", "F_yr")


@pytest.fixture(scope="module")
def fmu(tmp_path_factory):
    return cached_fmu(FmuBuildOptions(), cache=tmp_path_factory.getbasetemp() / "wmpc_fmu_cache")


def run_libcosim(fmu, x0, U):
    from fmpy import read_model_description

    vr = {v.name: v.valueReference for v in read_model_description(str(fmu)).modelVariables}
    log_output_level(CosimLogLevel.WARNING)
    ex = CosimExecution.from_step_size(step_size=int(round(0.02 * 1e9)))  # nanoseconds
    idx = ex.add_local_slave(local_slave=CosimLocalSlave(fmu_path=str(fmu), instance_name="plant"))
    obs = CosimObserver.create_last_value()
    ex.add_observer(observer=obs)
    man = CosimManipulator.create_override()
    ex.add_manipulator(manipulator=man)
    for name, value in zip(("x0", "y0", "psi0", "v0", "v_lat0", "r0", "delta0"), x0):
        ex.real_initial_value(slave_index=idx, variable_reference=vr[name], value=float(value))
    out_vr = [vr[n] for n in OUTPUTS]
    Y = []
    for u in U:
        man.slave_real_values(slave_index=idx, variable_references=[vr["a_req"], vr["delta_dot"]],
                              values=[float(u[0]), float(u[1])])
        assert ex.step(step_count=1)
        Y.append(obs.last_real_values(slave_index=idx, variable_references=out_vr))
    return np.array(Y)


def test_libcosim_matches_fmpy(fmu):
    x0, U = synthetic_lap_inputs(N_STEPS)
    Y_cosim = run_libcosim(fmu, x0, U)
    with FmuPlant(fmu) as p:
        p.reset(x0)
        Y_fmpy = np.array([np.r_[p.step(u), p.derived] for u in U])
    assert np.ptp(Y_cosim[:, 0]) > 10  # the car moved
    np.testing.assert_allclose(Y_cosim, Y_fmpy, rtol=1e-12, atol=1e-12)
