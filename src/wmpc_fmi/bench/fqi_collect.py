"""Fitted-Q collection with 1 and 2 worker processes: closed-loop intervals per second (``rl.fqi.collect``).

Run ``python -m wmpc_fmi.bench.fqi_collect --out docs/bench`` (writes ``fqi_collect.json``). The shipped catalog's
sets are each tried from every visited state of episodes of ``--episode-length`` intervals on the built-in
``tech`` track (85 % usage, random starts), all episodes in one round (one pool of processes; a collection
checkpoints every ``checkpoint_every`` states, one round each, and so starts its pool that often); whole episodes
only, so neither worker count collects states it throws away. 1 and 2 workers alternate over ``--rounds``; the data of the
two are checked equal (the collection's contract). The load average is recorded: read the ratio.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np


def _collect(workers: int, states: int, episode_length: int):
    from ..rl.config import EnvOptions
    from ..rl.env import WmpcEnv
    from ..rl.fqi import FqiOptions, collect
    from ..rl.switching import default_catalog

    cat = default_catalog()
    env = WmpcEnv(EnvOptions(tracks=("tech",), episode_length=episode_length), cat)
    opts = FqiOptions(states=states, checkpoint_every=states, seed=0)  # one round: one pool of workers
    try:
        t0 = time.perf_counter()
        data = collect(env, opts, progress=False, workers=workers)
        wall = time.perf_counter() - t0
    finally:
        env.close()
    return data, states * len(cat) / wall


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episode-length", type=int, default=16, help="intervals per episode (default 16)")
    ap.add_argument("--episodes", type=int, default=4, help="episodes per collection, a multiple of 2 (default 4)")
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--out", type=Path, default=Path("docs/bench"))
    args = ap.parse_args(argv)
    if args.episodes < 2 or args.episodes % 2:
        ap.error(f"--episodes {args.episodes}: a positive multiple of 2")
    states = args.episodes * args.episode_length
    res = {"track": "tech", "episode_length": args.episode_length, "states": states,
           "load_avg_before": os.getloadavg(), "intervals_per_s": {"local_1": [], "local_2": []}}
    first = {}
    for _ in range(args.rounds):
        for w in (1, 2):
            data, rate = _collect(w, states, args.episode_length)
            res["intervals_per_s"][f"local_{w}"].append(rate)
            first.setdefault(w, data)
    res["same_data"] = bool(np.array_equal(first[1].obs, first[2].obs) and np.array_equal(first[1].reward,
                                                                                           first[2].reward))
    med = {k: float(np.median(v)) for k, v in res["intervals_per_s"].items()}
    res["median_intervals_per_s"] = med
    res["ratio_2_over_1"] = med["local_2"] / med["local_1"]
    res["load_avg_after"] = os.getloadavg()
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "fqi_collect.json").write_text(json.dumps(res, indent=1) + "\n")
    print(json.dumps({k: res[k] for k in ("median_intervals_per_s", "ratio_2_over_1", "same_data", "load_avg_before",
                                          "load_avg_after")}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
