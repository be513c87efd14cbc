"""Export the weight-selection policy as a small C package (``wmpc export policy``).

The package holds the network compiled from the policy's ONNX (:mod:`wmpc_fmi.export.policy_c`), the
observation builder with its generated settings (:mod:`wmpc_fmi.export.policy_obs`), the ECU logic of the
SIL's policy node without its bus (``wmpc_policy_ecu.h``), the policy's copy of the reference, a
``Makefile`` (``-Werror``) and ``make check``: an allocation check, the recorded observations replayed
against onnxruntime's answers and a recorded run of the Python policy node replayed against its
``WeightSelect`` decisions. See ``docs/policy_c.md``.

Example:
    >>> pkg = export_policy("policy.onnx", "build/policy", track="monteblanco")   # doctest: +SKIP
    >>> ecu = PolicyEcuLibrary(build_package(pkg))                               # doctest: +SKIP
"""

from __future__ import annotations

import json
import logging
import math
import platform
import shutil
import uuid
from pathlib import Path

import numpy as np

from .. import __version__
from ..common.build import source_hash
from ..mpc.catalog import Catalog
from ..vehicle import SIM_DT
from .controller import render_template, template_dir
from .policy_c import CFLAGS, build_policy_library, generate_policy_c, read_policy_graph
from .policy_obs import CONFIG_HEADER, OBS_FILES, policy_options, write_config_header, write_reference_csv

log = logging.getLogger(__name__)

#: hand-written files copied into the package: the observation, the ECU logic, the check tools with the
#: controller package's CSV reader and allocation hooks (the same files)
COPIED = (*OBS_FILES, "wmpc_policy_ecu.h", "wmpc_policy_ecu.c", "wmpc_policy_check.c", "wmpc_policy_alloc_check.c",
          "wmpc_csv.h", "wmpc_csv.c", "alloc_hooks.h", "alloc_hooks.c")
RENDERED = {"policy_Makefile.in": "Makefile", "policy_README.md.in": "README.md"}
#: sources of the policy library
LIB_SOURCES = ("wmpc_policy_net.c", "wmpc_policy_obs.c", "wmpc_policy_ecu.c")
MANIFEST = "manifest.json"
REFERENCE = "reference.csv"
#: random observations in ``demo/observations.csv`` (besides those along the reference)
DEMO_RANDOM = 10_000
SIGNAL_COLUMNS = ("k", "v_lon", "pos_x", "pos_y", "has_path_s", "path_s", "has_status", "lat_dev", "vel_dev")


def shipped_policy() -> Path:
    """The shipped ``wmpc_fmi/data/policy.onnx``."""
    from ..can.policy import SHIPPED_POLICY

    return SHIPPED_POLICY


def random_observations(n: int, n_preview: int, seed: int = 0) -> np.ndarray:
    """``(n, 3 + 2 n_preview)`` SI observations over the documented ranges
    (:class:`~wmpc_fmi.rl.config.ObservationOptions`: speed [0, 40] m/s, deviations over the reward bounds,
    yaw rate [-1, 1] rad/s) and somewhat past them, so that the graph's clip is exercised."""
    rng = np.random.default_rng(seed)
    cols = [rng.uniform(-2, 45, n), rng.uniform(0, 0.6, n), rng.uniform(0, 1.5, n)]
    cols += [rng.uniform(-2, 45, n) for _ in range(n_preview)] + [rng.uniform(-1.3, 1.3, n) for _ in range(n_preview)]
    return np.stack(cols, axis=1).astype(np.float32)


# ------------------------------------------------------------------------------- the policy node's feed


def node_feed(ref, n_cycles: int, *, seed: int = 0, codec=None) -> list[list]:
    """CAN frames a policy ECU receives in ``n_cycles`` cycles of a car driving along ``ref``: per cycle
    ``VehPosition``, ``VehMotion`` (the plant's) and ``NmpcStatus``, ``NmpcDiag`` (the controller's), E2E
    protected, with counters. The car runs the reference speed with noise and a slowly varying lateral
    offset (reported as ``LatDev``, the speed error as ``VelDev``); ``PathS`` is its arc length.

    Returns:
        ``n_cycles`` lists of ``can.Message``.
    """
    from ..can.codec import Codec
    from ..can.nodes import wrap_angle

    codec = codec or Codec()
    rng = np.random.default_rng(seed)
    s, out, counters = float(ref.s[0]), [], {}
    length = float(ref.length) if ref.closed else float(ref.s[-1])
    phase = rng.uniform(0, 2 * np.pi, 3)
    for k in range(n_cycles):
        t = k * SIM_DT
        s_here = s % length if ref.closed else min(s, length)
        x, y, psi, v_ref = (float(np.interp(s_here, ref.s, getattr(ref, c))) for c in ("x", "y", "psi", "v"))
        off = 0.6 * math.sin(0.21 * t + phase[0]) + 0.2 * math.sin(1.3 * t + phase[1])
        v = max(v_ref + 0.8 * math.sin(0.17 * t + phase[2]) + rng.normal(0, 0.05), 0.0)
        frames = []
        for name, sig in (("VehPosition", {"PosX": x - off * math.sin(psi), "PosY": y + off * math.cos(psi)}),
                          ("VehMotion", {"Yaw": wrap_angle(psi), "VLon": v, "VLat": 0.0}),
                          ("NmpcStatus", {"StepStatus": 0, "ActiveSet": 0, "SolveTime": 0.5, "LatDev": off,
                                          "VelDev": v - v_ref}),
                          ("NmpcDiag", {"SelectState": 1, "NodeState": 0, "RejectedFrames": 0, "Fallbacks": 0,
                                        "StaleCycles": 0, "PathS": s_here})):
            c = counters.get(name, 0)
            counters[name] = (c + 1) & 0xF
            frames.append(codec.encode(name, sig, c, timestamp=t))
        out.append(frames)
        s += v * SIM_DT
    return out


