"""Robot-steps per second of the batched env on one core, beside the single env's ``step_arrays``.

Usage: python benchmarks/bench_vector.py [--robots 20] [--batches 1 16 64 256] [--robot-steps 400000]
                                         [--repeats 3] [--physics kinematic pymunk] [--baseline DIR]
                                         [--set KEY=VALUE ...] [--workload random constant CONTROLLER ...]

For each physics: ``single``: one env driven through ``env.step_arrays`` (now a batch of one arena through the
same compiled step); ``B=k``: ``swarm_relay_v0.vector_env(num_envs=k)`` driven through ``step_arrays`` with
(k, N, 2) float32 actions; ``baseline``: the single env and the batched
envs of another checkout of the package (``--baseline DIR``, a directory holding a ``swarm_relay_env`` package,
e.g. ``git archive <commit> swarm_relay_env | tar -x -C DIR``), imported under another name into the same process, so that both run under the same machine load (use that
directory for nothing else: numba's cache in its ``__pycache__`` names the modules it was compiled under). Each
run steps about ``--robot-steps`` robot-steps after a warm-up (``terminate_on_connection=False``, episodes long
enough that no run resets; each run goes on where the last ended) with the actions of ``--workload``: 'random'
(the default: uniform random wheel commands, a new draw every 100 steps), 'constant' (one draw), or a
controller's (its actions recorded first on an env of their own, one controller per arena, then replayed: the
same episodes, without the controller's time; a controller's early episode, robots crowded near Home, costs
more than random commands); the runs alternate, ``--repeats``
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
from types import SimpleNamespace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from swarm_relay_env import swarm_relay_v0

#: the clock the runs are timed with (``--clock``)
CLOCK = [time.perf_counter]
#: config fields every env gets (``--set``)
EXTRA: dict[str, Any] = {}
#: what drives the arenas (``--workload``) and how many timed runs each runner has (``--repeats``)
WORKLOAD = ["random"]
REPEATS = [3]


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


def _recorded(env: Any, first: Any, b_: int | None, total: int) -> list[NDArray[np.float32]]:
    """The actions of ``total`` steps that ``--workload``'s controller takes on ``env`` from ``first`` (the
    observations and flags its reset returned): one controller per arena (``b_`` arenas; None: the single env),
    its broadcasts delivered. The runners replay them on another env reset the same way, which then runs the same
    episode, with no controller's time in its timings."""
    from baselines import make_controller

    venv = b_ is not None
    arenas = b_ if venv else 1
    cfg = env.config
    ctrls = [make_controller(WORKLOAD[0]) for _ in range(arenas)]
    for b, c in enumerate(ctrls):
        if not c.supports_arrays:
            raise SystemExit(f"--workload {WORKLOAD[0]}: this controller has no act_arrays")
        c.reset(list(cfg.agent_ids), b, cfg)
    obs, flags = first.observations, first.flags
    inboxes: list[Any] = [None] * arenas
    out = []
    for _ in range(total):
        act = np.empty((arenas, cfg.n_robots, 2), dtype=np.float32)
        for b, c in enumerate(ctrls):
            act[b] = c.act_arrays(obs[b] if venv else obs, flags[b] if venv else flags, inboxes[b])
            if c.uses_channel:
                for agent, payload in c.outgoing().items():
                    env.broadcast(*((b, agent, payload) if venv else (agent, payload)))
        st = env.step_arrays(act if venv else act[0])
        out.append(act if venv else act[0])
        obs, flags = st.observations, st.flags
        inboxes = list(st.inboxes) if venv else [st.inboxes]
    return out


