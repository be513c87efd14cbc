"""The vehicle interface as a DBC (``wmpc_fmi/data/wmpc_vehicle.dbc``), loaded and checked with cantools.

Nodes ``PLANT``, ``NMPC_ECU`` and ``POLICY_ECU``; 11-bit IDs, little-endian signals; every message's first
8 bytes (its authentic PDU) are protected by AUTOSAR E2E profile 2 (CRC8 in byte 0, alive counter in the low
nibble of byte 1, a 16-entry data-ID list in the message attribute ``E2E_DataIDList``). The safety-relevant
messages (``ActuatorCmd``, ``WeightSelect``) are also authenticated with AUTOSAR SecOC
(:mod:`wmpc_fmi.can.secoc`): message attributes ``SecOC_Profile`` (``P01``/``P03``) and ``SecOC_DataId``, the
trailer as the signals ``SecOC_FV`` and ``SecOC_MAC`` (big-endian, bytes 8..11), so those frames are CAN FD
(``VFrameFormat`` ``StandardCAN_FD``, 12 bytes; the bus attribute ``BaudrateCANFD`` is the data-phase rate);
the others stay classic 8-byte frames. See ``docs/sil.md`` for the signal table and why CAN FD.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from ..errors import CanError, SecocError
from .secoc import SecocSpec
from .secoc import profile as secoc_profile

#: the shipped DBC
DBC_PATH = Path(str(resources.files("wmpc_fmi.data").joinpath("wmpc_vehicle.dbc")))

#: message name -> the signals the nodes read and write (besides CRC and Counter)
REQUIRED = {
    "VehPosition": ("PosX", "PosY"),
    "VehMotion": ("Yaw", "VLon", "VLat"),
    "VehDynamics": ("YawRate", "SteerAngle", "AccLat"),
    "ActuatorCmd": ("CmdMode", "AccelReq", "SteerRateReq"),
    "NmpcStatus": ("StepStatus", "ActiveSet", "SolveTime", "LatDev", "VelDev"),
    "NmpcDiag": ("SelectState", "NodeState", "RejectedFrames", "Fallbacks", "StaleCycles", "PathS"),
    "WeightSelect": ("PolicyState", "SetIndex", "CatalogHash"),
}
#: the three frames that make up one vehicle state
STATE_MESSAGES = ("VehPosition", "VehMotion", "VehDynamics")
NODES = ("PLANT", "NMPC_ECU", "POLICY_ECU")
#: the messages that must be authenticated (SecOC) in a wmpc vehicle DBC
SECURED = ("ActuatorCmd", "WeightSelect")
#: length of the E2E-protected authentic PDU of every message [bytes]
AUTHENTIC_BYTES = 8


@dataclass(frozen=True)
class E2eSpec:
    """AUTOSAR E2E profile 2 settings of one message (from its DBC attributes).

    Attributes:
        data_ids: the 16 data IDs, indexed by the alive counter.
        max_delta: largest accepted counter step (``E2E_MaxDeltaCounter``); larger steps are a wrong sequence.
    """

    data_ids: tuple[int, ...]
    max_delta: int


@dataclass(frozen=True)
class VehicleDbc:
    """A loaded and checked vehicle DBC.

    Attributes:
        db: the ``cantools.database.can.Database``.
        path: where it was loaded from.
        e2e: message name -> :class:`E2eSpec`.
        bitrate: the ``Baudrate`` attribute [bit/s].
        secoc: secured message name -> :class:`~wmpc_fmi.can.secoc.SecocSpec`.
        data_bitrate: the ``BaudrateCANFD`` attribute: data-phase rate of the CAN FD frames [bit/s].
    """

    db: object
    path: Path
    e2e: dict
    bitrate: int
    secoc: dict = None
    data_bitrate: int = 2_000_000

    def message(self, name: str):
        """The cantools ``Message`` called ``name``.

        Raises:
            CanError: no such message (the message names are listed).
        """
        try:
            return self.db.get_message_by_name(name)
        except KeyError:
            raise CanError(f"{self.path.name}: no message {name!r}; valid: {[m.name for m in self.db.messages]}") \
                from None

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(m.name for m in self.db.messages)


def _attr(msg, name, default=None):
    a = msg.dbc.attributes.get(name) if msg.dbc is not None else None
    return default if a is None else a.value


def load_dbc(path: str | Path | None = None) -> VehicleDbc:
    """Load a vehicle DBC (default :data:`DBC_PATH`) and check it against what the SIL nodes need.

    Every problem is collected (message, signal, attribute and what is wrong) and raised at once.

    Raises:
        CanError: the file is unreadable, not a DBC, or lacks a message, signal or E2E attribute.
    """
    import cantools

    path = Path(path) if path is not None else DBC_PATH
    try:
        db = cantools.database.load_file(str(path), database_format="dbc", strict=True)
    except FileNotFoundError:
        raise CanError(f"{path}: no such DBC file") from None
    except Exception as exc:  # noqa: BLE001 - cantools raises its own untyped parse errors
        raise CanError(f"{path}: not a valid DBC: {exc}") from exc
    problems = []
    e2e, secoc = {}, {}
    names = {m.name: m for m in db.messages}
    for name, signals in REQUIRED.items():
        msg = names.get(name)
        if msg is None:
            problems.append(f"message {name}: missing")
            continue
        have = {s.name for s in msg.signals}
        for sig in ("CRC", "Counter", *signals):
            if sig not in have:
                problems.append(f"message {name}: signal {sig} missing")
        problems += _check_secoc(msg, secoc)
        crc, ctr = msg.get_signal_by_name("CRC") if "CRC" in have else None, \
            msg.get_signal_by_name("Counter") if "Counter" in have else None
        if crc is not None and (crc.start, crc.length) != (0, 8):
            problems.append(f"message {name}: CRC must be bits 0..7 (profile 2), is {crc.start}|{crc.length}")
        if ctr is not None and (ctr.start, ctr.length) != (8, 4):
            problems.append(f"message {name}: Counter must be bits 8..11 (profile 2), is {ctr.start}|{ctr.length}")
        if _attr(msg, "E2E_Profile") != "P02":
            problems.append(f"message {name}: attribute E2E_Profile must be \"P02\", is {_attr(msg, 'E2E_Profile')!r}")
        raw = _attr(msg, "E2E_DataIDList", "")
        try:
            ids = tuple(int(v, 0) for v in str(raw).split(","))
        except ValueError:
            ids = ()
        if len(ids) != 16 or not all(0 <= v <= 255 for v in ids):
            problems.append(f"message {name}: attribute E2E_DataIDList must hold 16 bytes, is {raw!r}")
        max_delta = int(_attr(msg, "E2E_MaxDeltaCounter", 3) or 3)
        e2e[name] = E2eSpec(ids, max_delta)
    ids = [m.frame_id for m in db.messages]
    if len(ids) != len(set(ids)):
        problems.append(f"duplicate frame IDs: {sorted(ids)}")
    missing_nodes = [n for n in NODES if n not in {nd.name for nd in db.nodes}]
    if missing_nodes:
        problems.append(f"nodes {missing_nodes} missing")
    if problems:
        raise CanError(f"{path}: not a wmpc vehicle DBC:\n  " + "\n  ".join(problems))
    attrs = db.dbc.attributes if db.dbc is not None else {}
    rate, fd_rate = attrs.get("Baudrate"), attrs.get("BaudrateCANFD")
    return VehicleDbc(db, path, e2e, int(rate.value) if rate is not None else 500_000, secoc,
                      int(fd_rate.value) if fd_rate is not None else 2_000_000)


def _check_secoc(msg, secoc: dict) -> list[str]:
    """Problems of ``msg``'s length, frame format and SecOC attributes/trailer signals; fills ``secoc``."""
    name = msg.name
    prof_name = _attr(msg, "SecOC_Profile", "") or ""
    if not prof_name:
        if name in SECURED:
            return [f"message {name}: attribute SecOC_Profile missing (it must be authenticated: P01 or P03)"]
        if msg.length != AUTHENTIC_BYTES:
            return [f"message {name}: length {msg.length}, expected {AUTHENTIC_BYTES} (not secured)"]
        return []
    try:
        prof = secoc_profile(prof_name)
    except SecocError as exc:
        return [f"message {name}: attribute SecOC_Profile: {exc}"]
    problems = []
    did = _attr(msg, "SecOC_DataId", None)
    if not isinstance(did, int) or not 0 <= did <= 0xFFFF:
        problems.append(f"message {name}: attribute SecOC_DataId must be 0..65535, is {did!r}")
    spec = SecocSpec(prof, int(did or 0), AUTHENTIC_BYTES)
    if msg.length != spec.frame_bytes:
        problems.append(f"message {name}: length {msg.length}, expected {spec.frame_bytes} "
                        f"({AUTHENTIC_BYTES} authentic + {prof.trailer_bytes} SecOC {prof.name})")
    if msg.length > 8 and not msg.is_fd:
        problems.append(f"message {name}: {msg.length} bytes need CAN FD (attribute VFrameFormat StandardCAN_FD)")
    # the trailer: big-endian, FV (tx bits) from bit 7 of byte 8, then the MAC (cantools numbers the MSB)
    want = {"SecOC_FV": (8 * AUTHENTIC_BYTES + 7, prof.fv_tx_bits),
            "SecOC_MAC": (8 * AUTHENTIC_BYTES + 7 - prof.fv_tx_bits if prof.fv_tx_bits % 8
                          else 8 * (AUTHENTIC_BYTES + prof.fv_tx_bits // 8) + 7, prof.mac_bits)}
    have = {s.name: s for s in msg.signals}
    for sig, (start, length) in want.items():
        s = have.get(sig)
        if s is None:
            problems.append(f"message {name}: signal {sig} missing (SecOC {prof.name} trailer)")
        elif (s.start, s.length, s.byte_order) != (start, length, "big_endian"):
            problems.append(f"message {name}: signal {sig} must be {start}|{length}@0+ for SecOC {prof.name}, is "
                            f"{s.start}|{s.length} {s.byte_order}")
    if not problems:
        secoc[name] = spec
    return problems
