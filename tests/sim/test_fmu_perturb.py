"""Delay, lag and noise as the plant FMU's own parameters (fmus/variables.yaml ``perturbation``; docs/fmu.md): the
same perturbation file gives the in-process plant's lap, and the FMU refuses bad values itself."""

import math
import re

import numpy as np
import pytest

from wmpc_fmi.errors import FmuError
from wmpc_fmi.mpc.ocp import THETA_EXPERT
from wmpc_fmi.mpc.rti import RtiController
from wmpc_fmi.sim import ClosedLoop
from wmpc_fmi.sim.perturb import MAX_DELAY_S, MAX_LAG_S, Perturbation, perturbed_plant
from wmpc_fmi.track import load_track

pytest.importorskip("fmpy")

FULL = {"mu_scale": 0.8, "mass_scale": 1.15, "delay_s": {"accel": 0.05, "steer": 0.07}, "lag_s": 0.1,
        "noise": {"pos_m": 0.02, "yaw_rad": 0.0035, "vel_mps": 0.05, "yaw_rate_rps": 0.0035, "seed": 1}}
_M = (1 << 64) - 1


def _mix(z):
    z = (z + 0x9E3779B97F4A7C15) & _M
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & _M
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & _M
    return z ^ (z >> 31)


def fmu_gauss(seed: int, n: int, j: int) -> float:
    """The FMU's N(0, 1) of step ``n``, state component ``j`` (vehicle_plant_fmu.c ``gauss``), written out again to
    check it: SplitMix64 on the counter, Box-Muller."""
    key, c = _mix(seed), 2 * (8 * n + j)
    u1 = ((_mix((key + c) & _M) >> 11) + 1.0) * 2.0 ** -53
    u2 = (_mix((key + c + 1) & _M) >> 11) * 2.0 ** -53
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(6.283185307179586 * u2)


class FmuNoise:
    """A noise stream for the in-process loops with the FMU's numbers (row ``k`` of a run: the FMU's step ``k +
    offset``; offset 1 under a state estimator, which measures after the step, 0 without)."""

    def __init__(self, noise, offset):
        self.noise, self.offset, self.k = noise, offset, 0
        self.sigma = noise.sigma()

    def reset(self):
        self.k = 0

    def draw(self, n):
        out = np.zeros((n, 8))
        for i in range(n):
            for j in range(7):
                if self.sigma[j] > 0:
                    out[i, j] = fmu_gauss(self.noise.seed, self.k + i + self.offset, j) * self.sigma[j]
        self.k += n
        return out


def _lap(p, name, profile, steps=200, noise=None):
    ref = load_track("oval", usage_lat=0.9, usage_lon=0.9)
    with RtiController(theta=THETA_EXPERT, profile=profile) as c:
        plant = perturbed_plant(p, name)
        if noise is not None:
            plant.noise = noise
        loop = ClosedLoop(ref, c, plant)
        assert loop.backend == ("python" if name == "fmu" else "c")
        assert name != "fmu" or plant.in_plant
        loop.reset(40)
        log = loop.run(steps)
        plant.close()
    return log


def _same(a, b, fields=("x", "x_seen", "cmd", "u_applied", "lat_dev")):
    for f in fields:
        np.testing.assert_allclose(getattr(a, f), getattr(b, f), rtol=0, atol=1e-9, err_msg=f)


@pytest.mark.parametrize("profile", ["paper", "ideal"])
def test_fmu_delay_and_lag_give_the_c_loops_lap(profile):
    """Friction and mass into the vehicle parameters, delay and lag into the FMU's actuators: the C loop's lap."""
    p = Perturbation.from_dict({k: v for k, v in FULL.items() if k != "noise"})
    fmu, c = _lap(p, "fmu", profile), _lap(p, "casadi", profile)
    _same(fmu, c)
    assert not np.allclose(fmu.u_applied, fmu.cmd)  # the delay acted


