"""``make bench``: every benchmark of the project, each in its own process, output kept in ``--out``.

Each benchmark compares against its baseline inside the same run (the machines are noisy), so read
ratios rather than absolute numbers. The figures quoted in ``docs/`` come from these commands.
"""

from __future__ import annotations

import argparse
import importlib.util
import shutil
import subprocess
import sys
import time
from pathlib import Path

#: name -> (module, arguments); a module that is not part of the tree is skipped.
BENCHMARKS = {
    # the controller that ships (default profile, shipped catalog's default set) against a919305's, laps of
    # Monteblanco and Modena, the 26 sets and 0.35x speed (issue 29)
    "nmpc_shipped": ("wmpc_fmi.bench.nmpc", ["shipped"]),
    "nmpc": ("wmpc_fmi.bench.nmpc", ["speed"]),
    "nmpc_blasfeo": ("wmpc_fmi.bench.nmpc", ["blasfeo"]),  # wheel vs AVX2 BLASFEO, substeps 1 vs 2
    "nmpc_substeps": ("wmpc_fmi.bench.nmpc", ["substeps"]),  # RK4 steps 1 vs 2 at low speed
    "nmpc_acados": ("wmpc_fmi.bench.nmpc_acados", []),  # acados side by side; says why where it is skipped
    "nmpc_quality": ("wmpc_fmi.bench.nmpc", ["quality"]),  # the authors' 26 sets under both loop profiles
    "loop": ("wmpc_fmi.bench.loop", []),  # the whole closed loop: C loop + AVX2 against the Python loop on the wheel
    "nmpc_profile": ("wmpc_fmi.bench.nmpc", ["profile"]),  # instructions per step; needs valgrind
    "fmu_plant": ("wmpc_fmi.bench.fmu_plant", []),
    "controller_export": ("wmpc_fmi.bench.controller_export", []),
    "policy_c": ("wmpc_fmi.bench.policy_c", []),  # the policy in C against onnxruntime: agreement, time per decision
    "rl_env": ("wmpc_fmi.bench.rl_env", []),
    "vecu": ("wmpc_fmi.bench.vecu", []),  # controller vECU FMU backend vs the in-process SIL, doStep vs C step
    "mobo": ("wmpc_fmi.bench.mobo", []),
    "secoc": ("wmpc_fmi.bench.secoc", []),  # CMAC per frame (Python, C), bus load, step and SIL cycle with/without
    "certify_executor": ("wmpc_fmi.bench.certify_executor", []),  # laps/s with 1 and 2 workers, local and Ray
    "fqi_collect": ("wmpc_fmi.bench.fqi_collect", ["--episodes", "8"]),  # fitted-Q collection, 1 and 2 workers
    "perturb": ("wmpc_fmi.bench.perturb", []),  # a perturbed lap against the nominal one, both in the C loop
    "assume": ("wmpc_fmi.bench.assume", []),  # the package step with the delay compensation and friction estimate
}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("docs/bench"))
    ap.add_argument("only", nargs="*", help=f"subset of {sorted(BENCHMARKS)}")
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    failed = []
    for name, (module, extra) in BENCHMARKS.items():
        if args.only and name not in args.only:
            continue
        if importlib.util.find_spec(module) is None:
            print(f"[bench] {name}: {module} not present, skipped")
            continue
        if name == "nmpc_profile" and shutil.which("valgrind") is None:
            print(f"[bench] {name}: valgrind not installed, skipped")
            continue
        cmd = [sys.executable, "-m", module, *extra]
        if name.startswith("nmpc") or name in ("loop", "vecu", "policy_c", "perturb", "secoc", "assume"):
            cmd += ["--out", str(args.out)]
        print(f"[bench] {name}: {' '.join(cmd)}", flush=True)
        t0 = time.perf_counter()
        res = subprocess.run(cmd, capture_output=True, text=True)
        (args.out / f"{name}.txt").write_text(f"$ {' '.join(cmd)}\n{res.stdout}\n{res.stderr[-5000:]}")
        print(res.stdout.strip()[-2000:])
        print(f"[bench] {name}: exit {res.returncode} in {time.perf_counter() - t0:.0f} s")
        if res.returncode:
            failed.append(name)
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
