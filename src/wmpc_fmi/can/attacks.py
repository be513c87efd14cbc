"""Attacks on the vehicle bus: an attacker node with a bus of its own, and the arbitration a flood contends for.

The attacker listens to every frame (it knows the DBC, the E2E data IDs and the counters it sniffs, so its frames
pass the E2E check) but holds no SecOC key, except where the attack says otherwise. Each attack acts on the
messages it names inside its window ``[start, end)`` of simulated time; random choices come from its own seeded
generator, so a scenario replays exactly. Kinds (``type`` in a scenario's ``attacks:`` list):

- ``spoof``: every cycle a forged frame of each message, with a valid CRC and counter (the sniffed counter + 1),
  the sniffed truncated freshness + 1 and a random MAC; adversarial values (``ActuatorCmd``: full acceleration
  and full steering rate; ``WeightSelect``: the catalog set with the largest certified lateral deviation, with
  the right catalog hash).
- ``replay``: each authentic frame the attacker recorded is sent again ``delay`` seconds later, unchanged.
- ``wrong_key``: like ``spoof``, but the MAC is a real CMAC with the attacker's own key over the freshness value it
  tracks (what a node provisioned with another key, or a guessed key, sends).
- ``brute_force``: a forged ``ActuatorCmd`` per cycle (frame rate, 50 Hz) for the whole window, the truncated
  MAC counting through the values from a random start: a search of the 24-bit (P01) space.
- ``flood``: frames of the highest-priority ID ``frame_id`` (default 0x000) take ``load`` of the bus time of
  every cycle (1.0: saturation); they win every arbitration, so the nodes' frames of the cycle go out, in the
  order they are queued, only while bus time is left, and the others are lost (counted per message).
- ``compromised_policy``: the policy ECU itself is taken over: it holds the key and sends authentic
  ``WeightSelect`` frames with adversarial indices — every switching time it alternates between the set with
  the largest certified lateral deviation and the set farthest from it in normalised θ (the largest switching
  transient the catalog allows). Nothing on the bus can tell these frames from the policy's; what bounds the
  outcome is the catalog (every set certified).

Every frame a node accepts is compared with the attack frames of the cycle; the summary's
``attack_frames_accepted`` counts the matches (0 is the pass criterion, except for ``compromised_policy``).
"""

from __future__ import annotations

import logging
import math
import os
from collections import Counter, deque
from dataclasses import dataclass
from enum import Enum

import numpy as np

import can

from ..errors import ConfigError
from .bus import drain, frame_time
from .codec import Codec
from .dbc import AUTHENTIC_BYTES
from .faults import numeric_fields
from .secoc import SecocSender, pack_trailer, unpack_trailer

log = logging.getLogger(__name__)


class AttackKind(Enum):
    SPOOF = "spoof"
    REPLAY = "replay"
    WRONG_KEY = "wrong_key"
    BRUTE_FORCE = "brute_force"
    FLOOD = "flood"
    COMPROMISED_POLICY = "compromised_policy"


#: accepted keys of each kind (besides type, messages, start, end, seed)
ATTACK_KEYS = {AttackKind.SPOOF: set(), AttackKind.REPLAY: {"delay"}, AttackKind.WRONG_KEY: set(),
               AttackKind.BRUTE_FORCE: set(), AttackKind.FLOOD: {"load", "frame_id"},
               AttackKind.COMPROMISED_POLICY: set()}
_COMMON = {"type", "messages", "message", "start", "end", "seed"}
_DEFAULT_MESSAGES = {AttackKind.SPOOF: ("ActuatorCmd", "WeightSelect"), AttackKind.REPLAY: ("ActuatorCmd", "WeightSelect"),
                     AttackKind.WRONG_KEY: ("ActuatorCmd", "WeightSelect"), AttackKind.BRUTE_FORCE: ("ActuatorCmd",),
                     AttackKind.FLOOD: (), AttackKind.COMPROMISED_POLICY: ("WeightSelect",)}
#: the messages an attacker forges (the secured ones)
TARGETS = ("ActuatorCmd", "WeightSelect")