@pytest.mark.parametrize("profile", ["paper", "ideal"])
def test_fmu_noise_gives_the_lap_of_its_own_stream(profile):
    """The FMU's noise is its own seeded stream, not numpy's: with that stream fed to the C loop the laps agree;
    with numpy's they do not (the noise acts, and the streams differ)."""
    p = Perturbation.from_dict(FULL)
    offset = 1 if profile == "paper" else 0
    fmu = _lap(p, "fmu", profile, steps=120)
    c = _lap(p, "casadi", profile, steps=120, noise=FmuNoise(p.noise, offset))
    _same(fmu, c)
    numpy_stream = _lap(p, "casadi", profile, steps=120)
    assert np.max(np.abs(numpy_stream.x_seen - fmu.x_seen)) > 1e-4


def test_fmu_noise_stream_is_seeded_and_has_its_deviations():
    from wmpc_fmi.sim.fmu_plant import FmuPlant

    p = Perturbation.from_dict({"noise": {"pos_m": 0.1, "yaw_rad": 0.02, "vel_mps": 0.05, "yaw_rate_rps": 0.01,
                                          "seed": 7}})
    with FmuPlant(perturbation=p) as f:
        def run(n):
            f.reset(np.array([0, 0, 0, 10.0, 0, 0, 0.1]))
            e = [f.measured - f.x]
            for _ in range(n):
                f.step([0.0, 0.0])
                e.append(f.measured - f.x)
            return np.array(e)

        a = run(3000)
        np.testing.assert_array_equal(a, run(3000))  # seeded: the same after a reset
        sd = np.array([0.1, 0.1, 0.02, 0.05, 0.05, 0.01])
        np.testing.assert_allclose(np.std(a[:, :6], axis=0), sd, rtol=0.05)
        assert np.all(np.abs(np.mean(a[:, :6], axis=0)) < 4 * sd / math.sqrt(3001))
        assert np.all(a[:, 6] == 0)  # none on delta
        expect = [[fmu_gauss(7, n, j) * sd[j] for j in range(6)] for n in range(5)]
        np.testing.assert_allclose(a[:5, :6], expect, rtol=0, atol=1e-12)  # measured = state + sd * N(seed, n, j)
        f.perturbation = p.replace(noise=p.noise.__class__(pos_m=0.1, seed=8))
        f.reset(np.array([0, 0, 0, 10.0, 0, 0, 0.1]))
        assert abs((f.measured - f.x)[0] - a[0, 0]) > 1e-6  # another seed, another stream


def test_fmu_without_perturbation_is_the_plain_plant_bit_for_bit():
    from wmpc_fmi.sim import CasadiPlant
    from wmpc_fmi.sim.fmu_plant import FmuPlant

    x0 = np.array([0, 0, 0, 12.0, 0.1, 0.05, 0.02])
    with FmuPlant() as f:
        c = CasadiPlant()
        f.reset(x0)
        c.reset(x0)
        for k in range(50):
            u = [0.5 * math.sin(k / 7), 0.1 * math.cos(k / 5)]
            np.testing.assert_array_equal(f.step(u), c.step(u))
            np.testing.assert_array_equal(f.applied, u)
            np.testing.assert_array_equal(f.measured, f.x)


@pytest.mark.parametrize("name, value, says", [
    ("delay_accel", -0.1, r"delay_accel \[s\] = -0.1 is outside its range \[0, 2.5\]"),
    ("delay_steer", 3.0, r"delay_steer \[s\] = 3 is outside its range"),
    ("lag_steer", float("inf"), r"lag_steer \[s\] = inf is not finite"),
    ("noise_pos", float("nan"), r"noise_pos \[m\] = nan is not finite"),
    ("noise_yaw_rate", -1e-3, r"noise_yaw_rate \[rad/s\] = -0.001 is outside"),
    ("noise_seed", 1.5, r"noise_seed \[1\] = 1.5 is not a whole number"),
])
def test_fmu_refuses_bad_perturbation_values_in_set_real(name, value, says):
    from wmpc_fmi.sim.fmu_plant import FmuPlant

    with FmuPlant() as f:
        f._call(f._slave.fmi2Reset, f._c)
        f._stepping = False
        with pytest.raises(FmuError, match=says):
            f._set_named({name: value})
        assert any(re.search(says, m) for _, m in f.log)  # the FMU logged it


