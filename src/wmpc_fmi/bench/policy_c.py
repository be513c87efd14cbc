"""The policy compiled to C against onnxruntime: agreement on 10 000 observations and the time per decision.

Run: ``python -m wmpc_fmi.bench.policy_c [--out docs/bench]`` (prints JSON, writes ``policy_c.json``). For
the shipped fitted-Q policy and, where the tree has it, the trained PPO (``runs/rl_paper_default``):

1. agreement: 10 000 random SI observations over the documented ranges and past them
   (:func:`~wmpc_fmi.export.policy_package.random_observations`) and the observations along the authors'
   26 Monteblanco laps (their per-step logs in the shared data, built as the policy node builds them):
   actions that differ, largest logit difference;
2. time per decision, alternating in the same process (5 rounds): one observation through
   ``wmpc_policy_step`` (ctypes) and through an onnxruntime session (one thread), and 10 000 in one call
   (``wmpc_policy_run`` / one batched ``session.run``).

Numbers are in ``docs/policy_c.md``.
"""

from __future__ import annotations

import argparse
import json
import platform
import tempfile
import time
from pathlib import Path

import numpy as np

from ..export.policy_c import CompiledPolicy, build_policy_library, generate_policy_c
from ..export.policy_package import random_observations, shipped_policy
from ..rl.onnx_policy import OnnxPolicy

N_RANDOM = 10_000
PPO_RUN = Path("runs") / "rl_paper_default" / "policy.onnx"


def lap_observations(every: int = 40, window: int = 80) -> np.ndarray | None:
    """Observations along the authors' 26 Monteblanco laps (``shared/data/reference/authors_logs_monteblanco``):
    every ``every``-th step, the RMS deviations of the last ``window`` steps, the preview at the projection
    (searched near the previous one), as :class:`~wmpc_fmi.can.nodes.PolicyNode` builds them. ``None``
    without the shared data."""
    from ..rl.config import EnvOptions
    from ..rl.observation import ReferencePreview, project, raw_observation
    from ..track import load_track, shared_data_dir

    d = shared_data_dir()
    logs = sorted((d / "reference" / "authors_logs_monteblanco").glob("set_*.npz")) if d else []
    if not logs:
        return None
    ref = load_track("monteblanco")
    o = EnvOptions()
    preview = ReferencePreview(ref, o.observation)
    rows = []
    for f in logs:
        log = np.load(f)
        x, lat, vel = log["plant_x"], log["dev_lat"], log["dev_vel"]
        s = None
        for k in range(window, len(lat), every):
            s = project(ref, x[k, 0], x[k, 1], 0.0, window=ref.length) if s is None else project(ref, x[k, 0], x[k, 1], s)
            v_prev, r_prev = preview.sample(s)
            rms_lat, rms_vel = (float(np.sqrt(np.mean(np.square(e[k - window:k])))) for e in (lat, vel))
            rows.append(raw_observation(x[k, 3], rms_lat, rms_vel, v_prev, r_prev, o.reward))
    return np.asarray(rows, np.float32)


def agreement(onnx: OnnxPolicy, c: CompiledPolicy, obs: np.ndarray) -> dict:
    a_ort, l_ort = onnx.run(obs)
    a_c, l_c = c.run(obs)
    return {"observations": len(obs), "different_actions": int(np.sum(a_c != a_ort)),
            "max_logit_difference": float(np.max(np.abs(l_c - l_ort))),
            "max_abs_logit": float(np.max(np.abs(l_ort))), "distinct_actions": int(len(np.unique(a_ort)))}


def timing(onnx: OnnxPolicy, c: CompiledPolicy, obs: np.ndarray, rounds: int = 5, singles: int = 2000) -> dict:
    """Median over ``rounds`` alternating rounds [µs per observation]."""
    one = {"c_step_us": [], "onnxruntime_step_us": []}
    batch = {"c_run_us": [], "onnxruntime_run_us": []}
    rows = [np.ascontiguousarray(o) for o in obs[:singles]]
    for _ in range(rounds):
        t = time.perf_counter()
        for o in rows:
            c.step(o)
        one["c_step_us"].append((time.perf_counter() - t) / len(rows) * 1e6)
        t = time.perf_counter()
        for o in rows:
            onnx.step(o)
        one["onnxruntime_step_us"].append((time.perf_counter() - t) / len(rows) * 1e6)
        t = time.perf_counter()
        c.run(obs)
        batch["c_run_us"].append((time.perf_counter() - t) / len(obs) * 1e6)
        t = time.perf_counter()
        onnx.run(obs)
        batch["onnxruntime_run_us"].append((time.perf_counter() - t) / len(obs) * 1e6)
    out = {k: float(np.median(v)) for k, v in {**one, **batch}.items()}
    out["ratio_step_onnxruntime_over_c"] = out["onnxruntime_step_us"] / out["c_step_us"]
    out["ratio_run_onnxruntime_over_c"] = out["onnxruntime_run_us"] / out["c_run_us"]
    return out


def bench(policies: dict[str, Path]) -> dict:
    laps = lap_observations()
    out = {"machine": platform.machine(), "random_observations": N_RANDOM,
           "lap_observations": None if laps is None else len(laps), "policies": {}}
    with tempfile.TemporaryDirectory(prefix="wmpc_bench_policy_") as tmp:
        for i, (name, path) in enumerate(policies.items()):
            d = Path(tmp) / name
            generate_policy_c(path, d)
            c = CompiledPolicy(build_policy_library(d))
            onnx = OnnxPolicy(path)
            res = {"onnx": path.name, "learner": onnx.metadata.get("wmpc.learner"),
                   "random": agreement(onnx, c, random_observations(N_RANDOM, 10, seed=i))}
            if laps is not None:
                res["laps"] = agreement(onnx, c, laps)
            res["timing"] = timing(onnx, c, random_observations(N_RANDOM, 10, seed=10 + i))
            out["policies"][name] = res
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=None, help="folder for policy_c.json")
    args = ap.parse_args(argv)
    policies = {"fitted_q_shipped": shipped_policy()}
    if PPO_RUN.is_file():
        policies["ppo_rl_paper_default"] = PPO_RUN
    res = bench(policies)
    text = json.dumps(res, indent=1)
    print(text)
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "policy_c.json").write_text(text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
