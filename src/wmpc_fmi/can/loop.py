"""The SIL loop: plant, controller and policy nodes on one CAN bus, cycle by cycle.

Each 20 ms cycle ``k`` (simulated time ``t = k dt``), in lock-step order:

0. frames a ``delay`` fault held back and that are due now go on the bus;
1. the plant node sends the vehicle state (``VehPosition``, ``VehMotion``, ``VehDynamics``);
2. the policy node reads the bus and, every switching time (1.6 s), sends ``WeightSelect``;
3. the controller node reads the bus, steps the NMPC and sends ``ActuatorCmd``, ``NmpcStatus``, ``NmpcDiag``;
4. the plant node applies the newest valid command and steps the FMU;
5. the recorder writes every frame of the cycle to the logs.

Lock-step runs are deterministic (no wall clock enters); ``realtime: true`` paces the same cycle to
the wall clock (and reports overruns). The nodes talk only over the bus: a fault filter
(:mod:`wmpc_fmi.can.faults`) sits between each sender and the bus.
"""

from __future__ import annotations

import logging
import math
import time
import uuid
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from ..errors import ConfigError, WmpcError
from ..vehicle import SIM_DT
from .bus import BusConfig, bus_load
from .codec import REASON, Codec
from .faults import Fault, FaultFilter
from .nodes import ControllerNode, ControllerOptions, Planner, PlantNode, PolicyNode
from .recorder import Recorder
from .secoc import SecocConfig, SecocSession

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class SilConfig:
    """One SIL run.

    Attributes:
        name: run name (summary, figure titles).
        track: built-in track name or track file.
        duration: simulated time [s]; ``None`` drives ``laps`` laps at the reference's lap time.
        laps: laps to drive where ``duration`` is ``None``.
        start_index: reference point the car starts on.
        policy: policy spec (see :mod:`wmpc_fmi.can.policy`).
        realtime: pace the cycles to the wall clock.
        bus: python-can settings.
        controller: fault handling of the controller node.
        faults: faults to inject.
        logs: log formats to write (``blf``, ``asc``).
        abort_lat_m: stop the run when the lateral deviation exceeds this [m].
        switching_time: policy period [s] (paper: 1.6 s).
        track_options: ``usage_lat``/``usage_lon`` of the track's speed profile, or ``"catalog"``: the track
            options the controller's catalog was certified with (its provenance), else the defaults.
        secoc: SecOC of the secured messages (on by default; off is unsafe, see :class:`~wmpc_fmi.can.secoc.SecocConfig`).
        attacks: attacker nodes on the bus (:mod:`wmpc_fmi.can.attacks`).
        perturb: the plant's perturbation (:mod:`wmpc_fmi.sim.perturb`: friction and mass into the FMU's vehicle
            parameters, actuator delay and lag and the seeded measurement noise into its perturbation parameters;
            the plant node sends the FMU's measured states), or ``None``.
    """

    name: str = "sil"
    track: str = "oval"
    duration: float | None = 10.0
    laps: float = 1.0
    start_index: int = 0
    policy: str = "auto"
    realtime: bool = False
    bus: BusConfig = field(default_factory=BusConfig)
    controller: ControllerOptions = field(default_factory=ControllerOptions)
    faults: tuple[Fault, ...] = ()
    logs: tuple[str, ...] = ("blf", "asc")
    abort_lat_m: float = 10.0
    switching_time: float = 1.6
    track_options: object = "catalog"
    secoc: SecocConfig = field(default_factory=SecocConfig)
    attacks: tuple = ()
    perturb: object = None

    def __post_init__(self):
        from ..sim.perturb import as_perturbation

        object.__setattr__(self, "perturb", as_perturbation(self.perturb))
        problems = []
        to = self.track_options
        if to != "catalog" and not (isinstance(to, dict) and set(to) <= {"usage_lat", "usage_lon"} and all(
                isinstance(v, (int, float)) and not isinstance(v, bool) and 0 < v <= 1 for v in to.values())):
            problems.append(f"track_options={to!r}: 'catalog' or a mapping of usage_lat/usage_lon in (0, 1]")
        if self.duration is not None and not (isinstance(self.duration, (int, float)) and self.duration > 0):
            problems.append(f"duration={self.duration!r} must be a number > 0 (or null for laps)")
        if not (isinstance(self.laps, (int, float)) and self.laps > 0):
            problems.append(f"laps={self.laps!r} must be > 0")
        bad = [f for f in self.logs if f not in ("blf", "asc", "csv", "log")]
        if bad:
            problems.append(f"logs {bad}: valid formats are blf, asc, csv, log")
        n = self.switching_time / SIM_DT
        if not (self.switching_time > 0 and abs(n - round(n)) < 1e-9):
            problems.append(f"switching_time={self.switching_time} must be a positive multiple of {SIM_DT} s")
        if problems:
            raise ConfigError(f"sil '{self.name}': " + "; ".join(problems))


