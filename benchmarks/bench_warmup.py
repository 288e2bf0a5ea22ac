"""Cold start of a sweep: what the warm-up compiles per kind of task, and what it leaves to the workers.

Usage: python benchmarks/bench_warmup.py [--controllers random-walk,home-route,wall-chain,odneat]
       [--fidelity paper] [--mode parallel|parts|old] [--worker-steps 2000] [--top 8] [--cache DIR]

Sets ``NUMBA_CACHE_DIR`` to a new empty directory (``--cache DIR``: that one) before numba is imported, then, in
this process: the imports a sweep's parent does, the warm-up plan of ``swarm-relay reproduce``'s sweep with these
controllers (:func:`swarm_relay.warmup.plan`), then the warm-up (``--mode``, below), with each part's wall and CPU
time, numba compiles and their CPU time by package (each function's own time, less the functions it compiled on
the way), and its costliest functions. Then a fresh process on the same cache runs one batch of two runs of
``--worker-steps`` steps of each kind (the workers' code path, :func:`swarm_relay.sweep.run_tasks`) and counts
what it still compiles: 0 when the warm-up covered what the workers run.
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import subprocess
import sys
import tempfile
import time

_LISTENER = r'''
import time
from numba.core import event
RECS, STACK = [], []
class _L(event.Listener):
    def on_start(self, ev):
        f = ev.data["dispatcher"].py_func
        STACK.append([time.process_time(), 0.0, f"{f.__module__}.{f.__qualname__}"])
    def on_end(self, ev):
        t0, child, name = STACK.pop()
        total = time.process_time() - t0
        if STACK:
            STACK[-1][1] += total
        RECS.append((total - child, name))
event.register("numba:compile", _L())
'''

_CHILD = _LISTENER + r'''
import dataclasses, json, sys
from swarm_relay.sweep import SweepSpec, make_tasks, run_tasks
from swarm_relay.warmup import kinds
spec = json.loads(sys.argv[1])
tasks = make_tasks(SweepSpec(controllers=tuple(spec["controllers"]), fidelity=spec["fidelity"], runs=2))
for group in kinds(tasks).values():
    run_tasks([dataclasses.replace(t, overrides=(*t.overrides, ("max_cycles", spec["steps"]))) for t in group[:2]])
print(json.dumps(RECS))
'''


def _by_package(recs: list[tuple[float, str]]) -> dict[str, float]:
    out: dict[str, float] = collections.defaultdict(float)
    for self_t, name in recs:
        out[name.split(".")[0]] += self_t
    return dict(sorted(out.items(), key=lambda kv: -kv[1]))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--controllers", default="random-walk,home-route,wall-chain,odneat")
    ap.add_argument("--fidelity", default="paper")
    ap.add_argument("--top", type=int, default=8, help="functions listed per kind (default 8)")
    ap.add_argument("--cache", default=None, help="numba cache directory (default: a new empty one)")
    ap.add_argument("--worker-steps", type=int, default=2000,
                    help="steps of each short run of the worker check (default 2000)")
    ap.add_argument("--mode", choices=["parallel", "parts", "old"], default="parallel",
                    help="parallel: warmup.warm_up(workers=2) as a sweep runs it; parts: the plan's parts one after "
                         "the other, each timed; old: one short episode per kind, one after the other (the warm-up "
                         "before the plan)")
    args = ap.parse_args()
    if "numba" in sys.modules:  # pragma: no cover
        raise SystemExit("numba was imported before NUMBA_CACHE_DIR could be set")
    os.environ["NUMBA_CACHE_DIR"] = args.cache or tempfile.mkdtemp(prefix="numba-cold-")
    controllers = tuple(args.controllers.split(","))
    ns: dict = {}
    exec(_LISTENER, ns)  # noqa: S102 - the listener shared with the child process
    recs: list[tuple[float, str]] = ns["RECS"]
    load = os.getloadavg()[0]
    t_wall, t_cpu = time.perf_counter(), time.process_time()
    from swarm_relay import sweep, warmup

    tasks = sweep.make_tasks(sweep.SweepSpec(controllers=controllers, fidelity=args.fidelity, runs=10))
    print(f"imports and tasks: {time.perf_counter() - t_wall:.1f} s wall, {time.process_time() - t_cpu:.1f} s CPU, "
          f"{len(recs)} compiles; load average {load:.1f}")
    def report(label: str, fn) -> None:
        n0, t0, c0 = len(recs), time.perf_counter(), time.process_time()
        fn()
        mine = recs[n0:]
        pk = ", ".join(f"{k} {v:.1f}" for k, v in _by_package(mine).items())
        print(f"{label}: {time.perf_counter() - t0:.1f} s wall, {time.process_time() - c0:.1f} s CPU here, "
              f"{len(mine)} compiles here" + (f" ({pk} s CPU)" if mine else ""))
        count = collections.Counter(name for _, name in mine)
        per: dict[str, float] = collections.defaultdict(float)
        for self_t, name in mine:
            per[name] += self_t
        for name, t in sorted(per.items(), key=lambda kv: -kv[1])[:args.top]:
            print(f"    {t:6.2f} s  {name} x{count[name]}")

    p = warmup.plan(tasks)
    if args.mode == "old":  # the warm-up before the plan: one short episode per kind, one after the other
        for kind, group in warmup.kinds(tasks).items():
            report(warmup.describe_kind(kind), lambda g=group: sweep.run_task(warmup._short(g[0], warmup.WARM_UP_STEPS)))
    elif args.mode == "parts":  # the plan's parts one after the other, each timed
        print(p.describe())
        for t in p.env:
            report(f"1. env: {warmup.describe_kind(warmup._kind(t))}", lambda t=t: sweep.run_task(t))
        for c in p.controllers:
            report(f"2. kernels of {c[0]}", lambda c=c: warmup.compile_controller_kernels([c]))
        for t in p.episodes:
            report(f"3. {warmup.describe_kind(warmup._kind(t))}", lambda t=t: sweep.run_task(t))
    else:
        print(p.describe())
        report("the warm-up, workers=2 (compiles of its helper process not counted)",
               lambda: warmup.warm_up(tasks, sweep.run_task, workers=2))
    print(f"total here: {time.perf_counter() - t_wall:.1f} s wall, {time.process_time() - t_cpu:.1f} s CPU")
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", _CHILD, json.dumps({"controllers": controllers,
                                                                     "fidelity": args.fidelity,
                                                                     "steps": args.worker_steps})],
                         check=True, capture_output=True, text=True, env=os.environ).stdout
    left = json.loads(out.strip().splitlines()[-1])
    print(f"a worker on this cache (one batch of 2 runs per kind, {args.worker_steps} steps): {time.perf_counter() - t0:.1f} s wall, "
          f"{len(left)} compiles left to it ({sum(t for t, _ in left):.1f} s CPU)"
          + "".join(f"\n    {t:6.2f} s  {n}" for t, n in sorted(left, reverse=True)[:args.top]))


if __name__ == "__main__":
    main()
