"""Closed-loop speed: the whole loop (plant, estimate, window, NMPC, metrics) as the project's users run it.

Three workloads, each timed under two set-ups in the same run, alternating rounds, each round in a fresh
process (the BLASFEO and the loop backend are process-wide choices):

- ``today``: the Python step loop on the casadi wheel's BLASFEO (the loop before the C loop and the AVX2
  BLASFEO), ``ideal`` profile;
- ``new``: the closed loop in C on the BLASFEO ``auto`` picks (AVX2 where the CPU and the library allow),
  under the same ``ideal`` profile, and under ``paper``.

Workloads: a 110 s Monteblanco lap (the authors' set 0), 64 RL environment steps (1.6 s = 80 closed-loop
steps each) on Monteblanco, and one MOBO evaluation of the paper's problem (every segment of Monteblanco
and Modena). Needs ``../shared/data``.

Run ``python -m wmpc_fmi.bench.loop --out docs/bench`` (``make bench`` runs it).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

SETUPS = {
    "today": {"WMPC_LOOP_BACKEND": "python", "WMPC_BLASFEO": "wheel", "profile": "ideal"},
    "new": {"WMPC_LOOP_BACKEND": "auto", "WMPC_BLASFEO": "auto", "profile": "ideal"},
    "new_paper": {"WMPC_LOOP_BACKEND": "auto", "WMPC_BLASFEO": "auto", "profile": "paper"},
}
WORKLOADS = ("lap", "env_step", "mobo_eval")


def _worker(profile: str) -> dict:
    """One round of every workload in this process (its environment set by the parent)."""
    from ..common.build import blasfeo_choice
    from ..mobo.evaluate import EvalSettings, SegmentEvaluator
    from ..mpc.catalog import Catalog
    from ..mpc.rti import RtiController
    from ..rl.config import EnvOptions
    from ..rl.env import WmpcEnv
    from ..sim.lap import ClosedLoop
    from ..sim.plant import CasadiPlant
    from ..track import load_track, shared_data_dir

    cat = Catalog.load(shared_data_dir() / "reference" / "paper_catalog_F.csv")
    mb = load_track("monteblanco")
    out = {"blasfeo": blasfeo_choice().target}
    with RtiController(theta=cat[0], profile=profile) as c:
        loop = ClosedLoop(mb, c, CasadiPlant())
        out["backend"] = loop.backend
        loop.reset(0)
        loop.run(50)  # warm: library loaded, caches filled
        loop.reset(0)
        t0 = time.perf_counter()
        log = loop.run(loop.profile.n_steps(110.0, 0.02))
        out["lap"] = time.perf_counter() - t0
        out["lap_rms_lat_m"] = float(np.sqrt(np.mean(log.lat_dev ** 2)))
    env = WmpcEnv(EnvOptions(tracks=("monteblanco",), random_start=False, episode_length=10 ** 6, profile=profile),
                  cat, references=[mb])
    env.reset(seed=0)
    env.step(0)
    t0 = time.perf_counter()
    n = 64
    for k in range(n):
        env.step(k % len(cat))
    out["env_step"] = (time.perf_counter() - t0) / n
    env.close()
    ev = SegmentEvaluator(EvalSettings(tracks=("monteblanco", "modena"), profile=profile))
    ev.evaluate(cat[0])  # warm
    t0 = time.perf_counter()
    e = ev.evaluate(cat[0])
    out["mobo_eval"] = time.perf_counter() - t0
    out["mobo_eval_steps"] = int(e.steps)
    ev.close()
    return out


def bench_loop(rounds: int = 3, setups=tuple(SETUPS)) -> dict:
    """Each set-up's workloads, ``rounds`` times alternating, in fresh processes; medians and ratios to ``today``."""
    runs = {name: [] for name in setups}
    for r in range(rounds):
        for name in setups:
            env = dict(os.environ)
            cfg = SETUPS[name]
            env.update({k: v for k, v in cfg.items() if k.startswith("WMPC_")})
            code = f"import json; from wmpc_fmi.bench.loop import _worker; print(json.dumps(_worker({cfg['profile']!r})))"
            proc = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
            runs[name].append(json.loads(proc.stdout.strip().splitlines()[-1]))
            print(f"round {r + 1}/{rounds} {name}: " + ", ".join(f"{w} {runs[name][-1][w]:.4g} s" for w in WORKLOADS),
                  flush=True)
    out = {"rounds": rounds, "setups": {k: SETUPS[k] for k in setups}, "load_avg": list(os.getloadavg()),
           "median_s": {}, "runs": runs}
    for name in setups:
        out["median_s"][name] = {w: float(np.median([r[w] for r in runs[name]])) for w in WORKLOADS}
        out["median_s"][name]["backend"] = runs[name][0]["backend"]
        out["median_s"][name]["blasfeo"] = runs[name][0]["blasfeo"]
    if "today" in setups:
        base = out["median_s"]["today"]
        out["ratio_to_today"] = {name: {w: out["median_s"][name][w] / base[w] for w in WORKLOADS}
                                 for name in setups if name != "today"}
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=3, help="alternating rounds per set-up (default 3)")
    ap.add_argument("--out", type=Path, default=Path("docs/bench"))
    args = ap.parse_args(argv)
    from ..track import shared_data_dir

    if shared_data_dir() is None:
        print("skipped: the loop bench needs ../shared/data (Monteblanco, Modena, the authors' catalog)")
        return 0
    r = bench_loop(args.rounds)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "loop_speed.json").write_text(json.dumps(r, indent=1))
    for name, ratios in r.get("ratio_to_today", {}).items():
        print(f"{name}: " + ", ".join(f"{w} {v:.2f}x" for w, v in ratios.items()) + " of today's")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