@dataclass
class SilResult:
    """What a SIL run produced.

    Attributes:
        log: the run as a :class:`~wmpc_fmi.sim.lap.LapLog`: plant states, applied commands, and the
            deviations of the true state (:func:`true_deviation`; the controller's own, computed on the
            state it decoded, are ``trace["lat_dev_ctrl"]``/``trace["vel_dev_ctrl"]``).
        summary: the ``wmpc lap`` keys plus bus, fault and node statistics (``summary.json``).
        trace: per-cycle node arrays (active set, node and selection state, rejected frames, ...).
        logs: paths of the written CAN logs.
        messages: every frame the recorder saw (when kept).
        reference: the track's reference.
    """

    log: object
    summary: dict
    trace: dict
    logs: list
    messages: list
    reference: object


def true_deviation(ref, px: float, py: float, v: float, s_hint: float) -> tuple[float, float, float, float]:
    """Arc length, signed lateral and velocity deviation and reference speed of a true plant state.

    The car's position is projected on the reference polyline near ``s_hint`` (same definition as the C
    driver: signed distance to the nearest segment, left positive; the speed interpolated along it), so a
    fault that misleads the controller's estimate does not hide the vehicle's real deviation.
    """
    from ..rl.observation import project

    N = ref.n_points
    s = project(ref, px, py, s_hint, window=60.0)
    sk = s % ref.length if ref.closed else s
    i = int(np.clip(np.searchsorted(ref.s, sk, side="right") - 1, 0, N - 1))
    j = (i + 1) % N if ref.closed else min(i + 1, N - 1)
    seg = (ref.length - ref.s[i]) if j == 0 else (ref.s[j] - ref.s[i])
    u = (sk - ref.s[i]) / seg if seg > 0 else 0.0
    dx, dy = ref.x[j] - ref.x[i], ref.y[j] - ref.y[i]
    length = math.hypot(dx, dy)
    qx, qy = ref.x[i] + u * dx, ref.y[i] + u * dy
    lat = (dx * (py - qy) - dy * (px - qx)) / length if length > 0 else 0.0
    v_ref = float(ref.v[i] + u * (ref.v[j] - ref.v[i]))
    return s, float(lat), float(v - v_ref), v_ref


def load_reference(track, options: dict | None = None):
    """The reference of ``track`` (a built-in name, a file, or a Reference already) with ``options``
    (``usage_lat``, ``usage_lon``) for its speed profile.

    Raises:
        ConfigError: the track cannot be loaded.
    """
    if hasattr(track, "s") and hasattr(track, "n_points"):
        return track
    from ..track import load_track

    try:
        return load_track(str(track), **(options or {}))
    except (ValueError, OSError) as exc:
        raise ConfigError(f"track {track!r}: {exc}") from exc


def track_options(config: SilConfig, package) -> dict:
    """The track options of a run: the configured ones, or those the package's catalog was certified with."""
    from ..mpc.catalog import Catalog

    if config.track_options != "catalog":
        return dict(config.track_options)
    try:
        return Catalog.load(Path(package) / "catalog.json").track_options
    except WmpcError:
        return {}


