"""The cost of the scenario options per step: maintenance metrics and faults, against the default env.

Usage: python benchmarks/bench_scenarios.py [--steps 2000] [--robots 20] [--repeats 5]

Each variant runs ``--steps`` ``env.step_arrays`` calls with random actions (a new draw every 100 steps) after 200
warm-up steps, ``terminate_on_connection=False``; variants alternate, ``us/step`` is the best of ``--repeats``.
Variants: ``default``; ``track_maintenance`` (sampling every 10 steps, the default); ``faults`` (6 robots fail,
kind 'robot', at step 1, so every step pays for the silent radios); ``hazard`` (``fault_hazard=1e-4``: a draw per
robot every step, few failures); ``log-distance`` (the radio model: all pairs' AR(1) shadowing drawn in Python and
the O(N^2) link test), ``route_loss=0.2`` (an N x N draw), both, a moving Sink (``sink_motion='path'``, its
position computed in Python every step), ``walls`` (6 interior walls: the room-door map's two and a box) and
``walls+radio`` (the same with ``radio_blocked_by_walls``); both physics. Random actions rarely connect
the chain, so the maintenance cost measured is its bookkeeping; a connected sample costs a few hundred
microseconds more every 10th step (an eigenvalue problem of the chain's size), measured separately as
``fiedler sample``. Compare as ratios within one run (the machine is shared).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from bench_env import _run_arrays  # the script's own directory is on sys.path (python benchmarks/...)

from swarm_relay_env import swarm_relay_v0
from swarm_relay_env.maintenance import chain_sample, station_graph
from swarm_relay_env.maps import load_map
from swarm_relay_env.obstacles import rectangle

VARIANTS = {
    "default": {},
    "track_maintenance": {"track_maintenance": True},
    "faults": {"fault_kind": "robot", "fault_count": 6, "fault_at_step": 1},
    "hazard": {"fault_kind": "robot", "fault_hazard": 1e-4},
    "log-distance": {"radio_model": "log-distance"},
    "route_loss": {"route_loss": 0.2},
    "lossy-radio": {"radio_model": "log-distance", "route_loss": 0.2},
    "moving sink": {"sink_motion": "path", "sink_path": ((2.0, 2.0), (-1.0, 2.0)), "sink_path_mode": "ping-pong",
                    "sink_speed_mps": 0.02},
    # the room-door map's two walls (the arena stays the default 4 x 4 m) and a box: 6 interior walls
    "walls": {"obstacles": (*load_map("room-door")["obstacles"], *rectangle(0.8, -1.2, 1.4, -0.6))},
    "walls+radio": {"obstacles": (*load_map("room-door")["obstacles"], *rectangle(0.8, -1.2, 1.4, -0.6)),
                    "radio_blocked_by_walls": True},
}


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--robots", type=int, default=20)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args(argv)
    n = args.robots
    rng = np.random.default_rng(0)
    pool = [rng.uniform(-1, 1, (n, 2)) for _ in range(10)]
    for physics in ("kinematic", "pymunk"):
        envs = {k: swarm_relay_v0.parallel_env(n_robots=n, physics=physics, terminate_on_connection=False,
                                               max_cycles=10**7, **kw) for k, kw in VARIANTS.items()}
        best = dict.fromkeys(envs, float("inf"))
        for _ in range(args.repeats):
            for k, env in envs.items():
                best[k] = min(best[k], _run_arrays(env, pool, args.steps))
        base = best["default"]
        for k, us in best.items():
            print(f"{physics:9s} {k:18s} {us:8.1f} us/step  x{us / base:.3f}")
    # one connected sample: a chain of n robots 0.3 m apart (a path graph with skip links)
    adj = np.zeros((n, n), dtype=np.bool_)
    for i in range(n):
        for j in range(n):
            adj[i, j] = i != j and abs(i - j) <= 3
    in_range = np.zeros((2, n), dtype=np.bool_)
    in_range[0, :3] = True
    in_range[1, -3:] = True
    g = station_graph(adj, in_range, False)
    t = time.perf_counter()
    reps = 200
    for _ in range(reps):
        chain_sample(g)
    print(f"fiedler sample ({n} robots, connected): {(time.perf_counter() - t) / reps * 1e6:.0f} us")


if __name__ == "__main__":
    main()