def python_node_decisions(feed: list[list], policy_path: str | Path, ref, *, codec=None):
    """Run the SIL's :class:`~wmpc_fmi.can.nodes.PolicyNode` with the ONNX policy (onnxruntime) on ``feed``
    (:func:`node_feed`, over python-can's virtual bus).

    Returns:
        ``(frames, node)``: its ``WeightSelect`` frames as ``(cycle, can.Message)`` and the node (its
        ``rejected`` counters, ``refused``, ``decisions``).
    """
    from ..can.bus import BusConfig, drain
    from ..can.codec import Codec
    from ..can.nodes import Planner, PolicyNode
    from ..can.policy import policy_env_options
    from ..rl.onnx_policy import OnnxPolicy

    codec = codec or Codec()
    pol = OnnxPolicy(policy_path)
    env = policy_env_options(pol, ref)
    bus = BusConfig(channel=f"wmpc_policy_{uuid.uuid4().hex[:12]}")
    tx, rx = bus.open(), bus.open()
    try:
        node = PolicyNode(rx, codec, pol, Planner(ref), int(pol.metadata["wmpc.catalog_hash"][:8], 16),
                          switch_cycles=env.steps_per_switch, env_options=env)
        out = []
        for k, frames in enumerate(feed):
            node.t = k * SIM_DT
            for m in frames:
                tx.send(m)
            node.step(k)
            out += [(k, m) for m in drain(tx) if codec.name_of(m.arbitration_id) == "WeightSelect"]
        return out, node
    finally:
        tx.shutdown()
        rx.shutdown()


def feed_signals(feed: list[list], codec=None) -> np.ndarray:
    """The decoded signals of ``feed`` as ``wmpc_policy_check ecu`` reads them (:data:`SIGNAL_COLUMNS`)."""
    from ..can.codec import Codec

    codec = codec or Codec()
    rows = []
    for k, frames in enumerate(feed):
        sig = {}
        for m in frames:
            fr = codec.decode(m)
            sig[fr.name] = fr.signals
        st, diag = sig.get("NmpcStatus"), sig.get("NmpcDiag")
        rows.append([k, sig["VehMotion"]["VLon"], sig["VehPosition"]["PosX"], sig["VehPosition"]["PosY"],
                     int(diag is not None), diag["PathS"] if diag else 0.0, int(st is not None),
                     st["LatDev"] if st else 0.0, st["VelDev"] if st else 0.0])
    return np.asarray(rows, float)


# ------------------------------------------------------------------------------------------ package


def _save(path: Path, table: np.ndarray, header: str, fmt="%.17g") -> None:
    np.savetxt(path, table, delimiter=",", fmt=fmt, header=header, comments="")


def write_demo(folder: Path, graph, policy_path: Path, ref, *, n_random: int = DEMO_RANDOM,
               cycles: int = 2000, seed: int = 0) -> dict:
    """``demo/``: observations (random and along ``ref``) with onnxruntime's actions and logits, and a
    policy-node run (decoded signals, the Python node's decisions). Returns what it holds."""
    from ..rl.observation import ReferencePreview, project, raw_observation
    from ..rl.onnx_policy import OnnxPolicy

    folder.mkdir(parents=True, exist_ok=True)
    o = policy_options(graph.metadata, ref.name)
    n = o.observation.n_preview
    preview = ReferencePreview(ref, o.observation)
    feed = node_feed(ref, cycles, seed=seed)
    signals = feed_signals(feed)
    rng = np.random.default_rng(seed + 1)
    along = []
    for row in signals[::5]:
        s = project(ref, row[2], row[3], row[5], window=float(ref.length))
        v_ref, r_ref = preview.sample(s)
        along.append(raw_observation(row[1], rng.uniform(0, 0.5), rng.uniform(0, 1.2), v_ref, r_ref, o.reward))
    obs = np.vstack([random_observations(n_random, n, seed), np.asarray(along, np.float32)])
    actions, logits = OnnxPolicy(policy_path).run(obs)
    names = ",".join(f"o{i}" for i in range(obs.shape[1]))
    _save(folder / "observations.csv", obs.astype(float), names, fmt="%.9g")
    _save(folder / "expected_actions.csv", np.column_stack([actions, logits.astype(float)]),
          "action," + ",".join(f"logit{i}" for i in range(logits.shape[1])), fmt="%.9g")
    from ..can.codec import Codec

    codec = Codec()
    decisions = [(k, codec.decode(m).signals) for k, m in python_node_decisions(feed, policy_path, ref, codec=codec)[0]]
    _save(folder / "signals.csv", signals, ",".join(SIGNAL_COLUMNS))
    _save(folder / "expected_decisions.csv", np.asarray([[k, d["SetIndex"]] for k, d in decisions], float).reshape(-1, 2),
          "k,set", fmt="%d")
    return {"observations": len(obs), "random": n_random, "along_reference": len(along), "cycles": cycles,
            "decisions": len(decisions), "distinct_sets": len({d["SetIndex"] for _, d in decisions})}


