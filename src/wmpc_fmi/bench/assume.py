"""What the controller's assumptions cost in the exported package's step: ``wmpc_controller_step`` plain, with the
delay compensation (0.1 s: 5 plant steps before each solve, ``wmpc_delay.c``) and with the compensation and the
online friction estimate (15 plant steps per cornering sample, ``wmpc_friction.c``), on the same recorded states
(30 s of Monteblanco, expert set, paper loop), alternating in one process.

Run ``python -m wmpc_fmi.bench.assume --out docs/bench`` (``make bench`` runs it). Each round replays every state
through ``ExportedController.step`` (one ctypes call per step, the same for all three).
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np


def main(argv=None) -> int:
    from ..export.controller import ExportedController, build_package, demo_run, export_controller
    from ..mpc.catalog import expert_catalog
    from ..track import load_track

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("docs/bench"))
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--seconds", type=float, default=30.0)
    args = ap.parse_args(argv)
    cat = expert_catalog()
    ref = load_track("monteblanco")
    _, states, _ = demo_run(ref, cat, duration=args.seconds)
    configs = {"plain": (0.0, False), "delay_0.1s": (0.1, False), "delay_0.1s+friction_estimate": (0.1, True)}
    walls = {k: [] for k in configs}
    with tempfile.TemporaryDirectory(prefix="wmpc_bench_assume_") as tmp:
        pkg = export_controller(cat, Path(tmp) / "pkg")
        with ExportedController.load(build_package(pkg)) as c:
            c.set_reference(ref)
            for _ in range(args.rounds):
                for name, (delay, est) in configs.items():
                    c.set_model_delay(delay)
                    c.set_friction_estimate(est)
                    c.reset()
                    t0 = time.perf_counter()
                    for x in states:
                        c.step(x)
                    walls[name].append((time.perf_counter() - t0) / len(states) * 1e3)
            samples = c.friction_estimate()[1]
    med = {k: float(np.median(v)) for k, v in walls.items()}
    out = {"workload": f"{len(states)} recorded states ({args.seconds:g} s of Monteblanco, expert set, paper loop), "
                       "ExportedController.step", "ms_per_step": walls, "median_ms_per_step": med,
           "ratio_to_plain": {k: med[k] / med["plain"] for k in med}, "friction_samples_last_round": samples}
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "assume_step.json").write_text(json.dumps(out, indent=1) + "\n")
    print(", ".join(f"{k} {med[k]:.3f} ms (x {out['ratio_to_plain'][k]:.2f})" for k in med))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
