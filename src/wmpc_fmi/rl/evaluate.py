"""The paper's evaluation (section VI): 110 s laps for the trained policy, an untrained policy (random
initial network, fixed seed), every catalog set as a nominal NMPC and the expert set, on one track.

All runs drive the same environment from the same start point (a nominal NMPC is a policy that
always picks one set), so they differ only in the weights chosen. A run that leaves the 2 m corridor
stops there and is marked ``completed = False``; it is left out of the nominal front. The front's
hypervolume uses the reference point ``1.2 x`` each metric's worst value over the completed nominal
runs, and each policy's *exclusive* hypervolume is what its point adds to that front.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import logging
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..common.files import file_sha256, portable_path
from ..mpc.catalog import Catalog
from ..mpc.ocp import THETA_EXPERT
from ..sim.lap import run_in_start
from ..sim.metrics import deviation_metrics
from ..track import load_track
from ..vehicle import SIM_DT
from .config import EnvOptions, _plain, run_config
from .observation import PolicyError
from .pareto import dominated_by, exclusive_hypervolume, hypervolume_2d, pareto_mask
from .policy import ConstantPolicy, SB3Policy, check_action_count, load_policy
from .reward import mog_reward
from .switching import SwitchingLoop, env_evaluation_version, resolve_catalog

logger = logging.getLogger(__name__)

REF_POINT_FACTOR = 1.2


@dataclass
class RunTrace:
    """Per-step arrays of one evaluation run (``n`` closed-loop steps) and its per-interval actions."""

    name: str
    kind: str  # trained | untrained | nominal | expert
    s: np.ndarray
    x: np.ndarray  # (n, 7) plant states
    cmd: np.ndarray  # (n, 2)
    lat_dev: np.ndarray
    vel_dev: np.ndarray
    v_ref: np.ndarray
    gg_ratio: np.ndarray
    status: np.ndarray
    action: np.ndarray  # (n,) set index applied at each step
    rewards: np.ndarray  # (intervals,)
    completed: bool
    distance: float


def drive(env: SwitchingLoop, policy, *, name: str, kind: str, duration: float, start_index: int = 0,
          run_in_s: float = 0.0) -> RunTrace:
    """Run ``policy`` on ``env``'s first track for ``duration`` seconds from ``start_index``.

    ``env`` is a :class:`~wmpc_fmi.rl.switching.SwitchingLoop` (a :class:`~wmpc_fmi.rl.env.WmpcEnv` or
    the plain loop, which needs no gymnasium).

    A policy with ``raw_input = True`` (ONNX) gets the SI observation, the others the normalised one. A
    policy with ``needs_position = True`` (the group rule, :mod:`wmpc_fmi.rl.rule`) is told the reference and
    the car's arc length (``policy.locate(reference, s)``) before each decision.

    With ``run_in_s > 0`` (and a start off the start line) the car is placed ``run_in_s`` of reference time
    before ``start_index`` (:func:`~wmpc_fmi.sim.lap.run_in_start`, as certification places it) and the
    policy drives from there as always: it decides every switching interval from the placement on, and its
    observations (the last interval's deviations) carry through the start point. The run-in is not scored:
    the trace holds the ``duration`` seconds from step ``round(run_in_s / SIM_DT)`` on, so the first scored
    interval may begin mid-way through a decision. Leaving the corridor during the run-in ends the run
    (``completed = False``), as certification checks the corridor from the first step.
    """
    i_drive, k_run = run_in_start(env.references[0], start_index, run_in_s)
    n_target = int(round(duration / SIM_DT))
    n_total = k_run + n_target
    obs, info = env.reset(options={"track": 0, "start_index": i_drive})
    raw_input = bool(getattr(policy, "raw_input", False))
    needs_position = bool(getattr(policy, "needs_position", False))
    policy.reset()
    parts, actions, rewards, ends = [], [], [], []
    n = 0
    terminated = False
    while n < n_total:
        if needs_position:
            policy.locate(env.reference, env.position)
        a = int(policy.step(info["raw_observation"] if raw_input else obs))
        obs, r, terminated, truncated, info = env.step(a)
        log = env.last_log
        parts.append(log)
        actions.append(np.full(len(log.s), a, dtype=np.int16))
        rewards.append(r)
        n += len(log.s)
        ends.append(n)
        if terminated or truncated:
            break
    scored = slice(k_run, n_total)
    cat = {k: np.concatenate([getattr(p, k) for p in parts])[scored] for k in
           ("s", "x", "cmd", "lat_dev", "vel_dev", "v_ref", "gg_ratio", "status")}
    act = np.concatenate(actions)[scored]
    xy = cat["x"][:, :2]
    dist = float(np.sum(np.hypot(*np.diff(xy, axis=0).T))) if len(xy) > 1 else 0.0
    rew = np.asarray([r for r, end in zip(rewards, ends) if end > k_run])  # the intervals that reach the scoring
    return RunTrace(name, kind, cat["s"], cat["x"], cat["cmd"], cat["lat_dev"], cat["vel_dev"], cat["v_ref"],
                    cat["gg_ratio"], cat["status"], act, rew, (not terminated) and n >= n_total, dist)


def summarize_run(tr: RunTrace, reward_options=None) -> dict:
    """One row of ``results.csv``."""
    d = {"name": tr.name, "kind": tr.kind}
    m = deviation_metrics(tr.lat_dev, tr.vel_dev, tr.gg_ratio)
    d.update({k: m[k] for k in ("rms_lat_m", "rms_vel_mps", "max_abs_lat_m", "max_abs_vel_mps", "max_gg_ratio")})
    switches = int(np.sum(np.diff(tr.action) != 0)) if len(tr.action) > 1 else 0
    d.update({"completed": bool(tr.completed), "duration_s": len(tr.s) * SIM_DT, "distance_m": tr.distance,
              "solver_failures": int(np.sum(tr.status > 1)), "switches": switches,
              "sets_used": int(len(np.unique(tr.action))),
              "mean_interval_reward": float(np.mean(tr.rewards)) if len(tr.rewards) else float("nan"),
              "lap_reward_mog": mog_reward(m["rms_lat_m"], m["rms_vel_mps"], reward_options)})
    return d


def untrained_policy(trained: SB3Policy | None, env, seed: int = 0) -> SB3Policy:
    """A PPO policy with the trained one's architecture (SB3's default MLP when ``trained`` is ``None``, e.g.
    for an ONNX policy or a rule) and a random initial network (``seed``) on the
    :class:`~wmpc_fmi.rl.env.WmpcEnv` ``env``."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv

    kwargs = dict(trained.model.policy_kwargs or {}) if trained is not None else {}
    model = PPO("MlpPolicy", DummyVecEnv([lambda: env]), policy_kwargs=kwargs, seed=seed, device="cpu", n_steps=8,
                batch_size=8)
    return SB3Policy(model, env.catalog)


