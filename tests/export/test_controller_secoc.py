"""SecOC in the exported controller package (``wmpc_secoc.c`` on OpenSSL libcrypto, ``make secoc-check``): RFC 4493,
Python-made frames verify in C with the expected verdicts, C-made frames verify in Python, and the controller's
period with SecOC allocates nothing. The aarch64 build of the same checks is in test_controller_cross.py.

Needs make, a C compiler and OpenSSL's libcrypto.a (Debian ``libssl-dev``); skips, saying which, without them.
"""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from wmpc_fmi.can.codec import Codec
from wmpc_fmi.can.secoc import PROFILES, SecocReceiver, SecocSender, SecocSpec, SecocStatus
from wmpc_fmi.export.controller import export_controller
from wmpc_fmi.mpc.catalog import Catalog
from wmpc_fmi.mpc.ocp import THETA_EXPERT

SETS = np.array([THETA_EXPERT, [4.7, 1.2, 11.9, 5.9, 276.6, 630.2, 1555.4]])
KEY = bytes(range(0x40, 0x50))  # a test key: lives in the tests only
OTHER = bytes(range(0x50, 0x60))


def libcrypto_a(arch: str) -> Path | None:
    p = Path("/usr/lib") / arch / "libcrypto.a"
    return p if p.is_file() else None


def host_arch() -> str:
    out = subprocess.run(["cc", "-dumpmachine"], capture_output=True, text=True)
    return out.stdout.strip()


def write_frames(path: Path) -> list[int]:
    """Lines for ``secoc_check verify``: per profile authentic, replayed, forged, wrong-key and short frames; returns
    the expected statuses."""
    codec = Codec()
    lines, want = [], []
    for name in ("P01", "P03"):
        spec = SecocSpec(PROFILES[name], 0x110)
        tx, bad = SecocSender(spec, KEY, start=300), SecocSender(spec, OTHER, start=300)
        sig = {"CmdMode": 0, "AccelReq": 1.0, "SteerRateReq": 0.02}
        frames = [codec.encode("ActuatorCmd", sig, k).data[:8] for k in range(6)]
        secured = [tx.protect(bytes(p)) for p in frames]
        forged = bytearray(secured[3])
        forged[4] ^= 0x01
        cases = [(300, secured[0], 0), (301, secured[1], 0), (305, secured[5], 0),  # 3 lost before it
                 (303, secured[1], 3),  # replayed
                 (302, bytes(forged), 2), (302, bad.protect(bytes(frames[0])), 2), (302, secured[2][:11], 1)]
        for latest, frame, status in cases:
            lines.append(f"{KEY.hex()} {spec.data_id} {spec.profile.mac_bits} {spec.profile.fv_tx_bits} {latest} "
                         f"{bytes(frame).hex()} {status}")
            rx = SecocReceiver(spec, KEY)
            rx.reset(latest)
            assert rx.verify(frame)[0] == SecocStatus(status)  # the Python verdict the C one must equal
            want.append(status)
    path.write_text("# key data_id mac_bits fv_tx_bits latest frame expected\n" + "\n".join(lines) + "\n")
    return want


def run(cmd, cwd):
    return subprocess.run(cmd, cwd=cwd, capture_output=True, text=True)


@pytest.fixture(scope="module")
def package(tmp_path_factory):
    missing = [t for t in ("make", "cc") if shutil.which(t) is None]
    if missing:
        pytest.skip(f"needs {', '.join(missing)}")
    if libcrypto_a(host_arch()) is None:
        pytest.skip(f"needs OpenSSL's libcrypto.a for {host_arch()} (apt-get install libssl-dev)")
    d = tmp_path_factory.mktemp("secoc_pkg")
    pkg = export_controller(Catalog(SETS, default=1, source="two sets"), d / "pkg")
    frames = d / "frames.txt"
    want = write_frames(frames)
    proc = run(["make", "-s", "-j2", "secoc-check", f"SECOC_FRAMES={frames}", "ALLOC_STEPS=300"], pkg)
    return pkg, proc, want


def test_secoc_check_vectors_frames_and_no_allocation(package):
    pkg, proc, want = package
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out[-4000:]
    assert "secoc_check: 4/4 RFC 4493 vectors pass (OpenSSL 3" in out
    assert f"secoc_check: {len(want)} frames verified, {len(want)} with the expected status" in out
    assert re.search(r"secoc_check: alloc: \d+ allocations while setting up .*, 0 during 300 steps with SecOC "
                     r"\(0 frees\)", out)
    # why the context is keyed once and re-initialised: a copy per frame would allocate
    assert int(re.search(r"EVP_MAC_CTX_dup per frame would allocate (\d+) times", out).group(1)) > 0
    us = float(re.search(r"cmac: ([0-9.]+) us per frame", out).group(1))
    assert 0 < us < 100
    assert re.search(r"step: [0-9.]+ us without SecOC, [0-9.]+ us with .* rejected 0", out)
    assert "secoc-check: passed" in out


def test_c_made_frames_verify_in_python(package, tmp_path):
    pkg, proc, _ = package
    assert proc.returncode == 0
    codec = Codec()
    rows = []
    for name in ("P01", "P03"):
        spec = SecocSpec(PROFILES[name], 0x130)
        for k in range(5):
            pdu = codec.encode("WeightSelect", {"PolicyState": 0, "SetIndex": k, "CatalogHash": 0xABCDEF01}, k).data[:8]
            rows.append((spec, 1000 + 7 * k, bytes(pdu)))
    f = tmp_path / "pdus.txt"
    f.write_text("\n".join(f"{KEY.hex()} {s.data_id} {s.profile.mac_bits} {s.profile.fv_tx_bits} {fv} {p.hex()}"
                           for s, fv, p in rows) + "\n")
    out = run([str(pkg / "secoc_check"), "protect", str(f)], pkg)
    assert out.returncode == 0, out.stderr
    frames = [bytes.fromhex(h) for h in out.stdout.split()]
    assert len(frames) == len(rows)
    for (spec, fv, pdu), frame in zip(rows, frames):
        assert frame[:8] == pdu and len(frame) == 12
        rx = SecocReceiver(spec, KEY)
        rx.reset(fv)
        assert rx.verify(frame)[0] == SecocStatus.OK and rx.latest == fv + 1
        assert SecocSender(spec, KEY, start=fv).protect(pdu) == frame  # bit for bit what Python makes


def test_malformed_frame_file_is_refused(package, tmp_path):
    pkg, proc, _ = package
    assert proc.returncode == 0
    bad = tmp_path / "bad.txt"
    bad.write_text("00 1 24 8 0 abc 0\n")
    out = run([str(pkg / "secoc_check"), "verify", str(bad)], pkg)
    assert out.returncode == 2 and "bad.txt:1: malformed line" in out.stderr
