"""Steps per second of swarm_relay_v0 through the ParallelEnv API, and a per-stage breakdown.

Usage: python benchmarks/bench_env.py [--steps 3000] [--robots 10 20] [--substeps 4] [--repeats 3]

Random actions (float32 arrays, a new draw every 100 steps, as a random walk), default config,
terminate_on_connection=False. ``us/step`` is the best of ``--repeats`` timed runs of ``--steps`` env.step() calls
after 200 warm-up steps (numba kernels are compiled once and cached on disk). ``step_arrays us/step``: the same
episode through ``env.step_arrays`` (actions as one array; no obs, rewards or infos dicts), timed alternately with
``env.step``. ``kinematic``: both again with ``physics='kinematic'`` (compiled kinematics instead of pymunk), in
the same alternation.

A step is one call of the batched compiled step (``swarm_relay_env.fused.batch_step``, a batch of one arena);
``IR kernel alone`` and ``network kernel alone`` are the IR and network kernels timed alone (through their public
wrappers) on the final state. Numbers vary with machine load: compare as ratios within one run, and repeat.
``benchmarks/bench_vector.py`` times the batched env.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from swarm_relay_env import swarm_relay_v0
from swarm_relay_env.comms import NetworkState, compute_network
from swarm_relay_env.sensors import SensorGeometry, ir_readings


def _run(env, pool, steps: int) -> float:
    env.reset(seed=0)
    for k in range(200):  # warm-up
        env.step(pool[k % len(pool)])
    t = time.perf_counter()
    for k in range(steps):
        env.step(pool[(k // 100) % len(pool)])
    return (time.perf_counter() - t) / steps * 1e6


def _run_arrays(env, pool, steps: int, *, poses=None, warmup: int = 200) -> float:
    """As :func:`_run` through ``env.step_arrays`` (the same episode, no per-agent dicts); ``poses``: the start
    poses (reset option), ``warmup``: untimed steps first."""
    env.reset_arrays(seed=0, options=None if poses is None else {"poses": poses})
    for k in range(warmup):
        env.step_arrays(pool[k % len(pool)])
    t = time.perf_counter()
    for k in range(steps):
        env.step_arrays(pool[(k // 100) % len(pool)])
    return (time.perf_counter() - t) / steps * 1e6


def _best(fn, reps: int) -> float:
    best = float("inf")
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(reps):
            fn()
        best = min(best, (time.perf_counter() - t0) / reps * 1e6)
    return best


def bench(n: int, steps: int, substeps: int, repeats: int = 3) -> dict[str, float]:
    env = swarm_relay_v0.parallel_env(n_robots=n, terminate_on_connection=False, physics_substeps=substeps,
                                      max_cycles=steps + 1000)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    pool = [{a: rng.uniform(-1, 1, 2).astype(np.float32) for a in env.agents} for _ in range(64)]
    pool_arrays = [np.stack([d[a] for a in env.possible_agents]) for d in pool]
    kin = swarm_relay_v0.parallel_env(n_robots=n, terminate_on_connection=False, physics="kinematic",
                                      max_cycles=steps + 1000)
    api_us = arrays_us = kin_api_us = kin_arrays_us = float("inf")
    for _ in range(repeats):  # alternating, so that all see the same machine load
        api_us = min(api_us, _run(env, pool, steps))
        arrays_us = min(arrays_us, _run_arrays(env, pool_arrays, steps))
        kin_api_us = min(kin_api_us, _run(kin, pool, steps))
        kin_arrays_us = min(kin_arrays_us, _run_arrays(kin, pool_arrays, steps))

    out = {"api_us": api_us, "arrays_us": arrays_us, "kin_api_us": kin_api_us, "kin_arrays_us": kin_arrays_us}

    # the IR and network kernels alone, on the final state, into scratch buffers
    cfg = env.config
    poses, geom = env.poses, SensorGeometry(cfg)
    ir, rays = env.ir, env.ray_distances
    prev, res = env.network, NetworkState.empty(n)
    reps = max(200, steps // 5)
    out["sensors_us"] = _best(lambda: ir_readings(poses, geom, out=ir, rays_out=rays), reps)
    out["comms_us"] = _best(lambda: compute_network(poses, cfg.home_xy, cfg.sink_xy, cfg.comm_range_m,
                                                    cfg.optimal_range_m, cfg.routing, previous=prev, out=res), reps)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--robots", type=int, nargs="+", default=[10, 20])
    ap.add_argument("--substeps", type=int, default=4)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    print("| robots | steps/s | us/step | step_arrays us/step | kinematic: us/step | kinematic: step_arrays "
          "| IR kernel alone | network kernel alone |")
    print("|---|---|---|---|---|---|---|---|")
    for n in args.robots:
        r = bench(n, args.steps, args.substeps, args.repeats)
        print(f"| {n} | {1e6 / r['api_us']:,.0f} | {r['api_us']:.1f} | {r['arrays_us']:.1f} | "
              f"{r['kin_api_us']:.1f} | {r['kin_arrays_us']:.1f} | {r['sensors_us']:.1f} | {r['comms_us']:.1f} |")


if __name__ == "__main__":
    main()
