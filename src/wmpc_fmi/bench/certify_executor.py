"""Laps per second of certification with 1 and 2 workers, on local processes and on a local Ray instance.

Run ``python -m wmpc_fmi.bench.certify_executor --out docs/bench`` (writes ``certify_executor.json``). The
same 6 sets are driven from the same start each time; local 1 and 2 workers alternate over ``--rounds``;
Ray is started once with 1 CPU and once with 2 (start-up not timed). The load average is recorded: on a
shared machine the ratio, not the absolute rate, is what to read.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np

from ..mobo.certify import nominal_laps
from ..mpc.ocp import THETA_EXPERT

KW = dict(duration=60.0, start=(1, 2), start_mode="consistent", run_in_s=1.0,
          track_options={"usage_lat": 0.85, "usage_lon": 0.85})


def _sets(n: int) -> np.ndarray:
    th = np.tile(THETA_EXPERT, (n, 1))
    th[:, 0] = np.linspace(3.0, 12.0, n)
    return th


def _time(th, **kw) -> float:
    t0 = time.perf_counter()
    nominal_laps(th, "oval", **KW, **kw)
    return len(th) / (time.perf_counter() - t0)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sets", type=int, default=6)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--no-ray", action="store_true")
    ap.add_argument("--out", type=Path, default=Path("docs/bench"))
    args = ap.parse_args(argv)
    th = _sets(args.sets)
    res = {"sets": args.sets, "lap_s": KW["duration"], "track": "oval", "load_avg_before": os.getloadavg(),
           "laps_per_s": {"local_1": [], "local_2": []}}
    for _ in range(args.rounds):
        for w in (1, 2):
            res["laps_per_s"][f"local_{w}"].append(_time(th, workers=w))
    if not args.no_ray:
        import ray

        for w in (1, 2):
            ray.init(num_cpus=w, include_dashboard=False, log_to_driver=False)
            try:
                _time(th[:w], workers=w, executor="ray")  # warm the workers (imports, controller build)
                res["laps_per_s"][f"ray_{w}"] = [_time(th, workers=w, executor="ray") for _ in range(args.rounds)]
            finally:
                ray.shutdown()
    med = {k: float(np.median(v)) for k, v in res["laps_per_s"].items()}
    res["median_laps_per_s"] = med
    res["ratio_2_over_1"] = {b: med[f"{b}_2"] / med[f"{b}_1"] for b in ("local", "ray") if f"{b}_1" in med}
    res["load_avg_after"] = os.getloadavg()
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "certify_executor.json").write_text(json.dumps(res, indent=1))
    print(json.dumps({k: res[k] for k in ("median_laps_per_s", "ratio_2_over_1", "load_avg_before",
                                          "load_avg_after")}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
