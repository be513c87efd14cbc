"""Fault injection: a filter between a sender and the bus.

Every frame a node sends passes :meth:`FaultFilter.process`, which may drop it, hold it back for some
cycles, corrupt it, replace it by an older frame, or re-encode it with other signal values (a fault of
the sending ECU, with a valid CRC). Each fault acts on the messages it names inside its time window
``[start, end)`` of simulated time. Random faults draw from their own seeded generator, so a scenario
replays exactly.

Kinds (``type`` in a scenario file):

- ``loss``: drop a frame with probability ``rate``.
- ``delay``: deliver each frame ``cycles`` cycles late; when the window ends, the frames still held go
  out at once before the next one (a stream is never reordered).
- ``corrupt``: flip one payload bit (``target: payload``) or the CRC byte (``target: checksum``) of a
  frame with probability ``rate`` (default 1).
- ``wrong_hash``: ``WeightSelect`` carries catalog hash ``value`` (default: the right one XOR 0xFFFFFFFF).
- ``bad_index``: ``WeightSelect`` carries set index ``value`` (default 255, outside every catalog).
- ``silence``: the sender stops sending the messages (e.g. the policy going silent at ``start``).
- ``stale``: the sender repeats the last frame it sent before ``start`` (same counter and payload).
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass
from enum import Enum

import numpy as np

import can

from ..errors import ConfigError
from .codec import Codec


def numeric_fields(raw: dict, fields, problems: list[str]) -> dict:
    """The numeric ``fields`` (``(key, float | int)``) present in a scenario entry, converted; each one that is
    not a number (or not an integer where ``int`` is asked; booleans are neither) is appended to ``problems``."""
    kw = {}
    for key, typ in fields:
        if key in raw:
            v = raw[key]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or (typ is int and v != int(v)):
                problems.append(f"{key}={v!r} must be {'an integer' if typ is int else 'a number'}")
            else:
                kw[key] = typ(v)
    return kw


class FaultKind(Enum):
    LOSS = "loss"
    DELAY = "delay"
    CORRUPT = "corrupt"
    WRONG_HASH = "wrong_hash"
    BAD_INDEX = "bad_index"
    SILENCE = "silence"
    STALE = "stale"


#: accepted keys of each fault kind (besides type, messages, start, end)
FAULT_KEYS = {FaultKind.LOSS: {"rate", "seed"}, FaultKind.DELAY: {"cycles"},
              FaultKind.CORRUPT: {"target", "rate", "seed"}, FaultKind.WRONG_HASH: {"value"},
              FaultKind.BAD_INDEX: {"value"}, FaultKind.SILENCE: set(), FaultKind.STALE: set()}
_COMMON = {"type", "messages", "message", "start", "end"}


@dataclass(frozen=True)
class Fault:
    """One fault (see the module docstring for the kinds).

    Attributes:
        kind: what happens. messages: message names it acts on. start, end: window [s] of simulated
        time. rate: probability per frame (loss, corrupt). cycles: delay [cycles]. target: ``payload``
        or ``checksum`` (corrupt). value: the hash or index sent (wrong_hash, bad_index). seed: RNG seed.
    """

    kind: FaultKind
    messages: tuple[str, ...]
    start: float = 0.0
    end: float = math.inf
    rate: float = 1.0
    cycles: int = 1
    target: str = "payload"
    value: int | None = None
    seed: int = 0

    @classmethod
    def from_dict(cls, raw, where: str, message_names) -> Fault:
        """Build from a scenario entry.

        Raises:
            ConfigError: unknown type or key, unknown message, or a bad value (all problems listed).
        """
        if not isinstance(raw, dict):
            raise ConfigError(f"{where}: expected a mapping with 'type', got {raw!r}")
        problems = []
        try:
            kind = FaultKind(raw.get("type"))
        except ValueError:
            raise ConfigError(f"{where}.type: {raw.get('type')!r} is not a fault type; valid: "
                              f"{[k.value for k in FaultKind]}") from None
        unknown = set(raw) - _COMMON - FAULT_KEYS[kind]
        if unknown:
            problems.append(f"unknown keys {sorted(unknown)} for type {kind.value}; valid: "
                            f"{sorted(_COMMON | FAULT_KEYS[kind])}")
        msgs = raw.get("messages", raw.get("message"))
        if msgs is None and kind in (FaultKind.WRONG_HASH, FaultKind.BAD_INDEX):
            msgs = ["WeightSelect"]
        if msgs is not None and not isinstance(msgs, (str, list)):
            problems.append(f"messages={msgs!r} must be a message name or a list of them")
            msgs = []
        msgs = [msgs] if isinstance(msgs, str) else list(msgs or [])
        if not msgs:
            problems.append("'messages' must name at least one message")
        bad = [m for m in msgs if not isinstance(m, str) or m not in message_names]
        if bad:
            problems.append(f"messages {bad} not in the DBC; valid: {sorted(message_names)}")
        if kind in (FaultKind.WRONG_HASH, FaultKind.BAD_INDEX) and msgs != ["WeightSelect"]:
            problems.append(f"type {kind.value} acts on WeightSelect only, got {msgs}")
        kw = numeric_fields(raw, (("start", float), ("end", float), ("rate", float), ("cycles", int),
                                  ("seed", int), ("value", int)), problems)
        if "target" in raw:
            if raw["target"] not in ("payload", "checksum"):
                problems.append(f"target={raw['target']!r}; valid: ['checksum', 'payload']")
            else:
                kw["target"] = raw["target"]
        f = None
        if not problems:
            f = cls(kind, tuple(msgs), **kw)
            if not 0.0 <= f.rate <= 1.0:
                problems.append(f"rate={f.rate} must be in [0, 1]")
            if not 0 <= f.seed < 2 ** 32:
                problems.append(f"seed={f.seed} must be an integer in 0..2**32-1 (numpy's seed range)")
            if f.kind == FaultKind.DELAY and not 1 <= f.cycles <= 500:
                problems.append(f"cycles={f.cycles} must be in 1..500")
            if not (f.start >= 0 and f.end > f.start):
                problems.append(f"window start={f.start}, end={f.end}: need 0 <= start < end")
            if f.kind == FaultKind.BAD_INDEX and f.value is not None and not 0 <= f.value <= 255:
                problems.append(f"value={f.value} must fit the 8-bit SetIndex (0..255)")
            if f.kind == FaultKind.WRONG_HASH and f.value is not None and not 0 <= f.value < 2 ** 32:
                problems.append(f"value={f.value} must fit the 32-bit CatalogHash")
        if problems:
            raise ConfigError(f"{where}: " + "; ".join(problems))
        return f

    def active(self, t: float) -> bool:
        return self.start <= t < self.end


def _copy(msg: can.Message, data, timestamp: float) -> can.Message:
    """``msg`` with other ``data`` (frame format kept)."""
    return can.Message(arbitration_id=msg.arbitration_id, data=bytearray(data), is_extended_id=False,
                       timestamp=timestamp, is_fd=msg.is_fd, bitrate_switch=msg.bitrate_switch)


class FaultFilter:
    """Applies :class:`Fault` s to the frames of all senders (one filter per run).

    Args:
        faults: the faults, applied in order.
        codec: to re-encode frames (wrong_hash, bad_index) and to name frame IDs.
        secoc: the run's SecOC provisioning: a sender-side fault (wrong_hash, bad_index) on a secured message is
            the sending ECU's own, so its frame is re-authenticated with the sender's key and freshness value.

    Attributes:
        hits: fault index -> frames it acted on.
    """

    def __init__(self, faults, codec: Codec, secoc=None):
        self.faults = tuple(faults)
        self.codec = codec
        self.secoc = secoc
        self._rng = [np.random.default_rng(f.seed) for f in self.faults]
        self._held: list[tuple[int, int, object, can.Message]] = []  # (due cycle, order, bus, msg)
        self._order = 0
        self._frozen: dict[tuple[int, str], can.Message] = {}
        self._last: dict[str, can.Message] = {}
        self.hits = Counter()

    def process(self, msg: can.Message, bus, k: int, t: float) -> None:
        """Send ``msg`` on ``bus`` as the faults active at ``t`` (cycle ``k``) let it."""
        name = self.codec.name_of(msg.arbitration_id)
        delay = 0
        for i, f in enumerate(self.faults):
            if name not in f.messages:
                continue
            if not f.active(t):
                if f.kind == FaultKind.STALE and t < f.start:
                    self._frozen[(i, name)] = msg
                continue
            kind = f.kind
            if kind in (FaultKind.LOSS, FaultKind.SILENCE):
                if kind == FaultKind.SILENCE or self._rng[i].random() < f.rate:
                    self.hits[i] += 1
                    return
            elif kind == FaultKind.DELAY:
                delay += f.cycles
                self.hits[i] += 1
            elif kind == FaultKind.CORRUPT:
                if self._rng[i].random() < f.rate:
                    data = bytearray(msg.data)
                    if f.target == "checksum":
                        data[0] ^= 0x5A
                    else:
                        bit = int(self._rng[i].integers(8, 64))
                        data[bit // 8] ^= 1 << (bit % 8)
                    msg = _copy(msg, data, msg.timestamp)
                    self.hits[i] += 1
            elif kind == FaultKind.WRONG_HASH:
                fr = self.codec.decode(msg)
                value = f.value if f.value is not None else int(fr.signals["CatalogHash"]) ^ 0xFFFFFFFF
                msg = self.codec.reseal(msg, self._sender(name), CatalogHash=value)
                self.hits[i] += 1
            elif kind == FaultKind.BAD_INDEX:
                msg = self.codec.reseal(msg, self._sender(name), SetIndex=255 if f.value is None else f.value)
                self.hits[i] += 1
            elif kind == FaultKind.STALE:
                old = self._frozen.get((i, name))
                if old is None:
                    self.hits[i] += 1
                    return
                msg = _copy(old, old.data, msg.timestamp)
                self.hits[i] += 1
        if delay:
            self._order += 1
            self._held.append((k + delay, self._order, bus, msg))
            return
        if self._held:  # a frame never overtakes held frames of its own stream: they go out first (a burst)
            mine = [h for h in self._held if h[2] is bus and h[3].arbitration_id == msg.arbitration_id]
            if mine:
                self._held = [h for h in self._held if not (h[2] is bus and h[3].arbitration_id == msg.arbitration_id)]
                for h in sorted(mine, key=lambda h: h[:2]):
                    bus.send(h[3])
        bus.send(msg)

    def _sender(self, name: str):
        return self.secoc.sender(name) if self.secoc is not None else None

    def release(self, k: int) -> None:
        """Send the held frames due by cycle ``k`` (in the order they were sent)."""
        if not self._held:
            return
        due = sorted((h for h in self._held if h[0] <= k), key=lambda h: h[:2])
        if not due:
            return
        self._held = [h for h in self._held if h[0] > k]
        for _, _, bus, msg in due:
            bus.send(msg)

    def report(self) -> list[dict]:
        """Per fault: kind, messages, window and frames acted on."""
        return [{"type": f.kind.value, "messages": list(f.messages), "start": f.start,
                 "end": None if math.isinf(f.end) else f.end, "frames": int(self.hits[i])}
                for i, f in enumerate(self.faults)]
