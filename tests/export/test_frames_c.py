"""The C frame codec (cantools-generated pack/unpack, ``fmus/can/wmpc_frames.c``) against the Python codec:
the same bytes on the bus, the same decoded values and the same E2E verdicts; with ``wmpc_secoc.c`` (OpenSSL
libcrypto) the secured frames authenticate and verify the same way on both sides."""

from __future__ import annotations

import ctypes as C
from pathlib import Path

import numpy as np
import pytest

from wmpc_fmi.can.codec import Codec, E2eReceiver, E2eStatus
from wmpc_fmi.common.build import compile_shared_library
from wmpc_fmi.export.frames_c import FRAME_SOURCES, PROTECTION, generate_frames_c, snake

HAVE_CRYPTO = any(Path(d, "libcrypto.so").exists() for d in ("/usr/lib/x86_64-linux-gnu", "/usr/lib64", "/usr/lib"))


@pytest.fixture(scope="module")
def codec():
    return Codec()


@pytest.fixture(scope="module")
def clib(tmp_path_factory, codec):
    d = tmp_path_factory.mktemp("frames")
    generate_frames_c(d)
    shim = ['#include "wmpc_messages.h"']
    for m in codec.dbc.db.messages:
        s = snake(m.name)
        sigs = [snake(g.name) for g in m.signals if g.name not in PROTECTION]
        shim.append(f"int enc_{s}(const double *v, unsigned counter, uint8_t *out, unsigned *sat) {{ wmpc_{s} m; "
                    + " ".join(f"m.{f} = v[{i}];" for i, f in enumerate(sigs))
                    + f" return wmpc_encode_{s}(&m, counter, out, sat); }}")
        shim.append(f"int dec_{s}(const uint8_t *d, double *v) {{ wmpc_{s} m; if (wmpc_decode_{s}(d, {m.length}, &m)) "
                    "return -1; " + " ".join(f"v[{i}] = m.{f};" for i, f in enumerate(sigs)) + " return 0; }")
    (d / "shim.c").write_text("\n".join(shim) + "\n")
    lib = d / "libframes.so"
    compile_shared_library([d / n for n in FRAME_SOURCES] + [d / "shim.c"], lib, include_dirs=[d],
                           cflags=("-O2", "-fPIC", "-std=c99", "-ffp-contract=off", "-Wall", "-Werror"))
    return C.CDLL(str(lib))


def _signals(msg):
    return [g for g in msg.signals if g.name not in PROTECTION]


def test_same_bytes_and_values_as_the_python_codec(clib, codec):
    rng = np.random.default_rng(3)
    for m in codec.dbc.db.messages:
        s = snake(m.name)
        sigs = _signals(m)
        for trial in range(300):
            vals = []
            for g in sigs:
                span = g.maximum - g.minimum
                v = rng.uniform(g.minimum - 0.05 * span, g.maximum + 0.05 * span)  # some out of range: saturated
                vals.append(float(np.round(v)) if g.scale == 1 else float(v))
            counter = trial % 16
            want = codec.encode(m.name, dict(zip([g.name for g in sigs], vals)), counter)
            out = (C.c_uint8 * m.length)()
            sat = C.c_uint(0)
            assert getattr(clib, f"enc_{s}")((C.c_double * len(vals))(*vals), C.c_uint(counter), out,
                                             C.byref(sat)) == 0
            assert bytes(out) == bytes(want.data), (m.name, vals)
            back = (C.c_double * len(vals))()
            assert getattr(clib, f"dec_{s}")(out, back) == 0
            py = codec.decode(want).signals
            assert list(back) == [py[g.name] for g in sigs]


def test_a_non_finite_value_is_refused(clib):
    out = (C.c_uint8 * 8)()
    assert clib.enc_veh_position((C.c_double * 2)(float("nan"), 1.0), C.c_uint(0), out, None) == -1


class Rx(C.Structure):
    _fields_ = [("msg", C.c_int), ("cyclic", C.c_int), ("resync_cycles", C.c_long), ("last_counter", C.c_int),
                ("last_cycle", C.c_long), ("verify", C.c_void_p), ("verify_ctx", C.c_void_p)]


