"""Time odNEAT alone (no environment): microseconds per swarm step for 20 robots, 7 inputs, 2 outputs.

Synthetic task: random IR-like inputs; the energy rule has docs/task.md §4's shape (energy := 1 when the
robot's two outputs are within 0.05 of each other, a stand-in for "on the home route in optimal range"; := 0
on a rare random "collision"; else -0.001), so controllers mature, fail and are replaced. Every message
broadcast in one step reaches all other robots the next step (all-to-all: the reference's unlimited range;
broadcasts happen every 10 steps). Only odNEAT calls are timed (``act_all`` + ``end_step_all``); building
inputs and inboxes is not. Numba compilation is excluded by a warm-up run (its time is printed separately).
The "median-block estimate" scales the median time of 100-step blocks to the whole run: it discounts
preemption on a busy machine.

Usage: python benchmarks/bench_odneat.py [--steps 10000] [--robots 20] [--repeats 3] [--seed 0]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from odneat import OdneatConfig, OdneatSwarm

BLOCK = 100  # steps per timing block; the median block resists other processes on a busy machine


def run(n_steps: int, n_robots: int, seed: int, config: OdneatConfig) -> dict[str, float]:
    """One synthetic episode; returns timings (s) and event counts."""
    swarm = OdneatSwarm(n_robots, 7, 2, config, seed=seed)
    task_rng = np.random.default_rng(seed + 1_000_003)
    inputs = task_rng.random((n_steps, n_robots, 7))
    collide = task_rng.random((n_steps, n_robots)) < 0.002
    values = np.empty(n_robots)
    is_delta = np.empty(n_robots, dtype=bool)
    inboxes: list[list] | None = None
    t_act = t_end = 0.0
    block = np.zeros(n_steps // BLOCK + 1)  # odNEAT time per block of BLOCK steps
    n_messages = 0
    cpu0 = time.process_time()
    for t in range(n_steps):
        t0 = time.perf_counter()
        out = swarm.act_all(inputs[t])
        t1 = time.perf_counter()
        still = np.abs(out[:, 0] - out[:, 1]) < 0.05
        values[:] = -0.001
        is_delta[:] = True
        values[still] = 1.0
        is_delta[still] = False
        hit = collide[t] & ~still
        values[hit] = 0.0
        is_delta[hit] = False
        t2 = time.perf_counter()
        sent = swarm.end_step_all(values, inboxes, is_delta=is_delta)
        t3 = time.perf_counter()
        t_act += t1 - t0
        t_end += t3 - t2
        block[t // BLOCK] += (t1 - t0) + (t3 - t2)
        msgs = [m for m in sent if m is not None]
        n_messages += len(msgs)
        inboxes = [[m for m in msgs if m.sender_id != i] for i in range(n_robots)] if msgs else None
    cpu = time.process_time() - cpu0
    stats = swarm.stats()
    full = block[: n_steps // BLOCK]
    return {
        "robust_s": float(np.median(full)) * n_steps / BLOCK if len(full) else t_act + t_end,
        "cpu_s": cpu,
        "act_s": t_act,
        "end_s": t_end,
        "messages": float(n_messages),
        "replacements": float(sum(s["replacements"] for s in stats)),
        "accepted": float(sum(s["genomes_accepted"] for s in stats)),
        "rejected_tabu": float(sum(s["genomes_rejected_tabu"] for s in stats)),
        "known": float(sum(s["genomes_known"] for s in stats)),
        "species": float(np.mean([s["species_count"] for s in stats])),
        "population": float(np.mean([s["population_size"] for s in stats])),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=10_000)
    parser.add_argument("--robots", type=int, default=20)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    cfg = OdneatConfig()
    t0 = time.perf_counter()
    run(1200, 4, 123, cfg)  # compile (or load cached) numba kernels, past the first replacements
    print(f"warm-up (numba compile or cache load): {time.perf_counter() - t0:.2f} s")
    for r in range(args.repeats):
        res = run(args.steps, args.robots, args.seed + r, cfg)
        total = res["act_s"] + res["end_s"]
        us = 1e6 / args.steps
        print(
            f"run {r}: {args.steps} steps x {args.robots} robots: odneat {total:.3f} s "
            f"({total * us:.1f} us/step: act_all {res['act_s'] * us:.1f}, "
            f"end_step_all {res['end_s'] * us:.1f}); median-block estimate {res['robust_s']:.3f} s "
            f"({res['robust_s'] * us:.1f} us/step); whole loop incl. glue: {res['cpu_s']:.3f} s CPU; "
            f"{res['messages']:.0f} broadcasts, {res['replacements']:.0f} replacements, "
            f"{res['known']:.0f} known / {res['accepted']:.0f} accepted / "
            f"{res['rejected_tabu']:.0f} tabu-rejected genomes, "
            f"mean species {res['species']:.1f}, mean population {res['population']:.1f}"
        )


if __name__ == "__main__":
    main()
