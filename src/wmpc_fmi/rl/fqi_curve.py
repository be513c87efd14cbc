"""``python -m wmpc_fmi.rl.fqi_curve``: fitted Q's learning curve over seeds (states collected -> exclusive
hypervolume on validation starts), with intervals.

``evaluate`` drives every policy named ``<variant>_n<states>_s<seed>`` (fits on the first ``states`` states of
the pool of ``seed``, ``wmpc rl fqi --data``), the group rule and the untrained net from validation starts of the
training tracks (:func:`wmpc_fmi.rl.spread.start_points` ``validation``: never a reported point, with the
spread evaluation's run-in), every catalog set as a nominal NMPC from each start, and writes each policy's
exclusive hypervolume per start (``curve_evaluation.json``). The starts go through
:func:`wmpc_fmi.mobo.executor.map_calls` (``--workers``, ``--executor ray``).

``plot`` reads that file: per variant, states and track, the mean over seeds and starts with a 95 % interval
from a two-level bootstrap (seeds resampled, then starts within each: the spread between seeds counts as
well as the spread between starts), and the same for the paired difference to the group rule; the figure
and a JSON beside it.
"""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path

import numpy as np

from ..errors import ConfigError

#: the policy names of a curve: variant, states, seed
NAME = re.compile(r"^(?P<variant>.+)_n(?P<states>\d+)_s(?P<seed>\d+)$")


def evaluate_curve(policies: dict, catalog, env, *, starts: int, take=None, duration: float = 110.0,
                   run_in_s: float = 2.0, out_dir, executor: str = "local", workers: int = 1,
                   address: str | None = None) -> Path:
    """Drive ``policies`` (``{name: file}``; ``rule`` is the group rule) from the validation starts of every
    track of ``env.tracks`` (``starts`` of them, or those of indices ``take``); write ``curve_evaluation.json``.

    Returns:
        Its path.
    """
    import dataclasses

    from ..mobo.executor import map_calls
    from ..mpc.catalog import Catalog
    from ..track import load_track
    from .spread import _start_row, start_points

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    cat = catalog if isinstance(catalog, Catalog) else Catalog.load(catalog)
    env = dataclasses.replace(env, start=env.start or "consistent")
    calls = []
    for track in env.tracks:
        pts = start_points(load_track(track, usage_lat=env.usage_lat, usage_lon=env.usage_lon), starts, "validation")
        if take is not None:
            bad = [k for k in take if not 0 <= int(k) < len(pts)]
            if bad:
                raise ConfigError(f"--take {bad}: the validation set has starts 0..{len(pts) - 1}")
            pts = [pts[int(k)] for k in take]
        calls += [(dict(policies), cat, env, track, i, float(duration), float(run_in_s), 0,
                   str(out / Path(str(track)).stem / f"start_{i}")) for i in pts]
    rows = map_calls(_start_row, calls, executor=executor, workers=workers, address=address)
    result = {"start_set": "validation", "starts": int(starts), "take": None if take is None else [int(k) for k in take],
              "duration_s": float(duration), "run_in_s": float(run_in_s), "catalog_hash": cat.content_hash,
              "policies": {n: str(p) for n, p in policies.items()}, "tracks": {}}
    for call, row in zip(calls, rows):
        result["tracks"].setdefault(str(call[3]), []).append(row)
    path = out / "curve_evaluation.json"
    path.write_text(json.dumps(result, indent=1) + "\n")
    return path


