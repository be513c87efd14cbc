"""The FMI-LS-BUS CAN wire format: the Python codec against the standard's opcodes and field layout, and the
C layer (``fmus/lsbus/lsbus_can.c``) against the Python one."""

from __future__ import annotations

import ctypes as C
import struct

import pytest

from wmpc_fmi.can import lsbus
from wmpc_fmi.common.build import compile_shared_library
from wmpc_fmi.common.resources import resource_dir
from wmpc_fmi.errors import CanError

# FMI-LS-BUS 1.0.0, common part and CAN part: the operation codes as the standard lists them
STANDARD_OPCODES = {"FORMAT_ERROR": 0x0001, "CAN_TRANSMIT": 0x0010, "CANFD_TRANSMIT": 0x0011,
                    "CANXL_TRANSMIT": 0x0012, "CONFIRM": 0x0020, "ARBITRATION_LOST": 0x0030, "BUS_ERROR": 0x0031,
                    "CONFIGURATION": 0x0040, "STATUS": 0x0041, "WAKEUP": 0x0042}


def test_opcodes_are_the_standards():
    assert {op.name: int(op) for op in lsbus.OpCode} == STANDARD_OPCODES


def test_transmit_layout_byte_by_byte():
    raw = lsbus.pack_transmit(0x110, bytes(range(1, 9)))
    # header opCode UInt32, length UInt32 (16 + dataLength), id UInt32, ide UInt8, rtr UInt8, dataLength UInt16
    assert raw[:4] == b"\x10\x00\x00\x00"
    assert raw[4:8] == struct.pack("<I", 24)
    assert raw[8:12] == b"\x10\x01\x00\x00"
    assert raw[12:14] == b"\x00\x00"
    assert raw[14:16] == b"\x08\x00"
    assert raw[16:] == bytes(range(1, 9))
    fr = lsbus.parse_transmit(next(lsbus.read_operations(raw)))
    assert (fr.id, fr.data, fr.ide, fr.rtr) == (0x110, bytes(range(1, 9)), False, False)


def test_confirm_and_format_error_layout():
    assert lsbus.pack_confirm(0x101) == struct.pack("<III", 0x20, 12, 0x101)
    bad = b"\x99\x00\x00\x00\x08\x00\x00\x00"
    fe = lsbus.pack_format_error(bad)
    assert fe == struct.pack("<IIH", 0x01, 10 + len(bad), len(bad)) + bad
    assert lsbus.parse_format_error(next(lsbus.read_operations(fe))) == bad


def test_operations_back_to_back():
    buf = lsbus.pack_transmit(0x101, bytes(8)) + lsbus.pack_confirm(0x110) + lsbus.pack_transmit(0x7FF, b"", rtr=True)
    ops = list(lsbus.read_operations(buf))
    assert [o.name for o in ops] == ["CAN_TRANSMIT", "CONFIRM", "CAN_TRANSMIT"]
    assert lsbus.parse_transmit(ops[2]).rtr and len(ops[2].raw) == 16


@pytest.mark.parametrize("buf, where", [
    (b"\x10\x00\x00\x00\x18\x00", 0),                     # truncated header
    (struct.pack("<II", 0x10, 4), 0),                       # length below the header's
    (struct.pack("<II", 0x10, 40) + bytes(8), 0),           # length past the end
    (lsbus.pack_confirm(1) + struct.pack("<II", 0x20, 99), 12),
])
def test_malformed_binaries_are_refused_with_the_offset(buf, where):
    with pytest.raises(lsbus.LsBusFormatError) as exc:
        list(lsbus.read_operations(buf))
    assert exc.value.offset == where