def run_sil(config: SilConfig, *, fmu, package, out: str | Path | None = None, keep_messages: bool = False,
            policy=None, controller_fmu=None, plant_fmu=None, policy_fmu=None) -> SilResult:
    """Run one SIL scenario.

    Args:
        config: the run.
        fmu: the plant FMU file.
        package: the built controller package (folder).
        out: folder for the CAN logs and the untrained policy (``None``: no logs).
        keep_messages: keep every frame in :attr:`SilResult.messages`.
        policy: a :class:`~wmpc_fmi.can.policy.ResolvedPolicy` to use instead of ``config.policy``.
        controller_fmu: the controller vECU FMU (``wmpc export controller-fmu``, built from ``package``'s
            catalog) to run as the NMPC_ECU node instead of the package in process (the ``fmu`` backend,
            :mod:`wmpc_fmi.can.vecu`); the package still gives the loop profile and the policy's catalog.
        plant_fmu: the CAN plant FMU (FMI 3.0, ``VehiclePlantCan.fmu``, built for the package's loop profile) to
            run as the PLANT node instead of ``fmu`` behind the Python plant node.
        policy_fmu: the policy vECU FMU (``wmpc export policy-fmu``, built from the ONNX the scenario's policy
            resolves to) to run as the POLICY_ECU node instead of the Python policy node
            (:mod:`wmpc_fmi.can.vecu_policy`); it previews the scenario's reference. Or a function of the
            resolved policy giving that FMU, or ``None`` to keep the Python node
            (:func:`wmpc_fmi.export.policy_fmu.policy_fmu_for`).

    Raises:
        ConfigError: bad track or policy spec. CanError: the bus cannot be opened. BuildError: no built
        controller. FmuError: the FMU cannot be loaded. PolicyError: the policy does not fit the catalog.
    """
    from ..export.controller import ExportedController
    from ..sim.fmu_plant import FmuPlant
    from ..sim.lap import lap_log, nearest_point_deviation, start_state
    from ..vehicle import load_vehicle_params
    from .policy import resolve_policy

    topts = track_options(config, package)
    ref = load_reference(config.track, topts)
    out = Path(out) if out is not None else None
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
    dt = SIM_DT
    duration = config.duration if config.duration is not None else config.laps * ref.lap_time
    codec = Codec()
    secoc = SecocSession(config.secoc, codec.secured, receivers_of(codec))  # a bad key file fails here, first
    if not secoc.enabled:
        log.warning("%s: SecOC is off - any node on the bus can send ActuatorCmd and WeightSelect (unsafe)",
                    config.name)
    bus_cfg = config.bus
    if bus_cfg.interface == "virtual":  # a channel of its own, so concurrent runs never share frames
        bus_cfg = replace(bus_cfg, channel=f"{bus_cfg.channel}-{uuid.uuid4().hex[:8]}")
    ctrl = ExportedController.load(package)
    prof = ctrl.profile  # the loop profile the package was built for decides the SIL's conditions too
    n = prof.n_steps(duration, dt)
    if config.perturb is not None:  # friction and mass, delay, lag and noise: the plant FMU's parameters
        from ..sim.perturb import perturbed_plant

        plant = perturbed_plant(config.perturb, "fmu", vehicle=load_vehicle_params(), fmu_path=fmu)
    else:
        plant = FmuPlant(fmu)
    opened = []
    rec = None
    cnode = pnode = qnode = ref_tmp = None
    try:
        pol = policy or resolve_policy(config.policy, ctrl, ref, out)
        planner = Planner(ref)
        for _ in range(5 if config.attacks else 4):
            opened.append(bus_cfg.open())
        w = prof.estimator_windows
        if plant_fmu is not None:
            from .vecu import FmuPlantNode

            pnode = FmuPlantNode(opened[0], codec, plant_fmu, secoc=secoc, perturb=config.perturb)
        else:
            pnode = PlantNode(opened[0], codec, plant, estimator_windows=w[:7] if w is not None else None,
                              secoc=secoc)
        if controller_fmu is not None:
            import tempfile

            from ..export.controller import write_reference_csv
            from .vecu import FmuControllerNode

            if out is None:
                ref_tmp = Path(tempfile.mkdtemp(prefix="wmpc_ref_"))
            ref_csv = write_reference_csv((Path(out) if out is not None else ref_tmp) / "reference.csv", ref)
            cnode = FmuControllerNode(opened[1], codec, controller_fmu, ref_csv, config.controller, dt, secoc=secoc)
            if cnode.hash32 != ctrl.hash32:
                raise ConfigError(f"{controller_fmu}: catalog hash 0x{cnode.hash32:08x}, the package {package} has "
                                  f"0x{ctrl.hash32:08x}: build the FMU from the package's catalog")
        else:
            cnode = ControllerNode(opened[1], codec, ctrl, planner, config.controller, dt, secoc=secoc)
        switching = pol.env_options.switching_time if pol.env_options is not None else config.switching_time
        if abs(switching - config.switching_time) > 1e-9:
            log.warning("%s: the policy was trained for a switching time of %g s; the scenario says %g s, "
                        "the policy's is used", config.name, switching, config.switching_time)
        if callable(policy_fmu):
            policy_fmu = policy_fmu(pol)
        if policy_fmu is not None:
            import tempfile

            from .vecu_policy import FmuPolicyNode, write_policy_reference_csv

            ref_dir = Path(out) if out is not None else Path(tempfile.mkdtemp(prefix="wmpc_ref_"))
            qnode = FmuPolicyNode(opened[2], codec, policy_fmu,
                                  write_policy_reference_csv(ref_dir / "policy_reference.csv", ref), dt, secoc=secoc)
            qnode.check_policy(pol.path, pol.hash32)
        else:
            qnode = PolicyNode(opened[2], codec, pol.policy, planner, pol.hash32,
                               switch_cycles=int(round(switching / dt)), env_options=pol.env_options,
                               default_only=pol.default_only, secoc=secoc)
        paths = [out / f"{config.name}.{ext}" for ext in config.logs] if out is not None else []
        base = math.floor(time.time()) if not config.realtime else 0.0
        rec = Recorder(opened[3], paths, codec=codec, base_time=base, keep=keep_messages)
        filt = FaultFilter(config.faults, codec, secoc)
        clock = {"k": 0, "t": 0.0}
        attacker = _attacker(config, codec, opened, bus_cfg, dt, ctrl, secoc, qnode, package)
        for node in (pnode, cnode, qnode):
            if attacker is None:
                node.transmit = (lambda m, b=node.bus: filt.process(m, b, clock["k"], clock["t"]))
            else:  # the flood's arbitration decides first which frames get bus time
                node.transmit = (lambda m, b=node.bus: attacker.transmit(
                    m, lambda mm: filt.process(mm, b, clock["k"], clock["t"]), clock["k"]))
                node.on_accept = attacker.on_accept
        veh = load_vehicle_params()
        x0 = start_state(ref, config.start_index, prof.start, veh)[:7]
        pnode.reset(x0)
        cnode.reset()
        qnode.reset()
        settle = bus_cfg.settle

        X = np.empty((n, 7))
        XS = np.full((n, 8), np.nan)
        U = np.empty((n, 2))
        UA = np.empty((n, 2))
        D = np.full((n, 6), np.nan)
        R = np.zeros((n, 6))  # true s, lat, vel, v_ref; controller solve_ms, qp_iter
        C = np.zeros((n, 2))  # the controller's lat, vel (of the state it decoded)
        s_hint = float(ref.s[config.start_index % ref.n_points])
        status = np.zeros(n, dtype=np.int8)
        tr = {k: np.zeros(n, dtype=np.int32) for k in ("active_set", "node_state", "select_state", "cmd_mode",
                                                       "rejected", "stale_cycles")}
        overruns = 0
        stopped = False
        t0 = time.perf_counter()
        k = 0
        for k in range(n):
            t = k * dt
            clock["k"], clock["t"] = k, t
            for node in (pnode, cnode, qnode):
                node.t = (base + t) if not config.realtime else time.time()
            filt.release(k)
            pnode.send_state(k)
            if settle:
                time.sleep(settle)
            qnode.step(k)
            if attacker is not None:
                attacker.inject(k, "policy")
            if settle:
                time.sleep(settle)
            cnode.step(k)
            if attacker is not None:
                attacker.inject(k, "controller")
            if settle:
                time.sleep(settle)
            X[k] = pnode.x
            UA[k] = pnode.step(k)
            U[k] = pnode.cmd
            derived = getattr(getattr(pnode, "plant", None), "derived", None)  # the CAN plant FMU has none
            D[k] = derived if derived is not None else np.nan
            r = cnode.record
            if r is not None:
                C[k] = (r.lat_dev, r.vel_dev)
                R[k, 4:] = (r.solve_ms, r.qp_iter)
                status[k] = int(r.status)
                XS[k] = cnode.x_seen
            else:
                status[k] = 3  # NAN_STATE: no state to step on
            x = X[k]
            R[k, :4] = true_deviation(ref, float(x[0]), float(x[1]), float(x[3]), s_hint)
            s_hint = R[k, 0]
            if prof.metric == "nearest" and r is not None and r.near_index >= 0:
                # the authors' metric: the true state after the step against the planner's nearest point
                R[k, 1:3] = nearest_point_deviation(ref, r.near_index, pnode.x)
            if cnode.safe_stop:
                status[k] = 6
            tr["active_set"][k] = cnode.ctrl.active_set
            tr["node_state"][k] = int(cnode.node_state)
            tr["select_state"][k] = int(cnode.select_state)
            tr["cmd_mode"][k] = int(cnode.cmd_mode)
            tr["rejected"][k] = sum(cnode.rejected.values())
            tr["stale_cycles"][k] = min(cnode.stale_cycles, 255)
            rec.collect(t if not config.realtime else None)
            if config.realtime:
                lag = time.perf_counter() - (t0 + (k + 1) * dt)
                if lag < 0:
                    time.sleep(-lag)
                else:
                    overruns += 1
            if not np.all(np.isfinite(pnode.x)) or abs(R[k, 1]) > config.abort_lat_m or (r is not None and r.ref_end):
                stopped = not (r is not None and r.ref_end)
                k += 1
                break
        else:
            k = n
        wall = time.perf_counter() - t0
        rec.collect(None if config.realtime else k * dt)
        trace = {key: v[:k] for key, v in tr.items()}
        trace["lat_dev_ctrl"], trace["vel_dev_ctrl"] = C[:k, 0].copy(), C[:k, 1].copy()
        lap = lap_log(ref, dt * np.arange(k), X[:k], XS[:k], U[:k], R[:k], status[:k], veh, prof, stopped=stopped,
                      wall=wall, u_applied=UA[:k], derived=D[:k], perturbation=config.perturb)
        trace["t"] = lap.t
        timing = cnode.timing() if controller_fmu is not None else ctrl.timing()
    finally:
        if controller_fmu is not None and cnode is not None:
            cnode.fmu.close()
        if plant_fmu is not None and pnode is not None and pnode.fmu is not None:
            pnode.fmu.close()
        if ref_tmp is not None:
            import shutil

            shutil.rmtree(ref_tmp, ignore_errors=True)
        if policy_fmu is not None and qnode is not None:
            qnode.fmu.close()
        for b in opened[:3] + opened[4:]:
            b.shutdown()
        if rec is not None:
            rec.close()
        elif len(opened) > 3:
            opened[3].shutdown()
        plant.close()
        ctrl.close()

    summary = sil_summary(lap, config=config, ref_name=ref.name, topts=topts, k=k, dt=dt, wall=wall,
                          overruns=overruns, bus_cfg=bus_cfg, rec=rec, codec=codec, cnode=cnode, qnode=qnode,
                          pnode=pnode, pol=pol, filt=filt, trace=trace, catalog_hash=ctrl_hash(package),
                          timing=timing, paths=paths,
                          backends=("fmu" if controller_fmu is not None else "python",
                                    "fmu3" if plant_fmu is not None else "fmu2"), secoc=secoc, attacker=attacker)
    if controller_fmu is not None:
        summary["controller_fmu"] = {"format_errors_sent": cnode.fmu.format_errors,
                                     "fmu": Path(controller_fmu).name}
    if policy_fmu is not None:
        d = qnode.fmu.dostep_s
        summary["policy_fmu"] = {"fmu": Path(policy_fmu).name, "format_errors_sent": qnode.fmu.format_errors,
                                 "steps": len(d), "dostep_median_ms": float(np.median(d)) * 1e3 if d else None}
    return SilResult(lap, summary, trace, paths, rec.messages, ref)


