"""Plant perturbations: the file format and its checks, and the same lap from the C and the Python loop."""

import math

import numpy as np
import pytest

from wmpc_fmi.errors import ConfigError
from wmpc_fmi.mpc.ocp import THETA_EXPERT
from wmpc_fmi.mpc.rti import RtiController
from wmpc_fmi.sim import ClosedLoop
from wmpc_fmi.sim.perturb import Actuator, NoiseStream, Perturbation, PerturbedPlant, load_perturbation, perturbed_plant
from wmpc_fmi.track import load_track
from wmpc_fmi.vehicle import load_vehicle_params

FULL = {"mu_scale": 0.8, "mass_scale": 1.15, "delay_s": {"accel": 0.05, "steer": 0.07}, "lag_s": 0.1,
        "noise": {"pos_m": 0.02, "yaw_rad": 0.0035, "vel_mps": 0.05, "yaw_rate_rps": 0.0035, "seed": 1}}


def test_file_round_trip_and_vehicle(tmp_path):
    f = tmp_path / "p.yaml"
    f.write_text("mu_scale: 0.8\nmass_scale: 1.15\ndelay_s: {accel: 0.05, steer: 0.07}\nlag_s: 0.1\n"
                 "noise: {pos_m: 0.02, yaw_rad: 0.0035, vel_mps: 0.05, yaw_rate_rps: 0.0035, seed: 1}\n")
    p = load_perturbation(f)
    assert p == Perturbation.from_dict(FULL)
    assert p.delay_s == (0.05, 0.07) and p.lag_s == (0.1, 0.1) and p.mu_f_scale == p.mu_r_scale == 0.8
    assert Perturbation.from_dict(p.to_dict()) == p and p.content_hash == Perturbation.from_dict(FULL).content_hash
    v = load_vehicle_params()
    w = p.vehicle(v)
    assert w.tyre.mu_f == pytest.approx(0.8 * v.tyre.mu_f) and w.chassis.I_z == pytest.approx(1.15 * v.chassis.I_z)
    assert Perturbation().is_nominal and not p.is_nominal


@pytest.mark.parametrize("raw, field", [
    ({"delay_s": -0.01}, "delay_s.accel"), ({"delay_s": {"steer": -1}}, "delay_s.steer"),
    ({"mu_scale": 0}, "mu_f_scale"), ({"mu_r_scale": -0.5}, "mu_r_scale"), ({"mass_scale": "x"}, "mass_scale"),
    ({"noise": {"pos_m": float("nan")}}, "noise.pos_m"), ({"noise": {"seed": -1}}, "noise.seed"),
    ({"lag_s": float("inf")}, "lag_s.accel"), ({"delay": 0.1}, "unknown key"), ({"noise": {"pos": 1}}, "unknown key"),
    ({"mu_scale": 0.8, "mu_f_scale": 0.9}, "mu_scale with"), ({"delay_s": 5.0}, "delay_s.accel"),
])
def test_bad_values_name_the_field(raw, field):
    with pytest.raises(ConfigError, match=field.replace(".", r"\.")):
        Perturbation.from_dict(raw, source="p.yaml")


def test_bad_file_is_a_config_error(tmp_path):
    with pytest.raises(ConfigError, match="cannot read"):
        load_perturbation(tmp_path / "missing.yaml")
    (tmp_path / "bad.yaml").write_text("delay_s: [1, 2\n")
    with pytest.raises(ConfigError, match="bad.yaml"):
        load_perturbation(tmp_path / "bad.yaml")


def test_actuator_delay_and_lag():
    a = Actuator(Perturbation(delay_s=(0.06, 0.03)))  # 3 steps; 1.5 steps
    a.reset(0.5)
    out = np.array([a.apply([float(k + 1), float(k + 1)]) for k in range(6)])
    np.testing.assert_allclose(out[:, 0], [0.5, 0.5, 0.5, 1, 2, 3])
    np.testing.assert_allclose(out[:, 1], [0, 0.5, 1.5, 2.5, 3.5, 4.5])  # step mean of the held commands
    lag = Actuator(Perturbation(lag_s=(0.1, 0.0)))
    lag.reset(0.0)
    y = [lag.apply([1.0, 1.0]) for _ in range(5)]
    assert y[-1][1] == 1.0  # no lag on steer
    assert y[-1][0] == pytest.approx(1 - math.exp(-5 * 0.02 / 0.1))  # exact step response


