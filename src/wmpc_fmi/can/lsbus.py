"""The FMI-LS-BUS 1.0.0 CAN wire format in Python, for the co-simulation master and the tests.

A bus terminal's ``Rx_Data``/``Tx_Data`` Binary holds operations back to back. Each starts with the
header ``opCode`` (UInt32) and ``length`` (UInt32, the whole operation in bytes, header included); the
fields follow packed, little-endian (the standard's published layout, also in ``fmus/lsbus/lsbus_can.h``,
the C the FMUs use). Written by hand: no package registry carries the standard's headers or a codec.

Example:
    >>> buf = pack_transmit(0x101, bytes(8)) + pack_confirm(0x110)
    >>> [op.name for op in read_operations(buf)]
    ['CAN_TRANSMIT', 'CONFIRM']
"""

from __future__ import annotations

import struct
from collections.abc import Iterator
from dataclasses import dataclass
from enum import IntEnum

from ..errors import CanError

#: MIME type of the terminal's Binaries (both ends of a connection must carry the same string)
CAN_MIME_TYPE = 'application/org.fmi-standard.fmi-ls-bus.can; version="1.0.0"'
LS_BUS_VERSION = "1.0.0"
HEADER = struct.Struct("<II")  # opCode, length
TRANSMIT = struct.Struct("<IIIBBH")  # header, id, ide, rtr, dataLength; then the data
FD_TRANSMIT = struct.Struct("<IIIBBBH")  # header, id, ide, brs, esi, dataLength; then the data
ID_OP = struct.Struct("<III")  # header, id (confirm, arbitration lost)
FORMAT_ERROR = struct.Struct("<IIH")  # header, dataLength; then the faulty operation's bytes
MAX_DATA = 8  # classic CAN
FD_LENGTHS = (0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64)  # the data lengths a CAN FD DLC can say


class OpCode(IntEnum):
    """Operation codes of FMI-LS-BUS 1.0.0 (common and CAN part)."""

    FORMAT_ERROR = 0x0001
    CAN_TRANSMIT = 0x0010
    CANFD_TRANSMIT = 0x0011
    CANXL_TRANSMIT = 0x0012
    CONFIRM = 0x0020
    ARBITRATION_LOST = 0x0030
    BUS_ERROR = 0x0031
    CONFIGURATION = 0x0040
    STATUS = 0x0041
    WAKEUP = 0x0042


class LsBusFormatError(CanError):
    """A Binary that is not a sequence of well-formed LS-BUS operations.

    Attributes:
        offset: byte offset of the operation in the Binary.
    """

    def __init__(self, message: str, offset: int):
        super().__init__(message)
        self.offset = offset


@dataclass(frozen=True)
class Operation:
    """One operation: its code, and its bytes (header included)."""

    op_code: int
    raw: bytes

    @property
    def name(self) -> str:
        try:
            return OpCode(self.op_code).name
        except ValueError:
            return f"UNKNOWN(0x{self.op_code:04x})"


@dataclass(frozen=True)
class CanFrame:
    """The frame of a CAN transmit operation."""

    id: int
    data: bytes
    ide: bool = False
    rtr: bool = False
    fd: bool = False
    brs: bool = False


def pack_transmit(can_id: int, data: bytes, *, ide: bool = False, rtr: bool = False) -> bytes:
    """A CAN transmit operation (length 16 + len(data)).

    Raises:
        CanError: more than 8 data bytes, data on an RTR frame, or an ID that does not fit.
    """
    data = bytes(data)
    if len(data) > MAX_DATA or (rtr and data):
        raise CanError(f"CAN transmit: {len(data)} data bytes (rtr={rtr}); classic CAN carries 0..8, none with rtr")
    if not 0 <= can_id < (1 << 29 if ide else 1 << 11):
        raise CanError(f"CAN transmit: id 0x{can_id:x} does not fit a {'29' if ide else '11'}-bit identifier")
    return TRANSMIT.pack(OpCode.CAN_TRANSMIT, TRANSMIT.size + len(data), can_id, int(ide), int(rtr), len(data)) + data


def pack_fd_transmit(can_id: int, data: bytes, *, ide: bool = False, brs: bool = True, esi: bool = False) -> bytes:
    """A CAN FD transmit operation (length 17 + len(data)).

    Raises:
        CanError: a data length no CAN FD DLC says (0..8, 12, 16, 20, 24, 32, 48, 64) or an ID that does not fit.
    """
    data = bytes(data)
    if len(data) not in FD_LENGTHS:
        raise CanError(f"CAN FD transmit: {len(data)} data bytes; valid lengths: {list(FD_LENGTHS)}")
    if not 0 <= can_id < (1 << 29 if ide else 1 << 11):
        raise CanError(f"CAN FD transmit: id 0x{can_id:x} does not fit a {'29' if ide else '11'}-bit identifier")
    return FD_TRANSMIT.pack(OpCode.CANFD_TRANSMIT, FD_TRANSMIT.size + len(data), can_id, int(ide), int(brs), int(esi),
                            len(data)) + data