def merge_evaluations(results: list[dict], alias: dict | None = None) -> dict:
    """One ``curve_evaluation.json`` dict from several made at the same starts with the same settings (each
    start's policies pooled); ``alias`` renames policies (``{old: new}``, e.g. the same weights fitted under
    another variant's name).

    Raises:
        ConfigError: the files differ in catalog, run-in, duration or starts, or give one policy two values.
    """
    alias = alias or {}
    out = None
    for res in results:
        res = json.loads(json.dumps(res))
        for rows in res["tracks"].values():
            for r in rows:
                for key in ("exclusive_hv_pct", "completed"):
                    r[key] = {alias.get(n, n): v for n, v in r[key].items()}
        res["policies"] = {alias.get(n, n): v for n, v in res["policies"].items()}
        if out is None:
            out = res
            continue
        for key in ("catalog_hash", "run_in_s", "duration_s"):
            if res[key] != out[key]:
                raise ConfigError(f"merge: {key} {res[key]!r} differs from {out[key]!r}")
        if {t: [r["start_index"] for r in rows] for t, rows in res["tracks"].items()} != \
                {t: [r["start_index"] for r in rows] for t, rows in out["tracks"].items()}:
            raise ConfigError("merge: the evaluations have other tracks or starts")
        for t, rows in res["tracks"].items():
            for mine, theirs in zip(out["tracks"][t], rows):
                for n, v in theirs["exclusive_hv_pct"].items():
                    if n in mine["exclusive_hv_pct"] and abs(mine["exclusive_hv_pct"][n] - v) > 1e-9:
                        raise ConfigError(f"merge: {n} on {t} from point {mine['start_index']}: "
                                          f"{mine['exclusive_hv_pct'][n]} and {v}")
                    mine["exclusive_hv_pct"][n] = v
                    mine["completed"][n] = theirs["completed"][n]
        out["policies"].update(res["policies"])
    return out


def two_level_interval(values: np.ndarray, *, n_resamples: int = 10_000, seed: int = 0) -> dict:
    """Mean of ``values (seeds, starts)`` and a 95 % percentile interval from resampling the seeds and then,
    for each, its starts (both with replacement)."""
    v = np.asarray(values, float)
    rng = np.random.default_rng(seed)
    n_s, n_t = v.shape
    si = rng.integers(n_s, size=(n_resamples, n_s))
    ti = rng.integers(n_t, size=(n_resamples, n_s, n_t))
    means = v[si[:, :, None], ti].mean(axis=(1, 2))
    lo, hi = np.percentile(means, [2.5, 97.5])
    return {"mean": float(v.mean()), "low": float(lo), "high": float(hi), "seeds": int(n_s), "starts": int(n_t),
            "per_seed": [float(x) for x in v.mean(axis=1)]}


def curve_points(result: dict, variants=None) -> dict:
    """``{track: {variant: [{states, exclusive_hv_pct, minus_rule}, ...]}}`` from a ``curve_evaluation.json``
    dict, plus each track's ``rule`` and ``untrained`` means over the starts.

    Raises:
        ConfigError: a variant and state count without the same seeds on every start.
    """
    out = {}
    for track, rows in result["tracks"].items():
        groups: dict = {}
        for name in result["policies"]:
            m = NAME.match(name)
            if m and (variants is None or m["variant"] in variants):
                groups.setdefault(m["variant"], {}).setdefault(int(m["states"]), []).append(name)

        def pct(n, rows=rows):
            return np.array([r["exclusive_hv_pct"][n] for r in rows], float)

        per = {}
        for variant, by_n in groups.items():
            pts = []
            for n, names in sorted(by_n.items()):
                v = np.stack([pct(x) for x in names])
                p = {"states": n, "names": names, "exclusive_hv_pct": two_level_interval(v)}
                if "rule" in result["policies"]:
                    p["minus_rule"] = two_level_interval(v - pct("rule")[None, :])
                pts.append(p)
            per[variant] = pts
        base = {b: float(pct(b).mean()) for b in ("rule", "untrained") if all(b in r["exclusive_hv_pct"] for r in rows)}
        out[track] = {"variants": per, **base, "starts": [r["start_index"] for r in rows]}
    return out