def test_fmu_ranges_are_the_perturbation_files():
    from wmpc_fmi.export.fmu import fmu_spec

    v = fmu_spec().by_key("perturbation")
    assert v["delay_accel"].max_si == v["delay_steer"].max_si == MAX_DELAY_S
    assert v["lag_accel"].max_si == v["lag_steer"].max_si == MAX_LAG_S
    assert all(v[k].min_si == 0 for k in ("delay_accel", "lag_steer", "noise_pos", "noise_seed"))
    assert v["noise_pos"].max_si == 100.0  # Perturbation's noise bound


def test_a_mapped_fmu_keeps_the_perturbation_in_python():
    """An FMU driven through a mapping has no perturbation parameters here: the delay stays in front of it."""
    from wmpc_fmi.errors import ConfigError
    from wmpc_fmi.export.fmu import cached_fmu
    from wmpc_fmi.sim.fmu_plant import FmuPlant, own_fmu_mapping

    p = Perturbation.from_dict({"delay_s": 0.04})
    plant = perturbed_plant(p, "fmu", fmu_path=cached_fmu(), mapping=own_fmu_mapping())
    assert not plant.in_plant and plant.actuator is not None
    plant.close()
    with pytest.raises(ConfigError, match="no perturbation parameters"):
        perturbed_plant(p, "fmu", fmu_path=cached_fmu(), mapping=own_fmu_mapping(), in_fmu=True)
    with pytest.raises(ConfigError, match="perturbation= needs"):
        FmuPlant(cached_fmu(), mapping=own_fmu_mapping(), perturbation=p)


def test_lap_cli_sets_the_fmus_perturbation_parameters(tmp_path):
    """``wmpc lap --plant fmu --perturb FILE`` puts delay and lag into the FMU: the in-process plant's lap."""
    import json

    from wmpc_fmi.cli import main

    f = tmp_path / "p.yaml"
    f.write_text("mu_scale: 0.9\ndelay_s: {accel: 0.05, steer: 0.03}\nlag_s: 0.08\n")
    for plant in ("fmu", "casadi"):
        assert main(["lap", "--track", "oval", "--duration", "2", "--plant", plant, "--perturb", str(f),
                     "--out", str(tmp_path / plant)]) == 0
    s = json.loads((tmp_path / "fmu" / "summary.json").read_text())
    assert s["plant"].startswith("fmu perturbed in the FMU (mu x 0.9")
    a, b = (np.load(tmp_path / p / "log.npz") for p in ("fmu", "casadi"))
    for k in ("x", "cmd", "u_applied"):
        np.testing.assert_allclose(a[k], b[k], rtol=0, atol=1e-9, err_msg=k)
    bad = tmp_path / "bad.yaml"
    bad.write_text("delay_s: -0.02\nnoise: {pos_m: .nan}\n")
    assert main(["lap", "--track", "oval", "--plant", "fmu", "--perturb", str(bad), "--out", str(tmp_path / "c")]) == 2


@pytest.mark.parametrize("windows", [None, (3,) * 7])
def test_sil_plant_node_sends_the_fmus_measured_states(windows):
    """The SIL plant node on the FMU with its own noise: what it sends is the FMU's measured state (averaged under a
    state estimator), and the command the plant got is the FMU's applied one."""
    from wmpc_fmi.can.bus import BusConfig
    from wmpc_fmi.can.codec import Codec
    from wmpc_fmi.can.nodes import PlantNode

    p = Perturbation.from_dict({"delay_s": 0.04, "noise": {"pos_m": 0.05, "vel_mps": 0.1, "seed": 2}})
    plant = perturbed_plant(p, "fmu")
    bus = BusConfig(interface="virtual", channel=f"fmu-perturb-{windows is None}").open()
    try:
        node = PlantNode(bus, Codec(), plant, estimator_windows=windows)
        node.reset(np.array([0, 0, 0, 10.0, 0, 0, 0.0]))
        seen = [plant.inner.measured.copy()]
        assert windows is not None or np.array_equal(node.xs, seen[0])
        for k in range(4):
            applied = node.step(k)
            seen.append(plant.inner.measured.copy())
            np.testing.assert_array_equal(applied, plant.inner.applied)
        assert not np.array_equal(seen[-1], plant.x)  # the noise acts
        want = seen[-1] if windows is None else np.mean(seen[-3:], axis=0)
        np.testing.assert_allclose(node.xs, want, rtol=0, atol=1e-12)
    finally:
        bus.shutdown()
        plant.close()
