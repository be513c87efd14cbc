"""Per-step cost of the plant FMU stepped through fmpy, next to the in-process CasADi plant.

Run: ``.venv/bin/python -m wmpc_fmi.bench.fmu_plant`` (prints JSON). Numbers are in ``docs/fmu.md``.
"""

from __future__ import annotations

import argparse
import json
import logging
import platform
import time

import numpy as np

logger = logging.getLogger(__name__)


def synthetic_lap_inputs(n_steps: int = 5500, dt: float = 0.02) -> tuple[np.ndarray, np.ndarray]:
    """Inputs that drive the plant around lap-like loops: left-turn bias, steering sine, accelerate/brake.

    Args:
        n_steps: number of steps (5500 = a 110 s evaluation lap at 0.02 s).
        dt: step [s].

    Returns:
        ``(x0 (7,), U (n_steps, 2))``: start state [SI] and inputs ``[a m/s^2, delta_dot rad/s]``.
    """
    t = np.arange(n_steps) * dt
    a = 0.15 + 1.0 * np.sin(2 * np.pi * t / 25.0) - 0.6 * (np.sin(2 * np.pi * t / 7.0) > 0.8)
    # delta(t) = 0.035 + 0.025 sin(2 pi t / 9): about a 90 m radius with a slalom on top
    delta_dot = 0.025 * 2 * np.pi / 9.0 * np.cos(2 * np.pi * t / 9.0)
    x0 = np.array([5.0, -3.0, 0.4, 12.0, 0.0, 0.0, 0.035])
    return x0, np.c_[a, delta_dot]


def _time_plant(plant, x0, U) -> tuple[float, np.ndarray]:
    plant.reset(x0)
    X = np.empty((len(U), 7))
    t0 = time.perf_counter()
    for k, u in enumerate(U):
        X[k] = plant.step(u)
    return (time.perf_counter() - t0) / len(U), X


def bench_fmu_plant(n_steps: int = 5500, repeats: int = 3) -> dict:
    """Time ``FmuPlant`` (fmpy ``FMU2Slave``) and ``CasadiPlant`` on the same inputs, in one run.

    Args:
        n_steps: steps per run.
        repeats: runs per plant; the best is reported.

    Returns:
        dict with ``fmu_us_per_step``, ``casadi_us_per_step``, ``ratio_fmu_over_casadi``,
        ``max_abs_state_diff`` and the machine.
    """
    from ..sim.fmu_plant import FmuPlant
    from ..sim.plant import CasadiPlant

    x0, U = synthetic_lap_inputs(n_steps)
    fmu, cas = FmuPlant(), CasadiPlant()
    try:
        t_fmu, X_fmu = min((_time_plant(fmu, x0, U) for _ in range(repeats)), key=lambda r: r[0])
        t_cas, X_cas = min((_time_plant(cas, x0, U) for _ in range(repeats)), key=lambda r: r[0])
    finally:
        fmu.close()
    return {
        "n_steps": n_steps,
        "repeats": repeats,
        "fmu_us_per_step": round(t_fmu * 1e6, 2),
        "casadi_us_per_step": round(t_cas * 1e6, 2),
        "ratio_fmu_over_casadi": round(t_fmu / t_cas, 3),
        "max_abs_state_diff": float(np.max(np.abs(X_fmu - X_cas))),
        "machine": f"{platform.processor() or platform.machine()} / Python {platform.python_version()}",
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=5500)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO)
    print(json.dumps(bench_fmu_plant(args.steps, args.repeats), indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