@dataclass(frozen=True)
class Attack:
    """One attack (see the module docstring for the kinds).

    Attributes:
        kind: what the attacker does. messages: the messages it forges or replays. start, end: window [s].
        delay: replay delay [s]. load: bus time the flood takes (fraction of each cycle, 1 = saturation).
        frame_id: the flood's 11-bit ID. seed: RNG seed.
    """

    kind: AttackKind
    messages: tuple[str, ...] = ()
    start: float = 0.0
    end: float = math.inf
    delay: float = 1.0
    load: float = 1.0
    frame_id: int = 0
    seed: int = 0

    @classmethod
    def from_dict(cls, raw, where: str) -> Attack:
        """Build from a scenario entry.

        Raises:
            ConfigError: unknown type or key, a message that cannot be attacked, or a bad value (all listed).
        """
        if not isinstance(raw, dict):
            raise ConfigError(f"{where}: expected a mapping with 'type', got {raw!r}")
        try:
            kind = AttackKind(raw.get("type"))
        except ValueError:
            raise ConfigError(f"{where}.type: {raw.get('type')!r} is not an attack type; valid: "
                              f"{[k.value for k in AttackKind]}") from None
        problems = []
        unknown = set(raw) - _COMMON - ATTACK_KEYS[kind]
        if unknown:
            problems.append(f"unknown keys {sorted(unknown)} for type {kind.value}; valid: "
                            f"{sorted(_COMMON | ATTACK_KEYS[kind])}")
        msgs = raw.get("messages", raw.get("message", list(_DEFAULT_MESSAGES[kind])))
        msgs = [msgs] if isinstance(msgs, str) else list(msgs or [])
        allowed = {AttackKind.FLOOD: (), AttackKind.COMPROMISED_POLICY: ("WeightSelect",),
                   AttackKind.BRUTE_FORCE: TARGETS}.get(kind, TARGETS)
        bad = [m for m in msgs if m not in allowed]
        if bad:
            problems.append(f"messages {bad}: type {kind.value} acts on {list(allowed) or 'no message (bus time)'}")
        kw = numeric_fields(raw, (("start", float), ("end", float), ("delay", float), ("load", float),
                                  ("frame_id", int), ("seed", int)), problems)
        a = cls(kind, tuple(msgs), **kw)  # the checks below run on whatever parsed, so every problem is listed
        if not (a.start >= 0 and a.end > a.start):
            problems.append(f"window start={a.start}, end={a.end}: need 0 <= start < end")
        if not 0.02 <= a.delay <= 60:
            problems.append(f"delay={a.delay} must be in [0.02, 60] s")
        if not 0 < a.load <= 1:
            problems.append(f"load={a.load} must be in (0, 1]")
        if not 0 <= a.frame_id <= 0x7FF:
            problems.append(f"frame_id={a.frame_id} must be an 11-bit ID (0..0x7ff)")
        if problems:
            raise ConfigError(f"{where}: " + "; ".join(problems))
        return a

    def active(self, t: float) -> bool:
        return self.start <= t < self.end


def adversarial_sets(catalog) -> tuple[int, int]:
    """``(worst, farthest)``: the set with the largest certified max lateral deviation (over its certification
    tracks; the largest MOBO objective where uncertified) and the set farthest from it in θ normalised by the
    bounds."""
    from ..mpc.ocp import THETA_BOUNDS

    worst, best = 0, -1.0
    for i in range(len(catalog)):
        obj = catalog.objectives[i] if catalog.objectives else {}
        cert = (obj or {}).get("certification") or {}
        vals = [v.get("max_abs_lat_m", 0.0) for v in cert.values() if isinstance(v, dict)]
        vals = vals or [(obj or {}).get(g, {}).get("J0_max_lat_m", 0.0) for g in ("curve", "straight")]
        m = max(vals) if vals else 0.0
        if m > best:
            worst, best = i, m
    th = (np.asarray(catalog.theta) - THETA_BOUNDS[:, 0]) / (THETA_BOUNDS[:, 1] - THETA_BOUNDS[:, 0])
    far = int(np.argmax(np.linalg.norm(th - th[worst], axis=1)))
    return worst, far


def catalog_bound(catalog, track: str) -> dict:
    """What the catalog guarantees on ``track``: the largest certified max lateral deviation of any set there (or
    over every certification track where ``track`` has none) and the feasibility limit the sets were optimised
    under (MOBO: 2.0 m)."""
    per_track, anywhere = [], []
    for i in range(len(catalog)):
        cert = ((catalog.objectives[i] if catalog.objectives else {}) or {}).get("certification") or {}
        for key, v in cert.items():
            if isinstance(v, dict) and "max_abs_lat_m" in v:
                anywhere.append(v["max_abs_lat_m"])
                if key == track:
                    per_track.append(v["max_abs_lat_m"])
    return {"certified_on_track": bool(per_track),
            "certified_max_abs_lat_m": max(per_track or anywhere) if (per_track or anywhere) else None,
            "feasibility_max_lat_m": 2.0}


