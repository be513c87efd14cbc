"""Encoding and decoding of the vehicle DBC's frames with AUTOSAR E2E profile 2 protection and, for the
secured messages, AUTOSAR SecOC authentication (:mod:`wmpc_fmi.can.secoc`) around it.

Sender side (:class:`Codec.encode`): the signals are saturated to their DBC range, encoded by cantools,
the 4-bit alive counter goes into the low nibble of byte 1 and the CRC8 (polynomial 0x2F, over bytes
1..7 and the data ID that the counter selects) into byte 0 with ``cantools.autosar.compute_profile2_crc``.
Bytes 0..7 are the authentic PDU; a secured message (``SecOC_Profile`` in the DBC) then gets its SecOC
trailer from the stream's :class:`~wmpc_fmi.can.secoc.SecocSender` (E2E inside, SecOC outside), and goes out
as a CAN FD frame. Without a sender (SecOC switched off: unsafe) the trailer stays zero.

Receiver side (:class:`E2eReceiver`): one message stream's checks, in this order — length; the E2E CRC (a
stateless integrity check, so a corrupted frame is told from a forged one); for a secured stream, the SecOC
verification (MAC over the reconstructed freshness value; a frame that fails is ``SECOC_MAC`` or, authentic
but old, ``SECOC_FRESHNESS``); then the E2E counter step against the last accepted frame: 0 is a repeated
frame, 1 is fresh, up to ``E2E_MaxDeltaCounter`` (or up to the cycles elapsed since the last accepted frame,
for a cyclic message) is fresh with frames lost, anything else is a wrong sequence (an old or replayed
frame). Rejected frames never update the receiver's state.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum

from cantools.autosar import compute_profile2_crc

import can

from ..errors import CanError
from .dbc import AUTHENTIC_BYTES, VehicleDbc, load_dbc
from .secoc import SecocReceiver, SecocSender, SecocStatus


class E2eStatus(IntEnum):
    """Result of a receive check: AUTOSAR's ``E2E_P02CheckStatusType`` and the SecOC verification failures."""

    OK = 0
    OK_SOME_LOST = 1
    INITIAL = 2  # first frame, or the first after a long gap (resynchronised)
    REPEATED = 3
    WRONG_SEQUENCE = 4
    WRONG_CRC = 5
    WRONG_LENGTH = 6
    SECOC_MAC = 7  # SecOC: the MAC does not verify (forged, wrong key, corrupted trailer)
    SECOC_FRESHNESS = 8  # SecOC: authentic but not fresh (a replayed or repeated frame)

    @property
    def ok(self) -> bool:
        return self <= E2eStatus.INITIAL


#: rejection reason of each failed status (the keys of the controller's ``rejected`` counters)
REASON = {E2eStatus.REPEATED: "counter", E2eStatus.WRONG_SEQUENCE: "counter", E2eStatus.WRONG_CRC: "crc",
          E2eStatus.WRONG_LENGTH: "length", E2eStatus.SECOC_MAC: "secoc_mac",
          E2eStatus.SECOC_FRESHNESS: "secoc_freshness"}
_SECOC_STATUS = {SecocStatus.WRONG_LENGTH: E2eStatus.WRONG_LENGTH, SecocStatus.MAC: E2eStatus.SECOC_MAC,
                 SecocStatus.FRESHNESS: E2eStatus.SECOC_FRESHNESS}


@dataclass(frozen=True)
class Frame:
    """A decoded frame.

    Attributes:
        name: message name. counter: alive counter. signals: physical values (no CRC/Counter) [DBC units].
        status: the E2E check result (``OK`` where no receiver checked it).
    """

    name: str
    counter: int
    signals: dict
    status: E2eStatus = E2eStatus.OK


