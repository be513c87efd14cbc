"""The CAN bus of a SIL run, from python-can configuration, and the bus-load arithmetic.

Every node opens its own ``can.Bus`` on the same channel, so the nodes see only what travels over the
bus. ``interface: virtual`` (python-can's in-process bus) is the default and what the tests use; on
Linux ``interface: socketcan, channel: vcan0`` runs the same nodes over a kernel virtual CAN device
(see ``docs/sil.md``), and any other python-can interface works by configuration. Interfaces are
imported by python-can only when a bus is opened, so no vendor driver is needed for ``virtual``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import can

from ..errors import CanError, ConfigError

#: frame bits of a classic CAN data frame with an 11-bit ID and ``n`` data bytes, before stuffing:
#: SOF 1, ID 11, RTR 1, IDE 1, r0 1, DLC 4, data 8n, CRC 15, CRC delimiter 1, ACK 2, EOF 7, IFS 3
FRAME_OVERHEAD_BITS = 47
#: bits exposed to stuffing (SOF .. CRC): 34 + 8n
STUFF_EXPOSED_BITS = 34


def frame_bits(n_bytes: int = 8, *, worst_case: bool = True) -> int:
    """Bits on the wire of one classic 11-bit-ID frame with ``n_bytes`` of data.

    ``worst_case`` adds the most stuff bits possible, ``(34 + 8 n - 1) // 4`` (Davis et al., "Controller
    Area Network (CAN) schedulability analysis", 2007): 135 bits for 8 bytes.
    """
    n = int(n_bytes)
    stuff = (STUFF_EXPOSED_BITS + 8 * n - 1) // 4 if worst_case else 0
    return FRAME_OVERHEAD_BITS + 8 * n + stuff


#: CAN FD frame with an 11-bit ID (ISO 11898-1:2015), arbitration phase at the nominal rate: SOF 1, ID 11,
#: RRS 1, IDE 1, FDF 1, res 1, BRS 1, then after the data phase CRC delimiter 1, ACK 2, EOF 7, IFS 3
FD_ARBITRATION_BITS = 17 + 13
#: data phase (at the data rate when BRS is set): ESI 1, DLC 4, the data, stuff count 4, CRC 17 (<= 16 bytes) or 21
FD_DATA_FIXED_BITS = 1 + 4 + 4


def fd_frame_bits(n_bytes: int, *, worst_case: bool = True) -> tuple[int, int]:
    """``(arbitration-phase bits, data-phase bits)`` of one CAN FD frame with an 11-bit ID and ``n_bytes`` of data.

    ``worst_case`` adds the most dynamic stuff bits, one per 4 bits from SOF to the end of the data (those of the
    first 17 bits to the arbitration phase), and the fixed stuff bits of the CRC field, one per 4 bits of stuff
    count and CRC (ISO 11898-1:2015, 10.5).
    """
    n = int(n_bytes)
    crc = 17 if n <= 16 else 21
    arb, data = FD_ARBITRATION_BITS, FD_DATA_FIXED_BITS + 8 * n + crc
    fixed = -(-(4 + crc) // 4)
    data += fixed
    if worst_case:
        dyn_arb = (17 - 1) // 4
        dyn = (17 + 5 + 8 * n - 1) // 4
        arb, data = arb + dyn_arb, data + dyn - dyn_arb
    return arb, data


def frame_time(n_bytes: int, bitrate: int, *, fd: bool = False, data_bitrate: int | None = None) -> float:
    """Worst-case time one frame occupies the bus [s]: classic (:func:`frame_bits`) or CAN FD with the data
    phase at ``data_bitrate`` (bit-rate switch; ``None``: the nominal rate)."""
    if not fd:
        return frame_bits(n_bytes) / bitrate
    arb, data = fd_frame_bits(n_bytes)
    return arb / bitrate + data / (data_bitrate or bitrate)


def bus_load(frames_per_s: dict[str, float], bitrate: int, n_bytes: int = 8, *, sizes: dict | None = None,
             data_bitrate: int | None = None) -> dict[str, float]:
    """Worst-case bus load (fraction of the bus time) of each message and their ``total``.

    Args:
        frames_per_s: message -> frames per second.
        bitrate: nominal (arbitration) bit rate [bit/s].
        n_bytes: frame length of the messages not in ``sizes`` (classic frames).
        sizes: message -> ``(n_bytes, is_fd)``.
        data_bitrate: data-phase rate of the CAN FD frames [bit/s] (``None``: the nominal rate, no switch).
    """
    sizes = sizes or {}
    out = {}
    for k, v in frames_per_s.items():
        nb, fd = sizes.get(k, (n_bytes, False))
        out[k] = v * frame_time(nb, bitrate, fd=fd, data_bitrate=data_bitrate)
    out["total"] = sum(out.values())
    return out


@dataclass(frozen=True)
class BusConfig:
    """python-can bus settings of a SIL run.

    Attributes:
        interface: python-can interface name (``virtual``, ``socketcan``, ...).
        channel: channel name (a virtual bus name, ``vcan0``, ...).
        bitrate: nominal bit rate [bit/s] (for the bus-load figures, and passed to real interfaces).
        data_bitrate: CAN FD data-phase bit rate [bit/s] of the frames with bit-rate switch (the secured ones).
        settle_s: after each node's sends, wait this long for the frames to arrive at the other nodes
            (0 for ``virtual``, where a send is delivered before it returns; a few ms for socketcan).
        options: further keyword arguments for ``can.Bus``.
    """

    interface: str = "virtual"
    channel: str = "wmpc_sil"
    bitrate: int = 500_000
    settle_s: float | None = None
    options: dict = field(default_factory=dict)
    data_bitrate: int = 2_000_000

    def __post_init__(self):
        problems = []
        if not isinstance(self.interface, str) or not self.interface:
            problems.append(f"interface={self.interface!r} must be a python-can interface name")
        elif self.interface not in can.VALID_INTERFACES:
            problems.append(f"interface={self.interface!r} is not a python-can interface; valid: "
                            f"{sorted(can.VALID_INTERFACES)}")
        if not isinstance(self.bitrate, int) or not 10_000 <= self.bitrate <= 1_000_000:
            problems.append(f"bitrate={self.bitrate!r} must be an integer in 10000..1000000 bit/s")
        low = self.bitrate if isinstance(self.bitrate, int) else 10_000
        if isinstance(self.data_bitrate, bool) or not isinstance(self.data_bitrate, int) or \
                not low <= self.data_bitrate <= 8_000_000:
            problems.append(f"data_bitrate={self.data_bitrate!r} must be an integer in bitrate..8000000 bit/s")
        if self.settle_s is not None and not 0 <= float(self.settle_s) <= 0.1:
            problems.append(f"settle_s={self.settle_s!r} must be in [0, 0.1] s")
        if not isinstance(self.options, dict):
            problems.append(f"options={self.options!r} must be a mapping")
        if problems:
            raise ConfigError("bus: " + "; ".join(problems))

    @classmethod
    def from_dict(cls, raw: dict | None, where: str = "bus") -> BusConfig:
        """Build from a mapping (``interface``, ``channel``, ``bitrate``, ``settle_s``, other keys -> options).

        Raises:
            ConfigError: not a mapping, or a bad value.
        """
        if raw is None:
            return cls()
        if not isinstance(raw, dict):
            raise ConfigError(f"{where}: expected a mapping, got {raw!r}")
        raw = dict(raw)
        kw = {k: raw.pop(k) for k in ("interface", "channel", "bitrate", "settle_s", "data_bitrate") if k in raw}
        try:
            return cls(**kw, options=raw)
        except ConfigError as exc:
            raise ConfigError(f"{where}: {exc}") from None

    @property
    def settle(self) -> float:
        if self.settle_s is not None:
            return float(self.settle_s)
        return 0.0 if self.interface == "virtual" else 0.002

    def open(self) -> can.BusABC:
        """Open one node's bus.

        Raises:
            CanError: python-can cannot open it (missing interface, no such device, ...).
        """
        kw = dict(self.options)
        kw.setdefault("receive_own_messages", False)
        if self.interface == "virtual":
            kw.setdefault("rx_queue_size", 0)
        elif self.interface == "socketcan":
            kw.setdefault("fd", True)  # the secured frames are CAN FD (the vcan device carries them)
        else:
            kw.setdefault("bitrate", self.bitrate)
        try:
            return can.Bus(interface=self.interface, channel=self.channel, **kw)
        except (can.CanError, OSError, ImportError, ValueError) as exc:
            hint = " (see docs/sil.md for setting up vcan0)" if self.interface == "socketcan" else ""
            raise CanError(f"cannot open bus {self.interface}:{self.channel}: {exc}{hint}") from exc

    def to_dict(self) -> dict:
        return {"interface": self.interface, "channel": self.channel, "bitrate": self.bitrate,
                "data_bitrate": self.data_bitrate, "settle_s": self.settle, **self.options}


def drain(bus: can.BusABC) -> list[can.Message]:
    """Every frame waiting on ``bus`` (non-blocking)."""
    out = []
    while True:
        msg = bus.recv(timeout=0.0)
        if msg is None:
            return out
        out.append(msg)
