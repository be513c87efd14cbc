"""The SIL nodes. Each owns a ``can.Bus`` and knows only what arrives on it, decoded with the DBC.

- :class:`PlantNode` (``PLANT``): the plant FMU stepped by fmpy; sends the vehicle state every cycle
  and applies the last valid actuator command.
- :class:`ControllerNode` (``NMPC_ECU``): the exported C NMPC (catalog table compiled in) fed with the
  state it decodes; the reference comes from the :class:`Planner`. It checks every frame (E2E CRC and
  counter, catalog hash, set index), holds the last valid weight set up to a timeout and then falls back
  to the catalog's default set, extrapolates a stale state up to a bound and then commands a safe stop.
- :class:`PolicyNode` (``POLICY_ECU``): the policy (``policy.onnx`` in onnxruntime) picks a set every
  switching time from an observation built from the bus (speed, position, the controller's reported
  deviations) and the planner's reference, with :mod:`wmpc_fmi.rl.observation`. When the policy refuses
  an observation (not finite), it holds its last decision and counts the refusal.

A node never calls another node; the loop (:mod:`wmpc_fmi.can.loop`) only tells each node when its
turn in the cycle has come.
"""

from __future__ import annotations

import logging
import math
from collections import Counter
from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from ..errors import ConfigError, ParameterError
from ..mpc.controller import StepRecord, StepStatus
from ..mpc.profile import MovingAverageEstimator
from ..vehicle import SIM_DT, load_vehicle_params
from .bus import drain
from .codec import REASON, Codec, E2eReceiver
from .dbc import STATE_MESSAGES

log = logging.getLogger(__name__)


class NodeState(IntEnum):
    """``NmpcDiag.NodeState``."""

    NORMAL = 0
    EXTRAPOLATING = 1
    SAFE_STOP = 2
    NO_STATE = 3


class SelectState(IntEnum):
    """``NmpcDiag.SelectState``."""

    DEFAULT = 0  # no valid selection received yet: the default set drives
    VALID = 1
    HOLD = 2  # the selection is overdue; the last valid set stays
    FALLBACK = 3  # no valid selection within the timeout: back on the default set


class CmdMode(IntEnum):
    """``ActuatorCmd.CmdMode``."""

    NMPC = 0
    FALLBACK_PLAN = 1
    SAFE_STOP = 2


@dataclass(frozen=True)
class ControllerOptions:
    """Fault handling of the controller node.

    Attributes:
        select_timeout_s: without a valid ``WeightSelect`` for this long the node falls back to the
            catalog's default set (held until then; default: two switching times and 0.2 s).
        select_overdue_s: a selection older than this is reported as HOLD (default: one switching
            time and 0.1 s).
        stale_max_s: a state whose newest fresh frame is older than this ends extrapolation: the node
            latches a safe stop (0.2 s = 10 cycles).
        safe_stop_decel: deceleration of the safe stop [m/s^2], reached at the vehicle's jerk limit.
    """

    select_timeout_s: float = 3.4
    select_overdue_s: float = 1.7
    stale_max_s: float = 0.2
    safe_stop_decel: float = 3.0

    def __post_init__(self):
        problems = [f"{k}={getattr(self, k)!r} must be a number > 0" for k in
                    ("select_timeout_s", "select_overdue_s", "stale_max_s", "safe_stop_decel")
                    if not (isinstance(getattr(self, k), (int, float)) and not isinstance(getattr(self, k), bool)
                            and math.isfinite(getattr(self, k)) and getattr(self, k) > 0)]
        if not problems and self.select_overdue_s > self.select_timeout_s:
            problems.append(f"select_overdue_s={self.select_overdue_s} must be <= select_timeout_s="
                            f"{self.select_timeout_s}")
        if problems:
            raise ConfigError("controller: " + "; ".join(problems))