class AdversarialPolicy:
    """The compromised policy ECU's choice: ``worst`` and ``far`` in turn, every switching time."""

    raw_input = False

    def __init__(self, worst: int, far: int):
        self.picks = (int(worst), int(far))
        self.n = 0

    def reset(self) -> None:
        self.n = 0

    def step(self, obs) -> int:
        i = self.picks[self.n % 2]
        self.n += 1
        return i

    def close(self) -> None:
        pass


class Attacker:
    """The attacker node and the bus arbitration (see the module docstring).

    Args:
        attacks: the attacks of the run.
        codec: the DBC codec.
        bus: the attacker's own bus (it sniffs every frame on it).
        bitrate, data_bitrate: the bus rates (flood arbitration) [bit/s].
        dt: cycle time [s].
        catalog: the controller's catalog (adversarial set indices), or ``None``.
        secoc: the run's SecOC provisioning (its specs: the attacker knows the DBC, not the keys).

    Attributes:
        sent: attack -> frames sent. accepted: attack -> attack frames a node accepted.
        lost: message -> frames of the nodes that lost arbitration to the flood.
    """

    def __init__(self, attacks, codec: Codec, bus, *, bitrate: int, data_bitrate: int, dt: float, catalog=None,
                 secoc=None):
        self.attacks = tuple(attacks)
        self.codec, self.bus = codec, bus
        self.bitrate, self.data_bitrate, self.dt = int(bitrate), int(data_bitrate), float(dt)
        self.specs = dict(codec.secured)
        self.verifying = bool(secoc is not None and secoc.enabled)
        self.attempts = secoc.config.attempts if secoc is not None else 1
        self._rng = [np.random.default_rng(a.seed) for a in self.attacks]
        self._own_keys = [os.urandom(16) for _ in self.attacks]
        self._senders: dict = {}
        self.sent, self.accepted, self.lost = Counter(), Counter(), Counter()
        self._last: dict[str, can.Message] = {}  # newest authentic-looking frame per message (sniffed)
        self._fv: Counter = Counter()  # full freshness value the attacker tracks per message
        self._tape = {n: deque() for n in TARGETS}  # message -> (due cycle, attack, frame) of the replay attacks
        self._mine: dict = {}  # (id, data) -> (attack index, cycle) of this and the last cycle's attack frames
        self._cycle = -1
        self._used = 0.0
        self._mac_guess = {i: int(r.integers(1 << 24)) for i, r in enumerate(self._rng)}
        self.worst, self.far = adversarial_sets(catalog) if catalog is not None else (0, 0)

    @property
    def t(self) -> float:
        """Simulated time of the current cycle [s] (the first frame of a cycle starts it)."""
        return max(self._cycle, 0) * self.dt

    # -- listening
    def _sniff(self, k: int) -> None:
        for msg in drain(self.bus):
            name = self.codec.name_of(msg.arbitration_id)
            if name is None or (msg.arbitration_id, bytes(msg.data)) in self._mine:
                continue
            self._last[name] = msg
            if name in self.specs:
                self._fv[name] += 1
            for i, a in enumerate(self.attacks):
                if a.kind == AttackKind.REPLAY and name in a.messages and a.active(k * self.dt):
                    self._tape[name].append((k + int(round(a.delay / self.dt)), i, msg))

    def on_accept(self, name: str, msg: can.Message, k: int) -> None:
        """A node accepted ``msg`` in cycle ``k``: count it if it is an attack frame."""
        hit = self._mine.get((msg.arbitration_id, bytes(msg.data)))
        if hit is not None:
            self.accepted[hit[0]] += 1
            log.warning("cycle %d: attack frame of %s (%s) accepted", k, name, self.attacks[hit[0]].kind.value)

    # -- arbitration
    def transmit(self, msg: can.Message, send, k: int) -> None:
        """Put a node's ``msg`` on the bus through ``send`` if it wins bus time in cycle ``k`` (else it is lost)."""
        self._new_cycle(k)
        load = max((a.load for a in self.attacks if a.kind == AttackKind.FLOOD and a.active(k * self.dt)),
                   default=0.0)
        if load:
            need = frame_time(len(msg.data), self.bitrate, fd=msg.is_fd, data_bitrate=self.data_bitrate)
            if self._used + need > (1.0 - load) * self.dt + 1e-12:
                self.lost[self.codec.name_of(msg.arbitration_id) or hex(msg.arbitration_id)] += 1
                return
            self._used += need
        send(msg)

    def _new_cycle(self, k: int) -> None:
        if k != self._cycle:
            self._cycle, self._used = k, 0.0
            self._mine = {key: v for key, v in self._mine.items() if v[1] >= k - 1}

    # -- injecting
    def _send(self, i: int, msg: can.Message, k: int) -> None:
        self._mine[(msg.arbitration_id, bytes(msg.data))] = (i, k)
        self.bus.send(msg)
        self.sent[i] += 1

    def _forge(self, i: int, a: Attack, name: str, k: int) -> can.Message | None:
        last = self._last.get(name)
        if last is None:
            return None  # nothing sniffed yet: no counter or catalog hash to copy
        fr = self.codec.decode(last)
        if name == "ActuatorCmd":
            sig = {"CmdMode": 0, "AccelReq": 2.5, "SteerRateReq": 0.3}
        else:
            sig = {**fr.signals, "SetIndex": self.worst, "PolicyState": 0}
        msg = self.codec.encode(name, sig, (fr.counter + 1) & 0xF, timestamp=last.timestamp)
        spec = self.specs.get(name)
        if spec is None:
            return msg
        pdu = bytes(msg.data[:AUTHENTIC_BYTES])
        fv_tx, _ = unpack_trailer(spec, bytes(last.data[AUTHENTIC_BYTES:]))
        fv = self._fv[name] + 1
        if a.kind == AttackKind.WRONG_KEY:
            key = (i, name)
            if key not in self._senders:
                self._senders[key] = SecocSender(spec, self._own_keys[i])
            s = self._senders[key]
            s.fv = fv - 1
            data = s.protect(pdu)
        else:
            bits = spec.profile.mac_bits
            if a.kind == AttackKind.BRUTE_FORCE:
                mac = self._mac_guess[i] % (1 << bits)
                self._mac_guess[i] += 1
            else:
                mac = int(self._rng[i].integers(1 << bits))
            data = pdu + pack_trailer(spec, fv_tx + 1, mac)
        return self.codec.message_of(self.codec.message(name), data, last.timestamp)

    def inject(self, k: int, after: str) -> None:
        """The attacker's turn in cycle ``k``: ``after="policy"`` (its WeightSelect frames reach the controller in
        this cycle) or ``after="controller"`` (its ActuatorCmd frames reach the plant)."""
        self._new_cycle(k)
        self._sniff(k)
        t = k * self.dt
        wanted = "WeightSelect" if after == "policy" else "ActuatorCmd"
        for i, a in enumerate(self.attacks):
            if not a.active(t):
                continue
            if a.kind in (AttackKind.SPOOF, AttackKind.WRONG_KEY, AttackKind.BRUTE_FORCE) and wanted in a.messages:
                msg = self._forge(i, a, wanted, k)
                if msg is not None:
                    self._send(i, msg, k)
            elif a.kind == AttackKind.FLOOD and after == "policy":
                n = int(a.load * self.dt / frame_time(8, self.bitrate))
                for j in range(n):
                    self._send(i, can.Message(arbitration_id=a.frame_id, data=int(j).to_bytes(8, "big"),
                                              is_extended_id=False), k)
        tape = self._tape[wanted]
        while tape and tape[0][0] <= k:
            _, i, msg = tape.popleft()
            self._send(i, msg, k)

    def report(self) -> list[dict]:
        """Per attack: kind, messages, window, frames sent and accepted."""
        out = []
        for i, a in enumerate(self.attacks):
            r = {"type": a.kind.value, "messages": list(a.messages), "start": a.start,
                 "end": None if math.isinf(a.end) else a.end, "frames_sent": int(self.sent[i]),
                 "frames_accepted": int(self.accepted[i])}
            if a.kind == AttackKind.FLOOD:
                r.update(load=a.load, frame_id=a.frame_id, lost_arbitration=dict(sorted(self.lost.items())))
            if a.kind == AttackKind.REPLAY:
                r["delay"] = a.delay
            if a.kind in (AttackKind.SPOOF, AttackKind.WRONG_KEY, AttackKind.BRUTE_FORCE) and self.verifying:
                # each forged trailer is a guess of the truncated MAC for each freshness candidate the receiver tries
                bits = min((self.specs[m].profile.mac_bits for m in a.messages if m in self.specs), default=0)
                r["mac_bits"] = bits
                r["forgery_probability"] = min(1.0, self.sent[i] * self.attempts / float(1 << bits)) if bits else None
            if a.kind == AttackKind.COMPROMISED_POLICY:
                r["sets"] = [self.worst, self.far]
            out.append(r)
        return out
