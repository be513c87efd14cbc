"""The weight-selection ECU as the policy vECU FMU (``wmpc export policy-fmu``) on the master's bus.

:class:`FmuPolicyNode` stands where the Python :class:`~wmpc_fmi.can.nodes.PolicyNode` stands in
:func:`wmpc_fmi.can.loop.run_sil` (``policy_fmu=``), with the attributes the loop and its summary read
(``decisions``, ``refused``, ``held``, ``rejected``, ``hash32``); one cycle as the other FMU nodes
(:mod:`wmpc_fmi.can.vecu`): the frames received since its last turn go in as CAN transmit operations in Event
Mode, one ``fmi3DoStep``, and the ``WeightSelect`` it transmitted goes on the bus.
"""

from __future__ import annotations

import hashlib
from collections import Counter
from pathlib import Path

import numpy as np

from ..errors import ConfigError, FmuError
from ..vehicle import SIM_DT
from .nodes import Node
from .vecu import Fmu3Node, deliver_bus, secoc_parameters, send_operations

#: the rejected-frame counters of the policy FMU (``rejected_<reason>``)
REJECT_KEYS = ("crc", "counter", "length")
#: the columns of the policy's copy of the reference
REFERENCE_COLUMNS = ("s", "x", "y", "v", "yaw_rate")


def write_policy_reference_csv(path: str | Path, ref) -> Path:
    """The policy's copy of the reference: ``s,x,y,v,yaw_rate`` rows (``%.17g``: the same doubles) after a
    ``# reference NAME: closed=C length=L`` line (what the policy package's ``wmpc_csv.c`` reads)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    table = np.column_stack([ref.s, ref.x, ref.y, ref.v, ref.yaw_rate])
    header = (f"# reference {ref.name}: closed={int(ref.closed)} length={float(ref.length)!r}\n"
              + ",".join(REFERENCE_COLUMNS))
    np.savetxt(path, table, delimiter=",", fmt="%.17g", header=header, comments="")
    return path


class FmuPolicyNode(Node):
    """The policy ECU as an FMU.

    Args:
        bus: this node's bus (python-can; drained for the FMU each cycle).
        codec: the DBC codec (frame names for the counters).
        fmu: the policy FMU.
        reference_file: the scenario's reference as the policy's ``s,x,y,v,yaw_rate`` CSV
            (:func:`wmpc_fmi.export.policy_obs.write_reference_csv`), the FMU's ``reference_file``.
        dt: cycle time [s].
        secoc: the run's :class:`~wmpc_fmi.can.secoc.SecocSession`: with SecOC on, its WeightSelect key becomes the
            FMU's ``secoc_key_weight_select`` (the FMU authenticates its selections); ``None`` or off: unauthenticated.

    Raises:
        FmuError: the FMU cannot be loaded, refuses the reference, or runs another step size.
    """

    name = "POLICY_ECU"

    def __init__(self, bus, codec, fmu: str | Path, reference_file: str | Path, dt: float = SIM_DT, secoc=None):
        super().__init__(bus, codec)
        self.dt = float(dt)
        self.fmu = Fmu3Node(fmu, "POLICY_ECU", {"reference_file": str(Path(reference_file).resolve()),
                                                **secoc_parameters(secoc, ("WeightSelect",))})
        if abs(self.fmu.dt - self.dt) > 1e-12:
            raise FmuError(f"{fmu}: step size {self.fmu.dt} s, the loop runs {self.dt} s")
        self.hash32 = int(self.fmu.get(["catalog_hash32"])[0])
        self.n_sets = int(self.fmu.get(["n_sets"])[0])
        self.onnx_sha256 = str(self.fmu.get(["onnx_sha256"])[0])
        self.decisions: list[tuple[float, int]] = []
        self.held: list[tuple[float, int | None]] = []
        self.refused = 0
        self.rejected = Counter()

    def check_policy(self, onnx: str | Path | None, hash32: int) -> None:
        """Raise :class:`ConfigError` unless the FMU was built from ``onnx`` (its SHA-256) for catalog ``hash32``."""
        if self.hash32 != int(hash32):
            raise ConfigError(f"{self.fmu.path}: catalog hash 0x{self.hash32:08x}, the policy's is 0x{int(hash32):08x}")
        if onnx is not None and hashlib.sha256(Path(onnx).read_bytes()).hexdigest() != self.onnx_sha256:
            raise ConfigError(f"{self.fmu.path}: built from another ONNX than {onnx} (SHA-256 "
                              f"{self.onnx_sha256[:12]}…); build it with wmpc export policy-fmu --policy {onnx}")

    def reset(self) -> None:
        """Nothing to do: the FMU starts in its initial state (a second run needs a new node)."""

    def step(self, k: int) -> None:
        """One cycle: deliver what arrived, step the FMU, send what it transmitted, read its counters."""
        deliver_bus(self)
        send_operations(self, self.fmu.step(k * self.dt))
        n, refused, idx, *rej = self.fmu.get(["decisions", "refused", "set_index",
                                              *(f"rejected_{r}" for r in REJECT_KEYS)])
        if int(n) > len(self.decisions):
            self.decisions.append((self.t, int(idx)))
        if int(refused) > self.refused:
            self.refused = int(refused)
            self.held.append((self.t, int(idx) if int(idx) >= 0 else None))
        self.rejected = Counter({r: int(v) for r, v in zip(REJECT_KEYS, rej) if int(v)})

    def close(self) -> None:
        self.fmu.close()
        super().close()