class Codec:
    """Encode and decode the frames of a :class:`~wmpc_fmi.can.dbc.VehicleDbc` (default: the shipped one).

    Args:
        dbc: the loaded DBC or its path.
    """

    def __init__(self, dbc: VehicleDbc | str | None = None):
        self.dbc = dbc if isinstance(dbc, VehicleDbc) else load_dbc(dbc)
        self._by_name = {m.name: m for m in self.dbc.db.messages}
        self._by_id = {m.frame_id: m for m in self.dbc.db.messages}
        self._ranges = {m.name: {s.name: (s.minimum, s.maximum) for s in m.signals} for m in self.dbc.db.messages}
        self.secured = dict(self.dbc.secoc or {})  # message name -> SecocSpec
        self.saturated = 0  # signals clipped to their DBC range so far

    def frame_id(self, name: str) -> int:
        return self.message(name).frame_id

    def message(self, name: str):
        try:
            return self._by_name[name]
        except KeyError:
            raise CanError(f"no message {name!r} in {self.dbc.path.name}; valid: {sorted(self._by_name)}") from None

    def name_of(self, frame_id: int) -> str | None:
        m = self._by_id.get(int(frame_id))
        return m.name if m is not None else None

    def encode(self, name: str, signals: dict, counter: int, *, timestamp: float = 0.0,
               secoc: SecocSender | None = None) -> can.Message:
        """A protected ``can.Message`` of message ``name``.

        Args:
            name: message name.
            signals: physical values of every signal except CRC, Counter and the SecOC trailer [DBC units];
                values outside the DBC range are saturated (and counted in :attr:`saturated`).
            counter: alive counter (taken modulo 16).
            timestamp: message timestamp [s].
            secoc: the stream's SecOC sender (a secured message; it takes the next freshness value), or
                ``None``: the trailer stays zero (SecOC off).

        Raises:
            CanError: unknown message, a missing signal or a non-finite value. SecocError: the freshness
                value is exhausted.
        """
        msg = self.message(name)
        ranges = self._ranges[name]
        values = {"CRC": 0, "Counter": int(counter) & 0xF}
        if name in self.secured:
            values.update(SecOC_FV=0, SecOC_MAC=0)
        for sig, v in signals.items():
            lo, hi = ranges.get(sig, (None, None))
            v = float(v)
            if not math.isfinite(v):
                raise CanError(f"{name}.{sig}: value {v} is not finite")
            if lo is not None and v < lo:
                v, self.saturated = lo, self.saturated + 1
            elif hi is not None and v > hi:
                v, self.saturated = hi, self.saturated + 1
            values[sig] = v
        try:
            data = bytearray(msg.encode(values, scaling=True, padding=True, strict=False))  # range: clipped above
        except Exception as exc:  # noqa: BLE001 - cantools raises EncodeError/KeyError with bare text
            raise CanError(f"{name}: cannot encode {signals}: {exc}") from exc
        data[0] = self.crc(name, data)
        if secoc is not None:
            data = bytearray(secoc.protect(bytes(data[:AUTHENTIC_BYTES])))
        return self.message_of(msg, data, timestamp)

    @staticmethod
    def message_of(msg, data, timestamp: float = 0.0) -> can.Message:
        """The ``can.Message`` of DBC message ``msg`` carrying ``data`` (CAN FD with bit-rate switch where the DBC
        says so)."""
        return can.Message(arbitration_id=msg.frame_id, data=bytearray(data), is_extended_id=False,
                           timestamp=timestamp, is_fd=bool(msg.is_fd), bitrate_switch=bool(msg.is_fd))

    def crc(self, name: str, data: bytes | bytearray) -> int:
        """Profile-2 CRC8 of the authentic PDU ``data[:8]`` (its counter selects the data ID)."""
        ids = self.dbc.e2e[name].data_ids
        return int(compute_profile2_crc(bytes(data[:AUTHENTIC_BYTES]), ids[data[1] & 0xF]))

    def length(self, name: str) -> int:
        """Frame length of message ``name`` [bytes] (authentic PDU plus any SecOC trailer)."""
        return int(self.message(name).length)

    def reseal(self, msg: can.Message, secoc: SecocSender | None = None, **changes) -> can.Message:
        """Re-encode ``msg`` with some signals changed and a valid CRC (a sender-side fault); a secured frame is
        re-authenticated by the sender's ``secoc`` with the freshness value it already carries."""
        name = self.name_of(msg.arbitration_id)
        fr = self.decode(msg)
        sig = {**fr.signals, **changes}
        out = self.encode(name, sig, fr.counter, timestamp=msg.timestamp)
        if secoc is not None and name in self.secured:
            out.data = bytearray(secoc.reauthenticate(bytes(out.data[:AUTHENTIC_BYTES])))
        return out

    def decode(self, msg: can.Message) -> Frame:
        """Decode a frame without E2E checks (see :class:`E2eReceiver` for those).

        Raises:
            CanError: unknown frame ID or a payload cantools cannot decode.
        """
        m = self._by_id.get(msg.arbitration_id)
        if m is None:
            raise CanError(f"frame 0x{msg.arbitration_id:x} is not in {self.dbc.path.name}")
        try:
            sig = m.decode(bytes(msg.data), decode_choices=False, scaling=True)
        except Exception as exc:  # noqa: BLE001 - cantools DecodeError
            raise CanError(f"{m.name}: cannot decode {bytes(msg.data).hex()}: {exc}") from exc
        counter = int(sig.pop("Counter"))
        sig.pop("CRC")
        sig.pop("SecOC_FV", None)
        sig.pop("SecOC_MAC", None)
        return Frame(m.name, counter, sig)


