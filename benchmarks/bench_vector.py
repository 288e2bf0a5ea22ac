"""Robot-steps per second of the batched env on one core, beside the single env's ``step_arrays``.

Usage: python benchmarks/bench_vector.py [--robots 20] [--batches 1 16 64 256] [--robot-steps 400000]
                                         [--repeats 3] [--physics kinematic pymunk] [--baseline DIR]
                                         [--set KEY=VALUE ...]

For each physics: ``single``: one env driven through ``env.step_arrays`` (now a batch of one arena through the
same compiled step); ``B=k``: ``swarm_relay_v0.vector_env(num_envs=k)`` driven through ``step_arrays`` with
(k, N, 2) float32 actions; ``baseline``: the single env and the batched
envs of another checkout of the package (``--baseline DIR``, a directory holding a ``swarm_relay_env`` package,
e.g. ``git archive <commit> swarm_relay_env | tar -x -C DIR``), imported under another name into the same process, so that both run under the same machine load (use that
directory for nothing else: numba's cache in its ``__pycache__`` names the modules it was compiled under). Each
run steps about ``--robot-steps`` robot-steps after a warm-up (random actions, a new draw every 100 steps,
``terminate_on_connection=False``, episodes long enough that no run resets); the runs alternate, ``--repeats``
times, and the best of each is reported (with ``--baseline``, the ratios of the best and of the median times too). numba runs single-threaded: one core. Numbers vary with machine load:
compare within one run (``--clock cpu`` times the stepping thread's CPU time, which leaves out the time it waits
for a core on a shared machine). ``--set`` gives every env (this tree's and the baseline's) a config field, read
as a Python literal (``--set ir_detects_robots=True``).
"""

from __future__ import annotations

import argparse
import ast
import importlib.util
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from swarm_relay_env import swarm_relay_v0

#: the clock the runs are timed with (``--clock``)
CLOCK = [time.perf_counter]
#: config fields every env gets (``--set``)
EXTRA: dict[str, Any] = {}


def load_baseline(path: str) -> Any:
    """``swarm_relay_v0`` of the package in ``path/swarm_relay_env``, imported as ``swarm_relay_env_base``."""
    pkg = Path(path) / "swarm_relay_env"
    spec = importlib.util.spec_from_file_location("swarm_relay_env_base", pkg / "__init__.py",
                                                  submodule_search_locations=[str(pkg)])
    if spec is None or spec.loader is None:
        raise SystemExit(f"--baseline {path}: no swarm_relay_env package there")
    mod = importlib.util.module_from_spec(spec)
    sys.modules["swarm_relay_env_base"] = mod
    spec.loader.exec_module(mod)
    return mod.swarm_relay_v0


def _single_runner(v0: Any, physics: str, n: int, steps: int):
    env = v0.parallel_env(n_robots=n, physics=physics, terminate_on_connection=False, max_cycles=10**7, **EXTRA)
    env.reset_arrays(seed=0)
    rng = np.random.default_rng(0)
    pool = [rng.uniform(-1, 1, (n, 2)).astype(np.float32) for _ in range(16)]
    for k in range(200):
        env.step_arrays(pool[k % 16])

    def run() -> float:
        step = env.step_arrays
        t = CLOCK[0]()
        for k in range(steps):
            step(pool[(k // 100) % 16])
        return (CLOCK[0]() - t) / steps

    return run


def _vector_runner(v0: Any, physics: str, n: int, b_: int, steps: int):
    venv = v0.vector_env(num_envs=b_, n_robots=n, physics=physics, terminate_on_connection=False,
                         max_cycles=10**7, **EXTRA)
    venv.reset(seed=0)
    rng = np.random.default_rng(0)
    pool = [rng.uniform(-1, 1, (b_, n, 2)).astype(np.float32) for _ in range(4)]
    for k in range(max(20, 200 // b_)):
        venv.step_arrays(pool[k % 4])

    def run() -> float:
        step = venv.step_arrays
        t = CLOCK[0]()
        for k in range(steps):
            step(pool[(k // 100) % 4])
        return (CLOCK[0]() - t) / steps

    return run


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--robots", type=int, default=20)
    ap.add_argument("--batches", type=int, nargs="+", default=[1, 16, 64, 256])
    ap.add_argument("--robot-steps", type=int, default=400_000, help="robot-steps per timed run (default 400000)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--physics", nargs="+", default=["kinematic", "pymunk"], choices=["kinematic", "pymunk"])
    ap.add_argument("--baseline", default=None, help="a directory holding another swarm_relay_env to compare with")
    ap.add_argument("--clock", default="wall", choices=["wall", "cpu"],
                    help="wall: elapsed time; cpu: the stepping thread's CPU time (time.thread_time: on a shared "
                         "machine, time the process waits for a core is left out)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="a RelayConfig field")
    args = ap.parse_args()
    for item in args.set:
        key, sep, value = item.partition("=")
        if not sep:
            ap.error(f"--set takes KEY=VALUE, got {item!r}")
        try:
            EXTRA[key] = ast.literal_eval(value)
        except (ValueError, SyntaxError):
            EXTRA[key] = value
    if args.clock == "cpu":
        CLOCK[0] = time.thread_time
    n = args.robots
    base = load_baseline(args.baseline) if args.baseline else None
    print(f"N = {n} robots, one core; robot-steps per second (best of {args.repeats}, {args.clock} clock), "
          f"us per call in brackets{'; ' + str(EXTRA) if EXTRA else ''}\n")
    print("| physics | baseline single | single (step_arrays) | " + " | ".join(f"B={b}" for b in args.batches)
          + " |")
    print("|---|---|---|" + "---|" * len(args.batches))
    for physics in args.physics:
        runners: dict[str, tuple[Any, int]] = {}
        single_steps = max(200, args.robot_steps // n)
        if base is not None:
            runners["baseline"] = (_single_runner(base, physics, n, single_steps), 1)
        runners["single"] = (_single_runner(swarm_relay_v0, physics, n, single_steps), 1)
        for b_ in args.batches:
            steps = max(20, args.robot_steps // (n * b_))
            if base is not None:
                runners[f"base B={b_}"] = (_vector_runner(base, physics, n, b_, steps), b_)
            runners[f"B={b_}"] = (_vector_runner(swarm_relay_v0, physics, n, b_, steps), b_)
        times: dict[str, list[float]] = {key: [] for key in runners}
        for _ in range(args.repeats):  # alternating, so that all see the same machine load
            for key, (run, _b) in runners.items():
                times[key].append(run())
        best = {key: min(t) for key, t in times.items()}

        cells = {key: f"{runners[key][1] * n / t:,.0f} ({t * 1e6:.1f} us)" for key, t in best.items()}
        print(f"| {physics} | {cells.get('baseline', '-')} | {cells['single']} | "
              + " | ".join(cells[f"B={b}"] for b in args.batches) + " |")
        if base is not None:
            print("| " + physics + " (baseline) | | | "
                  + " | ".join(cells[f"base B={b}"] for b in args.batches) + " |")
            ratios = [("single", "baseline")] + [(f"B={b}", f"base B={b}") for b in args.batches]
            print(f"<!-- {physics}: baseline time / this time, best of {args.repeats} (median): "
                  + ", ".join(f"{new} {best[old] / best[new]:.2f} "
                              f"({float(np.median(times[old])) / float(np.median(times[new])):.2f})"
                              for new, old in ratios) + " -->")


if __name__ == "__main__":
    main()