def test_malformed_transmits_are_refused():
    good = lsbus.pack_transmit(0x101, bytes(8))
    wrong_dlc = good[:14] + struct.pack("<H", 7) + good[16:]   # length says 24, dataLength 7
    with pytest.raises(lsbus.LsBusFormatError, match="16 \\+ dataLength"):
        lsbus.parse_transmit(lsbus.Operation(0x10, wrong_dlc))
    with pytest.raises(lsbus.LsBusFormatError):
        lsbus.parse_transmit(lsbus.Operation(0x20, lsbus.pack_confirm(1)))
    with pytest.raises(lsbus.CanError):
        lsbus.pack_transmit(0x101, bytes(9))
    with pytest.raises(lsbus.CanError):
        lsbus.pack_transmit(0x800, bytes(8))


# ------------------------------------------------------------------ the C layer

class Buffer(C.Structure):
    _fields_ = [("mem", C.c_void_p), ("capacity", C.c_size_t), ("size", C.c_size_t), ("dropped", C.c_ulong)]


class Op(C.Structure):
    _fields_ = [("op_code", C.c_uint32), ("length", C.c_uint32), ("op", C.c_void_p)]


class Frame(C.Structure):
    _fields_ = [("id", C.c_uint32), ("ide", C.c_uint8), ("rtr", C.c_uint8), ("fd", C.c_uint8), ("brs", C.c_uint8),
                ("esi", C.c_uint8), ("data_length", C.c_uint16), ("data", C.c_uint8 * 64)]


@pytest.fixture(scope="module")
def clib(tmp_path_factory):
    src = resource_dir("fmus") / "lsbus"
    out = tmp_path_factory.mktemp("lsbus") / "liblsbus.so"
    compile_shared_library([src / "lsbus_can.c"], out, include_dirs=[src],
                           cflags=("-O2", "-fPIC", "-std=c99", "-Wall", "-Wextra", "-Werror"))
    lib = C.CDLL(str(out))
    lib.lsbus_op_name.restype = C.c_char_p
    return lib


def _cbuf(n=256):
    mem = (C.c_uint8 * n)()
    b = Buffer()
    return mem, b


def test_c_writes_what_python_writes(clib):
    mem, b = _cbuf()
    clib.lsbus_buffer_init(C.byref(b), mem, C.c_size_t(len(mem)))
    data = (C.c_uint8 * 8)(*range(10, 18))
    assert clib.lsbus_can_put_transmit(C.byref(b), C.c_uint32(0x120), C.c_uint8(0), C.c_uint8(0), data,
                                       C.c_uint16(8)) == 0
    assert clib.lsbus_can_put_confirm(C.byref(b), C.c_uint32(0x101)) == 0
    bad = (C.c_uint8 * 5)(1, 2, 3, 4, 5)
    assert clib.lsbus_put_format_error(C.byref(b), bad, C.c_size_t(5)) == 0
    got = bytes(mem[:b.size])
    assert got == (lsbus.pack_transmit(0x120, bytes(range(10, 18))) + lsbus.pack_confirm(0x101)
                   + lsbus.pack_format_error(bytes(range(1, 6))))


def test_c_refuses_what_does_not_fit(clib):
    mem, b = _cbuf(20)
    clib.lsbus_buffer_init(C.byref(b), mem, C.c_size_t(20))
    data = (C.c_uint8 * 8)()
    assert clib.lsbus_can_put_transmit(C.byref(b), C.c_uint32(1), C.c_uint8(0), C.c_uint8(0), data, C.c_uint16(8)) == -1
    assert (b.size, b.dropped) == (0, 1)
    assert clib.lsbus_can_put_transmit(C.byref(b), C.c_uint32(1), C.c_uint8(0), C.c_uint8(0), data, C.c_uint16(9)) == -1


def _c_read(clib, buf: bytes):
    arr = (C.c_uint8 * max(len(buf), 1)).from_buffer_copy(buf or b"\0")
    pos = C.c_size_t(0)
    out = []
    while True:
        op = Op()
        rc = clib.lsbus_next(arr, C.c_size_t(len(buf)), C.byref(pos), C.byref(op))
        if rc == 1:
            return out
        fr = Frame()
        parsed = clib.lsbus_can_parse_transmit(C.byref(op), C.byref(fr)) if rc == 0 else None
        out.append((rc, op.op_code, op.length, parsed, fr.id, bytes(fr.data[:fr.data_length])))
        if rc == 2:
            return out