def _actions(pool: list[NDArray[np.float32]], warm: int, steps: int, make: Any, first_of: Any,
             b_: int | None) -> list[NDArray[np.float32]]:
    """The actions of the warm-up and of every timed run, in order (``--workload``): 'random' a new draw from
    ``pool`` every 100 steps of a run, 'constant' its first draw, else the controller's on an env of its own
    (``make()``, reset by ``first_of``)."""
    if WORKLOAD[0] == "random":
        run = [pool[(k // 100) % len(pool)] for k in range(steps)]
        return [pool[k % len(pool)] for k in range(warm)] + run * REPEATS[0]
    if WORKLOAD[0] == "constant":
        return [pool[0]] * (warm + steps * REPEATS[0])
    rec = make()
    return _recorded(rec, first_of(rec), b_, warm + steps * REPEATS[0])


def _single_runner(v0: Any, physics: str, n: int, steps: int):
    def make() -> Any:
        return v0.parallel_env(n_robots=n, physics=physics, terminate_on_connection=False, max_cycles=10**7,
                               **EXTRA)

    env = make()
    env.reset_arrays(seed=0)
    rng = np.random.default_rng(0)
    pool = [rng.uniform(-1, 1, (n, 2)).astype(np.float32) for _ in range(16)]
    warm = 200
    acts = _actions(pool, warm, steps, make, lambda e: e.reset_arrays(seed=0), None)
    for k in range(warm):
        env.step_arrays(acts[k])
    at = [warm]

    def run() -> float:
        step = env.step_arrays
        seq = acts[at[0]:at[0] + steps]
        at[0] += steps
        t = CLOCK[0]()
        for a in seq:
            step(a)
        return (CLOCK[0]() - t) / steps

    return run


def _vector_runner(v0: Any, physics: str, n: int, b_: int, steps: int):
    def make() -> Any:
        return v0.vector_env(num_envs=b_, n_robots=n, physics=physics, terminate_on_connection=False,
                             max_cycles=10**7, **EXTRA)

    def first_of(v: Any) -> Any:
        obs, info = v.reset(seed=0)
        return SimpleNamespace(observations=obs, flags=info["flags"])

    venv = make()
    first_of(venv)
    rng = np.random.default_rng(0)
    pool = [rng.uniform(-1, 1, (b_, n, 2)).astype(np.float32) for _ in range(4)]
    warm = max(20, 200 // b_)
    acts = _actions(pool, warm, steps, make, first_of, b_)
    for k in range(warm):
        venv.step_arrays(acts[k])
    at = [warm]

    def run() -> float:
        step = venv.step_arrays
        seq = acts[at[0]:at[0] + steps]
        at[0] += steps
        t = CLOCK[0]()
        for a in seq:
            step(a)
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
    ap.add_argument("--workload", nargs="+", default=["random"],
                    help="what drives the arenas: 'random' (uniform random wheel commands, a new draw every 100 "
                         "steps; the default), 'constant' (one draw for the whole run), or a controller name "
                         "(random-walk, home-route, wall-chain, odneat, ...: its actions are recorded on an env of "
                         "their own first, then replayed, so only the env is timed); several: a row each, all "
                         "timed alternately in one run")
    args = ap.parse_args()
    REPEATS[0] = args.repeats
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
    print(f"N = {n} robots, one core; robot-steps per second (best of {args.repeats}, {args.clock} clock), us per "
          f"call in brackets{'; ' + str(EXTRA) if EXTRA else ''}\n")
    print("| physics | workload | baseline single | single (step_arrays) | "
          + " | ".join(f"B={b}" for b in args.batches) + " |")
    print("|---|---|---|---|" + "---|" * len(args.batches))
    for physics in args.physics:
        runners: dict[tuple[str, str], tuple[Any, int]] = {}
        single_steps = max(200, args.robot_steps // n)
        for w in args.workload:  # (each runner takes its actions when it is built)
            WORKLOAD[0] = w
            if base is not None:
                runners[(w, "baseline")] = (_single_runner(base, physics, n, single_steps), 1)
            runners[(w, "single")] = (_single_runner(swarm_relay_v0, physics, n, single_steps), 1)
            for b_ in args.batches:
                steps = max(20, args.robot_steps // (n * b_))
                if base is not None:
                    runners[(w, f"base B={b_}")] = (_vector_runner(base, physics, n, b_, steps), b_)
                runners[(w, f"B={b_}")] = (_vector_runner(swarm_relay_v0, physics, n, b_, steps), b_)
        times: dict[tuple[str, str], list[float]] = {key: [] for key in runners}
        for _ in range(args.repeats):  # alternating, so that all see the same machine load
            for key, (run, _b) in runners.items():
                times[key].append(run())
        best = {key: min(t) for key, t in times.items()}

        cells = {key: f"{runners[key][1] * n / t:,.0f} ({t * 1e6:.1f} us)" for key, t in best.items()}
        for w in args.workload:
            print(f"| {physics} | {w} | {cells.get((w, 'baseline'), '-')} | {cells[(w, 'single')]} | "
                  + " | ".join(cells[(w, f"B={b}")] for b in args.batches) + " |")
            if base is not None:
                print(f"| {physics} (baseline) | {w} | | | "
                      + " | ".join(cells[(w, f"base B={b}")] for b in args.batches) + " |")
                ratios = [("single", "baseline")] + [(f"B={b}", f"base B={b}") for b in args.batches]
                print(f"<!-- {physics}, {w}: baseline time / this time, best of {args.repeats} (median): "
                      + ", ".join(f"{new} {best[(w, old)] / best[(w, new)]:.2f} "
                                  f"({float(np.median(times[(w, old)])) / float(np.median(times[(w, new)])):.2f})"
                                  for new, old in ratios) + " -->")


if __name__ == "__main__":
    main()