def plot_curve(result: dict, path: str | Path, variants=None) -> dict:
    """Plot :func:`curve_points` (one panel per track) to ``path`` and write the points beside it (.json)."""
    from .plots import _plt

    pts = curve_points(result, variants)
    plt = _plt()
    fig, axes = plt.subplots(1, len(pts), figsize=(5.2 * len(pts), 4.0), squeeze=False)
    for ax, (track, d) in zip(axes[0], pts.items()):
        for j, (variant, ps) in enumerate(d["variants"].items()):
            x = np.array([p["states"] for p in ps], float) * (1 + 0.03 * (j - 0.5 * (len(d["variants"]) - 1)))
            m = np.array([p["exclusive_hv_pct"]["mean"] for p in ps])
            lo = m - np.array([p["exclusive_hv_pct"]["low"] for p in ps])
            hi = np.array([p["exclusive_hv_pct"]["high"] for p in ps]) - m
            ax.errorbar(x, m, yerr=[lo, hi], fmt="o-", capsize=3, color=f"C{j}", label=variant)
        for b, c in (("rule", "C2"), ("untrained", "0.5")):
            if b in d:
                ax.axhline(d[b], color=c, ls="--", lw=1, label=f"{'group rule' if b == 'rule' else b} ({d[b]:+.2f} %)")
        ax.set_xscale("log")
        ax.set_xlabel("states collected (x catalog sets tried from each)")
        ax.set_ylabel("exclusive hypervolume [% of the start's front]")
        seeds = {p["exclusive_hv_pct"]["seeds"] for ps in d["variants"].values() for p in ps}
        ax.set_title(f"{track}: {len(d['starts'])} validation starts, {'/'.join(map(str, sorted(seeds)))} seeds",
                     fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=130)
    plt.close(fig)
    path.with_suffix(".json").write_text(json.dumps({"catalog_hash": result["catalog_hash"], "run_in_s": result["run_in_s"],
                                                      "duration_s": result["duration_s"], "tracks": pts}, indent=1) + "\n")
    return pts


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    e = sub.add_parser("evaluate", help="drive the policies from validation starts")
    e.add_argument("--config", required=True, help="training/rl_*.yaml: the environment (tracks, starts, profile)")
    e.add_argument("--catalog", required=True, help="the catalog the policies index")
    e.add_argument("--policy", nargs="+", required=True, metavar="NAME=FILE",
                   help="<variant>_n<states>_s<seed>=q_policy.pt ..., rule=rule.json")
    e.add_argument("--starts", type=int, default=8, help="validation starts per track (default 8)")
    e.add_argument("--take", type=int, nargs="+", help="only these of them (indices)")
    e.add_argument("--duration", type=float, default=110.0)
    e.add_argument("--run-in", type=float, default=2.0, help="run-in before each start [s] (default 2)")
    e.add_argument("--workers", type=int, default=1)
    e.add_argument("--executor", choices=("local", "ray"), default="local")
    e.add_argument("--address")
    e.add_argument("--out", required=True)
    p = sub.add_parser("plot", help="the curve with intervals over seeds and starts")
    p.add_argument("evaluation", nargs="+", help="curve_evaluation.json (several: made at the same starts, pooled)")
    p.add_argument("--alias", nargs="*", default=[], metavar="OLD=NEW", help="rename policies")
    p.add_argument("--json", help="write the pooled evaluation here")
    p.add_argument("--variants", nargs="+", help="plot only these variants (default: every one)")
    p.add_argument("-o", "--output", required=True, help="figure (.png); the points go beside it as .json")
    a = ap.parse_args(argv)
    if a.cmd == "evaluate":
        from .config import load_config

        pols = {}
        for it in a.policy:
            k, sep, v = it.partition("=")
            if not sep:
                raise ConfigError(f"--policy {it!r}: expected NAME=FILE")
            pols[k] = v
        path = evaluate_curve(pols, a.catalog, load_config(a.config, smoke=False).env, starts=a.starts, take=a.take,
                              duration=a.duration, run_in_s=a.run_in, out_dir=a.out, executor=a.executor,
                              workers=a.workers, address=a.address)
        print(path)
        return 0
    alias = dict(x.split("=", 1) for x in a.alias)
    res = merge_evaluations([json.loads(Path(f).read_text()) for f in a.evaluation], alias)
    if a.json:
        Path(a.json).write_text(json.dumps(res, indent=1) + "\n")
    pts = plot_curve(res, a.output, a.variants)
    for track, d in pts.items():
        print(f"{track}: rule {d.get('rule', float('nan')):+.2f} %, untrained {d.get('untrained', float('nan')):+.2f} %")
        for variant, ps in d["variants"].items():
            for q in ps:
                m = q["exclusive_hv_pct"]
                r = q.get("minus_rule")
                print(f"  {variant:12s} {q['states']:5d} states: {m['mean']:+.2f} % [{m['low']:+.2f}, {m['high']:+.2f}]"
                      + (f"  - rule {r['mean']:+.2f} [{r['low']:+.2f}, {r['high']:+.2f}]" if r else ""))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
