"""``python -m wmpc_fmi.rl.curves``: learning curves of PPO and fitted Q from one evaluation.

Each learner's policies at several budgets (PPO checkpoints, fitted-Q fits on the first N states) are evaluated
together by ``wmpc rl evaluate`` (one set of nominal runs). This reads that evaluation's ``summary.json`` and the
runs' own records - PPO's ``progress.csv`` (steps and wall time per rollout; a resumed run's clock restarts and
is added up here), fitted Q's ``fqi.json`` (intervals driven, collection and fit time) - and plots each policy's
exclusive hypervolume against the closed-loop intervals the learner drove and against its wall time, with the
group rule and the untrained policy as lines. It also writes the points as JSON beside the figure.
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

from ..errors import ConfigError


def ppo_budget(run_dir: str | Path, steps: int) -> dict:
    """Env steps (= intervals) and wall seconds of a PPO run when it had done ``steps`` (its progress.csv)."""
    path = Path(run_dir) / "progress.csv"
    if not path.is_file():
        raise ConfigError(f"{path}: no progress.csv (not a PPO run folder of wmpc rl train)")
    total, last, wall = 0.0, 0.0, None
    with path.open() as fh:
        for row in csv.DictReader(fh):
            w = float(row["wall_s"])
            if w < last:  # a resumed session: its clock restarts
                total += last
            last = w
            if int(row["num_timesteps"]) >= steps and wall is None:
                wall = total + w
    if wall is None:
        wall = total + last
    return {"intervals": int(steps), "wall_s": wall}


def fqi_budget(run_dir: str | Path) -> dict:
    """Intervals driven and wall seconds (collection and fit) of a fitted-Q run (its fqi.json)."""
    path = Path(run_dir) / "fqi.json"
    if not path.is_file():
        raise ConfigError(f"{path}: no fqi.json (not a run folder of wmpc rl fqi)")
    d = json.loads(path.read_text())
    return {"intervals": int(d["intervals_driven"]), "wall_s": float(d["wall_s"]), "states": int(d["states"])}


def learning_curves(summary: str | Path, fqi: dict, ppo: dict, out: str | Path) -> dict:
    """Plot and write the curves; ``fqi``: ``{policy name: run folder}``, ``ppo``: ``{policy name: (run folder,
    steps)}``, the names those of the evaluation's policies."""
    s = json.loads(Path(summary).read_text())
    pols = s["policies"]
    points = []
    for learner, items in (("fitted Q", {k: fqi_budget(v) for k, v in fqi.items()}),
                           ("PPO", {k: ppo_budget(*v) for k, v in ppo.items()})):
        for name, b in items.items():
            if name not in pols:
                raise ConfigError(f"{summary}: no policy {name!r} (it has {sorted(pols)})")
            points.append({"learner": learner, "policy": name, **b, "exclusive_hv_pct": pols[name]["exclusive_hv_pct"],
                           "dominated": pols[name]["dominated"]})
    from .plots import _plt

    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), sharey=True)
    for ax, key, label in ((axes[0], "intervals", "closed-loop intervals driven (80 steps each)"),
                           (axes[1], "wall_s", "wall time [s]")):
        for learner, c in (("fitted Q", "C3"), ("PPO", "C0")):
            pts = sorted((p for p in points if p["learner"] == learner), key=lambda p: p[key])
            if pts:
                ax.plot([p[key] for p in pts], [p["exclusive_hv_pct"] for p in pts], "o-", color=c, label=learner)
        for name, c in (("rule", "C2"), ("untrained", "0.5")):
            if name in pols:
                ax.axhline(pols[name]["exclusive_hv_pct"], color=c, ls="--", lw=1,
                           label=f"{'group rule' if name == 'rule' else name} ({pols[name]['exclusive_hv_pct']:+.2f} %)")
        ax.set_xscale("log")
        ax.set_xlabel(label)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("exclusive hypervolume [% of the nominal front]")
    axes[0].legend(fontsize=8)
    fig.suptitle(f"{s['track']}: {s['catalog_size']}-set catalog {s['catalog_hash'][:12]}, {s['duration_s']:.0f} s lap")
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=130)
    plt.close(fig)
    res = {"summary": str(summary), "track": s["track"], "points": points,
           "rule_pct": pols.get("rule", {}).get("exclusive_hv_pct"),
           "untrained_pct": pols.get("untrained", {}).get("exclusive_hv_pct"), "figure": str(out)}
    out.with_suffix(".json").write_text(json.dumps(res, indent=1))
    return res


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--summary", required=True, help="summary.json of a wmpc rl evaluate run")
    ap.add_argument("--fqi", nargs="*", default=[], metavar="NAME=RUN", help="fitted-Q policies and their run folders")
    ap.add_argument("--ppo", nargs="*", default=[], metavar="NAME=RUN:STEPS", help="PPO policies, run folder and steps")
    ap.add_argument("-o", "--output", required=True, help="figure (.png); the points go beside it as .json")
    a = ap.parse_args(argv)

    def pairs(items):
        out = {}
        for it in items:
            k, sep, v = it.partition("=")
            if not sep:
                raise ConfigError(f"{it!r}: expected NAME=VALUE")
            out[k] = v
        return out

    ppo = {}
    for k, v in pairs(a.ppo).items():
        run, sep, steps = v.rpartition(":")
        if not sep or not steps.isdigit():
            raise ConfigError(f"--ppo {k}={v}: expected NAME=RUN:STEPS")
        ppo[k] = (run, int(steps))
    res = learning_curves(a.summary, pairs(a.fqi), ppo, a.output)
    for p in res["points"]:
        print(f"{p['learner']:8s} {p['policy']:10s} {p['intervals']:8d} intervals {p['wall_s']:8.0f} s  "
              f"exclusive HV {p['exclusive_hv_pct']:+.2f} %")
    print(f"wrote {res['figure']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