def _policy_paths(policy) -> dict[str, Path]:
    if isinstance(policy, Mapping):
        paths = {str(k): Path(v) for k, v in policy.items()}
    else:
        paths = {"trained": Path(policy)}
    if not paths:
        raise PolicyError("evaluate: no policy given")
    for name in paths:
        if name in ("untrained", "expert") or name.startswith("set_"):
            raise PolicyError(f"evaluate: policy name {name!r} is reserved (untrained, expert, set_*)")
    return paths


def evaluate(policy_path: str | Path | Mapping[str, str | Path], *, catalog: Catalog | str | Path | None = None,
             track: str = "tech", out_dir: str | Path, duration: float = 110.0, start_index: int = 0, seed: int = 0,
             env_options: EnvOptions | None = None, figures: bool = True, figure_prefix: str = "rl_",
             reported: Mapping[str, tuple[float, float]] | None = None, perturb=None, run_in_s: float = 0.0) -> dict:
    """Run the paper's comparison on one track and write ``results.csv``, ``summary.json`` and figures.

    Args:
        policy_path: trained policy (``.zip`` from training or ``.onnx``; a group rule ``.json``), or ``{name: path}`` to compare
            several trained policies against one set of nominal runs (the first one's network gives the
            untrained policy's architecture).
        catalog: the catalog the policies index (``None``: :func:`~wmpc_fmi.rl.switching.default_catalog`).
        track: evaluation track (built-in name, file or shared-data name).
        out_dir: output folder.
        duration: lap duration [s] (paper: 110 s = 5500 steps).
        start_index: reference point the car starts on.
        seed: seed of the untrained policy's random network.
        env_options: environment options (the track list is replaced by ``track``; the deviation
            limit, switching time and speed-profile settings are used); default: the training run's
            ``config.yaml`` next to the first ``.zip`` policy, else :class:`EnvOptions` defaults.
        figures: draw the figures.
        figure_prefix: prefix of the figure file names.
        reported: published points ``{name: (rms_lat_m, rms_vel_mps)}`` (e.g. the authors' agent) that are not
            driven here: each gets its exclusive hypervolume against this run's nominal front, as a row of kind
            ``reported``.
        perturb: the plant's perturbation for every run (:mod:`wmpc_fmi.sim.perturb`; a file, mapping or
            Perturbation; ``None``: the plant is the model).
        run_in_s: every run (policies, untrained, nominal sets, expert) is placed this much reference time
            before ``start_index`` and scored from the start point on (:func:`drive`; 0: no run-in).

    Returns:
        The summary dict (also in ``summary.json``).

    Raises:
        PolicyError: a policy's action count differs from the catalog, or a policy name is reserved.
        ConfigError: the track cannot be loaded.
    """
    from ..common.extras import require_extra

    require_extra("rl", "the RL evaluation")
    from .env import WmpcEnv

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    cat = resolve_catalog(catalog)
    paths = _policy_paths(policy_path)
    pols = {}
    run_env = None
    for name, path in paths.items():
        pols[name] = load_policy(path, cat)
        check_action_count(pols[name].n_actions, cat, where=str(path))
        if path.suffix in (".zip", ".pt"):
            opts_k, hash_k = run_config(path)
            if hash_k and hash_k != cat.content_hash:
                raise PolicyError(f"{path}: trained on catalog {hash_k[:12]}…, given {cat.content_hash[:12]}… "
                                  f"({cat.source})")
            run_env = run_env or opts_k
    base = env_options or run_env or EnvOptions()
    opts = dataclasses.replace(base, tracks=(track,), random_start=False, start_index=start_index,
                               episode_length=int(math.ceil((duration + run_in_s) / base.switching_time)) + 1)
    ref = load_track(track, usage_lat=opts.usage_lat, usage_lon=opts.usage_lon)
    # nominal runs use the catalog plus the expert set as one more (never chosen by a policy)
    ext = Catalog(np.vstack([cat.theta, THETA_EXPERT[None, :]]), cat.default)
    env = WmpcEnv(opts, ext, references=[ref], perturb=perturb)
    for name, pol in pols.items():
        fitted = getattr(pol, "profile", None) if getattr(pol, "needs_position", False) else None
        if fitted and fitted != env.profile.name:
            logger.warning("evaluate: %s was fitted under the %r profile, evaluated under %r", paths[name], fitted,
                           env.profile.name)
    runs: list[RunTrace] = []
    lap = {"duration": duration, "start_index": start_index, "run_in_s": float(run_in_s)}
    try:
        for name, pol in pols.items():
            logger.info("evaluate %s on %s: policy %s", name, ref.name, paths[name])
            runs.append(drive(env, pol, name=name, kind="trained", **lap))
        # always an untrained row: the first SB3 policy's architecture, else SB3's default (ONNX, rule)
        sb3 = [p for p in pols.values() if isinstance(p, SB3Policy)]
        spec_env = WmpcEnv(opts, cat, references=[ref])
        try:
            runs.append(drive(env, untrained_policy(sb3[0] if sb3 else None, spec_env, seed), name="untrained",
                              kind="untrained", **lap))
        finally:
            spec_env.close()
        for k in range(len(cat)):
            runs.append(drive(env, ConstantPolicy(k), name=f"set_{k:02d}", kind="nominal", **lap))
        runs.append(drive(env, ConstantPolicy(len(cat)), name="expert", kind="expert", **lap))
    finally:
        env.close()
    rows = [summarize_run(r, opts.reward) for r in runs]
    for name, (lat, vel) in (reported or {}).items():
        if name in {r["name"] for r in rows}:
            raise PolicyError(f"evaluate: reported point {name!r} has the name of a run")
        if not (math.isfinite(lat) and math.isfinite(vel) and lat > 0 and vel > 0):
            raise PolicyError(f"evaluate: reported point {name!r} = ({lat}, {vel}): need two positive RMS values")
        rows.append({"name": name, "kind": "reported", "rms_lat_m": float(lat), "rms_vel_mps": float(vel),
                     "completed": True})
    summary = front_analysis(rows)
    summary.update({"track": ref.name, "duration_s": duration, "start_index": start_index,
                    "run_in_s": float(run_in_s), "run_in_from": run_in_start(ref, start_index, run_in_s)[0],
                    "policy": {k: portable_path(v) for k, v in paths.items()},
                    "policy_sha256": {k: file_sha256(v) for k, v in paths.items() if Path(str(v)).is_file()},
                    "evaluation_version": env_evaluation_version(opts, cat),
                    "catalog_hash": cat.content_hash, "catalog_size": len(cat), "catalog_source": portable_path(cat.source),
                    "env_options": _plain(dataclasses.asdict(opts)),
                    **({"perturbation": env.perturbation.to_dict()} if env.perturbation is not None else {})})
    for r in rows:
        r["exclusive_hv"] = summary["policies"].get(r["name"], {}).get("exclusive_hv", "")
        r["exclusive_hv_pct"] = summary["policies"].get(r["name"], {}).get("exclusive_hv_pct", "")
        r["dominated_by"] = summary["policies"].get(r["name"], {}).get("dominated_by", "")
        r["on_front"] = r["name"] in summary["front"]
    with (out / "results.csv").open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    np.savez_compressed(out / "traces.npz", **{f"{r.name}__{k}": getattr(r, k) for r in runs
                                               for k in ("s", "lat_dev", "vel_dev", "action")})
    if figures:
        from .plots import evaluation_figures

        summary["figures"] = [str(p) for p in evaluation_figures(runs, rows, summary, ref, out, prefix=figure_prefix)]
        (out / "summary.json").write_text(json.dumps(summary, indent=1))
    return summary


