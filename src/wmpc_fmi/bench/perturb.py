"""A perturbed lap's cost: the 110 s Monteblanco lap (expert set, paper loop) on the nominal plant and on the plant
of ``perturb/example.yaml`` (friction, mass, delay, lag, noise), both in the C loop, alternating in one process.

Run ``python -m wmpc_fmi.bench.perturb --out docs/bench`` (``make bench`` runs it).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

EXAMPLE = Path(__file__).resolve().parents[3] / "perturb" / "example.yaml"


def main(argv=None) -> int:
    from ..mpc.ocp import THETA_EXPERT
    from ..mpc.rti import RtiController
    from ..sim.lap import ClosedLoop
    from ..sim.perturb import Perturbation, load_perturbation, perturbed_plant
    from ..track import load_track

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("docs/bench"))
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args(argv)
    p = load_perturbation(EXAMPLE) if EXAMPLE.is_file() else Perturbation.from_dict(
        {"mu_scale": 0.8, "mass_scale": 1.15, "delay_s": 0.08, "lag_s": 0.1,
         "noise": {"pos_m": 0.02, "yaw_rad": 0.0035, "vel_mps": 0.05, "yaw_rate_rps": 0.0035, "seed": 1}})
    ref = load_track("monteblanco")
    walls = {"nominal": [], "perturbed": []}
    backends = {}
    with RtiController(theta=THETA_EXPERT, profile="paper") as c:
        loops = {"nominal": ClosedLoop(ref, c, perturbed_plant(None)), "perturbed": ClosedLoop(ref, c, perturbed_plant(p))}
        for name, loop in loops.items():
            backends[name] = loop.backend
            loop.reset(0)
            loop.run(50)  # warm
        for _ in range(args.rounds):
            for name, loop in loops.items():
                loop.reset(0)
                t0 = time.perf_counter()
                loop.run(loop.profile.n_steps(110.0, 0.02))
                walls[name].append(time.perf_counter() - t0)
    med = {k: float(np.median(v)) for k, v in walls.items()}
    out = {"workload": "110 s Monteblanco lap, expert set, paper loop", "perturbation": p.to_dict(),
           "backend": backends, "wall_s": walls, "median_s": med, "ratio_perturbed_to_nominal":
           med["perturbed"] / med["nominal"]}
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "perturb_lap.json").write_text(json.dumps(out, indent=1) + "\n")
    print(f"nominal {med['nominal']:.2f} s, perturbed {med['perturbed']:.2f} s (x {out['ratio_perturbed_to_nominal']:.2f}); "
          f"backends {backends}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
