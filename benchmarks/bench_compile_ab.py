"""Cold start of two checkouts compared fairly: ``bench_compile.py`` in both at once, the cores swapped each round.

Usage: python benchmarks/bench_compile_ab.py TREE_A TREE_B [--physics kinematic] [--rounds 4] [--set KEY=VALUE ...]

TREE_A and TREE_B are directories holding a checkout of this repository (``git worktree add --detach DIR
<commit>``). Each round runs ``benchmarks/bench_compile.py`` of both trees at the same time, each pinned to a
core of its own (``taskset``; where it is missing, unpinned), each with its own empty numba cache and
``PYTHONPATH`` set to its tree, so that both see the machine's slow and fast minutes alike. Odd rounds give A
the first core and B the second, even rounds the other way round: two processes started together on a shared
2-core machine differ by about 1.5 s of CPU by their slot alone (docs/performance.md, cold start), which a
comparison in one slot order takes for a difference between the trees. Prints each run's CPU time and compile
count, then the medians, their ratio (B / A) and the differences B - A round by round.

The noise is large: the same tree as A and B (an A/A run, 2026-12-23, 4 rounds) gave B / A = 1.086, single runs
20.1-25.5 s. A difference of a second or two needs 8 rounds or more, and the differences per round agreeing in
sign.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import statistics
import subprocess
import sys
from pathlib import Path

_LINE = re.compile(r"first reset \+ step ([0-9.]+) s wall, ([0-9.]+) s CPU; ([0-9]+) compiles")


def _command(tree: Path, physics: str, sets: list[str], core: int | None) -> list[str]:
    cmd = [sys.executable, str(tree / "benchmarks" / "bench_compile.py"), "--physics", physics, "--top", "0"]
    for item in sets:
        cmd += ["--set", item]
    if core is not None:
        cmd = ["taskset", "-c", str(core), *cmd]
    return cmd


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("tree_a", type=Path)
    ap.add_argument("tree_b", type=Path)
    ap.add_argument("--physics", default="kinematic", choices=["pymunk", "kinematic"])
    ap.add_argument("--rounds", type=int, default=4, help="rounds, half in each slot order (default 4)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="a RelayConfig field")
    args = ap.parse_args()
    trees = {"A": args.tree_a.resolve(), "B": args.tree_b.resolve()}
    for name, tree in trees.items():
        if not (tree / "benchmarks" / "bench_compile.py").is_file() or not (tree / "swarm_relay_env").is_dir():
            raise SystemExit(f"tree {name} ({tree}) is not a checkout of this repository: it needs "
                             "benchmarks/bench_compile.py and swarm_relay_env/")
    if args.rounds < 1:
        raise SystemExit(f"--rounds must be at least 1, got {args.rounds}")
    cores = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []
    pin = shutil.which("taskset") is not None and len(cores) >= 2
    cpu: dict[str, list[float]] = {"A": [], "B": []}
    for r in range(args.rounds):
        order = ("A", "B") if r % 2 == 0 else ("B", "A")
        procs = {}
        for slot, name in enumerate(order):
            env = dict(os.environ, PYTHONPATH=str(trees[name]))
            env.pop("NUMBA_CACHE_DIR", None)  # bench_compile makes a new empty one
            procs[name] = subprocess.Popen(_command(trees[name], args.physics, args.set, cores[slot] if pin else None),
                                           cwd=trees[name], env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                           text=True)
        for slot, name in enumerate(order):
            out, _ = procs[name].communicate()
            m = _LINE.search(out)
            if procs[name].returncode != 0 or m is None:
                raise SystemExit(f"tree {name}'s bench_compile failed (exit {procs[name].returncode}):\n{out[-2000:]}")
            cpu[name].append(float(m.group(2)))
            print(f"round {r + 1}, slot {slot + 1}{' (core ' + str(cores[slot]) + ')' if pin else ''}: tree {name} "
                  f"{m.group(2)} s CPU, {m.group(1)} s wall, {m.group(3)} compiles", flush=True)
    med = {k: statistics.median(v) for k, v in cpu.items()}
    diffs = [b - a for a, b in zip(cpu["A"], cpu["B"])]
    print(f"median CPU: A {med['A']:.1f} s ({min(cpu['A']):.1f}-{max(cpu['A']):.1f}), B {med['B']:.1f} s "
          f"({min(cpu['B']):.1f}-{max(cpu['B']):.1f}); B / A = {med['B'] / med['A']:.3f}; B - A per round: "
          f"{', '.join(f'{d:+.1f}' for d in diffs)} (median {statistics.median(diffs):+.1f} s)")
    print(f"({args.rounds} rounds, slots alternated; {args.physics}{', ' + ', '.join(args.set) if args.set else ''})")


if __name__ == "__main__":
    main()
