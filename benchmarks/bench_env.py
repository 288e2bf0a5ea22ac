"""Steps per second of swarm_relay_v0 through the ParallelEnv API, and a per-stage breakdown.

Usage: python benchmarks/bench_env.py [--steps 3000] [--robots 10 20] [--substeps 4]

Random actions (a new draw every 100 steps, as a random walk), default config, terminate_on_connection=False.
The breakdown times each stage of a step in isolation on the same states (physics, IR sensors, comms/routes,
observation building, infos building); 'API overhead' is the rest (action parsing, dicts, rewards).
Numbers vary with machine load: compare stages as ratios within one run.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from swarm_relay_env import swarm_relay_v0
from swarm_relay_env.comms import compute_network
from swarm_relay_env.sensors import ir_readings


def bench(n: int, steps: int, substeps: int) -> dict[str, float]:
    env = swarm_relay_v0.parallel_env(n_robots=n, terminate_on_connection=False, physics_substeps=substeps)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    pool = [{a: rng.uniform(-1, 1, 2).astype(np.float32) for a in env.agents} for _ in range(64)]
    for k in range(200):  # warm-up (numba compiled and cached on first import)
        env.step(pool[k % 64])
    t = time.perf_counter()
    for k in range(steps):
        env.step(pool[(k // 100) % 64])
    api_us = (time.perf_counter() - t) / steps * 1e6
    # stage breakdown on the final state
    phys = env._physics
    wheels = np.full((n, 2), 0.1)
    reps = max(200, steps // 5)

    def timeit(fn):
        t0 = time.perf_counter()
        for _ in range(reps):
            fn()
        return (time.perf_counter() - t0) / reps * 1e6

    cfg = env.config
    out = {
        "api_us": api_us,
        "physics_us": timeit(lambda: phys.step(wheels)),
        "sensors_us": timeit(lambda: ir_readings(phys.poses, env._geom, out=env._ir, rays_out=env._rays)),
        "comms_us": timeit(lambda: compute_network(phys.poses, cfg.home_xy, cfg.sink_xy, cfg.comm_range_m,
                                                   cfg.optimal_range_m, cfg.routing, previous=env._net_prev,
                                                   out=env._net)),
        "observations_us": timeit(env._observations),
        "infos_us": timeit(lambda: env._infos(phys.wall_contact, [[] for _ in range(n)])),
    }
    out["api_overhead_us"] = out["api_us"] - sum(v for k, v in out.items() if k != "api_us")
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--robots", type=int, nargs="+", default=[10, 20])
    ap.add_argument("--substeps", type=int, default=4)
    args = ap.parse_args()
    print(f"| robots | steps/s | us/step | physics | sensors | comms | observations | infos | rest |")
    print("|---|---|---|---|---|---|---|---|---|")
    for n in args.robots:
        r = bench(n, args.steps, args.substeps)
        print(f"| {n} | {1e6 / r['api_us']:,.0f} | {r['api_us']:.0f} | {r['physics_us']:.0f} | {r['sensors_us']:.1f} | "
              f"{r['comms_us']:.1f} | {r['observations_us']:.1f} | {r['infos_us']:.1f} | {r['api_overhead_us']:.0f} |")


if __name__ == "__main__":
    main()