def test_noise_is_seeded_and_has_its_deviations():
    p = Perturbation.from_dict({"noise": {"pos_m": 0.1, "yaw_rate_rps": 0.01, "seed": 3}})
    s = NoiseStream(p.noise)
    a = s.draw(4000)
    s.reset()
    np.testing.assert_array_equal(a, s.draw(4000))
    assert np.all(a[:, [2, 3, 4, 6, 7]] == 0)
    assert np.std(a[:, 0]) == pytest.approx(0.1, rel=0.05) and np.std(a[:, 5]) == pytest.approx(0.01, rel=0.05)


@pytest.mark.parametrize("profile", ["paper", "ideal"])
def test_c_loop_equals_python_loop_under_a_perturbation(profile):
    ref = load_track("oval", usage_lat=0.9, usage_lon=0.9)
    p = Perturbation.from_dict({**FULL, "delay_s": {"accel": 0.05, "steer": 0.07}})
    logs = {}
    for backend in ("python", "c"):
        with RtiController(theta=THETA_EXPERT, profile=profile) as c:
            plant = perturbed_plant(p)
            assert isinstance(plant, PerturbedPlant)
            loop = ClosedLoop(ref, c, plant, backend=backend)
            assert loop.backend == backend
            loop.reset(40)
            first = loop.run(250)
            second = loop.run(150)
            logs[backend] = (first, second, loop.plant.x.copy(), loop.a)
    for a, b in zip(logs["python"][:2], logs["c"][:2]):
        for f in ("x", "x_seen", "cmd", "u_applied", "derived", "lat_dev", "vel_dev", "status"):
            np.testing.assert_allclose(getattr(a, f), getattr(b, f), rtol=0, atol=1e-9, err_msg=f)
    np.testing.assert_allclose(logs["python"][2], logs["c"][2], rtol=0, atol=1e-9)
    first = logs["c"][0]
    assert not np.allclose(first.cmd, first.u_applied)  # the actuators acted
    assert first.meta["perturbation"]["mu_f_scale"] == 0.8 and first.mu_scale == 0.8


def test_nominal_perturbation_is_the_plain_plant_and_the_same_lap():
    from wmpc_fmi.sim import CasadiPlant

    ref = load_track("oval", usage_lat=0.9, usage_lon=0.9)
    assert type(perturbed_plant(None)) is CasadiPlant
    logs = []
    for plant in (CasadiPlant(), PerturbedPlant(Perturbation(), CasadiPlant())):
        with RtiController(theta=THETA_EXPERT, profile="paper") as c:
            loop = ClosedLoop(ref, c, plant)
            loop.reset(0)
            logs.append(loop.run(200))
    np.testing.assert_array_equal(logs[0].x, logs[1].x)


def test_delay_compensation_c_loop_equals_python_loop():
    from wmpc_fmi.mpc.assumptions import ControllerAssumptions

    ref = load_track("oval", usage_lat=0.85, usage_lon=0.85)
    logs = {}
    for backend in ("python", "c"):
        with RtiController(theta=THETA_EXPERT, profile="paper") as c:
            loop = ClosedLoop(ref, c, perturbed_plant({"delay_s": 0.1}), backend=backend,
                              assume=ControllerAssumptions(model_delay_s=0.1))
            loop.reset(0)
            logs[backend] = loop.run(300)
    for f in ("x", "x_seen", "cmd", "u_applied", "lat_dev"):
        np.testing.assert_allclose(getattr(logs["python"], f), getattr(logs["c"], f), rtol=0, atol=1e-9, err_msg=f)
    log = logs["c"]
    assert not np.allclose(log.x_seen[10:, :2], log.x[10:, :2], atol=0.5)  # the controller saw a predicted pose
    with pytest.raises(ConfigError, match="model-delay"):
        ControllerAssumptions(model_delay_s=-0.1)


