"""``make demo``: the project's main job, end to end on what exists."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from .vehicle import SIM_DT, load_vehicle_params, param_vector, plant_step_function


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", type=Path, default=Path("out/demo"))
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    p = load_vehicle_params()
    step = plant_step_function()
    x = np.array([0, 0, 0, 20.0, 0, 0, 0.02])
    for _ in range(250):
        x = np.asarray(step(x, [0.0, 0.0], param_vector(p))[0]).ravel()
    print(f"vehicle {p.name}: 5 s at 20 m/s with delta=0.02 rad -> x={x[0]:.1f} m y={x[1]:.1f} m, "
          f"yaw rate {x[5]:.3f} rad/s (dt {SIM_DT} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
