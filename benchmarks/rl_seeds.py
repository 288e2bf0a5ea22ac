"""The learned arm's reliability over training seeds, and any policy on the paper's protocol.

    python benchmarks/rl_seeds.py eval POLICY.pt [--runs 30]         # one policy, the 6 paper cells
    python benchmarks/rl_seeds.py seeds --seeds 1 2 3 4 5 --out runs/seeds [--set total_steps=500000]

``eval`` runs a PPO policy file on the protocol ``swarm-relay reproduce`` runs the PPO arm with (fidelity
``paper``: compiled kinematics, the reference's wall rule, sequential routing; 10,000-step episodes; run r uses
seed r + 2), 30 runs per cell by default, on the batched env (``baselines.evaluate.run_episodes_batched``: the
same episodes as ``run_episode``), and prints per cell the median time to connectivity with its 95 % bootstrap
interval (``baselines.report.median_ci``) and the connected runs.

``seeds`` trains the default recipe (``PPOConfig()``, with ``--set`` overrides) once per seed, one training at a
time, then evaluates each run's kept policy (``best.pt``) as ``eval`` does; it writes ``OUT/summary.json`` (every
cell of every seed), ``OUT/curves.csv`` (each seed's periodic evaluations) and, with matplotlib,
``OUT/curves.png`` (median and range over the seeds of the periodic evaluation's success rate and median time).
Numbers go to docs/rl.md, never into tests.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

CELLS = ("2x5:10", "2x5:15", "2x5:20", "4x4:10", "4x4:15", "4x4:20")


def _median_ci(x):
    from swarm_relay.report import median_ci

    return median_ci(x)


def evaluate(policy: str, runs: int = 30, first_run: int = 0, deterministic: bool | None = None) -> list[dict]:
    """Per cell: median [95 % CI], connected runs, mean distance, and the wall time of the cell."""
    from baselines.evaluate import run_episodes_batched
    from baselines.ppo import PPOController
    from baselines.ppo.envs import fidelity_overrides
    from swarm_relay_env import paper_preset

    rows = []
    for cell in CELLS:
        arena, n = cell.split(":")
        cfg = dataclasses.replace(paper_preset(arena, int(n)), **fidelity_overrides("paper"))
        seeds = [r + 2 for r in range(first_run, first_run + runs)]
        t = time.perf_counter()
        res = run_episodes_batched(lambda: PPOController(policy, deterministic=deterministic), cfg, seeds, num_envs=8)
        times = [r.time_to_connectivity for r in res]
        lo, hi = _median_ci(times)
        rows.append({"cell": cell, "median": float(np.median(times)), "ci": [lo, hi],
                     "connected": sum(r.connected for r in res), "runs": len(res),
                     "distance_m": float(np.mean([r.distance_m for r in res])),
                     "wall_s": round(time.perf_counter() - t, 1)})
    return rows


def _print(rows: list[dict], title: str) -> None:
    print(title)
    for r in rows:
        print(f"  {r['cell']}: {r['median']:.0f} [{r['ci'][0]:.0f}, {r['ci'][1]:.0f}] {r['connected']}/{r['runs']}"
              f"  ({r['distance_m']:.0f} m, {r['wall_s']} s)", flush=True)


def _parse_sets(sets: list[str]) -> dict:
    out = {}
    for s in sets:
        k, _, v = s.partition("=")
        try:
            out[k] = json.loads(v)
        except json.JSONDecodeError:
            out[k] = v
    return {k: tuple(v) if isinstance(v, list) else v for k, v in out.items()}


def seeds_main(args: argparse.Namespace) -> None:
    from baselines import ppo

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    summary = {}
    curves = []
    for seed in args.seeds:
        cfg = ppo.PPOConfig(**{**_parse_sets(args.set), "seed": seed, "out_dir": str(out / f"seed{seed}")})
        t = time.perf_counter()
        result = ppo.train(cfg)
        wall = time.perf_counter() - t
        policy = result.best_checkpoint or result.checkpoint
        rows = evaluate(str(policy), runs=args.runs)
        _print(rows, f"seed {seed}: trained {result.global_step} env steps in {wall:.0f} s; {policy}")
        summary[seed] = {"train_wall_s": wall, "global_step": result.global_step, "policy": str(policy), "cells": rows}
        curves += [{"seed": seed, **e} for e in result.evaluations]
        (out / "summary.json").write_text(json.dumps(summary, indent=1))
    with open(out / "curves.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(curves[0]))
        w.writeheader()
        w.writerows(curves)
    plot(out / "curves.csv", out / "curves.png")


def plot(curves_csv: Path, dest: Path) -> None:
    """Median and range over seeds of the periodic evaluation, per cell: success rate and median time."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib is not installed: no plot")
        return
    with open(curves_csv, newline="") as f:
        rows = list(csv.DictReader(f))
    fig, axes = plt.subplots(2, 6, figsize=(18, 5.5), sharex=True)
    for j, cell in enumerate(CELLS):
        cr = [r for r in rows if r["scenario"] == cell]
        steps = sorted({int(r["global_step"]) for r in cr})
        for i, (key, label) in enumerate((("connected", "connected fraction"), ("median_time", "median time"))):
            vals = []
            for s in steps:
                v = [float(r[key]) / (float(r["episodes"]) if key == "connected" else 1.0)
                     for r in cr if int(r["global_step"]) == s]
                vals.append((np.median(v), min(v), max(v)))
            v = np.array(vals)
            ax = axes[i, j]
            ax.plot(np.array(steps) / 1e6, v[:, 0], color="C0")
            ax.fill_between(np.array(steps) / 1e6, v[:, 1], v[:, 2], color="C0", alpha=0.25)
            ax.set_title(cell if i == 0 else "")
            if j == 0:
                ax.set_ylabel(label)
            if i == 1:
                ax.set_xlabel("env steps (M)")
    fig.tight_layout()
    fig.savefig(dest, dpi=80)
    print(f"wrote {dest}")


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    e = sub.add_parser("eval")
    e.add_argument("policy")
    e.add_argument("--runs", type=int, default=30)
    e.add_argument("--sampled", action="store_true", help="sampled actions instead of what the file records")
    e.add_argument("--mean", action="store_true", help="mean actions instead of what the file records")
    s = sub.add_parser("seeds")
    s.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4, 5])
    s.add_argument("--out", default="runs/seeds")
    s.add_argument("--runs", type=int, default=30)
    s.add_argument("--set", action="append", default=[], help="PPOConfig override key=value (JSON values)")
    p = sub.add_parser("plot")
    p.add_argument("curves_csv")
    p.add_argument("dest")
    args = ap.parse_args(argv)
    if args.cmd == "eval":
        det = False if args.sampled else True if args.mean else None
        _print(evaluate(args.policy, runs=args.runs, deterministic=det), args.policy)
    elif args.cmd == "seeds":
        seeds_main(args)
    else:
        plot(Path(args.curves_csv), Path(args.dest))


if __name__ == "__main__":
    main()
