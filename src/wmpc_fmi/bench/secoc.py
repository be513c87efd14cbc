"""What SecOC costs: CMAC per frame (Python and C), the extra bus load at 50 Hz, the controller step with
verification against without, and the SIL cycle with SecOC on against off — each against its baseline in the
same run.

Run: ``.venv/bin/python -m wmpc_fmi.bench.secoc [--out docs/bench] [--sil-seconds 20]`` (prints JSON, writes
``secoc.json``). Numbers and their reading are in ``docs/sil.md`` ("What SecOC costs").

1. Python: :meth:`SecocSender.protect` and :meth:`SecocReceiver.verify` of one 8-byte authentic PDU (P01), and a
   node's whole ``Codec.encode`` with and without the SecOC sender, alternating blocks (median of the blocks).
2. C: the exported package's ``secoc_check alloc`` (``make secoc_check``, OpenSSL libcrypto): CMAC per frame, and
   the controller's period without SecOC and with it (a WeightSelect verified every period - the policy sends one
   every 80 - and the ActuatorCmd authenticated), in alternating blocks of 50 periods; the SecOC calls are timed
   on their own as well.
3. Bus load (worst-case stuffing, :func:`~wmpc_fmi.can.bus.frame_time`): ActuatorCmd at 50 Hz and WeightSelect at
   1/1.6 s as classic 8-byte frames (no SecOC) against 12-byte CAN FD frames with the trailer, data phase at
   2 Mbit/s (the DBC's ``BaudrateCANFD``) and without bit-rate switch.
4. SIL: a run of the oval with SecOC on and off, alternating, twice each: wall time per cycle.
"""

from __future__ import annotations

import argparse
import json
import platform
import re
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

from ..can.bus import bus_load, frame_time
from ..can.codec import Codec
from ..can.secoc import PROFILES, SecocReceiver, SecocSender, SecocSpec


def _per_call_us(fn, n: int, blocks: int = 7) -> float:
    """Median over ``blocks`` of the mean time of ``n`` calls of ``fn`` [µs]."""
    out = []
    for _ in range(blocks):
        t = time.perf_counter()
        for _ in range(n):
            fn()
        out.append((time.perf_counter() - t) / n * 1e6)
    return float(np.median(out))