#: every reason a node counts a rejected frame under (``rejected``, ``plant.rejected``, ``policy.rejected``): the
#: E2E check's (:data:`~wmpc_fmi.can.codec.REASON`) and the nodes' own. The summary lists each of them (0 where
#: none was rejected), so a SIL criterion may name any; a new reason goes into ``REASON`` or here.
REJECT_REASONS = tuple(sorted({*REASON.values(), "hash", "range"}))
#: the SecOC part of them (``secoc.rejected.<NODE>.<reason>``)
SECOC_REASONS = tuple(r for r in REJECT_REASONS if r.startswith("secoc_"))


def _reasons(counter) -> dict:
    return {**dict.fromkeys(REJECT_REASONS, 0), **{str(k): int(v) for k, v in sorted(counter.items())}}


def sil_summary(lap, *, config, ref_name, topts, k, dt, wall, overruns, bus_cfg, rec, codec, cnode,
                qnode, pnode, pol, filt, trace, catalog_hash, timing, paths,
                backends: tuple[str, str] = ("python", "fmu2"), secoc=None, attacker=None) -> dict:
    """The run's ``summary.json``: the lap's (:class:`~wmpc_fmi.sim.lap.LapLog`) metrics and the bus, node and fault statistics.

    The one place the SIL summary is assembled: :func:`summary_template` calls it for an empty run, and SIL
    criteria are checked against that template's leaves, so a metric added here can be named by a criterion.
    ``backends``: the controller's (``python``: the package in process; ``fmu``: the controller vECU FMU) and the
    plant's (``fmu2``: the FMI 2.0 FMU behind the Python node; ``fmu3``: the CAN plant FMU). ``secoc``: the run's
    :class:`~wmpc_fmi.can.secoc.SecocSession`; ``attacker``: its :class:`~wmpc_fmi.can.attacks.Attacker` (``None``:
    no attacks; the attack keys are there with zeros).
    """
    sim_s = k * dt
    nominal = {m.name: 1000.0 / m.cycle_time for m in codec.dbc.db.messages if m.cycle_time}
    frames = {**{m.name: 0 for m in codec.dbc.db.messages}, **dict(sorted(rec.frames.items()))}
    measured = {name: cnt / sim_s for name, cnt in frames.items()} if sim_s else dict.fromkeys(frames, 0.0)
    sizes = {m.name: (m.length, bool(m.is_fd)) for m in codec.dbc.db.messages}

    def load(rates):
        return bus_load(rates, bus_cfg.bitrate, sizes=sizes, data_bitrate=bus_cfg.data_bitrate)

    secoc = secoc if secoc is not None else SecocSession(SecocConfig(), codec.secured, receivers_of(codec))
    timeout = getattr(pnode, "cmd_timeout_cycle", None)
    summary = lap.summary()
    summary.update({
        "scenario": config.name,
        "backend": backends[0],
        "plant_backend": backends[1],
        "track": ref_name,
        "track_options": topts,
        "sim_s": sim_s,
        "cycles": int(k),
        "step_rate_hz": k / wall if wall > 0 else float("nan"),
        "realtime": bool(config.realtime),
        "realtime_overruns": overruns,
        "bus": {**bus_cfg.to_dict(), "frames": frames, "frames_total": rec.n,
                "load": load(measured), "load_nominal": load(nominal), "load_by_sender": _by_sender(codec, load(measured))},
        "rejected": _reasons(cnode.rejected),
        "rejected_total": int(sum(cnode.rejected.values())),
        "fallbacks": int(cnode.fallbacks),
        "selections": int(cnode.selections),
        "safe_stop": bool(cnode.safe_stop),
        "safe_stop_t": cnode.safe_stop_cycle * dt if cnode.safe_stop_cycle is not None else None,
        **_stop_metrics(lap, cnode.safe_stop_cycle),
        "extrapolated_cycles": int(cnode.extrapolated),
        "max_stale_cycles": int(np.max(trace["stale_cycles"])) if k else 0,
        "set_changes": int(np.count_nonzero(np.diff(trace["active_set"]))) if k > 1 else 0,
        "policy": {**pol.info(), "decisions": len(qnode.decisions), "rejected": _reasons(qnode.rejected),
                   "refused_observations": int(qnode.refused)},
        "plant": {"cmd_missing": int(pnode.cmd_missing), "rejected": _reasons(pnode.rejected),
                  "cmd_timeout_t": timeout * dt if timeout is not None else None,
                  "cmd_fallback_cycles": int(getattr(pnode, "cmd_fallback_cycles", 0))},
        "secoc": {**secoc.info(), "rejected": {
            node: {r: int(counts.get(r, 0)) for r in SECOC_REASONS}
            for node, counts in (("NMPC_ECU", cnode.rejected), ("PLANT", pnode.rejected), ("POLICY_ECU", qnode.rejected))}},
        "faults": filt.report(),
        **_attack_summary(attacker, codec, ref_name),
        "catalog_hash": catalog_hash,
        "saturated_signals": int(codec.saturated),
        "controller_timing": timing,
        "logs": [str(p) for p in paths],
    })
    return summary


