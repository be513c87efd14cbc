"""Step time of the exported C controller next to the in-process RTI controller, in one run.

Run: ``.venv/bin/python -m wmpc_fmi.bench.controller_export [--track monteblanco] [--catalog FILE]``
(prints JSON). Three measurements over the same lap: (1) the in-process
:class:`~wmpc_fmi.mpc.rti.RtiController` in closed loop, (2) the exported package through
:class:`~wmpc_fmi.export.controller.ExportedController` in closed loop, (3) the package's standalone
``wmpc_replay`` on the states of (2), without Python. The C-side figure is ``solve_ms`` (wall time of
``wmpc_step``); the Python-side figure is the wall time of ``Controller.step``. Numbers are in
``docs/controller_export.md``.
"""

from __future__ import annotations

import argparse
import json
import platform
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

from ..export.controller import (
    ExportedController,
    build_package,
    export_controller,
    read_commands_csv,
    write_reference_csv,
    write_states_csv,
)
from ..mpc.catalog import Catalog, expert_catalog
from ..mpc.controller import Controller
from ..mpc.rti import RtiController
from ..sim import CasadiPlant, ClosedLoop
from ..track import load_track, shared_data_dir

SWITCH_STEPS = 80  # 1.6 s, the RL switching time


class _Timed(Controller):
    """Wraps a controller and records the wall time of each ``step`` call seen from Python."""

    def __init__(self, inner: Controller):
        super().__init__(inner.theta)
        self.inner, self.spec, self.wall_ms, self.states = inner, inner.spec, [], []

    def set_reference(self, ref):
        self.inner.set_reference(ref)

    def _set_theta(self, theta):
        self.inner.set_theta(theta)

    def _reset(self):
        self.inner.reset()

    def _step(self, x):
        self.states.append(x.copy())
        t = time.perf_counter()
        r = self.inner.step(x)
        self.wall_ms.append(1e3 * (time.perf_counter() - t))
        return r


def _stats(ms) -> dict[str, float]:
    a = np.asarray(ms, float)
    return {"median_ms": float(np.median(a)), "p99_ms": float(np.percentile(a, 99)), "max_ms": float(a.max()),
            "mean_ms": float(a.mean())}


def _lap(ref, ctrl: Controller, catalog: Catalog, n_steps: int) -> tuple[dict, _Timed, np.ndarray]:
    timed = _Timed(ctrl)
    loop = ClosedLoop(ref, timed, CasadiPlant())
    loop.reset(0)
    solve, cmds, k = [], [], 0
    while len(solve) < n_steps:
        log = loop.run(SWITCH_STEPS, theta=catalog[(7 * k) % len(catalog)])
        solve.extend(log.solve_ms)
        cmds.append(log.cmd)
        k += 1
    return {"c_step": _stats(solve), "python_step": _stats(timed.wall_ms)}, timed, np.vstack(cmds)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--track", default="monteblanco", help="track (default monteblanco; 'oval' without data)")
    ap.add_argument("--catalog", type=Path, default=None, help="catalog (default the authors' 26 sets)")
    ap.add_argument("--seconds", type=float, default=None, help="run length [s] (default one lap)")
    args = ap.parse_args(argv)
    data = shared_data_dir()
    cat_path = args.catalog or (data / "reference" / "paper_catalog_F.csv" if data else None)
    catalog = Catalog.load(cat_path) if cat_path else expert_catalog()
    ref = load_track(args.track)
    seconds = args.seconds or ref.length / float(np.mean(ref.v))
    n = int(round(seconds / 0.02))
    with tempfile.TemporaryDirectory() as tmp:
        pkg = export_controller(catalog, Path(tmp) / "pkg")
        t = time.perf_counter()
        build_package(pkg)
        build_s = time.perf_counter() - t
        with RtiController(theta=catalog[catalog.default]) as a:
            inproc, _, cmd_a = _lap(ref, a, catalog, n)
        with ExportedController.load(pkg) as b:
            exported, timed, cmd_b = _lap(ref, b, catalog, n)
        subprocess.run(["make", "-s", "wmpc_replay"], cwd=pkg, check=True, capture_output=True)
        sets = (np.arange(len(timed.states)) // SWITCH_STEPS * 7) % len(catalog)
        write_reference_csv(pkg / "ref.csv", ref)
        write_states_csv(pkg / "states.csv", np.array(timed.states), sets)
        proc = subprocess.run(["./wmpc_replay", "ref.csv", "states.csv", "out.csv"], cwd=pkg, check=True,
                              capture_output=True, text=True)
        rep = read_commands_csv(pkg / "out.csv")
        replay = {"c_step": _stats(rep["solve_ms"]), "summary": proc.stderr.strip(),
                  "max_cmd_diff_vs_exported": float(np.max(np.abs(np.column_stack([rep["a"], rep["delta_dot"]])
                                                                  - cmd_b)))}
    print(json.dumps({
        "track": ref.name, "steps": n, "sets": len(catalog), "switch_every_steps": SWITCH_STEPS,
        "machine": f"{platform.processor() or platform.machine()}, {platform.python_version()}",
        "build_package_s": build_s, "in_process": inproc, "exported": exported, "replay_standalone": replay,
        "max_cmd_diff_exported_vs_in_process": float(np.max(np.abs(cmd_a - cmd_b))),
    }, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