def test_friction_assumption_scales_model_table_and_reference():
    from wmpc_fmi.mpc.assumptions import ControllerAssumptions, assumed_vehicle
    from wmpc_fmi.mpc.ocp import OcpSpec

    v = load_vehicle_params()
    w = assumed_vehicle(v, 0.5)
    assert w.tyre.mu_r == pytest.approx(0.5 * v.tyre.mu_r) and w.ggv.ay_max_at(20.0) == pytest.approx(0.5 * v.ggv.ay_max_at(20.0))
    a = ControllerAssumptions(model_mu_scale=0.5)
    assert a.spec(OcpSpec()).vehicle.tyre.mu_f == pytest.approx(0.5 * v.tyre.mu_f)
    assert a.spec(OcpSpec()).digest() != OcpSpec().digest()  # a library of its own
    slow = load_track("oval", **a.reference_options(v, 0.9))
    fast = load_track("oval", usage_lat=0.9, usage_lon=0.9)
    assert slow.lap_time > 1.3 * fast.lap_time
    assert ControllerAssumptions().reference_options(v, 0.9) == {} and ControllerAssumptions().is_nominal
    with pytest.raises(ConfigError, match="model-mu-scale"):
        ControllerAssumptions(model_mu_scale=0.0)


def test_lap_cli_perturb_and_assumptions(tmp_path):
    import json

    from wmpc_fmi.cli import main

    bad = tmp_path / "bad.yaml"
    bad.write_text("mu_scale: -1\n")
    assert main(["lap", "--track", "oval", "--perturb", str(bad), "--out", str(tmp_path / "a")]) == 2
    good = tmp_path / "p.yaml"
    good.write_text("delay_s: 0.06\n")
    assert main(["lap", "--track", "oval", "--duration", "3", "--perturb", str(good), "--model-delay", "0.06",
                 "--out", str(tmp_path / "b")]) == 0
    s = json.loads((tmp_path / "b" / "summary.json").read_text())
    assert s["perturbation"]["delay_s"] == {"accel": 0.06, "steer": 0.06} and s["assumptions"]["model_delay_s"] == 0.06
    assert s["departure"] is None and s["max_gg_applied"] > 0
    assert main(["lap", "--track", "oval", "--model-delay", "-1", "--out", str(tmp_path / "c")]) == 2
    # a catalog's assumptions are the lap's default, the command line's flags over them
    from pathlib import Path

    import wmpc_fmi

    cat = tmp_path / "assumed.json"
    shipped = Path(wmpc_fmi.__file__).parent / "data" / "catalog_default.json"
    assert main(["catalog", "assume", str(shipped), "--model-delay", "0.06", "-o", str(cat)]) == 0
    for extra, want in (([], 0.06), (["--model-delay", "0"], 0.0)):
        assert main(["lap", "--track", "oval", "--duration", "1", "--catalog", str(cat), *extra,
                     "--out", str(tmp_path / "d")]) == 0
        assert json.loads((tmp_path / "d" / "summary.json").read_text())["assumptions"]["model_delay_s"] == want


def test_plant_fmu_gives_the_same_perturbed_lap():
    """Friction and mass go into the FMU's parameters, delay, lag and noise sit in front of it (``in_fmu=False``; by
    default they go into the FMU, tests/sim/test_fmu_perturb.py): the FMU plant in the Python loop drives the same
    lap as the compiled plant in the C loop."""
    pytest.importorskip("fmpy")
    ref = load_track("oval", usage_lat=0.9, usage_lon=0.9)
    p = Perturbation.from_dict(FULL)
    logs = {}
    for name in ("fmu", "casadi"):
        with RtiController(theta=THETA_EXPERT, profile="paper") as c:
            plant = perturbed_plant(p, name, **({"in_fmu": False} if name == "fmu" else {}))
            assert not plant.in_plant
            loop = ClosedLoop(ref, c, plant)
            assert loop.backend == ("python" if name == "fmu" else "c")
            loop.reset(40)
            logs[name] = loop.run(200)
            plant.close()
    for f in ("x", "cmd", "u_applied", "lat_dev"):
        np.testing.assert_allclose(logs["fmu"].__dict__[f], logs["casadi"].__dict__[f], rtol=0, atol=1e-9, err_msg=f)