def receivers_of(codec) -> dict:
    """Message name -> the nodes that receive it (the receivers of its signals in the DBC)."""
    return {m.name: sorted({r for s in m.signals for r in s.receivers}) for m in codec.dbc.db.messages}


def package_catalog(package, ctrl):
    """The catalog of a controller package with its certification records (``catalog.json`` of the package when
    its content hash is the compiled-in one, else the compiled-in table alone)."""
    from ..mpc.catalog import Catalog
    from .policy import catalog_of

    try:
        cat = Catalog.load(Path(package) / "catalog.json")
        if cat.content_hash == ctrl.catalog_hash:
            return cat
    except WmpcError:
        pass
    return catalog_of(ctrl)


def _attacker(config, codec, opened, bus_cfg, dt, ctrl, secoc, qnode, package):
    """The run's :class:`~wmpc_fmi.can.attacks.Attacker` (``None`` without attacks); a ``compromised_policy``
    attack takes over the policy node inside its window."""
    if not config.attacks:
        return None
    from .attacks import AdversarialPolicy, Attacker, AttackKind

    cat = package_catalog(package, ctrl)
    att = Attacker(config.attacks, codec, opened[4], bitrate=bus_cfg.bitrate, data_bitrate=bus_cfg.data_bitrate,
                   dt=dt, catalog=cat, secoc=secoc)
    att.catalog = cat
    for i, a in enumerate(config.attacks):
        if a.kind == AttackKind.COMPROMISED_POLICY:
            qnode.policy = _Compromised(qnode.policy, AdversarialPolicy(att.worst, att.far), a, i, att)
    return att