def export_policy(policy: str | Path | None, out_dir: str | Path, *, catalog: Catalog | None = None,
                  track: str | None = None, demo: bool = True) -> Path:
    """Write the C package of ``policy`` (default: the shipped one) into ``out_dir``.

    Args:
        policy: the ``.onnx`` file (PPO's or fitted Q's export); ``None``: :func:`shipped_policy`.
        out_dir: package folder (created; an earlier export's files are overwritten).
        catalog: if given, checked against the policy (size, hash); supplies a hash the file lacks.
        track: the reference the policy previews (built-in name, file or shared-data name), copied to
            ``reference.csv``; default: monteblanco where the shared data has it, else ``tech``.
        demo: write ``demo/`` for ``make check`` (about 2 s).

    Returns:
        ``out_dir``.

    Raises:
        PolicyCompileError: the ONNX cannot be compiled (unsupported op, no catalog hash, ...).
        PolicyError: the metadata's observation does not fit the network.
        TrackFormatError: the track cannot be loaded.
        BuildError: a template is missing.
    """
    from ..track import load_track
    from .controller import default_check_track

    path = Path(policy) if policy is not None else shipped_policy()
    graph = read_policy_graph(path, catalog)
    ref = load_track(track or default_check_track())
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    generate_policy_c(graph, out)
    write_config_header(out, graph.metadata, graph.obs_dim, graph.name)
    for name in COPIED:
        shutil.copyfile(template_dir() / name, out / name)
    values = {"onnx_name": graph.name, "catalog_hash32_hex": f"0x{graph.catalog_hash32:08x}",
              "catalog_hash": graph.catalog_hash, "n_actions": graph.n_actions, "obs_dim": graph.obs_dim,
              "learner": graph.learner, "alloc_hooks": int(platform.libc_ver()[0] == "glibc"),
              "track": ref.name, "version": __version__}
    for src, dst in RENDERED.items():
        (out / dst).write_text(render_template(src, values))
    write_reference_csv(out / REFERENCE, ref)
    demo_info = write_demo(out / "demo", graph, path, ref) if demo else None
    o = policy_options(graph.metadata, ref.name)
    manifest = {
        "format": "wmpc-policy-package/1",
        "wmpc_fmi_version": __version__,
        "onnx": {"name": graph.name, "sha256": graph.sha256, "learner": graph.learner, "ops": graph.ops},
        "catalog_hash": graph.catalog_hash,
        "catalog_hash32": graph.catalog_hash32,
        "n_actions": graph.n_actions,
        "obs_dim": graph.obs_dim,
        "observation": {"n_preview": o.observation.n_preview, "lookahead_s": o.observation.lookahead,
                        "switching_time_s": o.switching_time, "switch_cycles": o.steps_per_switch},
        "reference": {"name": ref.name, "points": int(ref.n_points), "closed": bool(ref.closed),
                      "length_m": float(ref.length), "sha256": source_hash(out / REFERENCE)},
        "demo": demo_info,
        "cflags": " ".join(CFLAGS),
        "sources": {p.name: source_hash(p) for p in sorted(out.iterdir()) if p.suffix in (".c", ".h")},
    }
    (out / MANIFEST).write_text(json.dumps(manifest, indent=1))
    log.info("exported the policy %s (%s, %d sets, catalog %s) to %s", graph.name, graph.learner, graph.n_actions,
             graph.catalog_hash[:12], out)
    return out


def build_package(package_dir: str | Path, *, force: bool = False) -> Path:
    """Compile the package's library for Python (``libwmpc_policy_py.so``, reused while the sources match).

    Raises:
        BuildError: not a policy package, or the compiler failed.
    """
    from ..errors import BuildError

    pkg = Path(package_dir)
    missing = [n for n in (*LIB_SOURCES, CONFIG_HEADER) if not (pkg / n).is_file()]
    if missing:
        raise BuildError(f"{pkg}: not an exported policy package, missing {missing}")
    return build_policy_library([pkg / n for n in LIB_SOURCES], force=force)