def wrap_angle(a: float) -> float:
    """``a`` wrapped to [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def extrapolate(x: np.ndarray, a: float, delta_dot: float, dt: float, delta_max: float,
                resistance: float = 0.0) -> np.ndarray:
    """Plant state ``(7,)`` one step ``dt`` ahead on the kinematics of the single-track model.

    Position follows the body velocities and the heading the yaw rate; ``v_lon`` integrates the last
    acceleration command less ``resistance`` (the drag and rolling deceleration at this speed,
    :meth:`~wmpc_fmi.vehicle.params.Chassis.resistance_decel`) and ``delta`` the last steering-rate command;
    ``v_lat`` and ``r`` are held.
    """
    px, py, psi, v, vy, r, d = x
    c, s = math.cos(psi), math.sin(psi)
    return np.array([px + (v * c - vy * s) * dt, py + (v * s + vy * c) * dt, psi + r * dt,
                     max(v + (a - resistance) * dt, 0.0), vy, r, min(max(d + delta_dot * dt, -delta_max), delta_max)])


def _rms(values) -> float:
    return float(np.sqrt(np.mean(np.square(values)))) if len(values) else 0.0


class Planner:
    """The planner emulator: holds the reference trajectory the controller tracks and the policy previews.

    On a car the trajectory comes from the planning stack over a higher-bandwidth link, not over this
    CAN bus; here both ECUs read it from this object.
    """

    def __init__(self, ref):
        self.reference = ref


class Node:
    """Base of the nodes: a bus, the codec, per-message transmit counters and the SecOC provisioning.

    ``secoc`` (a :class:`~wmpc_fmi.can.secoc.SecocSession`, ``None``: SecOC off) authenticates the secured
    messages this node sends and gives its receivers of secured messages their verifier.
    """

    name = "NODE"

    def __init__(self, bus, codec: Codec, secoc=None):
        self.bus, self.codec = bus, codec
        self.secoc = secoc
        self._counter = Counter()
        self.tx = Counter()
        self.transmit = bus.send  # the loop may put a fault filter in between
        self.on_accept = None  # the loop's tap: called with (message name, can.Message, cycle) for accepted frames
        self.t = 0.0

    def receiver(self, message: str, **kw) -> E2eReceiver:
        """The E2E (and, for a secured message with SecOC on, SecOC) receiver of one stream."""
        sec = self.secoc.receiver(self.name, message) if self.secoc is not None else None
        return E2eReceiver(self.codec, message, secoc=sec, **kw)

    def send(self, message: str, signals: dict) -> None:
        c = self._counter[message]
        self._counter[message] = (c + 1) & 0xF
        sec = self.secoc.sender(message) if self.secoc is not None else None
        self.transmit(self.codec.encode(message, signals, c, timestamp=self.t, secoc=sec))
        self.tx[message] += 1

    def valid_frames(self, k: int):
        """The frames received since the last cycle that pass their E2E check, as ``(message, signals)``.

        ``self.rx`` maps the message names this node listens to onto their receivers; other messages are
        ignored, and frames that fail the check are counted in ``self.rejected`` by reason.
        """
        for msg in drain(self.bus):
            name = self.codec.name_of(msg.arbitration_id)
            if name not in self.rx:
                continue
            fr = self.rx[name].check(msg, k)
            if not fr.status.ok:
                self.rejected[REASON[fr.status]] += 1
                continue
            if self.on_accept is not None:
                self.on_accept(name, msg, k)
            yield name, fr.signals

    def close(self) -> None:
        self.bus.shutdown()


class PlantNode(Node):
    """The vehicle: the plant FMU behind the bus.

    Sends ``VehPosition``, ``VehMotion`` and ``VehDynamics`` (one counter value per cycle) and steps the
    plant with the newest valid ``ActuatorCmd``; without one in a cycle it holds the last command
    (counted in :attr:`cmd_missing`). Without a valid command for more than ``cmd_timeout_s`` the actuators
    take their own safe state (the actuator ECUs' reaction, ``docs/sil.md``): the acceleration ramps at the
    jerk limit to ``-stop_decel`` and on to standstill, the steering angle is held (steering rate 0), until a
    valid command arrives again; the first time is :attr:`cmd_timeout_cycle`, the cycles in
    :attr:`cmd_fallback_cycles`.

    The state it sends is the vehicle's state estimate: under a loop profile with state estimation (the
    paper's), the moving average of the plant states after each step, as a car's estimator lags; else
    the plant state itself. A :class:`~wmpc_fmi.sim.perturb.PerturbedPlant` adds its measurement noise to each
    state before the estimate (the same rows, in the same order, as the closed loop's; where the plant FMU applies
    the perturbation itself, its measured states, with its own noise), and its actuators decide the command the
    plant gets (what :meth:`step` returns).

    Args:
        bus: this node's bus.
        codec: the DBC codec.
        plant: an :class:`~wmpc_fmi.sim.fmu_plant.FmuPlant` (or any plant with reset/step).
        estimator_windows: moving-average windows of the 7 plant states (``None``: the exact state).
        secoc: SecOC provisioning (``None``: off).
        cmd_timeout_s: hold the last valid command this long, then the actuators' safe state [s].
        stop_decel: deceleration of the actuators' safe state [m/s^2].
        dt: cycle time [s].
    """

    name = "PLANT"

    def __init__(self, bus, codec: Codec, plant, estimator_windows=None, secoc=None, *, cmd_timeout_s: float = 0.1,
                 stop_decel: float = 3.0, dt: float = SIM_DT):
        super().__init__(bus, codec, secoc)
        self.plant = plant
        self.estimator = MovingAverageEstimator(estimator_windows) if estimator_windows is not None else None
        self.xs = np.zeros(7)
        self.rx = self.receiver("ActuatorCmd")
        self.cmd = np.zeros(2)
        self.cmd_missing = 0
        self.rejected = Counter()
        self.x = np.zeros(7)
        self.dt = float(dt)
        self.cmd_timeout = max(1, int(round(cmd_timeout_s / self.dt)))
        self.stop_decel = float(stop_decel)
        self.jerk_min = float(load_vehicle_params().limits.jerk_min)
        self.cmd_age = 0
        self.cmd_timeout_cycle: int | None = None
        self.cmd_fallback_cycles = 0

    def reset(self, x0) -> None:
        self.plant.reset(np.asarray(x0, float))
        self.x = np.asarray(self.plant.x, float).copy()
        self.xs = self.estimator.reset(self.x) if self.estimator is not None else self.x
        self._noise = getattr(self.plant, "noise", None)
        self._measures = bool(getattr(self.plant, "measures", False))  # the plant FMU's own noise
        self._pending = self._noise.draw(1)[0, :7] if self._noise is not None and self.estimator is None else None
        if self._pending is not None:  # without an estimator the first state sent is measured too
            self.xs = self.x + self._pending
        elif self._measures and self.estimator is None:
            self.xs = self.plant.seen(0.0)[:7]
        self.cmd[:] = 0.0
        self.rx.reset()
        self.cmd_age = 0
        self.cmd_timeout_cycle = None
        self.cmd_fallback_cycles = 0

    def send_state(self, k: int) -> None:
        x = self.xs
        derived = getattr(self.plant, "derived", None)
        a_lat = float(derived[1]) if derived is not None and np.isfinite(derived[1]) else float(x[3] * x[5])
        self.send("VehPosition", {"PosX": x[0], "PosY": x[1]})
        self.send("VehMotion", {"Yaw": wrap_angle(float(x[2])), "VLon": x[3], "VLat": x[4]})
        self.send("VehDynamics", {"YawRate": x[5], "SteerAngle": x[6], "AccLat": a_lat})

    def step(self, k: int) -> np.ndarray:
        """Apply the newest valid command received and advance the plant one step; returns the applied command."""
        got = False
        for msg in drain(self.bus):
            if self.codec.name_of(msg.arbitration_id) != "ActuatorCmd":
                continue
            fr = self.rx.check(msg, k)
            if not fr.status.ok:
                self.rejected[REASON[fr.status]] += 1
                continue
            if self.on_accept is not None:
                self.on_accept("ActuatorCmd", msg, k)
            self.cmd[:] = (fr.signals["AccelReq"], fr.signals["SteerRateReq"])
            got = True
        if not got:
            self.cmd_missing += 1
            self.cmd_age += 1
            if self.cmd_age > self.cmd_timeout:  # the actuators' safe state
                if self.cmd_timeout_cycle is None:
                    self.cmd_timeout_cycle = k
                    log.warning("cycle %d: no valid ActuatorCmd for %d cycles; actuators brake, steering held",
                                k, self.cmd_age)
                self.cmd_fallback_cycles += 1
                a = max(float(self.cmd[0]) + self.jerk_min * self.dt, -self.stop_decel)
                self.cmd[:] = (0.0 if self.x[3] <= 0.1 else a, 0.0)
        else:
            self.cmd_age = 0
        applied = self.cmd.copy()
        self.x = np.asarray(self.plant.step(applied), float).copy()
        applied = np.asarray(getattr(self.plant, "applied", applied), float).copy()
        seen = self.x
        if self._noise is not None:
            seen = self.x + self._noise.draw(1)[0, :7]
        elif self._measures:
            seen = self.plant.seen(0.0)[:7]
        self.xs = self.estimator.update(seen) if self.estimator is not None else seen
        return applied


class ControllerNode(Node):
    """The motion-control ECU: the exported NMPC behind the bus (see the module docstring).

    Args:
        bus: this node's bus.
        codec: the DBC codec.
        controller: an :class:`~wmpc_fmi.export.controller.ExportedController` (catalog compiled in).
        planner: holds the reference.
        options: fault handling.
        dt: cycle time [s].
        secoc: SecOC provisioning (``None``: off).

    Attributes:
        rejected: rejected frames by reason (``crc``, ``counter``, ``length``, ``secoc_mac``,
            ``secoc_freshness``, ``hash``, ``range``).
        fallbacks: times the node fell back to the default set.
        safe_stop: the safe stop is latched.
        extrapolated: cycles driven on an extrapolated (partly stale) state.
        selections: valid selections applied.
    """

    name = "NMPC_ECU"

    def __init__(self, bus, codec: Codec, controller, planner: Planner, options: ControllerOptions | None = None,
                 dt: float = SIM_DT, secoc=None):
        super().__init__(bus, codec, secoc)
        self.ctrl = controller
        # the NMPC's acceleration state: the commanded acceleration, averaged as the loop profile says
        prof = getattr(controller, "profile", None)
        w = getattr(prof, "estimator_windows", None)
        self._a_est = MovingAverageEstimator(w[7:]) if w is not None else None
        self.planner = planner
        self.options = options or ControllerOptions()
        self.dt = float(dt)
        veh = getattr(controller, "spec", None)
        veh = getattr(veh, "vehicle", None) or load_vehicle_params()
        self.delta_max = float(veh.limits.delta_max)
        self.chassis = veh.chassis
        self.jerk_min = float(veh.limits.jerk_min)
        self.rx = {m: self.receiver(m) for m in STATE_MESSAGES}
        self.rx["WeightSelect"] = self.receiver("WeightSelect", cyclic=False, resync_cycles=10 ** 9)
        self.stale_max = max(1, int(round(self.options.stale_max_s / self.dt)))
        self.timeout = int(round(self.options.select_timeout_s / self.dt))
        self.overdue = int(round(self.options.select_overdue_s / self.dt))
        controller.set_reference(planner.reference)
        self.reset()

    def reset(self) -> None:
        self.ctrl.reset()
        self.ctrl.select(self.ctrl.default_set)
        for r in self.rx.values():
            r.reset()
        self.xhat: np.ndarray | None = None
        self._parts: dict = {}
        self.age = dict.fromkeys(STATE_MESSAGES, 0)
        self.a = 0.0
        self.a_seen = 0.0
        self.x_seen: np.ndarray | None = None
        if self._a_est is not None:
            self._a_est.reset([0.0])
        self.cmd = np.zeros(2)
        self.rejected = Counter()
        self.fallbacks = 0
        self.selections = 0
        self.safe_stop = False
        self.safe_stop_cycle: int | None = None
        self.extrapolated = 0
        self.select_state = SelectState.DEFAULT
        self.last_select: int | None = None
        self.node_state = NodeState.NO_STATE
        self.record: StepRecord | None = None
        self.cmd_mode = CmdMode.NMPC

    @property
    def stale_cycles(self) -> int:
        return max(self.age.values()) if self.xhat is not None else 255

    # -- 1. inputs
    def _receive(self, k: int) -> dict:
        fresh = {}
        for name, signals in self.valid_frames(k):
            if name == "WeightSelect":
                self._on_select(signals, k)
            else:
                fresh[name] = signals
        return fresh

    def _on_select(self, sig: dict, k: int) -> None:
        if int(sig["CatalogHash"]) != self.ctrl.hash32:
            self.rejected["hash"] += 1
            log.debug("WeightSelect: catalog hash 0x%08x, controller has 0x%08x", int(sig["CatalogHash"]),
                      self.ctrl.hash32)
            return
        idx = int(sig["SetIndex"])
        if not 0 <= idx < self.ctrl.n_sets:
            self.rejected["range"] += 1
            return
        try:
            self.ctrl.select(idx)
        except ParameterError:
            self.rejected["range"] += 1
            return
        self.selections += 1
        self.last_select = k
        self.select_state = SelectState.VALID

    def _update_selection(self, k: int) -> None:
        if self.last_select is None or self.select_state == SelectState.FALLBACK:
            return
        age = k - self.last_select
        if age > self.timeout:
            self.ctrl.select(self.ctrl.default_set)
            self.select_state = SelectState.FALLBACK
            self.fallbacks += 1
            log.info("cycle %d: no valid weight selection for %.2f s; default set %d", k, age * self.dt,
                     self.ctrl.default_set)
        elif age > self.overdue:
            self.select_state = SelectState.HOLD

    def _update_state(self, fresh: dict) -> None:
        if self.xhat is None:  # the first state needs each of the three frames once
            self._parts.update(fresh)
            if len(self._parts) < len(STATE_MESSAGES):
                return
            p = self._parts
            x = np.array([p["VehPosition"]["PosX"], p["VehPosition"]["PosY"], p["VehMotion"]["Yaw"],
                          p["VehMotion"]["VLon"], p["VehMotion"]["VLat"], p["VehDynamics"]["YawRate"],
                          p["VehDynamics"]["SteerAngle"]])
            self.xhat = x
            self.age = dict.fromkeys(STATE_MESSAGES, 0)
            return
        x = extrapolate(self.xhat, self.a, float(self.cmd[1]), self.dt, self.delta_max,
                        self.chassis.resistance_decel(float(self.xhat[3])))
        for name in STATE_MESSAGES:
            s = fresh.get(name)
            if s is None:
                self.age[name] += 1
                continue
            self.age[name] = 0
            if name == "VehPosition":
                x[0], x[1] = s["PosX"], s["PosY"]
            elif name == "VehMotion":
                x[2] = self.xhat[2] + wrap_angle(s["Yaw"] - self.xhat[2])  # unwrap against the last heading
                x[3], x[4] = s["VLon"], s["VLat"]
            else:
                x[5], x[6] = s["YawRate"], s["SteerAngle"]
        self.xhat = x

    # -- 2. one cycle
    def step(self, k: int) -> None:
        """Receive, update state and selection, step the NMPC and send command, status and diagnostics."""
        fresh = self._receive(k)
        self._update_selection(k)
        self._update_state(fresh)
        if self.xhat is None:
            self.node_state = NodeState.NO_STATE
            self.cmd[:] = 0.0
            self.record = None
            self.cmd_mode = CmdMode.SAFE_STOP
        else:
            if self.stale_cycles > self.stale_max and not self.safe_stop:
                self.safe_stop, self.safe_stop_cycle = True, k
                log.warning("cycle %d: vehicle state stale for %d cycles (bound %d); safe stop", k,
                            self.stale_cycles, self.stale_max)
                if hasattr(self.ctrl, "request_safe_stop"):
                    # the driver's safe stop; the pose is only extrapolated from here on, so it steers along its
                    # last plan by the distance driven, not for the reference from that pose (docs/sil.md)
                    self.ctrl.request_safe_stop(pose_known=False)
            if self.stale_cycles > 0:
                self.extrapolated += 1
            x8 = np.append(self.xhat, self.a_seen)
            self.x_seen = x8
            rec = self.ctrl.step(x8)
            self.record = rec
            if self.safe_stop:
                self.node_state = NodeState.SAFE_STOP
                self.cmd_mode = CmdMode.SAFE_STOP
                if hasattr(self.ctrl, "request_safe_stop") and rec.status == StepStatus.SAFE_STOP:
                    a, steer = float(rec.cmd[0]), float(rec.cmd[1])  # follows the last plan by distance
                else:
                    a, steer = max(self.a + self.jerk_min * self.dt, -self.options.safe_stop_decel), 0.0
                if self.xhat[3] <= 0.1:
                    a, steer = 0.0, 0.0  # standing: hold
                self.cmd[:] = (a, steer)
            else:
                self.node_state = NodeState.EXTRAPOLATING if self.stale_cycles > 0 else NodeState.NORMAL
                self.cmd_mode = CmdMode.NMPC if rec.status.ok else (
                    CmdMode.SAFE_STOP if rec.status == StepStatus.SAFE_STOP else CmdMode.FALLBACK_PLAN)
                self.cmd[:] = rec.cmd
        self.a = float(self.cmd[0])
        self.a_seen = float(self._a_est.update([self.a])[0]) if self._a_est is not None else self.a
        self._send_outputs()

    def _send_outputs(self) -> None:
        rec = self.record
        st = StepStatus.SAFE_STOP if self.safe_stop else (rec.status if rec is not None else StepStatus.NAN_STATE)
        self.send("ActuatorCmd", {"CmdMode": int(self.cmd_mode), "AccelReq": self.cmd[0],
                                  "SteerRateReq": self.cmd[1]})
        self.send("NmpcStatus", {"StepStatus": int(st), "ActiveSet": self.ctrl.active_set,
                                 "SolveTime": rec.solve_ms if rec else 0.0, "LatDev": rec.lat_dev if rec else 0.0,
                                 "VelDev": rec.vel_dev if rec else 0.0})
        self.send("NmpcDiag", {"SelectState": int(self.select_state), "NodeState": int(self.node_state),
                               "RejectedFrames": min(sum(self.rejected.values()), 65535),
                               "Fallbacks": min(self.fallbacks, 255), "StaleCycles": min(self.stale_cycles, 255),
                               "PathS": rec.s if rec else 0.0})


class PolicyNode(Node):
    """The weight-selection ECU: a policy behind the bus.

    Every ``switch_cycles`` cycles it builds the observation of :mod:`wmpc_fmi.rl.observation` from the
    newest ``VehMotion``/``VehPosition`` frames, the RMS of the ``NmpcStatus`` deviations received since
    its last decision, and the planner's reference preview at the projection of the car (searched near
    the controller's ``NmpcDiag.PathS``), and sends ``WeightSelect`` with the catalog hash it was
    trained for.

    A policy refuses an observation that is not finite
    (:class:`~wmpc_fmi.rl.observation.ObservationError`). The node then holds: it sends its last decision
    again (so the controller keeps that set and does not time out), or nothing before its first decision
    (the controller stays on its default set). Each refusal is counted in :attr:`refused` (the SIL
    summary's ``policy.refused_observations``) and logged.

    Args:
        bus: this node's bus.
        codec: the DBC codec.
        policy: anything with ``step(obs) -> int`` (:class:`~wmpc_fmi.rl.onnx_policy.OnnxPolicy`,
            :class:`~wmpc_fmi.rl.policy.ConstantPolicy`).
        planner: holds the reference.
        catalog_hash32: the hash the frames carry (the policy's catalog).
        switch_cycles: cycles per switching time (80 = 1.6 s).
        env_options: observation and reward options (their bounds normalise the observation).
        default_only: the policy is the default set, not a trained policy (``PolicyState`` 1).
        secoc: SecOC provisioning (``None``: off); the policy ECU authenticates ``WeightSelect``.
    """

    name = "POLICY_ECU"

    def __init__(self, bus, codec: Codec, policy, planner: Planner, catalog_hash32: int, *, switch_cycles: int = 80,
                 env_options=None, default_only: bool = False, secoc=None):
        super().__init__(bus, codec, secoc)
        from ..rl.config import EnvOptions
        from ..rl.observation import ReferencePreview

        self.policy = policy
        self.planner = planner
        self.hash32 = int(catalog_hash32)
        self.switch_cycles = int(switch_cycles)
        self.env_options = env_options or EnvOptions(tracks=(planner.reference.name,))
        self.preview = ReferencePreview(planner.reference, self.env_options.observation)
        self.default_only = default_only
        self.rx = {m: self.receiver(m) for m in ("VehPosition", "VehMotion", "NmpcStatus", "NmpcDiag")}
        self.reset()

    def reset(self) -> None:
        for r in self.rx.values():
            r.reset()
        self.last = {}
        self.s = 0.0
        self.lat, self.vel = [], []
        self.rejected = Counter()
        self.decisions: list[tuple[float, int]] = []
        self.refused = 0
        self.held: list[tuple[float, int | None]] = []
        if hasattr(self.policy, "reset"):
            self.policy.reset()

    def observe(self):
        """The observation from what was received (SI units for a policy with ``raw_input``, else normalised),
        or ``None`` before the first state frames."""
        from ..rl.observation import Normalisation, project, raw_observation

        if "VehMotion" not in self.last or "VehPosition" not in self.last:
            return None
        ref = self.planner.reference
        p = self.last["VehPosition"]
        hint = self.last.get("NmpcDiag", {}).get("PathS")
        if hint is None:
            s = project(ref, p["PosX"], p["PosY"], 0.0, window=float(ref.length))
        else:
            s = project(ref, p["PosX"], p["PosY"], float(hint))
        self.s = s
        v_prev, r_prev = self.preview.sample(s)
        o = self.env_options
        raw = raw_observation(self.last["VehMotion"]["VLon"], _rms(self.lat), _rms(self.vel), v_prev, r_prev, o.reward)
        if getattr(self.policy, "raw_input", False):
            return raw
        return Normalisation.from_options(o.observation, o.reward)(raw)

    def step(self, k: int) -> None:
        for name, signals in self.valid_frames(k):
            self.last[name] = signals
            if name == "NmpcStatus":
                self.lat.append(signals["LatDev"])
                self.vel.append(signals["VelDev"])
        if k % self.switch_cycles:
            return
        obs = self.observe()
        if obs is None:
            return
        from ..rl.observation import ObservationError

        self.lat, self.vel = [], []
        if getattr(self.policy, "needs_position", False):  # the group rule: its group is not in the observation
            self.policy.locate(self.planner.reference, self.s)
        try:
            idx = int(self.policy.step(obs))
        except ObservationError as exc:
            self.refused += 1
            idx = self.decisions[-1][1] if self.decisions else None
            self.held.append((self.t, idx))
            log.warning("cycle %d: %s; %s", k, exc, f"holding set {idx}" if idx is not None else
                        "no decision to hold yet (the controller keeps its default set)")
            if idx is None:
                return
        else:
            self.decisions.append((self.t, idx))
        self.send("WeightSelect", {"PolicyState": int(self.default_only), "SetIndex": idx,
                                   "CatalogHash": self.hash32})