class _Compromised:
    """The policy ECU taken over inside the attack's window: the adversarial choice, sent with the ECU's key."""

    def __init__(self, policy, adversary, attack, index, attacker):
        self._policy, self._adv, self._attack, self._i, self._att = policy, adversary, attack, index, attacker

    def __getattr__(self, name):
        return getattr(self._policy, name)

    def reset(self):
        self._adv.reset()
        if hasattr(self._policy, "reset"):
            self._policy.reset()

    def step(self, obs) -> int:
        if not self._attack.active(self._att.t):
            return self._policy.step(obs)
        self._att.sent[self._i] += 1  # an authentic frame follows: accepted by design
        self._att.accepted[self._i] += 1
        return self._adv.step(obs)


def _attack_summary(attacker, codec, track: str) -> dict:
    """The attack keys of the summary (zeros and ``None`` without attacks, so every run has them)."""
    from .attacks import AttackKind, catalog_bound

    lost = dict.fromkeys((m.name for m in codec.dbc.db.messages), 0)
    bound = {"certified_on_track": None, "certified_max_abs_lat_m": None, "feasibility_max_lat_m": None}
    if attacker is None:
        return {"attacks": [], "attack_frames_sent": 0, "attack_frames_accepted": 0,
                "attack_forgery_probability": 0.0, "lost_arbitration": lost, "catalog_bound": bound}
    rep = attacker.report()
    if any(a.kind == AttackKind.COMPROMISED_POLICY for a in attacker.attacks):
        bound = catalog_bound(attacker.catalog, track)
    return {"attacks": rep,
            "attack_frames_sent": int(sum(r["frames_sent"] for r in rep)),
            "attack_frames_accepted": int(sum(r["frames_accepted"] for r in rep
                                              if r["type"] != AttackKind.COMPROMISED_POLICY.value)),
            # chance that a forged trailer was accepted at least once by luck (brute force and spoof tries)
            "attack_forgery_probability": float(sum(r.get("forgery_probability") or 0.0 for r in rep)),
            "lost_arbitration": {**lost, **dict(sorted(attacker.lost.items()))},
            "catalog_bound": bound}