class E2eReceiver:
    """Profile-2 check of one message stream (see the module docstring).

    Args:
        codec: the codec (DBC, data IDs).
        name: the message this receiver checks.
        cyclic: the message is sent every cycle (a counter step up to the elapsed cycles is then fresh).
        resync_cycles: after this many cycles without an accepted frame, any counter but the last accepted
            one is accepted (INITIAL); the last one is always a repeated frame.
        secoc: the stream's SecOC receiver (a secured message with SecOC on), else frames are not verified.
    """

    def __init__(self, codec: Codec, name: str, *, cyclic: bool = True, resync_cycles: int = 16,
                 secoc: SecocReceiver | None = None):
        self.codec, self.name = codec, name
        self.spec = codec.dbc.e2e[name]
        self.secoc = secoc
        self.n_bytes = codec.length(name)
        self.cyclic = cyclic
        self.resync_cycles = int(resync_cycles)
        self.last_counter: int | None = None
        self.last_cycle: int | None = None

    def reset(self) -> None:
        self.last_counter = self.last_cycle = None
        if self.secoc is not None:
            self.secoc.reset()

    def check(self, msg: can.Message, cycle: int) -> Frame:
        """Check and decode ``msg`` received in ``cycle``; the returned frame's ``status`` says if it is valid."""
        data = bytes(msg.data)
        if len(data) != self.n_bytes:
            return Frame(self.name, -1, {}, E2eStatus.WRONG_LENGTH)
        if self.codec.crc(self.name, data) != data[0]:
            return Frame(self.name, data[1] & 0xF, {}, E2eStatus.WRONG_CRC)
        if self.secoc is not None:
            st, _ = self.secoc.verify(data)
            if not st.ok:
                return Frame(self.name, data[1] & 0xF, {}, _SECOC_STATUS[st])
        c = data[1] & 0xF
        if self.last_counter is not None and c == self.last_counter:
            st = E2eStatus.REPEATED  # however long ago: a frozen sender repeats its last frame
        elif self.last_counter is None or cycle - self.last_cycle > self.resync_cycles:
            st = E2eStatus.INITIAL
        else:
            d = (c - self.last_counter) % 16
            elapsed = cycle - self.last_cycle
            if d == 0:
                st = E2eStatus.REPEATED
            elif d == 1:
                st = E2eStatus.OK
            elif d <= self.spec.max_delta or (self.cyclic and d <= elapsed):
                st = E2eStatus.OK_SOME_LOST
            else:
                st = E2eStatus.WRONG_SEQUENCE
        if not st.ok:
            return Frame(self.name, c, {}, st)
        fr = self.codec.decode(msg)
        self.last_counter, self.last_cycle = c, cycle
        return Frame(fr.name, fr.counter, fr.signals, st)