def test_c_reads_what_python_writes_and_refuses_malformed(clib):
    buf = lsbus.pack_transmit(0x101, b"\x01\x02") + lsbus.pack_confirm(7) + lsbus.pack_transmit(0x130, bytes(8))
    got = _c_read(clib, buf)
    assert [(g[0], g[1], g[2]) for g in got] == [(0, 0x10, 18), (0, 0x20, 12), (0, 0x10, 24)]
    assert got[0][3:] == (0, 0x101, b"\x01\x02") and got[1][3] == -1 and got[2][4] == 0x130
    # a length past the end: malformed, reading stops with the rest of the Binary
    trunc = lsbus.pack_confirm(7) + struct.pack("<II", 0x10, 64) + bytes(4)
    got = _c_read(clib, trunc)
    assert [(g[0], g[2]) for g in got] == [(0, 12), (2, 12)]
    # a transmit whose length is not 16 + dataLength
    good = lsbus.pack_transmit(0x101, bytes(8))
    wrong = good[:14] + struct.pack("<H", 3) + good[16:]
    assert _c_read(clib, wrong)[0][3] == -1
    assert _c_read(clib, b"") == []


def test_c_names_every_opcode(clib):
    for name, code in STANDARD_OPCODES.items():
        assert clib.lsbus_op_name(C.c_uint32(code)).decode() == name
    assert clib.lsbus_op_name(C.c_uint32(0x77)).decode() == "UNKNOWN"


def test_can_fd_transmit_both_ways(clib):
    """The secured 12-byte frames travel as CAN FD transmit operations (17 + n bytes, bit-rate switch)."""
    data = bytes(range(12))
    op = lsbus.pack_fd_transmit(0x110, data)
    assert len(op) == 29 and struct.unpack_from("<II", op) == (0x11, 29)
    fr = lsbus.parse_frame(next(lsbus.read_operations(op)))
    assert (fr.id, fr.data, fr.fd, fr.brs) == (0x110, data, True, True)
    assert lsbus.pack_frame(0x101, bytes(8)) == lsbus.pack_transmit(0x101, bytes(8))
    with pytest.raises(CanError, match="valid lengths"):
        lsbus.pack_fd_transmit(0x110, bytes(13))
    mem, b = _cbuf()
    clib.lsbus_buffer_init(C.byref(b), mem, C.c_size_t(len(mem)))
    arr = (C.c_uint8 * 12)(*data)
    assert clib.lsbus_can_put_frame(C.byref(b), C.c_uint32(0x110), arr, C.c_uint16(12)) == 0
    assert clib.lsbus_can_put_frame(C.byref(b), C.c_uint32(0x101), arr, C.c_uint16(8)) == 0
    assert bytes(mem[:b.size]) == op + lsbus.pack_transmit(0x101, data[:8])
    buf = (C.c_uint8 * len(op)).from_buffer_copy(op)
    pos, o, f = C.c_size_t(0), Op(), Frame()
    assert clib.lsbus_next(buf, C.c_size_t(len(op)), C.byref(pos), C.byref(o)) == 0
    assert clib.lsbus_can_parse_frame(C.byref(o), C.byref(f)) == 0
    assert (f.id, f.fd, f.brs, bytes(f.data[:f.data_length])) == (0x110, 1, 1, data)
    bad = op[:15] + struct.pack("<H", 13) + op[17:]  # dataLength 13: no CAN FD length
    buf = (C.c_uint8 * len(bad)).from_buffer_copy(bad)
    pos = C.c_size_t(0)
    clib.lsbus_next(buf, C.c_size_t(len(bad)), C.byref(pos), C.byref(o))
    assert clib.lsbus_can_parse_frame(C.byref(o), C.byref(f)) == -1