def summary_template() -> dict:
    """The summary of an empty run (one cycle, nothing counted): every key a real run's summary has, from
    :func:`sil_summary` itself. SIL criteria are validated against its leaves before anything is built.

    Dynamic parts (per message, per node, per rejection reason) come from the DBC and
    :data:`REJECT_REASONS`; the lists (``faults``, ``logs``) are leaves.
    """
    from collections import Counter
    from types import SimpleNamespace

    from ..mpc.profile import get_profile
    from ..sim.lap import lap_log
    from ..vehicle import load_vehicle_params
    from .policy import ResolvedPolicy

    z = np.zeros
    ref = SimpleNamespace(s=z(1), n_points=1, group=np.array(["curve"]))
    lap = lap_log(ref, z(1), z((1, 7)), z((1, 8)), z((1, 2)), z((1, 6)), z(1, dtype=np.int8), load_vehicle_params(),
                  get_profile("paper"), stopped=False, wall=0.0)
    node = _Idle(rejected=Counter(), decisions=[], safe_stop=False, safe_stop_cycle=None)
    pol = ResolvedPolicy(None, "", "", None, 0)
    codec = Codec()
    timing = {"n_steps": 0, "last_ms": 0.0, "max_ms": 0.0, "mean_ms": 0.0, "last_qp_ms": 0.0}  # ExportedController.timing
    return sil_summary(lap, config=SilConfig(), ref_name="", topts={"usage_lat": 1.0, "usage_lon": 1.0}, k=1, dt=SIM_DT, wall=1.0,
                       overruns=0, bus_cfg=BusConfig(), rec=_Idle(frames={}, n=0), codec=codec, cnode=node,
                       qnode=node, pnode=node, pol=pol, filt=FaultFilter((), codec),
                       trace={"stale_cycles": z(1, int), "active_set": z(1, int)}, catalog_hash=None, timing=timing,
                       paths=[])


