"""AUTOSAR SecOC (Secure Onboard Communication) for the safety-relevant frames of the vehicle bus.

A secured frame is ``authentic PDU ‖ truncated freshness value ‖ truncated MAC`` (AUTOSAR SWS SecOC). The
MAC is AES-128 CMAC (RFC 4493 / NIST SP 800-38B, from the ``cryptography`` package) over
``data ID (16 bit, big-endian) ‖ authentic PDU ‖ full freshness value (big-endian, freshness_bits wide)``,
truncated to its most significant bits. The authentic PDU is the E2E-protected 8-byte frame of
:mod:`wmpc_fmi.can.codec` (E2E inside, SecOC outside, as AUTOSAR layers them); the trailer follows it, packed
big-endian: the ``fv_tx_bits`` low bits of the freshness value, then the ``mac_bits`` high bits of the CMAC.

Profiles (:data:`PROFILES`, AUTOSAR SWS SecOC, "SecOC profiles"):

- ``P01`` "24Bit-CMAC-8Bit-FV": 24-bit MAC, 8 bits of freshness on the wire (common on classic CAN);
- ``P03`` "JASPAR": 28-bit MAC, 4 bits of freshness on the wire.

Both trailers are 4 bytes. The full freshness value is a per-message counter of ``freshness_bits`` (key file,
default 64) that the sender increments for every frame and the receiver tracks (the freshness value manager
of both ECUs; on a car it persists across power cycles, in the SIL every run starts at 0).

Receiver (:meth:`SecocReceiver.verify`), the freshness reconstruction of SWS SecOC: with ``latest`` the last
accepted value and ``m = 2**fv_tx_bits``, the candidate is the smallest value above ``latest`` whose low bits
are the received ones, i.e. in ``(latest, latest + m]``; with ``attempts = k`` (SecOCAuthenticationBuildAttempts)
the candidates ``candidate + j m`` for ``j < k`` are tried as well. A candidate whose MAC verifies is accepted
and becomes ``latest``. This is the **resynchronisation window**: up to ``k m - 1`` frames lost in a row are
recovered (P01, k = 1: 255 frames = 5.1 s at 50 Hz; P03: 15 frames = 0.3 s); after a longer gap every frame of
the stream fails as ``mac`` until the FV managers are resynchronised (a new key provisioning; the receiver's
reaction rule in ``docs/sil.md`` applies meanwhile). A frame that fails is classified, for the counters only,
by one more CMAC: if it verifies with the value ``m`` below the candidate (an authentic frame that is not fresh:
a replay or a frozen sender) the reason is ``freshness``, else ``mac``. Rejected frames never change the
receiver's state. Each tried candidate is one forgery chance: a random trailer is accepted with probability
``k / 2**mac_bits`` per frame.

Freshness overflow: a sender whose counter would pass ``2**freshness_bits - 1`` raises
:class:`~wmpc_fmi.errors.SecocError` (the key must be renewed; AUTOSAR forbids a wrap, which would make old
frames fresh again); a receiver never accepts a candidate beyond that value.

Key file (JSON, given at run time; never committed — ``wmpc sil keygen FILE`` writes a random one)::

    {"format": "wmpc-secoc-keys/1",
     "freshness_bits": 64,                       # optional, 8..64, multiple of 8, >= the profiles' tx bits
     "keys": {"ActuatorCmd": "<32 hex digits>",  # AES-128: 16 bytes per secured message
              "WeightSelect": "<32 hex digits>"}}

A missing, unreadable or malformed file, a key that is not 16 bytes of hex and a secured message without a key
are each a :class:`~wmpc_fmi.errors.SecocKeyError` that names the file, the field and the value's length.

Why not ``cantools.autosar.secoc``: it reads the SecOC settings from an ARXML database only (a DBC has no
place for them), so the profile, data ID and layout are read from this project's DBC attributes and the CMAC
comes from ``cryptography``; only the trailer packing and the freshness bookkeeping are written here.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from enum import IntEnum
from pathlib import Path

from cryptography.hazmat.primitives.ciphers import algorithms
from cryptography.hazmat.primitives.cmac import CMAC

from ..errors import SecocError, SecocKeyError

KEY_FORMAT = "wmpc-secoc-keys/1"
KEY_BYTES = 16  # AES-128


@dataclass(frozen=True)
class SecocProfile:
    """An AUTOSAR SecOC profile: MAC and transmitted freshness lengths [bit] (CMAC/AES-128 for both)."""

    name: str
    title: str
    mac_bits: int
    fv_tx_bits: int

    @property
    def trailer_bits(self) -> int:
        return self.mac_bits + self.fv_tx_bits

    @property
    def trailer_bytes(self) -> int:
        return (self.trailer_bits + 7) // 8


PROFILES = {
    "P01": SecocProfile("P01", "24Bit-CMAC-8Bit-FV", 24, 8),
    "P03": SecocProfile("P03", "JASPAR", 28, 4),
}


def profile(name: str) -> SecocProfile:
    """The profile called ``name`` (``P01``, ``P03``).

    Raises:
        SecocError: unknown profile (the known ones are listed).
    """
    try:
        return PROFILES[str(name)]
    except KeyError:
        raise SecocError(f"SecOC profile {name!r} unknown; valid: {sorted(PROFILES)}") from None


def cmac(key: bytes, data: bytes) -> bytes:
    """AES-128 CMAC (RFC 4493) of ``data`` under ``key`` (16 bytes): the 16-byte tag."""
    c = CMAC(algorithms.AES(key))
    c.update(data)
    return c.finalize()


def truncate_mac(tag: bytes, bits: int) -> int:
    """The ``bits`` most significant bits of a CMAC tag, as an integer."""
    return int.from_bytes(tag, "big") >> (8 * len(tag) - bits)


class SecocStatus(IntEnum):
    """Result of a verification (after SWS SecOC's ``SecOC_VerificationResultType``)."""

    OK = 0
    WRONG_LENGTH = 1  # not a secured frame of this message
    MAC = 2  # no freshness candidate makes the MAC verify
    FRESHNESS = 3  # authentic but not fresh (verifies with an old freshness value: replay, frozen sender)

    @property
    def ok(self) -> bool:
        return self == SecocStatus.OK


#: the rejection reason of each failed status (the nodes' ``rejected`` counters)
REASON = {SecocStatus.WRONG_LENGTH: "secoc_length", SecocStatus.MAC: "secoc_mac",
          SecocStatus.FRESHNESS: "secoc_freshness"}


@dataclass(frozen=True)
class SecocKeys:
    """The keys of a run: message name -> 16-byte key, and the full freshness length.

    Attributes:
        keys: message name -> AES-128 key.
        freshness_bits: length of the full freshness value [bit].
        source: where they came from (a file path, or ``"ephemeral"``).
    """

    keys: dict
    freshness_bits: int = 64
    source: str = "ephemeral"

    def key(self, name: str) -> bytes:
        """The key of message ``name``.

        Raises:
            SecocKeyError: the file has no key for it.
        """
        try:
            return self.keys[name]
        except KeyError:
            raise SecocKeyError(f"{self.source}: keys.{name}: missing (the DBC secures {name}); "
                                f"keys in the file: {sorted(self.keys)}") from None

    @classmethod
    def random(cls, names, freshness_bits: int = 64) -> SecocKeys:
        """Fresh random keys (``os.urandom``) for ``names``: provisioning for one run, never written."""
        return cls({n: os.urandom(KEY_BYTES) for n in names}, freshness_bits, "ephemeral")

    def to_dict(self) -> dict:
        return {"format": KEY_FORMAT, "freshness_bits": self.freshness_bits,
                "keys": {n: k.hex() for n, k in sorted(self.keys.items())}}

    def save(self, path: str | Path) -> Path:
        """Write the key file (mode 0600)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
        with os.fdopen(fd, "w") as f:
            json.dump(self.to_dict(), f, indent=1)
        return path


def load_keys(path: str | Path) -> SecocKeys:
    """Read a key file (format in the module docstring); every problem is reported at once.

    Raises:
        SecocKeyError: missing or unreadable file, not JSON, wrong ``format``, a key that is not 32 hex
            digits (16 bytes; the message gives the length found), a bad ``freshness_bits``.
    """
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise SecocKeyError(f"{path}: SecOC key file not found (write one with: wmpc sil keygen {path})") from None
    except OSError as exc:
        raise SecocKeyError(f"{path}: SecOC key file unreadable: {exc}") from exc
    try:
        raw = json.loads(text)
    except ValueError as exc:
        raise SecocKeyError(f"{path}: SecOC key file is not JSON: {exc}") from None
    if not isinstance(raw, dict):
        raise SecocKeyError(f"{path}: SecOC key file must be a JSON object, got {type(raw).__name__}")
    problems = []
    if raw.get("format") != KEY_FORMAT:
        problems.append(f"format: {raw.get('format')!r}, expected {KEY_FORMAT!r}")
    unknown = set(raw) - {"format", "freshness_bits", "keys", "comment"}
    if unknown:
        problems.append(f"unknown fields {sorted(unknown)}; valid: comment, format, freshness_bits, keys")
    fb = raw.get("freshness_bits", 64)
    if isinstance(fb, bool) or not isinstance(fb, int) or not (8 <= fb <= 64 and fb % 8 == 0):
        problems.append(f"freshness_bits: {fb!r} must be 8, 16, ..., 64")
    keys = {}
    kmap = raw.get("keys")
    if not isinstance(kmap, dict) or not kmap:
        problems.append(f"keys: {kmap!r} must map message names to 32 hex digits")
        kmap = {}
    for name, hexkey in kmap.items():
        if not isinstance(hexkey, str):
            problems.append(f"keys.{name}: {type(hexkey).__name__}, expected a string of 32 hex digits")
            continue
        try:
            k = bytes.fromhex(hexkey)
        except ValueError:
            problems.append(f"keys.{name}: not hex ({len(hexkey)} characters)")
            continue
        if len(k) != KEY_BYTES:
            problems.append(f"keys.{name}: {len(k)} bytes, AES-128 needs {KEY_BYTES} (32 hex digits)")
            continue
        keys[str(name)] = k
    if problems:
        raise SecocKeyError(f"{path}: invalid SecOC key file:\n  " + "\n  ".join(problems))
    return SecocKeys(keys, int(fb), str(path))


@dataclass(frozen=True)
class SecocSpec:
    """SecOC settings of one message (DBC attributes ``SecOC_Profile``, ``SecOC_DataId``).

    Attributes:
        profile: the profile. data_id: SecOC data ID (16 bit). authentic_bytes: length of the authentic PDU.
    """

    profile: SecocProfile
    data_id: int
    authentic_bytes: int = 8

    @property
    def frame_bytes(self) -> int:
        return self.authentic_bytes + self.profile.trailer_bytes


def mac_input(spec: SecocSpec, pdu: bytes, fv: int, freshness_bits: int) -> bytes:
    """Data the MAC covers: data ID (2 bytes BE) ‖ authentic PDU ‖ full freshness value (BE)."""
    return spec.data_id.to_bytes(2, "big") + bytes(pdu) + int(fv).to_bytes(freshness_bits // 8, "big")


def pack_trailer(spec: SecocSpec, fv: int, mac: int) -> bytes:
    """The trailer: the low ``fv_tx_bits`` of ``fv``, then the truncated ``mac``, big-endian, zero-padded."""
    p = spec.profile
    value = ((fv & ((1 << p.fv_tx_bits) - 1)) << p.mac_bits) | mac
    value <<= 8 * p.trailer_bytes - p.trailer_bits
    return value.to_bytes(p.trailer_bytes, "big")


def unpack_trailer(spec: SecocSpec, trailer: bytes) -> tuple[int, int]:
    """``(truncated freshness, truncated MAC)`` of a trailer."""
    p = spec.profile
    value = int.from_bytes(trailer, "big") >> (8 * p.trailer_bytes - p.trailer_bits)
    return value >> p.mac_bits, value & ((1 << p.mac_bits) - 1)


class SecocSender:
    """Authenticates the frames of one message stream.

    Args:
        spec: the message's SecOC settings. key: its 16-byte key. freshness_bits: full freshness length.
        start: the last freshness value used (the first frame carries ``start + 1``).
    """

    def __init__(self, spec: SecocSpec, key: bytes, freshness_bits: int = 64, *, start: int = 0):
        if len(key) != KEY_BYTES:
            raise SecocKeyError(f"SecOC key of data ID {spec.data_id}: {len(key)} bytes, AES-128 needs {KEY_BYTES}")
        self.spec, self.freshness_bits = spec, int(freshness_bits)
        self._cmac = CMAC(algorithms.AES(key))
        self.fv = int(start)
        self.sent = 0
        self.max_fv = (1 << self.freshness_bits) - 1

    def _tag(self, data: bytes) -> bytes:
        c = self._cmac.copy()
        c.update(data)
        return c.finalize()

    def protect(self, pdu: bytes) -> bytes:
        """The secured frame of the authentic ``pdu``, with the next freshness value.

        Raises:
            SecocError: the PDU has the wrong length, or the freshness value is exhausted (renew the key).
        """
        s = self.spec
        if len(pdu) != s.authentic_bytes:
            raise SecocError(f"SecOC data ID {s.data_id}: authentic PDU of {len(pdu)} bytes, expected {s.authentic_bytes}")
        if self.fv >= self.max_fv:
            raise SecocError(f"SecOC data ID {s.data_id}: freshness value exhausted at {self.fv} "
                             f"(2^{self.freshness_bits} - 1); renew the key before sending more frames")
        self.fv += 1
        self.sent += 1
        return self._secure(pdu)

    def _secure(self, pdu: bytes) -> bytes:
        s = self.spec
        tag = self._tag(mac_input(s, pdu, self.fv, self.freshness_bits))
        return bytes(pdu) + pack_trailer(s, self.fv, truncate_mac(tag, s.profile.mac_bits))

    def reauthenticate(self, pdu: bytes) -> bytes:
        """The last frame again with another authentic ``pdu`` and the same freshness value (fault injection of
        a sending ECU that computes wrong values: its frames stay authentic)."""
        if len(pdu) != self.spec.authentic_bytes or self.fv == 0:
            raise SecocError(f"SecOC data ID {self.spec.data_id}: nothing sent yet or a PDU of {len(pdu)} bytes")
        return self._secure(pdu)


class SecocReceiver:
    """Verifies the frames of one message stream (reconstruction and classification: module docstring).

    Args:
        spec: the message's SecOC settings. key: its 16-byte key. freshness_bits: full freshness length.
        attempts: freshness candidates tried per frame (1: gaps up to ``2**fv_tx_bits - 1`` lost frames).

    Attributes:
        latest: the last accepted freshness value. verified: frames accepted.
    """

    def __init__(self, spec: SecocSpec, key: bytes, freshness_bits: int = 64, *, attempts: int = 1):
        if len(key) != KEY_BYTES:
            raise SecocKeyError(f"SecOC key of data ID {spec.data_id}: {len(key)} bytes, AES-128 needs {KEY_BYTES}")
        if not (isinstance(attempts, int) and 1 <= attempts <= 16):
            raise SecocError(f"attempts={attempts!r} must be an integer in 1..16")
        self.spec, self.freshness_bits, self.attempts = spec, int(freshness_bits), attempts
        self._cmac = CMAC(algorithms.AES(key))
        self.max_fv = (1 << self.freshness_bits) - 1
        self.reset()

    def reset(self, latest: int = 0) -> None:
        self.latest = int(latest)
        self.verified = 0

    def _ok(self, pdu: bytes, fv: int, mac: int) -> bool:
        c = self._cmac.copy()
        c.update(mac_input(self.spec, pdu, fv, self.freshness_bits))
        return truncate_mac(c.finalize(), self.spec.profile.mac_bits) == mac

    def verify(self, frame: bytes) -> tuple[SecocStatus, bytes]:
        """``(status, authentic PDU)`` of a received secured ``frame``; only ``OK`` advances :attr:`latest`."""
        s = self.spec
        frame = bytes(frame)
        if len(frame) != s.frame_bytes:
            return SecocStatus.WRONG_LENGTH, b""
        pdu = frame[:s.authentic_bytes]
        fv_tx, mac = unpack_trailer(s, frame[s.authentic_bytes:])
        m = 1 << s.profile.fv_tx_bits
        base = self.latest - self.latest % m
        cand = base + fv_tx if fv_tx > self.latest % m else base + m + fv_tx
        for j in range(self.attempts):
            fv = cand + j * m
            if fv > self.max_fv:
                break
            if self._ok(pdu, fv, mac):
                self.latest = fv
                self.verified += 1
                return SecocStatus.OK, pdu
        old = cand - m  # in (latest - m, latest]: was this frame authentic once?
        if old >= 1 and self._ok(pdu, old, mac):
            return SecocStatus.FRESHNESS, pdu
        return SecocStatus.MAC, pdu


@dataclass(frozen=True)
class SecocConfig:
    """The ``secoc:`` block of a SIL scenario.

    Attributes:
        enabled: authenticate and verify the secured messages (default). ``False`` is an **unsafe** choice: the
            trailer stays zero and nothing is verified, so any node on the bus can command the car.
        keys: key file (format in the module docstring); ``None``: random keys for this run only (the ECUs
            are provisioned at start, nothing is written, the logs cannot be verified afterwards).
        attempts: freshness candidates per frame (resynchronisation window ``attempts * 2**fv_tx_bits - 1``).
    """

    enabled: bool = True
    keys: str | None = None
    attempts: int = 1

    def __post_init__(self):
        problems = []
        if not isinstance(self.enabled, bool):
            problems.append(f"enabled={self.enabled!r} must be true or false")
        if self.keys is not None and not (isinstance(self.keys, str) and self.keys):
            problems.append(f"keys={self.keys!r} must be a key file path")
        if isinstance(self.attempts, bool) or not isinstance(self.attempts, int) or not 1 <= self.attempts <= 16:
            problems.append(f"attempts={self.attempts!r} must be an integer in 1..16")
        if problems:
            from ..errors import ConfigError

            raise ConfigError("secoc: " + "; ".join(problems))

    @classmethod
    def from_dict(cls, raw, where: str = "secoc") -> SecocConfig:
        """From a scenario's ``secoc:`` mapping (``enabled``, ``keys``, ``attempts``).

        Raises:
            ConfigError: not a mapping, an unknown key or a bad value.
        """
        from ..errors import ConfigError

        if raw is None:
            return cls()
        if not isinstance(raw, dict):
            raise ConfigError(f"{where}: expected a mapping (enabled, keys, attempts), got {raw!r}")
        bad = set(raw) - {"enabled", "keys", "attempts"}
        if bad:
            raise ConfigError(f"{where}: unknown keys {sorted(bad)}; valid: ['attempts', 'enabled', 'keys']")
        return cls(**raw)


class SecocSession:
    """The SecOC provisioning of one run: the keys of the DBC's secured messages, one sender per sent stream and
    one receiver per receiving node and stream.

    Args:
        config: the scenario's settings.
        specs: secured message name -> :class:`SecocSpec` (the codec's ``secured``).
        receivers: secured message name -> the nodes that receive it (the DBC's), for the summary's counters.

    Raises:
        SecocKeyError: the key file is missing or malformed, or lacks a key for a secured message.
    """

    def __init__(self, config: SecocConfig, specs: dict, receivers: dict | None = None):
        self.config, self.specs = config, dict(specs)
        self.receiving = {n: tuple(sorted((receivers or {}).get(n, ()))) for n in self.specs}
        if config.keys is not None:
            self.keys = load_keys(config.keys)
            for name in self.specs:
                self.keys.key(name)
        else:
            self.keys = SecocKeys.random(self.specs)
        self.senders: dict = {}
        self.receivers: dict = {}

    @property
    def enabled(self) -> bool:
        return self.config.enabled

    def sender(self, name: str) -> SecocSender | None:
        """The sender of stream ``name`` (``None`` if it is not secured or SecOC is off)."""
        if not self.enabled or name not in self.specs:
            return None
        if name not in self.senders:
            self.senders[name] = SecocSender(self.specs[name], self.keys.key(name), self.keys.freshness_bits)
        return self.senders[name]

    def receiver(self, node: str, name: str) -> SecocReceiver | None:
        """A receiver of stream ``name`` for ``node`` (``None`` if it is not secured or SecOC is off)."""
        if not self.enabled or name not in self.specs:
            return None
        r = SecocReceiver(self.specs[name], self.keys.key(name), self.keys.freshness_bits,
                          attempts=self.config.attempts)
        self.receivers[(node, name)] = r
        return r

    def info(self) -> dict:
        """The summary's ``secoc`` entry (no key material)."""
        return {"enabled": self.enabled,
                "keys": "ephemeral" if self.config.keys is None else Path(self.config.keys).name,
                "attempts": self.config.attempts, "freshness_bits": self.keys.freshness_bits,
                "messages": {n: {"profile": s.profile.name, "title": s.profile.title, "mac_bits": s.profile.mac_bits,
                                 "fv_tx_bits": s.profile.fv_tx_bits, "data_id": s.data_id}
                             for n, s in sorted(self.specs.items())},
                "authenticated": {n: self.senders[n].sent if n in self.senders else 0 for n in sorted(self.specs)},
                "verified": {node: {n: self.receivers[(node, n)].verified if (node, n) in self.receivers else 0
                                    for n in sorted(self.specs) if node in self.receiving[n]}
                             for node in sorted({x for v in self.receiving.values() for x in v})}}
