"""The controller's envelope: how far the plant may differ from the NMPC's model before a lap leaves the corridor.

A matrix over the perturbation factors of :mod:`wmpc_fmi.sim.perturb` (friction, actuator delay, actuator lag,
mass and yaw inertia, sensor noise) x tracks x controllers (fixed catalog sets and the shipped policy), each
cell a lap driven in pieces from spread starts (:class:`EnvelopeOptions`). One factor at a time: the factor
walks its grid from the model's value towards harder until a level fails (some cell leaves the 2 m corridor),
then the boundary is bisected between the last level that holds and the first that fails down to the factor's
tolerance. Then combined corners (pairs of factors, and all of them, each at a fraction of its own boundary).

Every cell's result goes to ``cells.jsonl`` in the output folder as it is driven (the run resumes from it);
``envelope.json`` holds the boundaries, ``envelope.md`` the report, ``envelope_*.png`` the plots.
:func:`store_in_catalog` adds the envelope to a catalog's latest certification record.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import ConfigError
from ..mpc.catalog import Catalog
from ..sim.perturb import Perturbation, SensorNoise
from ..vehicle import SIM_DT

logger = logging.getLogger(__name__)

#: version of the envelope's method (factor grids and tolerances, the start scheme, the holding rule); stored with
#: every envelope and compared by ``wmpc verify`` (raise it when any of them changes)
ENVELOPE_VERSION = 1

#: the noise one unit of ``noise_scale`` means (the issue's example file: 2 cm, 0.2 deg, 0.05 m/s, 0.2 deg/s)
BASE_NOISE = SensorNoise(pos_m=0.02, yaw_rad=0.0035, vel_mps=0.05, yaw_rate_rps=0.0035, seed=1)


@dataclass(frozen=True)
class Factor:
    """One perturbation factor: its value on the model, the grid towards harder, the bisection tolerance."""

    name: str
    nominal: float
    levels: tuple
    tol: float
    unit: str = ""

    def perturbation(self, value: float, base: Perturbation | None = None) -> Perturbation:
        base = base or Perturbation()
        if self.name == "noise_scale":
            return base.replace(noise=dataclasses.replace(BASE_NOISE), noise_scale=float(value))
        return base.replace(**{self.name: float(value)})


FACTORS = {
    "mu_scale": Factor("mu_scale", 1.0, (0.8, 0.7, 0.6, 0.5), 0.05, "x"),
    "delay_s": Factor("delay_s", 0.0, (0.1, 0.12, 0.15, 0.2, 0.3), 0.01, "s"),
    "lag_s": Factor("lag_s", 0.0, (0.3, 0.4, 0.6), 0.05, "s"),
    "mass_scale": Factor("mass_scale", 1.0, (1.3, 1.6), 0.05, "x"),
    "noise_scale": Factor("noise_scale", 0.0, (3.0, 10.0), 0.5, "x base noise"),
}


@dataclass(frozen=True)
class EnvelopeOptions:
    """What :func:`run_envelope` drives.

    Attributes:
        tracks: track names (built-in, file or shared-data names).
        sets: catalog sets driven as fixed-weight NMPCs.
        policy: a policy file (``.onnx``, ``.zip``, ``.json``) that picks sets every switching time, or ``None``.
        factors: names of :data:`FACTORS` to bisect.
        duration: seconds of a lap (split over the starts).
        starts: spread starts per lap: start ``k`` at reference point ``k n / starts`` drives
            ``duration / starts`` s; start 0 is the start line with the profile's start, the others are placed
            ``run_in_s`` of reference time earlier on the reference's own motion (``consistent``) and drive
            that much more. The corridor is checked from the first step.
        run_in_s: the run-in [s].
        max_lat_dev: the corridor half width [m].
        usage: g-g usage of computed speed profiles (tracks with their own speed keep it).
        corners: fractions of each factor's boundary at which the combined corners are driven.
        complete: drive every cell of a level that fails too (else a level stops at its first departure: its
            verdict is the same, and the bisection costs a fraction).
        model_delay_s: the actuator delay the controller is told and compensates
            (:class:`~wmpc_fmi.mpc.assumptions.ControllerAssumptions`) on every perturbed level; the nominal level, the
            reference of every comparison, is driven by the controller as it is.
        model_mu_scale: the friction the controller is built for on every perturbed level (its model, its g-g-v
            constraint and the reference's speed profile; :func:`~wmpc_fmi.mpc.assumptions.assumed_vehicle`).
        estimate_friction: the controller estimates the friction online on every perturbed level
            (:class:`~wmpc_fmi.mpc.assumptions.FrictionEstimator`).
        friction_prior: the friction the estimate starts from (``None``: the default,
            :data:`~wmpc_fmi.mpc.assumptions.FRICTION_PRIOR`; 1: no prior).
    """

    tracks: tuple = ("monteblanco", "modena")
    sets: tuple = (0, 8, 16)  # the shipped 17-set catalog's first, middle and last (default_sets)
    policy: str | None = None
    factors: tuple = tuple(FACTORS)
    duration: float = 110.0
    starts: int = 4
    run_in_s: float = 2.0
    max_lat_dev: float = 2.0
    usage: float = 0.85
    corners: tuple = (0.5,)
    complete: bool = False
    model_delay_s: float = 0.0
    model_mu_scale: float = 1.0
    estimate_friction: bool = False
    friction_prior: float | None = None

    def __post_init__(self):
        problems = []
        unknown = [f for f in self.factors if f not in FACTORS]
        if unknown:
            problems.append(f"factors {unknown} (valid: {', '.join(FACTORS)})")
        if not (self.duration > 0 and int(self.starts) >= 1 and 0 <= self.run_in_s < 30 and self.max_lat_dev > 0
                and 0 < self.usage <= 1):
            problems.append(f"duration={self.duration}, starts={self.starts}, run_in_s={self.run_in_s}, "
                            f"max_lat_dev={self.max_lat_dev}, usage={self.usage} (valid: > 0, >= 1, [0, 30), > 0, (0, 1])")
        if not self.tracks or not (self.sets or self.policy):
            problems.append("need at least one track and one set or a policy")
        if problems:
            raise ConfigError("envelope: " + "; ".join(problems))
        for k in ("tracks", "sets", "factors", "corners"):
            object.__setattr__(self, k, tuple(getattr(self, k)))

    def controllers(self) -> list[str]:
        return [f"set_{k}" for k in self.sets] + (["policy"] if self.policy else [])


def default_sets(n_sets: int) -> tuple:
    """The fixed sets an envelope drives by default: a catalog's first, middle and last (its extremes of the
    fronts' order and one between)."""
    if n_sets < 1:
        raise ConfigError("envelope: the catalog has no sets")
    return tuple(sorted({0, n_sets // 2, n_sets - 1}))


@dataclass
class _Cache:
    """The cells driven so far (from ``cells.jsonl``), keyed by (perturbation hash, track, controller, start)."""

    path: Path
    rows: dict = field(default_factory=dict)

    def load(self):
        if self.path.is_file():
            for line in self.path.read_text().splitlines():
                if line.strip():
                    r = json.loads(line)
                    self.rows[(r["perturbation_hash"], r["track"], r["controller"], r["start"])] = r
        return self

    def add(self, row: dict) -> None:
        self.rows[(row["perturbation_hash"], row["track"], row["controller"], row["start"])] = row
        with self.path.open("a") as fh:
            fh.write(json.dumps(row) + "\n")


class EnvelopeRun:
    """The matrix of one :class:`EnvelopeOptions` on one catalog, resumable from its output folder."""

    def __init__(self, catalog: Catalog, opts: EnvelopeOptions, out_dir, *, progress: bool = True):
        from ..track import load_track

        self.catalog, self.opts, self.out = catalog, opts, Path(out_dir)
        self.out.mkdir(parents=True, exist_ok=True)
        bad = [k for k in opts.sets if not 0 <= int(k) < len(catalog)]
        if bad:
            raise ConfigError(f"envelope: sets {bad} are not in the catalog (0..{len(catalog) - 1})")
        self.refs = []
        for t in opts.tracks:
            try:
                self.refs.append(load_track(t, usage_lat=opts.usage, usage_lon=opts.usage))
            except (ValueError, OSError) as exc:
                raise ConfigError(f"envelope: cannot load track {t!r}: {exc}") from exc
        self._check_cells_identity()
        self.cache = _Cache(self.out / "cells.jsonl").load()
        self.progress = progress
        self._policy = None
        self._nominal_logs: dict = {}
        self._t0 = time.perf_counter()
        self._driven = 0

    def cells_identity(self) -> dict:
        """What a cell's result depends on besides its key (perturbation, track, controller, start): the catalog,
        the policy file, the options that shape a lap, what the controller assumes, the method and the evaluation
        version. A folder's ``cells.jsonl`` is resumed only under the same (``cells_identity.json``)."""
        o = self.opts
        ident = record_identity(self.catalog, o)
        keep = ("duration", "starts", "run_in_s", "max_lat_dev", "usage", "model_delay_s", "model_mu_scale",
                "estimate_friction", "friction_prior")
        out = {"catalog_hash": ident["catalog_hash"], "policy_sha256": ident["policy_sha256"],
               "envelope_version": ident["envelope_version"], "evaluation_id": ident["evaluation_version"]["id"],
               **{k: getattr(o, k) for k in keep}}
        if o.estimate_friction:  # cells driven by an older estimator are not resumed (only where it is on)
            from ..mpc.assumptions import FRICTION_ESTIMATOR_VERSION

            out["friction_estimator"] = FRICTION_ESTIMATOR_VERSION
        return out

    def _check_cells_identity(self) -> None:
        f = self.out / "cells_identity.json"
        now = self.cells_identity()
        if f.is_file():
            was = json.loads(f.read_text())
            diff = [f"{k} {was.get(k)!r} -> {now[k]!r}" for k in now if was.get(k) != now[k]]
            if diff:
                raise ConfigError(f"{self.out}: its cells.jsonl was driven under other settings ({'; '.join(diff)}); "
                                  "resume it with the same ones, or use another --out")
        elif (self.out / "cells.jsonl").is_file():
            logger.warning("%s: cells.jsonl without cells_identity.json (made before it was recorded): resumed as it "
                           "is", self.out)
        f.write_text(json.dumps(now, indent=1) + "\n")

    # -- one lap's pieces
    def _policy_for(self, name: str):
        from .policy import ConstantPolicy, load_policy

        if name == "policy":
            if self._policy is None:
                self._policy = load_policy(self.opts.policy, self.catalog)
            return self._policy
        return ConstantPolicy(int(name.split("_")[1]))

    def _drive(self, env, ti: int, controller: str, k: int):
        """Drive start ``k`` of track ``ti``; the concatenated :class:`~wmpc_fmi.sim.lap.LapLog` parts."""
        from ..sim.lap import LapLog

        o = self.opts
        ref = self.refs[ti]
        i0 = k * ref.n_points // o.starts
        run_in = o.run_in_s if k > 0 else 0.0
        i_drive = ref.index_before(i0, run_in) if run_in else i0
        start = "consistent" if k > 0 else None
        n_target = int(round((o.duration / o.starts + run_in) / SIM_DT))
        env.options = dataclasses.replace(env.options, start=start)
        obs, info = env.reset(options={"track": ti, "start_index": i_drive})
        pol = self._policy_for(controller)
        pol.reset()
        raw_input = bool(getattr(pol, "raw_input", False))
        needs_position = bool(getattr(pol, "needs_position", False))
        parts, n = [], 0
        while n < n_target:
            if needs_position:
                pol.locate(env.reference, env.position)
            a = int(pol.step(info["raw_observation"] if raw_input else obs))
            obs, _, term, trunc, info = env.step(a)
            parts.append(env.last_log)
            n += len(env.last_log.t)
            if term or trunc:
                break
        arrays = {f.name: np.concatenate([getattr(p, f.name) for p in parts])[:n_target]
                  for f in dataclasses.fields(LapLog) if isinstance(getattr(parts[0], f.name), np.ndarray)}
        arrays["t"] = SIM_DT * np.arange(len(arrays["s"])) - run_in
        log = LapLog(**arrays, stopped_early=any(p.stopped_early for p in parts), mu_scale=parts[0].mu_scale,
                     meta=parts[0].meta)
        return log, i0

    def _cell(self, env, p: Perturbation, ti: int, controller: str, k: int) -> dict:
        from ..sim.metrics import departure, deviation_from_nominal

        key = (p.content_hash, self.refs[ti].name, controller, k)
        if key in self.cache.rows:  # resumed: a nominal row without its log gives no vs_nominal to later cells
            return self.cache.rows[key]
        log, i0 = self._drive(env, ti, controller, k)
        self._driven += 1
        ref = self.refs[ti]
        dep = departure(log, self.opts.max_lat_dev, ref)
        lat = np.abs(log.lat_dev)
        row = {"perturbation_hash": p.content_hash, "perturbation": p.to_dict(), "track": ref.name,
               "controller": controller, "start": k, "start_index": i0, "in_corridor": dep is None,
               "departure": dep, "max_abs_lat_m": float(np.nanmax(lat)) if len(lat) else None,
               "rms_lat_m": float(np.sqrt(np.nanmean(log.lat_dev ** 2))) if len(lat) else None,
               "rms_vel_mps": float(np.sqrt(np.nanmean(log.vel_dev ** 2))) if len(lat) else None,
               "max_gg_applied": float(np.nanmax(log.gg_applied)) if len(lat) and np.isfinite(log.gg_applied).any()
               else None, "driven_s": float(len(log.t) * SIM_DT)}
        if p.is_nominal:
            self._nominal_logs[key] = log
        else:
            nom = self._nominal_logs.get((Perturbation().content_hash, ref.name, controller, k))
            if nom is not None:
                row["vs_nominal"] = deviation_from_nominal(log, nom, float(ref.s[-1] + ref.ds[-1]))
        self.cache.add(row)
        return row

    def evaluate(self, p: Perturbation, label: str = "") -> dict:
        """Every cell under ``p``; ``{"holds": bool, "cells": [...], "departures": [...]}``."""
        from .config import EnvOptions
        from .switching import SwitchingLoop

        o = self.opts
        from ..mpc.assumptions import ControllerAssumptions

        assume = ControllerAssumptions(o.model_delay_s, o.model_mu_scale, o.estimate_friction, o.friction_prior)
        assume = None if assume.is_nominal or p.is_nominal else assume
        refs = self.refs
        if assume is not None and assume.model_mu_scale != 1.0:
            from ..track import load_track
            from ..vehicle import load_vehicle_params

            if getattr(self, "_refs_assumed", None) is None:
                self._refs_assumed = [load_track(t, **assume.reference_options(load_vehicle_params(), o.usage))
                                      for t in o.tracks]
            refs = self._refs_assumed
        env = SwitchingLoop(EnvOptions(tracks=o.tracks, random_start=False, episode_length=10 ** 6,
                                       max_lat_dev=o.max_lat_dev, usage_lat=o.usage, usage_lon=o.usage),
                            self.catalog, references=refs, perturb=None if p.is_nominal else p, assume=assume)
        t0 = time.perf_counter()
        cells = []
        nominal_fails = self._nominal_failures()
        try:
            for ti in range(len(self.refs)):
                for c in o.controllers():
                    for k in range(o.starts):
                        r = self._cell(env, p, ti, c, k)
                        cells.append(r)
                        judged = (r["track"], r["controller"], r["start"]) not in nominal_fails
                        if not (r["in_corridor"] or p.is_nominal or o.complete or not judged):
                            raise StopIteration
        except StopIteration:
            pass
        finally:
            env.close()
        nominal_fails = self._nominal_failures()
        judged = [r for r in cells if (r["track"], r["controller"], r["start"]) not in nominal_fails]
        out = {"perturbation": p.to_dict(), "label": label, "describe": p.describe(),
               "holds": all(r["in_corridor"] for r in judged), "cells": len(cells),
               "departures": [{k_: r[k_] for k_ in ("track", "controller", "start", "departure")}
                              for r in judged if not r["in_corridor"]]}
        if self.progress:
            el = time.perf_counter() - self._t0
            logger.info("envelope: %-40s %s (%d departures of %d cells; %.0f s, %d laps driven, %.0f s total)",
                        label or p.describe(), "holds" if out["holds"] else "FAILS", len(out["departures"]),
                        len(cells), time.perf_counter() - t0, self._driven, el)
        return out

    def _nominal_failures(self) -> set:
        h = Perturbation().content_hash
        return {(r["track"], r["controller"], r["start"]) for key, r in self.cache.rows.items()
                if key[0] == h and not r["in_corridor"]}

    def check(self, p: Perturbation) -> dict:
        """Every cell under ``p`` and nominally, each perturbed cell's rms lateral deviation against its nominal
        one's; writes ``check.json``. ``{"holds", "max_rms_ratio", "cells": [...]}``."""
        self.opts = dataclasses.replace(self.opts, complete=True)
        self.evaluate(Perturbation(), "nominal")
        r = self.evaluate(p, p.describe())
        h0, h1 = Perturbation().content_hash, p.content_hash
        cells = []
        for (h, track, c, k), row in sorted(self.cache.rows.items(), key=lambda kv: (kv[0][1], kv[0][2], kv[0][3])):
            if h != h1:
                continue
            nom = self.cache.rows.get((h0, track, c, k))
            ratio = row["rms_lat_m"] / nom["rms_lat_m"] if nom and nom["rms_lat_m"] else None
            cells.append({"track": track, "controller": c, "start": k, "in_corridor": row["in_corridor"],
                          "rms_lat_m": row["rms_lat_m"], "nominal_rms_lat_m": nom["rms_lat_m"] if nom else None,
                          "rms_ratio": ratio, "max_abs_lat_m": row["max_abs_lat_m"]})
        ratios = [c["rms_ratio"] for c in cells if c["rms_ratio"] is not None]
        lap = {}
        for c in cells:  # per lap (track, controller): rms over its starts' samples, weighted by time driven alike
            key = (c["track"], c["controller"])
            lap.setdefault(key, [[], []])
            lap[key][0].append(c["rms_lat_m"] ** 2)
            lap[key][1].append(c["nominal_rms_lat_m"] ** 2 if c["nominal_rms_lat_m"] else np.nan)
        laps = [{"track": t, "controller": c, "rms_lat_m": float(np.sqrt(np.mean(a))),
                 "nominal_rms_lat_m": float(np.sqrt(np.mean(b))),
                 "rms_ratio": float(np.sqrt(np.mean(a) / np.mean(b)))} for (t, c), (a, b) in lap.items()]
        out = {"perturbation": p.to_dict(), "describe": p.describe(), "model_delay_s": self.opts.model_delay_s,
               "model_mu_scale": self.opts.model_mu_scale, "estimate_friction": self.opts.estimate_friction,
               "options": _plain(dataclasses.asdict(self.opts)), "holds": r["holds"], "departures": r["departures"],
               "max_rms_ratio_start": max(ratios) if ratios else None,
               "max_rms_ratio_lap": max(x["rms_ratio"] for x in laps) if laps else None, "laps": laps, "cells": cells,
               "command": getattr(self, "command", "")}
        (self.out / "check.json").write_text(json.dumps(out, indent=1) + "\n")
        return out

    # -- the matrix
    def bisect(self, f: Factor) -> dict:
        """Walk ``f``'s grid, then bisect between the last level that holds and the first that fails."""
        levels = []
        ok_v, bad_v = f.nominal, None
        for v in f.levels:
            r = self.evaluate(f.perturbation(v), f"{f.name} = {v:g}")
            levels.append({"value": v, **{k: r[k] for k in ("holds", "departures")}})
            if r["holds"]:
                ok_v = v
            else:
                bad_v = v
                break
        if bad_v is not None:
            while abs(bad_v - ok_v) > f.tol * (1 + 1e-9):
                mid = round(0.5 * (ok_v + bad_v), 6)
                r = self.evaluate(f.perturbation(mid), f"{f.name} = {mid:g} (bisection)")
                levels.append({"value": mid, **{k: r[k] for k in ("holds", "departures")}})
                if r["holds"]:
                    ok_v = mid
                else:
                    bad_v = mid
        first = next((lv for lv in levels if lv["value"] == bad_v), None)
        return {"factor": f.name, "unit": f.unit, "nominal": f.nominal, "holds_to": ok_v, "fails_at": bad_v,
                "tolerance": f.tol, "levels": levels, "first_departures": first["departures"] if first else []}

    def run(self) -> dict:
        """The whole matrix; writes ``envelope.json``, ``envelope.md`` and the plots. Returns the envelope."""
        o = self.opts
        nominal = self.evaluate(Perturbation(), "nominal")
        boundaries = {name: self.bisect(FACTORS[name]) for name in o.factors}
        corners = []
        # corners: the factors that fail somewhere on their grid (the others hold everywhere it went)
        names = [n for n in o.factors if boundaries[n]["fails_at"] is not None and boundaries[n]["holds_to"] != FACTORS[n].nominal]
        for frac in o.corners:
            combos = [(a, b) for i, a in enumerate(names) for b in names[i + 1:]] + ([tuple(names)] if len(names) > 2 else [])
            for combo in combos:
                p = Perturbation()
                for n in combo:
                    f = FACTORS[n]
                    v = f.nominal + frac * (boundaries[n]["holds_to"] - f.nominal)
                    p = f.perturbation(round(v, 6), p)
                r = self.evaluate(p, f"corner {'+'.join(combo)} at {frac:g} of their boundaries")
                corners.append({"factors": list(combo), "fraction": frac, "perturbation": p.to_dict(),
                                "describe": p.describe(), "holds": r["holds"], "departures": r["departures"]})
        env = {"options": _plain(dataclasses.asdict(o)), **record_identity(self.catalog, o),
               "nominal_failures": sorted(map(list, self._nominal_failures())), "nominal_holds": nominal["holds"],
               "boundaries": boundaries, "corners": corners,
               "summary": {n: {"holds_to": b["holds_to"], "fails_at": b["fails_at"]} for n, b in boundaries.items()},
               "command": getattr(self, "command", "")}
        (self.out / "envelope.json").write_text(json.dumps(env, indent=1) + "\n")
        write_report(env, list(self.cache.rows.values()), self.out)
        return env


def _plain(d):
    """JSON-plain, with every path as artefacts record it (:func:`~wmpc_fmi.common.files.portable_path`)."""
    from ..common.files import portable_path

    out = json.loads(json.dumps(d, default=lambda v: portable_path(v) if isinstance(v, Path) else str(v)))
    if isinstance(out, dict) and isinstance(out.get("policy"), str):
        out["policy"] = portable_path(out["policy"])  # the options' policy file (a str field)
    return out


def record_identity(catalog: Catalog, o: EnvelopeOptions) -> dict:
    """What an envelope was measured on, as ``wmpc verify`` checks it: the catalog's content hash, the hash of each
    set it drove (:func:`~wmpc_fmi.mpc.catalog.set_hash`), the policy file's sha256, the evaluation version of its
    laps (:func:`~wmpc_fmi.sim.version.evaluation_version`: the paper loop on its tracks at its usage) and
    :data:`ENVELOPE_VERSION`."""
    from ..common.files import file_sha256
    from ..mpc.catalog import set_hash
    from ..sim.version import evaluation_version

    return {"catalog_hash": catalog.content_hash,
            "set_hashes": {str(k): set_hash(catalog.theta[int(k)]) for k in o.sets},
            "policy_sha256": file_sha256(o.policy) if o.policy else None,
            "evaluation_version": evaluation_version("paper", o.tracks, track_options={
                "usage_lat": o.usage, "usage_lon": o.usage}),
            "envelope_version": ENVELOPE_VERSION}


def write_report(env: dict, rows: list[dict], out: Path) -> list[Path]:
    """``envelope.md`` and ``envelope_boundaries.png`` / ``envelope_departures.png`` from an envelope and its cells."""
    out = Path(out)
    lines = ["# Envelope", "", f"Catalog `{env['catalog_hash'][:12]}`, options `{json.dumps(env['options'])}`.", "",
             "| factor | holds to | fails at | tolerance | first departures (track, controller, start: t, s, side) |",
             "|---|---|---|---|---|"]
    for n, b in env["boundaries"].items():
        deps = "; ".join(f"{d['track']} {d['controller']} #{d['start']}: t {d['departure']['t_s']:.1f} s, "
                         f"s {d['departure']['s_m']:.0f} m, {d['departure'].get('curve_side', d['departure']['side'])}, "
                         f"{d['departure']['v_mps']:.1f} m/s" for d in b["first_departures"][:6])
        more = f" (+{len(b['first_departures']) - 6})" if len(b["first_departures"]) > 6 else ""
        lines.append(f"| {n} | {b['holds_to']:g} | {'-' if b['fails_at'] is None else format(b['fails_at'], 'g')} | "
                     f"{b['tolerance']:g} | {deps}{more} |")
    if env["corners"]:
        lines += ["", "| corner | holds | departures |", "|---|---|---|"]
        for c in env["corners"]:
            lines.append(f"| {c['describe']} | {c['holds']} | {len(c['departures'])} |")
    if env["nominal_failures"]:
        lines += ["", f"Cells that leave the corridor on the model itself (not judged): {env['nominal_failures']}"]
    (out / "envelope.md").write_text("\n".join(lines) + "\n")
    figs = []
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..common.figures import save_figure
    bs = env["boundaries"]
    fig, axes = plt.subplots(1, max(1, len(bs)), figsize=(3.2 * max(1, len(bs)), 3.2), squeeze=False)
    for ax, (n, b) in zip(axes[0], bs.items()):
        vs = [lv["value"] for lv in b["levels"]]
        ax.scatter(vs, [1 if lv["holds"] else 0 for lv in b["levels"]],
                   c=["tab:green" if lv["holds"] else "tab:red" for lv in b["levels"]])
        ax.axvline(b["holds_to"], color="tab:green", ls="--")
        if b["fails_at"] is not None:
            ax.axvline(b["fails_at"], color="tab:red", ls=":")
        ax.set_xlabel(f"{n} [{b['unit']}]")
        ax.set_yticks([0, 1], ["fails", "holds"])
    figs.append(save_figure(fig, out / "envelope_boundaries.png",
                            title="envelope: every lap in the corridor (green) or a departure (red)"))
    deps = [r for r in rows if not r["in_corridor"] and r.get("departure")]
    if deps:
        fig, ax = plt.subplots(figsize=(7, 3.5))
        tracks = sorted({r["track"] for r in deps})
        for i, t in enumerate(tracks):
            own = [r for r in deps if r["track"] == t]
            ax.scatter([r["departure"]["s_m"] for r in own], [r["departure"]["v_mps"] for r in own], label=t,
                       marker="ox^sd"[i % 5], alpha=0.6)
        ax.set_xlabel("arc length at departure [m]")
        ax.set_ylabel("speed at departure [m/s]")
        ax.legend()
        figs.append(save_figure(fig, out / "envelope_departures.png", title="where the perturbed laps left the corridor"))
    return figs


def combine(envelopes: dict) -> dict:
    """One envelope of several runs (e.g. one per track, run side by side): per factor the run whose boundary lies
    closest to the model's value decides (``holds_to``: every run holds there; ``fails_at``: the nearest failure);
    each run's own boundaries stay under ``runs``.

    Args:
        envelopes: ``{name: envelope}`` (each :meth:`EnvelopeRun.run`'s ``envelope.json``).
    """
    summary = {}
    for n in sorted({f for e in envelopes.values() for f in e["summary"]}):
        nom = FACTORS[n].nominal
        own = {k: e["summary"][n] for k, e in envelopes.items() if n in e["summary"]}
        holds = min((b["holds_to"] for b in own.values()), key=lambda v: abs(v - nom))
        fails = [b["fails_at"] for b in own.values() if b["fails_at"] is not None]
        summary[n] = {"holds_to": holds, "fails_at": min(fails, key=lambda v: abs(v - nom)) if fails else None,
                      "decided_by": sorted(k for k, b in own.items() if b["holds_to"] == holds)}
    first = next(iter(envelopes.values()))
    ident = {}
    if all("evaluation_version" in e for e in envelopes.values()):
        ev = {k: v for k, v in first["evaluation_version"].items() if k != "id"}  # one id per run, not one of all
        ev["tracks"] = {t: d for e in envelopes.values() for t, d in e["evaluation_version"]["tracks"].items()}
        ev["ids"] = {k: e["evaluation_version"].get("id") for k, e in envelopes.items()}
        ident = {"set_hashes": first.get("set_hashes"), "policy_sha256": first.get("policy_sha256"),
                 "evaluation_version": ev, "envelope_version": first.get("envelope_version")}
    return {"summary": summary, "options": {**first["options"], "tracks": sorted(
        {t for e in envelopes.values() for t in e["options"]["tracks"]})},
            "catalog_hash": first["catalog_hash"], **ident,
            "corners": [c for e in envelopes.values() for c in e["corners"]],
            "nominal_failures": [f for e in envelopes.values() for f in e["nominal_failures"]],
            "runs": {k: {"summary": e["summary"], "command": e.get("command", "")} for k, e in envelopes.items()},
            "command": "; ".join(e.get("command", "") for e in envelopes.values())}


#: the fields of :func:`record_identity` besides the catalog hash
IDENTITY = ("set_hashes", "policy_sha256", "evaluation_version", "envelope_version")


def store_in_catalog(catalog: Catalog, env: dict) -> Catalog:
    """``catalog`` with ``env``'s summary added to its latest certification record (``provenance.certification
    .envelope``; an additive field: the record's other fields and the earlier certifications stay as they are)."""
    prov = dict(catalog.provenance or {})
    rec = dict(prov.get("certification") or {})
    rec["envelope"] = {"summary": env["summary"], "options": env["options"], "corners": [
        {k: c[k] for k in ("factors", "fraction", "describe", "holds")} for c in env["corners"]],
        "nominal_failures": env["nominal_failures"], "command": env.get("command", ""),
        **{k: env[k] for k in ("catalog_hash", *IDENTITY) if k in env},
        **({"runs": env["runs"]} if "runs" in env else {})}
    prov["certification"] = rec
    return dataclasses.replace(catalog, provenance=prov)