class _Idle:
    """A node of a run where nothing happened: the given attributes, and 0 for any counter not given (so a
    counter a node gains and :func:`sil_summary` reports is in :func:`summary_template` without an edit here)."""

    def __init__(self, **attrs):
        self.__dict__.update(attrs)

    def __getattr__(self, name):
        if name.startswith("__"):
            raise AttributeError(name)
        return 0


def _stop_metrics(lap, cycle: int | None) -> dict:
    """Where a safe stop left the car: ``safe_stop_max_lat_m``, the largest |lateral deviation| of the true state
    from the stop's cycle to standstill (or the run's end), and ``rest_lat_m``, the |deviation| where it first
    stood (``v_lon < 0.1``; None if it did not stop); both None without a safe stop."""
    if cycle is None or cycle >= len(lap.t):
        return {"safe_stop_max_lat_m": None, "rest_lat_m": None}
    lat = np.abs(np.asarray(lap.lat_dev[cycle:]))
    rest = np.flatnonzero(np.asarray(lap.x[cycle:, 3]) < 0.1)
    end = int(rest[0]) if len(rest) else len(lat) - 1
    return {"safe_stop_max_lat_m": float(np.max(lat[:end + 1])),
            "rest_lat_m": float(lat[end]) if len(rest) else None}


def _by_sender(codec, load: dict) -> dict:
    """Bus load of each node's message set (sum over the messages it sends)."""
    out: dict = {}
    for m in codec.dbc.db.messages:
        if m.name in load:
            out[m.senders[0]] = out.get(m.senders[0], 0.0) + load[m.name]
    return out


def ctrl_hash(package) -> str | None:
    import json

    p = Path(package) / "manifest.json"
    try:
        return json.loads(p.read_text()).get("catalog_hash")
    except (OSError, ValueError):
        return None