def pack_frame(can_id: int, data: bytes, *, fd: bool = False, ide: bool = False) -> bytes:
    """A CAN FD transmit (with bit-rate switch) where ``fd``, else a CAN transmit."""
    return pack_fd_transmit(can_id, data, ide=ide) if fd else pack_transmit(can_id, data, ide=ide)


def pack_confirm(can_id: int) -> bytes:
    """A CAN confirm operation (length 12)."""
    return ID_OP.pack(OpCode.CONFIRM, ID_OP.size, can_id)


def pack_format_error(operation: bytes) -> bytes:
    """A format error operation carrying the faulty operation's bytes (length 10 + their count)."""
    operation = bytes(operation)[:0xFFFF]
    return FORMAT_ERROR.pack(OpCode.FORMAT_ERROR, FORMAT_ERROR.size + len(operation), len(operation)) + operation


def read_operations(buf: bytes) -> Iterator[Operation]:
    """The operations of a Binary, in order.

    Raises:
        LsBusFormatError: a header that does not fit what is left, or a length below 8 or past the end.
    """
    buf = bytes(buf)
    pos = 0
    while pos < len(buf):
        if len(buf) - pos < HEADER.size:
            raise LsBusFormatError(f"LS-BUS: {len(buf) - pos} bytes at offset {pos}, less than a header (8)", pos)
        code, length = HEADER.unpack_from(buf, pos)
        if length < HEADER.size or length > len(buf) - pos:
            raise LsBusFormatError(f"LS-BUS: operation 0x{code:04x} at offset {pos} has length {length}; "
                                   f"{len(buf) - pos} bytes are left (a length is 8 or more)", pos)
        yield Operation(code, buf[pos:pos + length])
        pos += length


def parse_transmit(op: Operation) -> CanFrame:
    """The frame of a CAN transmit operation.

    Raises:
        LsBusFormatError: not a transmit, or its length is not 16 + dataLength, dataLength > 8, data with rtr.
    """
    raw = op.raw
    if op.op_code != OpCode.CAN_TRANSMIT or len(raw) < TRANSMIT.size:
        raise LsBusFormatError(f"LS-BUS: {op.name} of {len(raw)} bytes is not a CAN transmit (>= 16 bytes)", 0)
    _, length, can_id, ide, rtr, n = TRANSMIT.unpack_from(raw)
    if length != TRANSMIT.size + n or n > MAX_DATA or ide > 1 or rtr > 1 or (rtr and n):
        raise LsBusFormatError(f"LS-BUS: CAN transmit with length {length}, dataLength {n}, ide {ide}, rtr {rtr} "
                               "(length must be 16 + dataLength, dataLength <= 8, no data with rtr)", 0)
    return CanFrame(can_id, raw[TRANSMIT.size:], bool(ide), bool(rtr))


def parse_fd_transmit(op: Operation) -> CanFrame:
    """The frame of a CAN FD transmit operation.

    Raises:
        LsBusFormatError: not an FD transmit, its length is not 17 + dataLength, a dataLength no DLC says, or
            ide/brs/esi not 0/1.
    """
    raw = op.raw
    if op.op_code != OpCode.CANFD_TRANSMIT or len(raw) < FD_TRANSMIT.size:
        raise LsBusFormatError(f"LS-BUS: {op.name} of {len(raw)} bytes is not a CAN FD transmit (>= 17 bytes)", 0)
    _, length, can_id, ide, brs, esi, n = FD_TRANSMIT.unpack_from(raw)
    if length != FD_TRANSMIT.size + n or n not in FD_LENGTHS or max(ide, brs, esi) > 1:
        raise LsBusFormatError(f"LS-BUS: CAN FD transmit with length {length}, dataLength {n}, ide {ide}, brs {brs}, "
                               f"esi {esi} (length must be 17 + dataLength, dataLength one of {list(FD_LENGTHS)})", 0)
    return CanFrame(can_id, raw[FD_TRANSMIT.size:], bool(ide), False, True, bool(brs))


def parse_frame(op: Operation) -> CanFrame:
    """The frame of a CAN or CAN FD transmit operation (:func:`parse_transmit`, :func:`parse_fd_transmit`)."""
    return parse_fd_transmit(op) if op.op_code == OpCode.CANFD_TRANSMIT else parse_transmit(op)


def parse_id(op: Operation) -> int:
    """The CAN ID of a confirm or arbitration-lost operation.

    Raises:
        LsBusFormatError: its length is not 12.
    """
    if len(op.raw) != ID_OP.size:
        raise LsBusFormatError(f"LS-BUS: {op.name} of {len(op.raw)} bytes (12 expected)", 0)
    return ID_OP.unpack(op.raw)[2]


def parse_format_error(op: Operation) -> bytes:
    """The faulty operation's bytes a format error carries.

    Raises:
        LsBusFormatError: its length is not 10 + dataLength.
    """
    if op.op_code != OpCode.FORMAT_ERROR or len(op.raw) < FORMAT_ERROR.size:
        raise LsBusFormatError(f"LS-BUS: {op.name} is not a format error", 0)
    _, length, n = FORMAT_ERROR.unpack_from(op.raw)
    if length != FORMAT_ERROR.size + n:
        raise LsBusFormatError(f"LS-BUS: format error with length {length} and dataLength {n}", 0)
    return op.raw[FORMAT_ERROR.size:]
