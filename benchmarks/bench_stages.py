"""Cost of each stage of the batched env's compiled step, per arena-step, at several batch sizes.

Usage: python benchmarks/bench_stages.py [--robots 20] [--batches 1 16 64 256] [--arena-steps 40000]
                                         [--repeats 3] [--physics kinematic]

A ``swarm_relay_v0.vector_env(num_envs=B)`` is stepped 300 steps with random actions (so its arenas hold
realistic routes and contacts), then each stage runs alone in a compiled loop over the B arenas, on the batch's
own buffers (so the cache sees the same footprint as in ``batch_step``): ``physics`` (the kinematic kernel, from
poses saved after the warm-up: the copy back is included), ``IR`` (``sensors._ir_kernel``), ``network``
(``comms._network_degrees``: radio graph, routes, longest route, optimal range, Home's component),
``observations`` (IR columns and ``fill_comm_features_degrees``), and ``full`` (``venv.step_arrays``, Python
included). Times are µs per arena-step, best of ``--repeats``; the stages of one repeat run back to back, so
compare within a run.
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
def _physics_loop(reps, saved, wheels, dt, axle, radius, half_w, half_h, wall_code, passes, poses, start,
                  contacts, distance, segs):  # pragma: no cover
    for _ in range(reps):
        for b in range(poses.shape[0]):
            poses[b, :, :] = saved[b]
            _kinematic_kernel(wheels[b], dt, axle, radius, half_w, half_h, wall_code, passes, poses[b], start[b],
                              contacts[b], distance[b], segs)


@nb.njit
def _ir_loop(reps, poses, mount_cs, ray_cs, radius, rng_m, top_k, half_w, half_h, detect, ir, rays,
             segs):  # pragma: no cover
    for _ in range(reps):
        for b in range(poses.shape[0]):
            _ir_kernel(poses[b], mount_cs, ray_cs, radius, rng_m, top_k, half_w, half_h, detect, ir[b], rays, segs)


@nb.njit
def _network_loop(reps, poses, station, comm, opt, mode, route, length, adj, dist, in_range, on_longest,
                  in_optimal, home_comp, degree, walls):  # pragma: no cover
    radio = np.empty(0, dtype=np.float64)
    shadow = np.empty(0, dtype=np.float64)
    lost = np.empty((0, 0), dtype=np.bool_)
    p = 0
    for _ in range(reps):
        p = 1 - p
        for b in range(poses.shape[0]):
            _network_degrees(poses[b], station, comm, opt, mode, route[b, 1 - p], length[b, 1 - p], route[b, p],
                             length[b, p], adj[b], dist[b if dist.shape[0] > 1 else 0], in_range[b], on_longest[b], in_optimal[b],
                             home_comp[b], degree[b], radio, shadow, lost, walls)


@nb.njit
def _obs_loop(reps, obs, ir, in_range, length, degree, on_longest, in_optimal):  # pragma: no cover
    ns = ir.shape[2]
    for _ in range(reps):
        for b in range(obs.shape[0]):
            for i in range(obs.shape[1]):
                for s in range(ns):
                    obs[b, i, s] = ir[b, i, s]
            fill_comm_features_degrees(obs[b], ns, in_range[b], length[b, 0], degree[b], on_longest[b],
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

    def timed(key: str, fn, *args) -> None:  # type: ignore[no-untyped-def]
        fn(1, *args)  # compile / warm
        t = time.perf_counter()
        fn(reps, *args)
        out[key] = (time.perf_counter() - t) / (reps * b_) * 1e6

    station = np.array([cfg.home_xy, cfg.sink_xy], dtype=np.float64)
    c = core.C
    rays = np.empty((n, geom.n_sensors, cfg.ir_rays_per_sensor))  # as batch_step: one scratch for all arenas
    wheels = np.clip(pool[0].astype(np.float64), -1, 1) * cfg.max_wheel_speed_mps
    if physics == "kinematic":
        saved = core.poses.copy()
        ka = venv._core.physics[0].kernel_args
        timed("physics", _physics_loop, saved, wheels, ka[0], ka[1], ka[2], ka[3], ka[4], ka[5], ka[6],
              core.poses, core.start, core.contacts, core.distance, core.segs)
        core.poses[:] = saved
    timed("IR", _ir_loop, core.poses, geom.mount_cs, geom.ray_cs, geom.radius, geom.range, geom.top_k,
          geom.half_w, geom.half_h, geom.detect_robots, core.ir, rays, core.segs)
    degree = np.zeros((b_, n), dtype=np.int64)
    # as batch_step: one scratch for the distances unless the arenas keep theirs
    dist = core.dist if core.dist.shape[1] == n else np.zeros((1, n, n))
    walls = core.segs if cfg.radio_blocked_by_walls else core.segs[:0]
    timed("network", _network_loop, core.poses, station, float(c[_f.C_COMM]), float(c[_f.C_OPT]),
          int(core.CI[_f.CI_ROUTING]), core.route, core.length, core.adj, dist, core.in_range,
          core.on_longest, core.in_optimal, core.home_comp, degree, walls)
    obs = np.zeros((b_, n, core.obs_dim), dtype=np.float32)
    timed("observations", _obs_loop, obs, core.ir, core.in_range, core.length, degree, core.on_longest,
          core.in_optimal)
    steps = max(20, arena_steps // b_)
    t = time.perf_counter()
    for k in range(steps):
        venv.step_arrays(pool[(k // 100) % 4])
    out["full"] = (time.perf_counter() - t) / (steps * b_) * 1e6
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--robots", type=int, default=20)
    ap.add_argument("--batches", type=int, nargs="+", default=[1, 16, 64, 256])
    ap.add_argument("--arena-steps", type=int, default=40_000, help="arena-steps per timed stage (default 40000)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--physics", default="kinematic", choices=["kinematic", "pymunk"])
    args = ap.parse_args()
    keys = (["physics"] if args.physics == "kinematic" else []) + ["IR", "network", "observations", "full"]
    print(f"N = {args.robots} robots, {args.physics}, one core; µs per arena-step (best of {args.repeats})\n")
    print("| B | " + " | ".join(keys) + " | full - stages |")
    print("|---|" + "---|" * (len(keys) + 1))
    for b_ in args.batches:
        best = dict.fromkeys(keys, float("inf"))
        for _ in range(args.repeats):
            res = profile(args.physics, args.robots, b_, args.arena_steps)
            for key in keys:
                best[key] = min(best[key], res[key])
        rest = best["full"] - sum(best[k] for k in keys if k != "full")
        print(f"| {b_} | " + " | ".join(f"{best[k]:.2f}" for k in keys) + f" | {rest:.2f} |")


if __name__ == "__main__":
    main()
