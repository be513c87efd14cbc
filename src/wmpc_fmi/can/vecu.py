"""Virtual ECUs on the co-simulation master's bus: FMI 3.0 FMUs with an FMI-LS-BUS CAN terminal,
stepped through fmpy's ``FMU3Slave``.

The master is the importer with integrated bus simulation (the LS-BUS topology where the importer routes
the bus itself): every frame a node transmits goes, through the SIL's fault filter
(:mod:`wmpc_fmi.can.faults`), to every other node; frames pending for a node are delivered in one
``Rx_Data`` Binary, arbitrated by CAN ID (the lower ID first; a stable order within one ID). It shares
today's SIL loop (:func:`wmpc_fmi.can.loop.run_sil`), scenarios, recorder and criteria: a
:class:`FmuControllerNode` stands where the Python :class:`~wmpc_fmi.can.nodes.ControllerNode` stands,
with the same attributes the loop reads.

One cycle of an FMU node (cycle ``k``, ``t = k dt``), in the SIL's turn order:

1. Event Mode: the frames received since its last turn as CAN transmit operations in ``CAN.Rx_Data``,
   ``CAN.Rx_Clock`` ticks, ``fmi3UpdateDiscreteStates``; Step Mode;
2. ``fmi3DoStep(t, dt)``: the node runs its cycle; it returns with ``eventHandlingNeeded`` where
   ``CAN.Tx_Clock`` ticked;
3. Event Mode: ``CAN.Tx_Clock`` read (it resets) and ``CAN.Tx_Data`` read; each CAN transmit is sent on
   the bus with the node's timestamp; a Format Error the node answered with is counted and logged.
"""

from __future__ import annotations

import logging
import shutil
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import can

from ..errors import FmuError
from ..vehicle import SIM_DT
from . import lsbus
from .bus import drain
from .nodes import CmdMode, ControllerOptions, Node, NodeState, SelectState

log = logging.getLogger(__name__)

_STATUS = ("OK", "Warning", "Discard", "Error", "Fatal")
REJECT_KEYS = ("crc", "counter", "length", "hash", "range", "secoc_mac", "secoc_freshness")


def secoc_parameters(secoc, messages) -> dict:
    """The ``secoc_key_<message>`` String parameters of a node FMU: the session's keys (hex) where SecOC is on."""
    from cantools.database.can.c_source import camel_to_snake_case  # the FMU variables' names, as frames_c's

    if secoc is None or not secoc.enabled:
        return {}
    return {f"secoc_key_{camel_to_snake_case(m)}": secoc.keys.key(m).hex() for m in messages}


def arbitrate(frames: list[can.Message]) -> list[can.Message]:
    """Frames in CAN arbitration order: lower ID wins, a stable order within one ID."""
    return sorted(frames, key=lambda m: m.arbitration_id)


def to_operations(frames: list[can.Message]) -> bytes:
    """The frames as LS-BUS CAN transmit operations, back to back."""
    return b"".join(lsbus.pack_frame(m.arbitration_id, bytes(m.data), fd=m.is_fd, ide=m.is_extended_id)
                    for m in frames)


def deliver_bus(node) -> None:
    """Hand ``node``'s FMU the frames waiting on its bus, in CAN-ID order, as LS-BUS transmit operations."""
    node.fmu.deliver(to_operations(arbitrate(drain(node.bus))))


def send_operations(node, ops: list[lsbus.Operation]) -> None:
    """Put the CAN and CAN FD frames among an FMU's transmitted operations on ``node``'s bus, counted per message
    (other operations — confirms, format errors — stay between the FMU and the master)."""
    for op in ops:
        if op.op_code not in (lsbus.OpCode.CAN_TRANSMIT, lsbus.OpCode.CANFD_TRANSMIT):
            continue
        fr = lsbus.parse_frame(op)
        node.transmit(can.Message(arbitration_id=fr.id, data=fr.data, is_extended_id=fr.ide, timestamp=node.t,
                                  is_fd=fr.fd, bitrate_switch=fr.brs))
        name = node.codec.name_of(fr.id)
        if name:
            node.tx[name] += 1