def test_friction_estimator_finds_the_plants_friction():
    from wmpc_fmi.mpc.assumptions import FrictionEstimator
    from wmpc_fmi.sim import CasadiPlant

    v = load_vehicle_params()
    plant = CasadiPlant(vehicle=Perturbation(mu_f_scale=0.6, mu_r_scale=0.6).vehicle(v))
    plant.reset(np.array([0, 0, 0, 15.0, 0, 0, 0.0]))
    xs, cmd = [], []
    for k in range(150):  # steer in, then hold: a car that corners on a low-friction road
        u = np.array([0.3, 0.1 if k < 40 else 0.0])
        xs.append(np.append(plant.x, 0.0))
        cmd.append(u)
        plant.step(u)
    est = FrictionEstimator(v)
    assert est.estimate() is None
    est.update(np.array(xs), np.array(cmd))
    assert est.samples >= 20 and est.estimate() == pytest.approx(0.6)


def test_friction_estimate_without_prior_keeps_the_nominal_lap():
    """Without a prior (friction_prior 1) the estimate stays at 1 on the model itself: the lap is the one without
    the estimate, bit for bit."""
    from wmpc_fmi.mpc.assumptions import ControllerAssumptions
    from wmpc_fmi.sim import CasadiPlant

    ref = load_track("oval", usage_lat=0.85, usage_lon=0.85)
    logs = []
    for est in (False, True):
        with RtiController(theta=THETA_EXPERT, profile="paper") as c:
            loop = ClosedLoop(ref, c, CasadiPlant(),
                              assume=ControllerAssumptions(estimate_friction=est, friction_prior=1.0))
            loop.reset(0)
            logs.append(loop.run(800))
    assert logs[1].meta["friction_estimates"] == []
    np.testing.assert_array_equal(logs[0].x, logs[1].x)


def test_friction_prior_slows_from_the_start_and_rises_on_the_model():
    """With the default prior (0.6) the loop starts on a reference slowed to it, joined from the car's speed (no
    step at the car), and on the model the assumed friction rises to 1 once the fit has its cornering samples; on
    a plant at 0.6 it stays at 0.6 or lower."""
    from wmpc_fmi.mpc.assumptions import FRICTION_PRIOR, ControllerAssumptions
    from wmpc_fmi.sim import CasadiPlant

    ref = load_track("oval", usage_lat=0.85, usage_lon=0.85)
    i0 = ref.n_points // 3
    out = {}
    for mu in (1.0, 0.6):
        with RtiController(theta=THETA_EXPERT, profile="paper") as c:
            plant = CasadiPlant(vehicle=Perturbation(mu_f_scale=mu, mu_r_scale=mu).vehicle(load_vehicle_params()))
            loop = ClosedLoop(ref, c, plant, assume=ControllerAssumptions(estimate_friction=True))
            x0 = loop.reset(i0, start="consistent")
            assert loop.ref is not ref and loop.ref.v[i0] == pytest.approx(x0[3])  # joined at the car's speed
            assert np.all(loop.ref.v <= ref.v + 1e-12) and loop.ref.v.min() < ref.v.min() - 1.0
            log = loop.run(600)
            out[mu] = log.meta["friction_estimates"]
    assert out[1.0][0] == (0.0, FRICTION_PRIOR) and out[1.0][-1][1] == 1.0
    assert out[0.6][0] == (0.0, FRICTION_PRIOR) and all(m <= 0.6 for _, m in out[0.6])


def test_assumed_friction_falls_at_once_and_rises_at_its_rate():
    from wmpc_fmi.mpc.assumptions import assumed_friction

    assert assumed_friction(0.6, None, 0.6, 0.25, 0.2) == 0.6  # no estimate yet: the prior stays
    assert assumed_friction(0.8, 0.55, 0.6, 0.25, 0.2) == 0.55  # lower: at once
    assert assumed_friction(0.6, 1.0, 0.6, 0.25, 0.1) == 0.6  # 0.05 up needs 0.2 s at 0.25/s
    assert assumed_friction(0.6, 1.0, 0.6, 0.25, 0.2) == 0.65
    assert assumed_friction(0.6, 1.0, 0.6, 0.25, 1.6) == 1.0
    assert assumed_friction(0.6, 0.7, 0.6, 0.25, 1.6) == 0.7  # never above the estimate


