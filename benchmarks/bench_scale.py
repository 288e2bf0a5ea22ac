"""Cost per robot-step as the swarm grows at constant density, both physics, and where the time goes.

Usage: python benchmarks/bench_scale.py [--robots 20 100 300 1000] [--steps-budget 20000] [--repeats 3]
                                        [--baseline DIR] [--vector B]

Density is the paper's 4 x 4 m arena with 20 robots (0.8 m^2 per robot): N robots get a square arena of side
4 sqrt(N / 20) m (28.3 m for 1,000). The paper's initial placement (a 0.6364 m square near Home) holds about 15
discs of radius 0.08 m, so for this benchmark the robots start on a jittered square lattice filling the arena
(``reset(options={'poses': ...})``, seeded; lattice pitch = side / ceil(sqrt(N)), jitter +-0.15 pitch, headings
uniform), which keeps the density uniform from the first step. Actions: uniform in [-1, 1], a new draw every 100
steps (a random walk), ``terminate_on_connection=False``, default config otherwise (routing 'propagate', IR sees
walls only).

Per N and physics: ``step_arrays`` steps/s and us per robot-step (best of ``--repeats`` runs of
``steps-budget / N`` steps, at least 200, after 50 warm-up steps; the two physics alternate so both see the same
machine load), and the ratio of the per-robot-step cost to N = 20 in the same run. Then the stages alone on the
final state (best of 5 batches): ``physics`` (the physics' ``step``; for pymunk also ``space`` = pymunk's own
``Space.step`` x substeps, its broadphase and solver), ``ir`` (``ir_readings``), ``comms``
(``compute_network``) and ``obs`` (``fill_comm_features_degrees``). ``--baseline DIR``: also the single env
of another checkout of the package (as in ``bench_vector.py``), alternating with this one in the same run.
``--vector B``: also the batched env (``swarm_relay_v0.vector_env(B, ...)``, every arena started on the same
lattice, actions drawn per arena), its ``step_arrays`` timed in the same alternation: robot-steps/s of the whole
batch and us per robot-step, with its ratio to N = 20. Numbers vary with machine load: compare ratios within one
run.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np
from bench_env import _best, _run_arrays  # the script's own directory is on sys.path (python benchmarks/...)
from bench_vector import load_baseline

from swarm_relay_env import swarm_relay_v0
from swarm_relay_env.comms import NetworkState, compute_network
from swarm_relay_env.observations import fill_comm_features_degrees
from swarm_relay_env.sensors import SensorGeometry, ir_readings

#: m^2 per robot: the paper's 4 x 4 m arena with 20 robots
AREA_PER_ROBOT = 16.0 / 20.0


def arena_side(n: int) -> float:
    """Side [m] of the square arena that holds ``n`` robots at the paper's density."""
    return math.sqrt(AREA_PER_ROBOT * n)


def lattice_poses(n: int, side: float, radius: float, seed: int = 0) -> np.ndarray:
    """``n`` poses on a jittered square lattice filling a ``side`` x ``side`` arena (no overlaps, inside)."""
    rng = np.random.default_rng(seed)
    k = math.ceil(math.sqrt(n))
    pitch = side / k
    ij = np.array([(i, j) for j in range(k) for i in range(k)][:n], dtype=np.float64)
    jitter = rng.uniform(-0.15, 0.15, (n, 2)) * pitch
    xy = -side / 2 + (ij + 0.5) * pitch + jitter
    lim = side / 2 - radius - 1e-6
    xy = np.clip(xy, -lim, lim)
    heading = rng.uniform(-math.pi, math.pi, n)
    return np.column_stack([xy, heading])


def make_env(n: int, physics: str, steps: int, v0=swarm_relay_v0):
    side = arena_side(n)
    env = v0.parallel_env(n_robots=n, arena_width_m=side, arena_height_m=side, physics=physics,
                                      terminate_on_connection=False, max_cycles=steps + 10_000)
    poses = lattice_poses(n, side, env.config.robot_radius_m)
    return env, poses




def make_vector(n: int, physics: str, b_: int, steps: int):
    side = arena_side(n)
    venv = swarm_relay_v0.vector_env(b_, n_robots=n, arena_width_m=side, arena_height_m=side, physics=physics,
                                     terminate_on_connection=False, max_cycles=steps + 10_000)
    return venv, lattice_poses(n, side, venv.config.robot_radius_m)