@pytest.mark.parametrize("name, cyclic, resync", [("VehMotion", 1, 16), ("WeightSelect", 0, 10 ** 9)])
def test_same_e2e_verdicts_as_the_python_receiver(clib, codec, name, cyclic, resync):
    rng = np.random.default_rng(11)
    py = E2eReceiver(codec, name, cyclic=bool(cyclic), resync_cycles=resync)
    rx = Rx()
    msg = [m.name for m in codec.dbc.db.messages].index(name)
    clib.wmpc_e2e_rx_init(C.byref(rx), msg, cyclic, C.c_long(resync))
    sig = {g.name: 0.0 for g in _signals(codec.message(name))}
    seen = set()
    counter = 0
    for k in range(3000):
        r = rng.random()
        counter = (counter + (1 if r < 0.6 else int(rng.integers(0, 16)))) % 16
        frame = codec.encode(name, sig, counter)
        data = bytearray(frame.data)
        if rng.random() < 0.05:
            data[int(rng.integers(0, 8))] ^= 1 << int(rng.integers(0, 8))
        if rng.random() < 0.02:
            data = data[:7]
        frame.data, frame.dlc = data, len(data)
        cycle = k + int(rng.integers(0, 3)) * (k // 100)
        want = py.check(frame, cycle).status
        arr = (C.c_uint8 * 16).from_buffer_copy(bytes(data).ljust(16, b"\0"))
        got = clib.wmpc_e2e_check(C.byref(rx), arr, C.c_size_t(len(data)), C.c_long(cycle))
        assert E2eStatus(got) == want, k
        seen.add(want)
    assert {E2eStatus.OK, E2eStatus.WRONG_CRC, E2eStatus.REPEATED, E2eStatus.WRONG_LENGTH} <= seen


@pytest.fixture(scope="module")
def secoc_lib(tmp_path_factory):
    if not HAVE_CRYPTO:
        pytest.skip("needs OpenSSL libcrypto (apt-get install libssl-dev)")
    d = tmp_path_factory.mktemp("frames_secoc")
    generate_frames_c(d)
    (d / "shim.c").write_text('#include "wmpc_messages.h"\n'
                              "int enc_cmd(uint8_t *out, unsigned counter) { wmpc_actuator_cmd m = {0, 0.5, 0.01}; "
                              "return wmpc_encode_actuator_cmd(&m, counter, out, 0); }\n")
    lib = d / "libframes_secoc.so"
    compile_shared_library([d / n for n in FRAME_SOURCES] + [d / "wmpc_secoc.c", d / "shim.c"], lib, include_dirs=[d],
                           cflags=("-O2", "-fPIC", "-std=c99", "-Wall", "-Werror"), libs=["crypto"])
    c = C.CDLL(str(lib))
    c.wmpc_secoc_create.restype = C.c_void_p
    c.wmpc_secoc_create.argtypes = [C.c_void_p, C.c_char_p]
    c.wmpc_secoc_protect.argtypes = [C.c_void_p, C.c_char_p, C.c_void_p]
    c.wmpc_secoc_free.argtypes = [C.c_void_p]
    c.wmpc_e2e_check.argtypes = [C.c_void_p, C.c_void_p, C.c_size_t, C.c_long]
    return c


class Spec(C.Structure):
    _fields_ = [("data_id", C.c_uint16), ("mac_bits", C.c_uint8), ("fv_tx_bits", C.c_uint8),
                ("authentic_bytes", C.c_uint8), ("freshness_bits", C.c_uint8), ("attempts", C.c_uint8)]


def test_secured_frames_verify_in_c_through_the_receiver_hook_and_back(secoc_lib, codec):
    from wmpc_fmi.can.secoc import SecocReceiver, SecocSender

    c, name = secoc_lib, "ActuatorCmd"
    spec = codec.secured[name]
    key = bytes(range(16, 32))
    cs = Spec(spec.data_id, spec.profile.mac_bits, spec.profile.fv_tx_bits, 8, 64, 1)
    c_rx_stream, c_tx_stream = c.wmpc_secoc_create(C.byref(cs), key), c.wmpc_secoc_create(C.byref(cs), key)
    try:
        rx = Rx()
        msg = [m.name for m in codec.dbc.db.messages].index(name)
        c.wmpc_e2e_rx_init(C.byref(rx), msg, 1, C.c_long(16))
        rx.verify = C.cast(c.wmpc_secoc_verify_hook, C.c_void_p).value
        rx.verify_ctx = c_rx_stream
        tx, py_rx = SecocSender(spec, key), E2eReceiver(codec, name, secoc=SecocReceiver(spec, key))
        sig = {"CmdMode": 0, "AccelReq": 0.5, "SteerRateReq": 0.01}
        frames = [codec.encode(name, sig, k, secoc=tx) for k in range(40)]
        for k, f in enumerate(frames[:30]):  # Python-made authentic frames verify in C (with the E2E check)
            buf = (C.c_uint8 * 12).from_buffer_copy(bytes(f.data))
            assert E2eStatus(c.wmpc_e2e_check(C.byref(rx), buf, 12, k)).ok
        replay = (C.c_uint8 * 12).from_buffer_copy(bytes(frames[10].data))
        assert E2eStatus(c.wmpc_e2e_check(C.byref(rx), replay, 12, 30)) == E2eStatus.SECOC_FRESHNESS
        forged = bytearray(codec.encode(name, {**sig, "AccelReq": 2.5}, 30).data)  # valid CRC and counter
        forged[8:] = frames[30].data[8:]
        fb = (C.c_uint8 * 12).from_buffer_copy(bytes(forged))
        assert E2eStatus(c.wmpc_e2e_check(C.byref(rx), fb, 12, 30)) == E2eStatus.SECOC_MAC
        # and back: C encodes and authenticates, Python verifies
        out = (C.c_uint8 * 12)()
        for k in range(20):
            assert c.enc_cmd(out, k) == 0
            assert c.wmpc_secoc_protect(c_tx_stream, bytes(out)[:8], out) == 0
            m = codec.message_of(codec.message(name), bytes(out))
            assert py_rx.check(m, k).status.ok, k
    finally:
        c.wmpc_secoc_free(c_rx_stream)
        c.wmpc_secoc_free(c_tx_stream)