class Fmu3Node:
    """One FMI 3.0 LS-BUS node FMU instance, every call through one checked choke point.

    Args:
        path: the ``.fmu``.
        name: instance name.
        parameters: variable name -> value set before initialisation (Float64, Int32 or String).

    Attributes:
        vr: variable name -> value reference. messages: the FMU's last log messages ``(status, text)``.
        format_errors: Format Error operations the FMU sent. confirms: confirm operations it sent.
        dostep_s: wall time of each ``fmi3DoStep`` [s].

    Raises:
        FmuError: the FMU cannot be loaded, has no CAN terminal, or refuses a parameter (its message).
    """

    def __init__(self, path: str | Path, name: str = "node", parameters: dict | None = None):
        from fmpy import extract, read_model_description
        from fmpy.fmi3 import FMU3Slave

        self.path = Path(path)
        try:
            md = read_model_description(str(self.path))
        except Exception as exc:  # noqa: BLE001 - fmpy raises bare exceptions for unreadable FMUs
            raise FmuError(f"{self.path}: not a readable FMU: {exc}") from exc
        if md.fmiVersion != "3.0" or md.coSimulation is None:
            raise FmuError(f"{self.path}: FMI {md.fmiVersion}; a virtual ECU is FMI 3.0 co-simulation")
        self.md = md
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.types = {v.name: v.type for v in md.modelVariables}
        missing = [n for n in ("CAN.Rx_Data", "CAN.Rx_Clock", "CAN.Tx_Data", "CAN.Tx_Clock") if n not in self.vr]
        if missing:
            raise FmuError(f"{self.path}: no CAN terminal variables {missing}")
        self.messages: list[tuple[int, str]] = []
        self.format_errors = 0
        self.confirms = 0
        self.dostep_s: list[float] = []  # wall time of each fmi3DoStep call [s]
        self._unzip = extract(str(self.path))
        self._slave = None
        try:
            self._slave = FMU3Slave(guid=md.guid, unzipDirectory=self._unzip,
                                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
            self._slave.instantiate(eventModeUsed=True, logMessage=self._on_log, loggingOn=False)
        except Exception as exc:  # noqa: BLE001 - fmpy raises bare exceptions for load/instantiate
            self.close()
            raise FmuError(f"{self.path}: cannot load/instantiate: {exc} {self._last()}") from exc
        self.dt = float(md.defaultExperiment.stepSize) if md.defaultExperiment and md.defaultExperiment.stepSize \
            else SIM_DT
        self._rx = [self.vr["CAN.Rx_Data"]]
        self._rx_clock = [self.vr["CAN.Rx_Clock"]]
        self._tx = [self.vr["CAN.Tx_Data"]]
        self._tx_clock = [self.vr["CAN.Tx_Clock"]]
        self.event_mode = False
        self._call("enterInitializationMode", startTime=0.0)
        for key, value in (parameters or {}).items():
            self.set(key, value)
        self._call("exitInitializationMode")
        self.event_mode = True  # FMI 3.0: with eventModeUsed the FMU leaves initialisation in Event Mode

    # -- the choke point
    def _on_log(self, env, status, category, message):
        text = message.decode("utf-8", "replace") if message else ""
        self.messages.append((int(status), text))
        del self.messages[:-50]
        level = logging.ERROR if status >= 3 else logging.WARNING if status >= 1 else logging.DEBUG
        log.log(level, "[%s] %s", self.path.stem, text)

    def _last(self) -> str:
        return f"(FMU says: {self.messages[-1][1]})" if self.messages else ""

    def _call(self, fn: str, *args, **kw):
        from fmpy.fmi1 import FMICallException

        try:
            return getattr(self._slave, fn)(*args, **kw)
        except FMICallException as exc:
            st = _STATUS[exc.status] if 0 <= exc.status < len(_STATUS) else str(exc.status)
            raise FmuError(f"{self.path.name}: {exc.function} returned fmi3{st} {self._last()}") from None

    # -- values
    def set(self, name: str, value) -> None:
        """Set a parameter or input by name (Float64, Int32, String)."""
        if name not in self.vr:
            raise FmuError(f"{self.path.name}: no variable {name!r}")
        t = self.types[name]
        setter = {"Float64": "setFloat64", "Int32": "setInt32", "String": "setString"}.get(t)
        if setter is None:
            raise FmuError(f"{self.path.name}: {name} is {t}; set Float64, Int32 or String")
        self._call(setter, [self.vr[name]], [value])

    def get(self, names: list[str]) -> list:
        """Values of ``names`` (one fmpy call per type)."""
        out = {}
        by_type: dict[str, list[str]] = {}
        for n in names:
            by_type.setdefault(self.types[n], []).append(n)
        for t, group in by_type.items():
            vals = self._call(f"get{t}", [self.vr[n] for n in group])
            out.update(zip(group, vals))
        return [out[n] for n in names]

    # -- one cycle
    def deliver(self, operations: bytes) -> None:
        """Event Mode: hand ``operations`` to the node (``CAN.Rx_Data`` and a tick of ``CAN.Rx_Clock``)."""
        if not self.event_mode:
            self._call("enterEventMode")
            self.event_mode = True
        if operations:
            self._call("setBinary", self._rx, [operations])
            self._call("setClock", self._rx_clock, [True])
            self._call("updateDiscreteStates")

    def step(self, t: float) -> list[lsbus.Operation]:
        """Step Mode from ``t`` for one step; the operations the node sent (its Tx clock ticked)."""
        if self.event_mode:
            self._call("enterStepMode")
            self.event_mode = False
        t0 = time.perf_counter()
        event, terminate, _, _ = self._call("doStep", t, self.dt)
        self.dostep_s.append(time.perf_counter() - t0)
        if not event:
            return []
        self._call("enterEventMode")
        self.event_mode = True
        return self.read_tx()

    def read_tx(self) -> list[lsbus.Operation]:
        """Event Mode: the operations of ``CAN.Tx_Data`` if ``CAN.Tx_Clock`` ticked (reading it resets it)."""
        if not self._call("getClock", self._tx_clock)[0]:
            return []
        raw = self._call("getBinary", self._tx)[0] or b""
        ops = list(lsbus.read_operations(raw))
        for op in ops:
            if op.op_code == lsbus.OpCode.FORMAT_ERROR:
                self.format_errors += 1
                log.warning("%s answered with an LS-BUS Format Error (%d bytes of the faulty operation)",
                            self.path.stem, len(lsbus.parse_format_error(op)))
            elif op.op_code == lsbus.OpCode.CONFIRM:
                self.confirms += 1
        return ops

    def close(self) -> None:
        if self._slave is not None:
            try:
                self._slave.terminate()
            except Exception:  # noqa: BLE001 - terminating a broken instance
                pass
            try:
                self._slave.freeInstance()
            except Exception:  # noqa: BLE001
                pass
            self._slave = None
        if getattr(self, "_unzip", None):
            shutil.rmtree(self._unzip, ignore_errors=True)
            self._unzip = None


@dataclass(frozen=True)
class FmuStepRecord:
    """What the loop reads of a controller step (the fields of :class:`~wmpc_fmi.mpc.controller.StepRecord`)."""

    cmd: np.ndarray
    status: object
    qp_iter: int
    solve_ms: float
    s: float
    lat_dev: float
    vel_dev: float
    v_ref: float
    ref_end: bool
    near_index: int


class _ActiveSet:
    """``node.ctrl.active_set`` as the loop reads it."""

    def __init__(self, node):
        self._node = node

    @property
    def active_set(self) -> int:
        return self._node.active_set


OUTPUTS = ("accel_cmd", "steer_rate_cmd", "step_status", "qp_iter", "solve_time_ms", "path_s", "lat_dev", "vel_dev",
           "v_ref", "ref_end", "near_index", "active_set", "node_state", "select_state", "cmd_mode", "safe_stop",
           "safe_stop_cycle", "rejected_crc", "rejected_counter", "rejected_length", "rejected_hash",
           "rejected_range", "rejected_secoc_mac", "rejected_secoc_freshness", "fallbacks", "selections", "extrapolated_cycles", "stale_cycles",
           *(f"x_seen.{k}" for k in ("x", "y", "psi", "v_lon", "v_lat", "r", "delta", "a")))


class FmuControllerNode(Node):
    """The motion-control ECU as the controller vECU FMU (``wmpc export controller-fmu``) on the master's bus.

    Args:
        bus: this node's bus (python-can; the master drains it for the FMU each cycle).
        codec: the DBC codec (frame names for the counters).
        fmu: the controller FMU.
        reference_file: the scenario's reference as ``s,x,y,psi,v`` CSV (the FMU's ``reference_file``).
        options: fault handling, set as the FMU's parameters.
        dt: cycle time [s].
        secoc: the run's :class:`~wmpc_fmi.can.secoc.SecocSession`: with SecOC on, its keys of ActuatorCmd and
            WeightSelect become the FMU's ``secoc_key_*`` parameters (the FMU authenticates and verifies itself);
            ``None`` or off: the parameters stay empty (SecOC off in the FMU, unsafe).

    Attributes:
        as :class:`~wmpc_fmi.can.nodes.ControllerNode` (``record``, ``rejected``, ``fallbacks``, ...), read
        from the FMU's outputs after each step.
    """

    name = "NMPC_ECU"

    def __init__(self, bus, codec, fmu: str | Path, reference_file: str | Path,
                 options: ControllerOptions | None = None, dt: float = SIM_DT, secoc=None):
        super().__init__(bus, codec)
        self.options = options or ControllerOptions()
        self.dt = float(dt)
        o = self.options
        self.fmu = Fmu3Node(fmu, "NMPC_ECU", {
            "select_timeout_s": o.select_timeout_s, "select_overdue_s": o.select_overdue_s,
            "stale_max_s": o.stale_max_s, "safe_stop_decel": o.safe_stop_decel,
            "reference_file": str(Path(reference_file).resolve()),
            **secoc_parameters(secoc, ("ActuatorCmd", "WeightSelect"))})
        if abs(self.fmu.dt - self.dt) > 1e-12:
            raise FmuError(f"{fmu}: step size {self.fmu.dt} s, the loop runs {self.dt} s")
        self.hash32 = int(self.fmu.get(["catalog_hash32"])[0])
        self.n_sets = int(self.fmu.get(["n_sets"])[0])
        self.ctrl = _ActiveSet(self)
        self.n_steps = 0
        self._set_outputs({})

    def reset(self) -> None:
        """Nothing to do: the FMU starts in its initial state (a second run needs a new node)."""

    def _set_outputs(self, v: dict) -> None:
        from ..mpc.controller import StepStatus

        g = v.get
        self.cmd = np.array([g("accel_cmd", 0.0), g("steer_rate_cmd", 0.0)])
        self.active_set = int(g("active_set", 0))
        self.node_state = NodeState(int(g("node_state", NodeState.NO_STATE)))
        self.select_state = SelectState(int(g("select_state", SelectState.DEFAULT)))
        self.cmd_mode = CmdMode(int(g("cmd_mode", CmdMode.NMPC)))
        self.safe_stop = bool(g("safe_stop", False))
        sc = int(g("safe_stop_cycle", -1))
        self.safe_stop_cycle = sc if sc >= 0 else None
        self.rejected = Counter({k: int(g(f"rejected_{k}", 0)) for k in REJECT_KEYS if int(g(f"rejected_{k}", 0))})
        self.fallbacks = int(g("fallbacks", 0))
        self.selections = int(g("selections", 0))
        self.extrapolated = int(g("extrapolated_cycles", 0))
        self.stale_cycles = int(g("stale_cycles", 255))
        st = int(g("step_status", -1))
        if st < 0:
            self.record, self.x_seen = None, None
            return
        self.x_seen = np.array([g(f"x_seen.{k}") for k in ("x", "y", "psi", "v_lon", "v_lat", "r", "delta", "a")])
        self.record = FmuStepRecord(self.cmd.copy(), StepStatus(st), int(g("qp_iter")), float(g("solve_time_ms")),
                                    float(g("path_s")), float(g("lat_dev")), float(g("vel_dev")), float(g("v_ref")),
                                    bool(g("ref_end")), int(g("near_index")))

    def step(self, k: int) -> None:
        """One cycle: deliver what arrived, step the FMU, send what it transmitted, read its diagnostics."""
        deliver_bus(self)
        send_operations(self, self.fmu.step(k * self.dt))
        self._set_outputs(dict(zip(OUTPUTS, self.fmu.get(list(OUTPUTS)))))
        self.n_steps += self.record is not None

    def timing(self) -> dict:
        """Step-time statistics of the NMPC inside the FMU (as ``ExportedController.timing``) and the median wall
        time of the node's ``fmi3DoStep`` through fmpy."""
        mx, total = self.fmu.get(["solve_time_max_ms", "solve_time_total_ms"])
        n = self.n_steps
        d = self.fmu.dostep_s
        return {"n_steps": n, "last_ms": self.record.solve_ms if self.record else 0.0, "max_ms": float(mx),
                "mean_ms": float(total) / n if n else 0.0,
                "dostep_median_ms": float(np.median(d)) * 1e3 if d else None}

    def close(self) -> None:
        self.fmu.close()
        super().close()


#: the CAN plant FMU's variables (``fmus/variables.yaml`` names, as the FMI 2.0 plant)
PLANT_STATES = ("x", "y", "psi", "v_lon", "v_lat", "r", "delta")
PLANT_INITIAL = ("x0", "y0", "psi0", "v0", "v_lat0", "r0", "delta0")
PLANT_RECEIVED = ("a_req", "delta_dot")  # the newest valid ActuatorCmd
PLANT_APPLIED = ("a_applied", "delta_dot_applied")  # the command the plant got, after the FMU's delay and lag
PLANT_COUNTERS = ("cmd_missing", "rejected_crc", "rejected_counter", "rejected_length", "rejected_secoc_mac",
                  "rejected_secoc_freshness")


def perturbation_parameters(p) -> dict:
    """``{FMU parameter name: value}`` of a perturbation for the plant FMUs (SI names of ``fmus/variables.yaml``):
    the perturbed vehicle's ``mu_f, mu_r, m, I_z`` and the delay, lag and noise parameters (``a_applied0`` 0)."""
    from ..export.fmu import fmu_spec
    from ..vehicle import PLANT_PARAM_NAMES, load_vehicle_params, param_vector

    spec = fmu_spec()
    P = dict(zip(PLANT_PARAM_NAMES, param_vector(p.vehicle(load_vehicle_params()))))
    out = {v.name: float(P[v.key]) for v in spec.variables
           if v.group == "parameters" and v.key in ("mu_f", "mu_r", "m", "I_z")}
    pv = p.fmu_parameters(0.0)
    out.update({v.name: float(pv[v.key]) for v in spec.variables if v.group == "perturbation"})
    return out


class FmuPlantNode(Node):
    """The vehicle as the CAN plant FMU (``VehiclePlantCan.fmu``, FMI 3.0) on the master's bus, in the place of
    :class:`~wmpc_fmi.can.nodes.PlantNode` (same attributes for the loop).

    The FMU sends its state frames at the end of each step (and at its initial event); the master puts them on
    the bus at the start of the next cycle (:meth:`send_state`), as the plant node sends the state it reached.

    Args:
        bus: this node's bus. codec: the DBC codec. fmu: the CAN plant FMU.
        perturb: a :class:`~wmpc_fmi.sim.perturb.Perturbation` set into the FMU's parameters at every reset
            (friction and mass into ``mu_f, mu_r, m, I_z``; delay, lag and noise into its perturbation parameters),
            or ``None``.
    """

    name = "PLANT"

    def __init__(self, bus, codec, fmu: str | Path, secoc=None, perturb=None):
        super().__init__(bus, codec)
        self.path = Path(fmu)
        self._secoc = secoc_parameters(secoc, ("ActuatorCmd",))
        self._perturb = perturbation_parameters(perturb) if perturb is not None else {}
        self.fmu: Fmu3Node | None = None
        self.x = np.zeros(7)
        self.cmd = np.zeros(2)
        self.cmd_missing = 0
        self.rejected = Counter()
        self._pending: list[lsbus.Operation] = []

    def reset(self, x0) -> None:
        """A fresh instance at state ``x0`` ``(7,)`` (its initial-state parameters); its initial event's frames wait."""
        if self.fmu is not None:
            self.fmu.close()
        x0 = np.asarray(x0, float).reshape(7)
        self.fmu = Fmu3Node(self.path, "PLANT", {**self._perturb, **dict(zip(PLANT_INITIAL, map(float, x0))),
                                                  **self._secoc})
        self._pending = self.fmu.read_tx()
        self.x = np.asarray(self.fmu.get(list(PLANT_STATES)), float)

    def send_state(self, k: int) -> None:
        """Put the frames the FMU sent at the end of its last step on the bus."""
        send_operations(self, self._pending)
        self._pending = []

    def step(self, k: int) -> np.ndarray:
        """Deliver the cycle's frames, step the FMU; returns the command it applied."""
        deliver_bus(self)
        self._pending = self.fmu.step(k * self.fmu.dt)
        vals = self.fmu.get([*PLANT_STATES, *PLANT_RECEIVED, *PLANT_APPLIED, *PLANT_COUNTERS])
        self.x = np.asarray(vals[:7], float)
        self.cmd = np.asarray(vals[7:9], float)
        applied = np.asarray(vals[9:11], float)
        self.cmd_missing = int(vals[11])
        self.rejected = Counter({k: int(v) for k, v in zip(("crc", "counter", "length", "secoc_mac", "secoc_freshness"),
                                                           vals[12:]) if v})
        return applied

    def close(self) -> None:
        if self.fmu is not None:
            self.fmu.close()
            self.fmu = None
        super().close()