def python_costs(n: int = 5000) -> dict:
    spec = SecocSpec(PROFILES["P01"], 0x110)
    key = bytes(range(16))
    tx, rx = SecocSender(spec, key), SecocReceiver(spec, key)
    pdu = bytes(8)
    protect_us = _per_call_us(lambda: tx.protect(pdu), n)
    frames = [tx.protect(pdu) for _ in range(8 * n)]
    it = iter(frames)
    verify_us = _per_call_us(lambda: rx.verify(next(it)), n)
    codec = Codec()
    sender = SecocSender(codec.secured["ActuatorCmd"], key)
    sig = {"CmdMode": 0, "AccelReq": 0.5, "SteerRateReq": 0.01}
    plain, secured = [], []
    for _ in range(7):  # alternating blocks: the node's encode without and with the SecOC sender
        plain.append(_per_call_us(lambda: codec.encode("ActuatorCmd", sig, 1), n // 5, 1))
        secured.append(_per_call_us(lambda: codec.encode("ActuatorCmd", sig, 1, secoc=sender), n // 5, 1))
    p, s = float(np.median(plain)), float(np.median(secured))
    return {"protect_us": protect_us, "verify_us": verify_us,
            "encode_us": {"without_secoc": p, "with_secoc": s, "ratio": s / p}}


def c_costs(steps: int) -> dict:
    from ..export.controller import export_controller
    from ..mpc.catalog import expert_catalog

    with tempfile.TemporaryDirectory() as tmp:
        pkg = export_controller(expert_catalog(), Path(tmp) / "pkg")
        build = subprocess.run(["make", "-s", "-j2", "secoc_check"], cwd=pkg, capture_output=True, text=True)
        if build.returncode:
            return {"skipped": f"make secoc_check failed (OpenSSL libcrypto.a missing?): {build.stderr[-500:]}"}
        proc = subprocess.run(["./secoc_check", "alloc", str(steps)], cwd=pkg, capture_output=True, text=True)
    out = proc.stdout
    step = re.search(r"step: ([0-9.]+) us without SecOC, ([0-9.]+) us with .*?(\d+) \+ (\d+) steps alternating; "
                     r"the SecOC calls ([0-9.]+) us", out)
    cmac = re.search(r"cmac: ([0-9.]+) us per frame \(.*?, (OpenSSL [^)]*)\)", out)
    alloc = re.search(r"alloc: (\d+) allocations while setting up .*?, (\d+) during (\d+) steps", out)
    if proc.returncode or not (step and cmac and alloc):
        return {"failed": out[-2000:] + proc.stderr[-500:]}
    without, with_ = float(step.group(1)), float(step.group(2))
    return {"cmac_us": float(cmac.group(1)), "libcrypto": cmac.group(2),
            "step_us": {"without_secoc": without, "with_secoc": with_, "ratio": with_ / without,
                        "steps_each": [int(step.group(3)), int(step.group(4))],
                        "secoc_calls_us": float(step.group(5)),
                        "secoc_calls_share": float(step.group(5)) / without},
            "allocations": {"setup": int(alloc.group(1)), "in_steps": int(alloc.group(2)),
                            "steps": int(alloc.group(3))}}


def bus_costs() -> dict:
    codec = Codec()
    nominal, data = codec.dbc.bitrate, codec.dbc.data_bitrate
    rates = {m.name: 1000.0 / m.cycle_time for m in codec.dbc.db.messages if m.cycle_time}
    secured = {m.name: (m.length, bool(m.is_fd)) for m in codec.dbc.db.messages}
    classic = {m.name: (8, False) for m in codec.dbc.db.messages}
    with_brs = bus_load(rates, nominal, sizes=secured, data_bitrate=data)
    no_brs = bus_load(rates, nominal, sizes=secured, data_bitrate=None)
    before = bus_load(rates, nominal, sizes=classic)
    return {
        "bitrate": nominal, "data_bitrate": data,
        "frame_us": {"classic_8": frame_time(8, nominal) * 1e6,
                     "fd_12_brs": frame_time(12, nominal, fd=True, data_bitrate=data) * 1e6,
                     "fd_12_no_brs": frame_time(12, nominal, fd=True) * 1e6},
        "ActuatorCmd_50Hz": {"classic_no_secoc": before["ActuatorCmd"], "fd_secoc_brs": with_brs["ActuatorCmd"],
                             "fd_secoc_no_brs": no_brs["ActuatorCmd"],
                             "extra_no_brs": no_brs["ActuatorCmd"] - before["ActuatorCmd"],
                             "extra_brs": with_brs["ActuatorCmd"] - before["ActuatorCmd"]},
        "total": {"classic_no_secoc": before["total"], "fd_secoc_brs": with_brs["total"],
                  "fd_secoc_no_brs": no_brs["total"]},
    }


def sil_costs(seconds: float) -> dict:
    import logging

    from ..can.artifacts import prepare
    from ..can.loop import SilConfig, run_sil
    from ..can.secoc import SecocConfig

    logging.getLogger("wmpc_fmi").setLevel(logging.ERROR)
    with tempfile.TemporaryDirectory() as tmp:
        fmu, pkg = prepare(Path(tmp), fmu=None, package=None, catalog=None)
        walls = {"on": [], "off": []}
        rms = {}
        for rep in range(2):
            for mode in ("on", "off"):
                cfg = SilConfig(name=f"bench_{mode}", track="oval", duration=seconds, policy="default", logs=(),
                                secoc=SecocConfig(enabled=mode == "on"))
                s = run_sil(cfg, fmu=fmu, package=pkg).summary
                walls[mode].append(s["wall_s"] / s["cycles"] * 1e3)
                rms[mode] = s["rms_lat_m"]
    on, off = float(np.median(walls["on"])), float(np.median(walls["off"]))
    return {"seconds": seconds, "cycle_ms": {"secoc_on": on, "secoc_off": off, "ratio": on / off},
            "runs": walls, "rms_lat_m": rms}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=None, help="folder for secoc.json")
    ap.add_argument("--steps", type=int, default=2000, help="controller periods of the C measurement")
    ap.add_argument("--sil-seconds", type=float, default=20.0, help="simulated time of each SIL run [s]")
    args = ap.parse_args(argv)
    res = {"machine": f"{platform.processor() or platform.machine()}, {platform.python_version()}",
           "python": python_costs(), "c": c_costs(args.steps), "bus": bus_costs(),
           "sil": sil_costs(args.sil_seconds)}
    text = json.dumps(res, indent=1)
    print(text)
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "secoc.json").write_text(text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