def evaluate_tracks(policy_path, tracks, *, out_dir: str | Path, **kwargs) -> dict:
    """:func:`evaluate` on each of ``tracks`` (into ``out_dir/<track>``) and one table across them.

    The table (``tracks_summary.json`` and ``tracks_summary.md`` in ``out_dir``) has, per track and per
    non-nominal run (the policies, the untrained one, the expert set), RMS lateral and velocity deviation,
    whether it completed, whether a nominal set dominates it, its exclusive hypervolume [% of the front's] and
    whether it lies within the nominal front's spread. ``kwargs`` are :func:`evaluate`'s.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    per_track = {}
    for track in tracks:
        s = evaluate(policy_path, track=track, out_dir=out / Path(str(track)).stem, **kwargs)
        per_track[s["track"]] = s
    table = {"tracks": list(per_track), "catalog_hash": next(iter(per_track.values()))["catalog_hash"] if per_track
             else None, "results": {t: {"front": s["front"], "hv_front": s["hv_front"], "ref_point": s["ref_point"],
                                        "policies": s["policies"]} for t, s in per_track.items()}}
    (out / "tracks_summary.json").write_text(json.dumps(table, indent=1))
    lines = ["| track | run | RMS lat [m] | RMS vel [m/s] | completed | dominated by | exclusive HV | within spread |",
             "|---|---|---|---|---|---|---|---|"]
    for t, s in per_track.items():
        for name, p in s["policies"].items():
            lines.append(f"| {t} | {name} | {p['rms_lat_m']:.4f} | {p['rms_vel_mps']:.4f} | {p['completed']} | "
                         f"{p['dominated_by'] or '—'} | {p['exclusive_hv_pct']:+.2f} % | {p['within_spread']} |")
    (out / "tracks_summary.md").write_text("\n".join(lines) + "\n")
    return table


def front_analysis(rows: list[dict]) -> dict:
    """Nominal front, reference point, hypervolumes and each non-nominal run's exclusive share."""
    nominal = [r for r in rows if r["kind"] == "nominal" and r["completed"]]
    if not nominal:
        return {"front": [], "ref_point": None, "hv_front": 0.0, "policies": {},
                "note": "no nominal run completed the lap"}
    Y = np.array([[r["rms_lat_m"], r["rms_vel_mps"]] for r in nominal])
    ref_point = REF_POINT_FACTOR * Y.max(axis=0)
    hv = hypervolume_2d(Y, ref_point)
    front = [nominal[i]["name"] for i in np.flatnonzero(pareto_mask(Y))]
    pols = {}
    for r in rows:
        if r["kind"] == "nominal":
            continue
        y = np.array([r["rms_lat_m"], r["rms_vel_mps"]])
        ex = exclusive_hypervolume(y, Y, ref_point) if r["completed"] else 0.0
        dom = [nominal[i]["name"] for i in dominated_by(y, Y)]
        pols[r["name"]] = {"rms_lat_m": r["rms_lat_m"], "rms_vel_mps": r["rms_vel_mps"], "completed": r["completed"],
                           "exclusive_hv": ex, "exclusive_hv_pct": 100.0 * ex / hv if hv > 0 else 0.0,
                           "dominated": bool(dom), "dominated_by": " ".join(dom),
                           "within_spread": bool(np.all(y <= Y.max(axis=0)))}
    return {"front": front, "ref_point": ref_point.tolist(), "hv_front": hv, "policies": pols}