def test_friction_prior_is_validated():
    from wmpc_fmi.mpc.assumptions import ControllerAssumptions

    for bad in ({"friction_prior": 0.1}, {"friction_prior": float("nan")}, {"friction_rise_per_s": 0.0},
                {"friction_prior": True}):
        with pytest.raises(ConfigError, match=next(iter(bad))):
            ControllerAssumptions(estimate_friction=True, **bad)
    a = ControllerAssumptions(estimate_friction=True, friction_prior=0.7)
    assert a.to_dict()["friction_prior"] == 0.7 and "friction_prior" not in ControllerAssumptions().to_dict()


def test_friction_reference_joins_the_cars_speed_within_the_braking_usage():
    """A reference slowed below the car's speed brakes from it at no more than the usage of the controller's
    braking limit, then follows the slowed profile."""
    from wmpc_fmi.mpc.assumptions import friction_reference

    v = load_vehicle_params()
    ref = load_track("oval", usage_lat=0.85, usage_lon=0.85)
    plain = friction_reference(ref, v, 0.6, 0.9)
    i0 = int(np.argmax(ref.v - plain.v))
    joined = friction_reference(ref, v, 0.6, 0.9, start=(i0, float(ref.v[i0])))
    assert joined.v[i0] == pytest.approx(ref.v[i0]) and plain.v[i0] < ref.v[i0] - 1.0
    k = i0 + np.arange(0, 400)
    k = k[k < ref.n_points - 1]
    dv2 = (joined.v[k + 1] ** 2 - joined.v[k] ** 2) / (2 * ref.ds[k])
    ramp = joined.v[k] > plain.v[k] + 1e-9
    assert ramp.sum() > 5 and np.all(dv2[ramp] >= -0.9 * np.abs(v.ggv.ax_min_at(joined.v[k][ramp])) - 1e-9)
    after = np.argmin(ramp)
    np.testing.assert_array_equal(joined.v[k[after:]], plain.v[k[after:]])
    np.testing.assert_array_equal(joined.v[:i0], plain.v[:i0])


def test_friction_reference_leaves_the_resistance_within_the_scaled_constraint():
    """The friction-given reference accelerates no harder than the scaled g-g constraint allows once the driving
    resistance is paid: commanded a = v dv/ds + resistance(v) <= usage x mu a_x,max(v) wherever it accelerates above
    20 m/s (without the correction, x 0.5 asked for more: the Norisring start-7 departure, docs/envelope.md)."""
    from wmpc_fmi.mpc.assumptions import ControllerAssumptions, assumed_vehicle

    v = load_vehicle_params()
    usage = 0.85
    ref = load_track("oval", **ControllerAssumptions(model_mu_scale=0.5).reference_options(v, usage))
    scaled = assumed_vehicle(v, 0.5)
    fast = (ref.a > 0.05) & (ref.v > 20)
    assert fast.sum() > 50
    need = ref.a[fast] + v.chassis.drag_per_mass * ref.v[fast] ** 2 + v.chassis.roll_decel
    assert np.all(need <= usage * scaled.ggv.ax_max_at(ref.v[fast]) + 1e-3)
    plain = load_track("oval", vehicle=scaled, regenerate_speed=True, usage_lat=usage, usage_lon=usage)
    fast = (plain.a > 0.05) & (plain.v > 20)
    over = plain.a[fast] + v.chassis.drag_per_mass * plain.v[fast] ** 2 + v.chassis.roll_decel
    assert np.any(over > usage * scaled.ggv.ax_max_at(plain.v[fast]) + 0.1)  # what the correction removes


def test_the_packages_estimator_takes_the_python_thresholds():
    """The package's friction estimate is initialised with the loop's thresholds (wmpc_controller.c)."""
    from pathlib import Path

    from wmpc_fmi.mpc.assumptions import FRICTION_MIN_AY, FRICTION_MIN_SAMPLES

    src = (Path(__file__).resolve().parents[2] / "controller_export" / "templates" / "wmpc_controller.c").read_text()
    assert f"WMPC_MODEL_I_MU_R, {FRICTION_MIN_AY!r}, {FRICTION_MIN_SAMPLES});" in src
