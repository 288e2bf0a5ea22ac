"""Benchmark: wall time of the full heuristic protocol, and of single 10,000-step episodes (docs/task.md §7).

    python benchmarks/bench_protocol.py                 # both parts, all cores, default fidelity
    python benchmarks/bench_protocol.py --runs 5        # a shorter protocol (5 runs per cell)
    python benchmarks/bench_protocol.py --episodes-only # only the per-episode timings
    python benchmarks/bench_protocol.py --protocol-only --controllers random-walk,home-route,odneat \
        --fidelity default,paper                        # the three-arm protocol in two fidelity modes, same run

Part 1 runs ``swarm-relay sweep``'s engine on the paper's protocol for random walk and pre-programmed (2 x 2 x 3 x 30
= 360 episodes) into a fresh temporary results file, so nothing is skipped. The target is <= 2 minutes on 2 cores.
With several fidelity modes (``--fidelity default,paper``) each mode's protocol runs in turn, ``--rounds`` times,
and the ratio of each mode's median wall time to the first mode's is printed (the ratio is what carries over
between machines and loads).

Part 2 times one 10,000-step episode (no early stop on connection) per controller and group size in this process,
as the reference's figures are for its simulation loop only: random walk 20 robots 5.7 s, 10 robots 3.5 s,
pre-programmed 20 robots 5.9 s.

The machine's load average is printed with the results: on a shared machine other processes slow everything down.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path


def _episode_timings(repeats: int) -> list[dict]:
    from baselines import make_controller
    from baselines.evaluate import run_episode
    from swarm_relay.reference import REFERENCE_SPEED_S
    from swarm_relay_env import make_config

    rows = []
    for controller, n in (("random-walk", 10), ("random-walk", 20), ("home-route", 20)):
        cfg = make_config(arena="4x4", n_robots=n, terminate_on_connection=False)
        run_episode(make_controller(controller), make_config(cfg, max_cycles=50), 0)  # warm-up (numba caches)
        best = float("inf")
        for r in range(repeats):
            res = run_episode(make_controller(controller), cfg, 2 + r)
            best = min(best, res.wall_time_s)
        rows.append({"controller": controller, "n_robots": n, "steps": cfg.max_cycles, "seconds": round(best, 3),
                     "steps_per_s": round(cfg.max_cycles / best), "reference_s": REFERENCE_SPEED_S.get((controller, n))})
    return rows


def _protocol(runs: int, workers: int | None, fidelity: str, controllers: tuple[str, ...] | None = None) -> dict:
    from swarm_relay.results import read_results
    from swarm_relay.sweep import SweepSpec, default_workers, run_sweep

    spec = SweepSpec(runs=runs, fidelity=fidelity, **({"controllers": controllers} if controllers else {}))
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.jsonl"
        t0 = time.perf_counter()
        outcome = run_sweep(spec, path, workers=workers, progress=sys.stderr.isatty())
        wall = time.perf_counter() - t0
        recs = read_results(path).records
    steps = sum(r["steps"] for r in recs)
    return {"episodes": outcome.completed, "workers": workers or default_workers(), "wall_s": round(wall, 1),
            "env_steps": steps, "episode_cpu_s": round(sum(r["wall_time_s"] for r in recs), 1),
            "steps_per_s": round(steps / wall), "fidelity": fidelity}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--runs", type=int, default=30, help="runs per cell (default 30: the paper's 360 episodes)")
    p.add_argument("--workers", type=int, default=None, help="worker processes (default: all cores)")
    p.add_argument("--fidelity", default="default",
                   help="fidelity mode, or several comma-separated to compare (default: default)")
    p.add_argument("--controllers", default=None,
                   help="comma-separated controllers of the protocol (default: random-walk,home-route)")
    p.add_argument("--rounds", type=int, default=1, help="with several fidelity modes: rounds of all modes")
    p.add_argument("--repeats", type=int, default=2, help="repeats of each 10,000-step episode (best is kept)")
    p.add_argument("--episodes-only", action="store_true", help="skip the protocol")
    p.add_argument("--protocol-only", action="store_true", help="skip the single-episode timings")
    p.add_argument("--json", action="store_true", help="print one JSON object at the end")
    args = p.parse_args(argv)
    out: dict = {"cpus": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()}
    out["load_before"] = [round(x, 2) for x in os.getloadavg()]
    if not args.protocol_only:
        out["episodes"] = _episode_timings(args.repeats)
        print("| controller | robots | 10,000 steps (s) | steps/s | reference (s) |")
        print("|---|---|---|---|---|")
        for r in out["episodes"]:
            print(f"| {r['controller']} | {r['n_robots']} | {r['seconds']:.2f} | {r['steps_per_s']:,} | "
                  f"{r['reference_s'] if r['reference_s'] is not None else '-'} |")
    if not args.episodes_only:
        modes = [m.strip() for m in args.fidelity.split(",") if m.strip()]
        controllers = tuple(c.strip() for c in args.controllers.split(",")) if args.controllers else None
        walls: dict[str, list[float]] = {m: [] for m in modes}
        out["protocol"] = []
        for _ in range(max(1, args.rounds) if len(modes) > 1 else 1):
            for mode in modes:
                prot = _protocol(args.runs, args.workers, mode, controllers)
                out["protocol"].append(prot)
                walls[mode].append(prot["wall_s"])
                print(f"\nprotocol ({mode}): {prot['episodes']} episodes, {prot['env_steps']:,} env steps in "
                      f"{prot['wall_s']} s on {prot['workers']} workers ({prot['steps_per_s']:,} steps/s; "
                      f"{prot['episode_cpu_s']} s of episode time)")
        if len(modes) > 1:
            import statistics

            base = statistics.median(walls[modes[0]])
            for mode in modes:
                med = statistics.median(walls[mode])
                print(f"{mode}: median {med:.1f} s over {len(walls[mode])} rounds, {med / base:.2f} x {modes[0]}")
    out["load_after"] = [round(x, 2) for x in os.getloadavg()]
    print(f"load average before {out['load_before']}, after {out['load_after']} on {out['cpus']} CPUs")
    if args.json:
        print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
