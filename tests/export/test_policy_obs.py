"""The policy's observation built in C equals rl.observation's on a lap's states: projection and preview
to 1e-9, the float observation bit for bit; its settings come from the Python configuration."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from wmpc_fmi.export.controller import template_dir
from wmpc_fmi.export.policy_c import build_policy_library, generate_policy_c, read_policy_graph
from wmpc_fmi.export.policy_obs import OBS_FILES, CObservation, observation_values, policy_options, write_config_header
from wmpc_fmi.rl.observation import PROJECT_WINDOW_M, ReferencePreview, project, raw_observation
from wmpc_fmi.track import load_track, shared_data_dir
from wmpc_fmi.track.reference import build_reference

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = ROOT / "src" / "wmpc_fmi" / "data" / "policy.onnx"
TOL = 1e-9


@pytest.fixture(scope="module")
def obs_library(tmp_path_factory):
    d = tmp_path_factory.mktemp("policy_obs")
    graph = read_policy_graph(SHIPPED)
    generate_policy_c(graph, d)
    write_config_header(d, graph.metadata, graph.obs_dim, graph.name)
    for f in OBS_FILES:
        shutil.copyfile(template_dir() / f, d / f)
    return build_policy_library(d), graph


def _lap_states(ref, n: int = 3000, seed: int = 0) -> np.ndarray:
    """``(n, 3)`` [x, y, v] along ``ref`` every ~0.8 s of its profile, up to 1.5 m off the path."""
    rng = np.random.default_rng(seed)
    s = np.linspace(0.0, ref.s[-1], n)
    x, y, psi = (np.interp(s, ref.s, getattr(ref, c)) for c in ("x", "y", "psi"))
    off = rng.uniform(-1.5, 1.5, n)
    return np.column_stack([x - off * np.sin(psi), y + off * np.cos(psi), np.interp(s, ref.s, ref.v) + rng.normal(0, 1, n)])


def _compare_along(ref, states: np.ndarray, lib, graph, rms=None):
    """Walk ``states`` as the policy node does (the first projection over the whole path, then near the last
    one) and compare every step."""
    o = policy_options(graph.metadata)
    py_prev = ReferencePreview(ref, o.observation)
    c = CObservation(lib, ref, o.observation.n_preview)
    assert c.period == pytest.approx(py_prev.period, abs=TOL)
    rng = np.random.default_rng(1)
    s_py, worst = None, 0.0
    for k, (x, y, v) in enumerate(states):
        lat, vel = rms[k] if rms is not None else rng.uniform(0, 0.5, 2)
        hint = s_py
        s_py = project(ref, x, y, 0.0, window=float(ref.length)) if hint is None else project(ref, x, y, hint)
        v_py, r_py = py_prev.sample(s_py)
        obs_py = raw_observation(v, lat, vel, v_py, r_py, o.reward)
        s_c = c.project(x, y, 0.0, float(ref.length)) if hint is None else c.project(x, y, hint, PROJECT_WINDOW_M)
        v_c, r_c = c.sample(s_py)
        obs_c, s_b = c.build(x, y, v, hint, lat, vel)
        worst = max(worst, abs(s_c - s_py), float(np.max(np.abs(v_c - v_py))), float(np.max(np.abs(r_c - r_py))))
        assert abs(s_c - s_py) <= TOL and s_b == s_c, f"step {k}: projection {s_c!r} vs {s_py!r}"
        np.testing.assert_allclose(v_c, v_py, rtol=0, atol=TOL, err_msg=f"step {k}: speed preview")
        np.testing.assert_allclose(r_c, r_py, rtol=0, atol=TOL, err_msg=f"step {k}: yaw-rate preview")
        np.testing.assert_array_equal(obs_c, obs_py, err_msg=f"step {k}: observation")
    c.close()
    return worst


def test_same_as_python_on_a_builtin_lap(obs_library):
    lib, graph = obs_library
    ref = load_track("tech")
    worst = _compare_along(ref, _lap_states(ref, 1500), lib, graph)
    assert worst <= TOL


def test_same_as_python_on_an_open_path(obs_library):
    lib, graph = obs_library
    full = load_track("flow")
    k = 700
    ref = build_reference("open", full.s[:k], full.x[:k], full.y[:k], full.psi[:k], full.kappa[:k], closed=False,
                          length=float(full.s[k - 1]), vehicle=None, v=full.v[:k])
    states = _lap_states(ref, 600, seed=3)
    states = np.vstack([states, [[ref.x[-1] + 5.0, ref.y[-1], 20.0]]])  # past the end: held at the last point
    _compare_along(ref, states, lib, graph)


def test_same_as_python_on_the_authors_lap(obs_library):
    """Their set-0 Monteblanco lap (5499 states, shared data), with its interval deviations."""
    lib, graph = obs_library
    d = shared_data_dir()
    f = d / "reference" / "authors_logs_monteblanco" / "set_00.npz" if d else None
    if f is None or not f.is_file():
        pytest.skip("the authors' lap logs are not in the shared data (set WMPC_SHARED_DATA)")
    log = np.load(f)
    x = log["plant_x"][1:]
    lat, vel = log["dev_lat"], log["dev_vel"]
    rms = [(float(np.sqrt(np.mean(np.square(lat[max(0, k - 80):k + 1])))),
            float(np.sqrt(np.mean(np.square(vel[max(0, k - 80):k + 1]))))) for k in range(len(lat))]
    rms[200] = (float("nan"), float("inf"))  # a diverged interval: reported as the bounds' upper ends
    # every second state of the lap (the projection's hint then moves about 1.5 m a step, as in the SIL)
    worst = _compare_along(load_track("monteblanco"), x[::2, [0, 1, 3]], lib, graph, rms=rms[::2])
    assert worst <= TOL


def test_settings_come_from_the_python_configuration(obs_library, tmp_path):
    _, graph = obs_library
    o = policy_options(graph.metadata)
    values = observation_values(graph.metadata, graph.obs_dim)
    assert values["n_preview"] == o.observation.n_preview == int(graph.metadata["wmpc.n_preview"])
    assert float(values["lookahead"]) == float(graph.metadata["wmpc.lookahead_s"])
    assert values["switch_cycles"] == 80 and float(values["lat_fallback"]) == o.reward.lat_bounds[1]
    # another preview count in the metadata changes the header (and a network of the old size is refused)
    meta = {**graph.metadata, "wmpc.n_preview": "4", "wmpc.lookahead_s": "2.0"}
    header = write_config_header(tmp_path, meta, 11).read_text()
    assert "#define WMPC_OBS_N_PREVIEW 4" in header and "{0.0, 0.6666666666666666, 1.3333333333333333, 2.0}" in header
    from wmpc_fmi.rl.observation import PolicyError

    with pytest.raises(PolicyError, match="takes 23 observations, its metadata"):
        observation_values(meta, 23)


def test_bad_reference_is_refused(obs_library):
    from wmpc_fmi.errors import TrackFormatError

    lib, graph = obs_library
    ref = load_track("oval")

    class _Bad:
        name, closed, length = "bad", True, ref.length
        s, x, y, v = ref.s.copy(), ref.x, ref.y, ref.v
        yaw_rate = ref.yaw_rate.copy()

    _Bad.yaw_rate[5] = np.nan
    with pytest.raises(TrackFormatError, match="bad: the C observation refused it"):
        CObservation(lib, _Bad, 10)
    _Bad.yaw_rate = ref.yaw_rate
    _Bad.s[7] = _Bad.s[6]
    with pytest.raises(TrackFormatError):
        CObservation(lib, _Bad, 10)