def run_vector(venv, pool, steps: int, poses, warmup: int = 50) -> float:
    """us per ``step_arrays`` call of the batch (actions ``pool[k]`` of shape (B, N, 2), a new one every 100
    calls), after ``warmup`` untimed calls from a reset onto ``poses``."""
    venv.reset_arrays(seed=0, options={"poses": poses})
    for k in range(warmup):
        venv.step_arrays(pool[k % len(pool)])
    t = time.perf_counter()
    for k in range(steps):
        venv.step_arrays(pool[(k // 100) % len(pool)])
    return (time.perf_counter() - t) / steps * 1e6


def stages(env, reps: int) -> dict[str, float]:
    """Each stage alone (us per call) on the env's current state, into scratch buffers where it writes."""
    phys, cfg = env._physics, env.config
    n = cfg.n_robots
    out: dict[str, float] = {}
    wheels = np.zeros((n, 2))
    out["physics"] = _best(lambda: phys.step(wheels), reps)
    if cfg.physics == "pymunk":
        space, h, sub = phys.space, phys.h, phys._substeps

        def space_steps():
            for _ in range(sub):
                space.step(h)

        out["space"] = _best(space_steps, reps)
    ir, rays = env.ir, env.ray_distances  # copies: scratch buffers of the right shapes
    geom = SensorGeometry(cfg)
    out["ir"] = _best(lambda: ir_readings(phys.poses, geom, out=ir, rays_out=rays), reps)
    prev, res = NetworkState.empty(n), NetworkState.empty(n)
    net = env.network  # the last step's routes (read-only copies) stand in for the previous step's
    prev.route[:], prev.length[:] = net.route, net.length
    out["comms"] = _best(lambda: compute_network(phys.poses, cfg.home_xy, cfg.sink_xy, cfg.comm_range_m,
                                                 cfg.optimal_range_m, cfg.routing, previous=prev, out=res), reps)
    obs = np.empty(env._obs.shape, dtype=np.float32)
    degree = res.adj.sum(axis=1).astype(np.int64)  # the step has these from its neighbour lists
    out["obs"] = _best(lambda: fill_comm_features_degrees(obs, 7, res.in_range, res.length, degree,
                                                          res.on_longest, res.in_optimal_range), reps)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--robots", type=int, nargs="+", default=[20, 100, 300, 1000])
    ap.add_argument("--steps-budget", type=int, default=20_000, help="robot-steps per timed run (N x steps)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--baseline", default=None, help="a directory holding another swarm_relay_env to compare with")
    ap.add_argument("--vector", type=int, default=0, metavar="B", help="also time the batched env of B arenas")
    args = ap.parse_args()
    base_v0 = load_baseline(args.baseline) if args.baseline else None
    rng = np.random.default_rng(0)
    rows = []
    vec_rows: list[tuple[int, str, float]] = []
    for n in args.robots:
        steps = max(200, args.steps_budget // n)
        pool = [rng.uniform(-1, 1, (n, 2)) for _ in range(16)]
        envs = {p: make_env(n, p, steps) for p in ("kinematic", "pymunk")}
        bases = {p: make_env(n, p, steps, base_v0) for p in envs} if base_v0 is not None else {}
        best = dict.fromkeys(envs, float("inf"))
        best_base = dict.fromkeys(bases, float("inf"))
        b_ = args.vector
        vsteps = max(50, steps // b_) if b_ else 0
        vecs = {p: make_vector(n, p, b_, vsteps) for p in envs} if b_ else {}
        vpool = [rng.uniform(-1, 1, (b_, n, 2)) for _ in range(4)] if b_ else []
        best_vec = dict.fromkeys(vecs, float("inf"))
        for _ in range(args.repeats):
            for p, (env, poses) in envs.items():
                best[p] = min(best[p], _run_arrays(env, pool, steps, poses=poses, warmup=50))
                if p in bases:
                    best_base[p] = min(best_base[p], _run_arrays(bases[p][0], pool, steps, poses=bases[p][1], warmup=50))
                if p in vecs:
                    best_vec[p] = min(best_vec[p], run_vector(vecs[p][0], vpool, vsteps, vecs[p][1]))
        for p, t in best_vec.items():
            vec_rows.append((n, p, t))
        for p, t in best_base.items():
            print(f"N = {n} {p}: baseline {1e6 / t:,.0f} steps/s, this {1e6 / best[p]:,.0f} (time ratio "
                  f"{best[p] / t:.3f})")
        st = {p: stages(env, max(20, steps // 10)) for p, (env, _) in envs.items()}
        rows.append((n, best, st))
    base = {p: rows[0][1][p] / rows[0][0] for p in ("kinematic", "pymunk")}
    print(f"reference for the ratio: N = {rows[0][0]}")
    print("| robots | arena [m] | physics | steps/s | us/step | us/robot-step | x N0 | stages us: physics (pymunk "
          "space) | ir | comms | obs |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for n, best, st in rows:
        for p in ("kinematic", "pymunk"):
            s = st[p]
            phys = f"{s['physics']:.0f}" + (f" ({s['space']:.0f})" if "space" in s else "")
            print(f"| {n} | {arena_side(n):.1f} | {p} | {1e6 / best[p]:,.0f} | {best[p]:.0f} | "
                  f"{best[p] / n:.2f} | {best[p] / n / base[p]:.2f} | {phys} | {s['ir']:.0f} | {s['comms']:.0f} | "
                  f"{s['obs']:.0f} |")

    if vec_rows:
        b_ = args.vector
        v0 = {p: t / (b_ * rows[0][0]) for n, p, t in vec_rows if n == rows[0][0]}
        single = {(n, p): t for n, best, _ in rows for p, t in best.items()}
        print(f"\nbatched env, B = {b_} (us per call of the whole batch):")
        print("| robots | physics | robot-steps/s | us/call | us/robot-step | x N0 | single env us/robot-step |")
        print("|---|---|---|---|---|---|---|")
        for n, p, t in vec_rows:
            print(f"| {n} | {p} | {1e6 * b_ * n / t:,.0f} | {t:,.0f} | {t / (b_ * n):.2f} | "
                  f"{t / (b_ * n) / v0[p]:.2f} | {single[(n, p)] / n:.2f} |")


if __name__ == "__main__":
    main()
