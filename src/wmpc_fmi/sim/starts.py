"""Starts off the start line: the spread-start matrix of the racetrack-database circuits, with diagnostics.

Each line of ``../shared/data/tracks/racetrack-database`` (13 circuits, centre line and raceline) is driven by the
expert set under the paper loop at 90 % of the g-g-v limits for 30 s from reference points ``k n / 9``
(k = 1..8) and stopped when it leaves the 2 m corridor (``tests/sim/test_circuits.py``, ``pytest -m slow``).
:func:`drive_start` runs one start and says where it is (speed, reference acceleration, curvature, whether the
heading wraps within the first window) and what the start-up looked like (QP iterations of the first solve,
steps at the steering-rate limit and at the NMPC's iteration limit, the g-g ratio). ``python -m
wmpc_fmi.sim.starts`` prints and writes the matrix (or the cases of ``--cases``) for each ``--start`` mode;
docs/nmpc.md ("Starts") has the causes of the departures it found and their fixes.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from ..errors import ConfigError
from ..vehicle import SIM_DT
from .lap import ClosedLoop, StopRule

#: the paper loop's margin below the g-g-v limits
USAGE = 0.9
#: spread starts: reference points k n / SPREAD for k = 1..SPREAD - 1
SPREAD = 9
MAX_LAT_DEV = 2.0
#: a steering-rate command at the limit [rad/s] (the limit is 0.322)
RATE_AT_LIMIT = 0.32
#: the start-up the diagnostics look at [s]
STARTUP_S = 2.0
#: reference points ahead in which a heading wrap meets the first window (about 3 s at the speeds of a start)
WRAP_LOOKAHEAD = 200


def database_lines(root: Path | None = None) -> list[Path]:
    """The racetrack-database files, centre lines then racelines (empty where the data is absent)."""
    if root is None:
        from ..track import shared_data_dir

        data = shared_data_dir()
        if not data:
            return []
        root = data / "tracks" / "racetrack-database"
    return sorted((root / "tracks").glob("*.csv")) + sorted((root / "racelines").glob("*.csv"))


def line_name(path: Path) -> str:
    """``tracks/Name`` or ``racelines/Name``."""
    return f"{path.parent.name}/{path.stem}"


def spread_index(ref, k: int) -> int:
    """Reference point of spread start ``k`` (0: the start line)."""
    return int(k) * ref.n_points // SPREAD


def drive_start(ctrl, ref, k: int, *, start: str | None = None, seconds: float = 30.0,
                cold_plan: str | None = None, warm_up_iterations: int | None = None):
    """Drive spread start ``k`` of ``ref`` with ``ctrl`` (its profile); returns ``(log, row)`` with the
    :class:`~wmpc_fmi.sim.lap.LapLog` and a dict of where the start lies and how it went (``left``: out of
    the corridor or a failed solve)."""
    loop = ClosedLoop(ref, ctrl, _plant())
    i = spread_index(ref, k)
    opts = {k_: v for k_, v in (("cold_plan", cold_plan), ("warm_up_iterations", warm_up_iterations)) if v is not None}
    loop.reset(i, start=start, **opts)
    log = loop.run(loop.profile.n_steps(seconds, SIM_DT), stop=StopRule(max_lat_dev=MAX_LAT_DEV))
    head = log.t < STARTUP_S
    psi = np.mod(ref.psi[i:i + WRAP_LOOKAHEAD], 2 * np.pi)
    row = {
        "line": ref.name, "k": int(k), "index": i, "start": start or loop.profile.start,
        "left": bool(log.stopped_early or np.any(log.status > 1)), "t_end_s": float(log.t[-1]),
        "max_lat_m": float(np.max(np.abs(log.lat_dev))), "rms_lat_m": float(np.sqrt(np.mean(log.lat_dev ** 2))),
        "gg_max": float(np.max(log.gg_ratio)),
        "v_ref": float(ref.v[i]), "a_ref": float(ref.a[i]), "kappa": float(ref.kappa[i]),
        "curve": bool(ref.group[i] == 1), "heading_in_0_2pi": bool(0.0 <= ref.psi[i] < 2 * np.pi),
        "heading_wraps_ahead": bool(np.any(np.abs(np.diff(psi)) > np.pi)),
        "first_qp_iter": int(log.qp_iter[0]),
        "startup_rate_limit_steps": int(np.sum(np.abs(log.cmd[head, 1]) > RATE_AT_LIMIT)),
        "startup_max_iter_steps": int(np.sum(log.status[head] == 1)),
        "startup_gg_max": float(np.max(log.gg_ratio[head])),
    }
    return log, row


def _plant():
    from .plant import CasadiPlant

    return CasadiPlant()


def matrix(starts=("paper",), cases=None, seconds: float = 30.0, lines=None, **reset_opts) -> list[dict]:
    """Rows of :func:`drive_start` for every line and spread start 1..8 (or the ``(line, k)`` of ``cases``),
    per start mode, with the expert set under the paper loop."""
    from ..mpc.ocp import THETA_EXPERT
    from ..mpc.rti import RtiController
    from ..track import load_track

    lines = database_lines() if lines is None else list(lines)
    if not lines:
        raise ConfigError("no racetrack-database lines: ../shared/data/tracks/racetrack-database is absent")
    rows = []
    with RtiController(theta=THETA_EXPERT, profile="paper") as ctrl:
        for path in lines:
            ks = range(1, SPREAD) if cases is None else [k for name, k in cases if name == line_name(path)]
            if not ks:
                continue
            ref = load_track(path, usage_lat=USAGE, usage_lon=USAGE)
            for k in ks:
                for mode in starts:
                    _, row = drive_start(ctrl, ref, k, start=mode, seconds=seconds, **reset_opts)
                    row["line"] = line_name(path)
                    rows.append(row)
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--start", action="append", choices=("paper", "consistent", "ideal"),
                    help="start mode (repeatable; default: paper and consistent)")
    ap.add_argument("--cases", help="JSON list of [line, k] pairs (e.g. [[\"tracks/Norisring\", 2]]); default: all")
    ap.add_argument("--seconds", type=float, default=30.0, help="seconds per start (default 30)")
    ap.add_argument("--cold-plan", choices=("measured", "reference"),
                    help="the NMPC's first solve (default: reference for the consistent start, else measured)")
    ap.add_argument("--warm-up-iterations", type=int, help="SQP iterations of the first solve (default 5)")
    ap.add_argument("--out", help="write the rows as JSON here")
    a = ap.parse_args(argv)
    cases = None
    if a.cases:
        try:
            cases = [(str(n), int(k)) for n, k in json.loads(Path(a.cases).read_text())]
        except (OSError, ValueError, TypeError) as e:
            raise SystemExit(f"--cases {a.cases}: expected a JSON list of [line, k] pairs ({e})") from None
    t0 = time.perf_counter()
    rows = matrix(tuple(a.start or ("paper", "consistent")), cases, a.seconds, cold_plan=a.cold_plan,
                  warm_up_iterations=a.warm_up_iterations)
    for r in rows:
        if r["left"] or cases is not None:
            how = f"LEFT at {r['t_end_s']:.2f} s" if r["left"] else "ok"
            print(f"{r['line']:24s} k={r['k']} i={r['index']:5d} {r['start']:10s} "
                  f"{how:15s} max|lat| {r['max_lat_m']:.2f} m  "
                  f"v {r['v_ref']:.1f} a_ref {r['a_ref']:+.2f} kappa {r['kappa']:+.4f}  first QP it "
                  f"{r['first_qp_iter']}, start-up: rate-limit steps {r['startup_rate_limit_steps']}, MAX_ITER "
                  f"{r['startup_max_iter_steps']}, g-g {r['startup_gg_max']:.2f}")
    for mode in sorted({r["start"] for r in rows}):
        own = [r for r in rows if r["start"] == mode]
        print(f"{mode}: {sum(r['left'] for r in own)} of {len(own)} starts left the corridor")
    print(f"({time.perf_counter() - t0:.0f} s)")
    if a.out:
        Path(a.out).write_text(json.dumps(rows, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
