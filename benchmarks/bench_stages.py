"""Cost of each stage of the batched env's compiled step, per arena-step, at several batch sizes.

Usage: python benchmarks/bench_stages.py [--robots 20] [--batches 1 16 64 256] [--arena-steps 40000]
                                         [--repeats 3]

A kinematic ``swarm_relay_v0.vector_env(num_envs=B)`` is stepped 300 steps with random actions (so that its
arenas hold realistic routes and contacts), then a compiled loop steps every arena through the first stages
only, on the batch's own buffers and evolving state (as ``batch_step`` sees them: the arenas move on at every
step, so branches are as (un)predictable as there): ``physics`` (the kinematic kernel), then also ``IR``
(``sensors._ir_kernel``), ``network`` (``comms._network_degrees``: radio graph, routes, longest route, optimal
range, Home's component), ``observations`` (the IR columns and ``fill_comm_features_degrees``); a stage's cost
is the difference of two such loops (each started from the same state). ``full``: ``venv.step_arrays``
(Python included); ``rest``: full minus the stages (the step's other work and Python). Times are the thread's
CPU time (``time.thread_time``: on a shared machine the time it waits for a core is left out) in µs per
arena-step, best of ``--repeats``.
"""

from __future__ import annotations

import argparse
import time

import numba as nb
import numpy as np

from swarm_relay_env import fused as _f
from swarm_relay_env import swarm_relay_v0
from swarm_relay_env.comms import _network_degrees
from swarm_relay_env.observations import fill_comm_features_degrees
from swarm_relay_env.physics import _kinematic_kernel
from swarm_relay_env.sensors import SensorGeometry, _ir_kernel


@nb.njit
def _stages(level, reps, wheels, dt, axle, radius, half_w, half_h, wall_code, passes, poses, start, contacts,
            distance, segs, mount_cs, ray_cs, rng_m, top_k, detect, ir, rays, station, comm, opt, mode, route,
            length, adj, dist, in_range, on_longest, in_optimal, home_comp, degree, walls, obs):  # pragma: no cover
    """``reps`` steps of every arena through the first ``level`` + 1 stages (physics, IR, network, observations)
    on the arenas' own, evolving state (so that branches see what they see in ``batch_step``)."""
    radio = np.empty(0, dtype=np.float64)
    shadow = np.empty(0, dtype=np.float64)
    lost = np.empty((0, 0), dtype=np.bool_)
    ns = ir.shape[2]
    p = 0
    for _ in range(reps):
        p = 1 - p
        for b in range(poses.shape[0]):
            _kinematic_kernel(wheels[b], dt, axle, radius, half_w, half_h, wall_code, passes, poses[b], start[b],
                              contacts[b], distance[b], segs)
            if level >= 1:
                _ir_kernel(poses[b], mount_cs, ray_cs, radius, rng_m, top_k, half_w, half_h, detect, ir[b], rays,
                           segs)
            if level >= 2:
                _network_degrees(poses[b], station, comm, opt, mode, route[b, 1 - p], length[b, 1 - p],
                                 route[b, p], length[b, p], adj[b], dist[b if dist.shape[0] > 1 else 0],
                                 in_range[b], on_longest[b], in_optimal[b], home_comp[b], degree[b], radio, shadow,
                                 lost, walls)
            if level >= 3:
                for i in range(obs.shape[1]):
                    for c in range(ns):
                        obs[b, i, c] = ir[b, i, c]
                fill_comm_features_degrees(obs[b], ns, in_range[b], length[b, p], degree[b], on_longest[b],
                                           in_optimal[b])


def profile(physics: str, n: int, b_: int, arena_steps: int) -> dict[str, float]:
    """µs per arena-step of each stage for one batch size (one timing each; the caller repeats)."""
    venv = swarm_relay_v0.vector_env(num_envs=b_, n_robots=n, physics=physics, terminate_on_connection=False,
                                     max_cycles=10**7)
    venv.reset(seed=0)
    rng = np.random.default_rng(0)
    pool = [rng.uniform(-1, 1, (b_, n, 2)).astype(np.float32) for _ in range(4)]
    for k in range(300):
        venv.step_arrays(pool[(k // 50) % 4])
    core = venv._core
    cfg = core.cfg
    geom = SensorGeometry(cfg)
    reps = max(1, arena_steps // b_)
    out: dict[str, float] = {}

    station = np.array([cfg.home_xy, cfg.sink_xy], dtype=np.float64)
    c = core.C
    rays = np.empty((0, geom.n_sensors, cfg.ir_rays_per_sensor))  # as batch_step: no ray distances kept
    wheels = np.clip(pool[0].astype(np.float64), -1, 1) * cfg.max_wheel_speed_mps
    ka = core.physics[0].kernel_args
    degree = np.zeros((b_, n), dtype=np.int64)
    # as batch_step: one scratch for the distances unless the arenas keep theirs
    dist = core.dist if core.dist.shape[1] == n else np.zeros((1, n, n))
    walls = core.segs if cfg.radio_blocked_by_walls else core.segs[:0]
    obs = np.zeros((b_, n, core.obs_dim), dtype=np.float32)
    args = (wheels, ka[0], ka[1], ka[2], ka[3], ka[4], ka[5], ka[6], core.poses, core.start, core.contacts,
            core.distance, core.segs, geom.mount_cs, geom.ray_cs, geom.range, geom.top_k, geom.detect_robots,
            core.ir, rays, station, float(c[_f.C_COMM]), float(c[_f.C_OPT]), int(core.CI[_f.CI_ROUTING]),
            core.route, core.length, core.adj, dist, core.in_range, core.on_longest, core.in_optimal,
            core.home_comp, degree, walls, obs)
    saved = (core.F.copy(), core.I.copy(), core.Bo.copy())
    prev = 0.0
    for level, key in enumerate(("physics", "IR", "network", "observations")):
        core.F[:], core.I[:], core.Bo[:] = saved  # every level from the same state
        _stages(level, 1, *args)  # compile / warm
        t = time.thread_time()
        _stages(level, reps, *args)
        cum = (time.thread_time() - t) / (reps * b_) * 1e6
        out[key] = cum - prev
        prev = cum
    core.F[:], core.I[:], core.Bo[:] = saved
    steps = max(20, arena_steps // b_)
    t = time.thread_time()
    for k in range(steps):
        venv.step_arrays(pool[0])
    out["full"] = (time.thread_time() - t) / (steps * b_) * 1e6
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--robots", type=int, default=20)
    ap.add_argument("--batches", type=int, nargs="+", default=[1, 16, 64, 256])
    ap.add_argument("--arena-steps", type=int, default=40_000, help="arena-steps per timed stage (default 40000)")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    keys = ["physics", "IR", "network", "observations", "full"]
    print(f"N = {args.robots} robots, kinematic, one core; µs per arena-step (best of {args.repeats})\n")
    print("| B | " + " | ".join(keys) + " | rest |")
    print("|---|" + "---|" * (len(keys) + 1))
    for b_ in args.batches:
        best = dict.fromkeys(keys, float("inf"))
        for _ in range(args.repeats):
            res = profile("kinematic", args.robots, b_, args.arena_steps)
            for key in keys:
                best[key] = min(best[key], res[key])
        rest = best["full"] - sum(best[k] for k in keys if k != "full")
        print(f"| {b_} | " + " | ".join(f"{best[k]:.2f}" for k in keys) + f" | {rest:.2f} |")


if __name__ == "__main__":
    main()
