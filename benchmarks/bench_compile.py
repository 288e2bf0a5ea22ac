"""Cold start: the first env reset + step on an empty numba cache, and where its compile time goes.

Usage: python benchmarks/bench_compile.py [--physics pymunk] [--set KEY=VALUE ...] [--top 25] [--cache DIR] [--pad K]

Runs in this process, with ``NUMBA_CACHE_DIR`` set to a new empty directory (``--cache DIR``: that one; numba
then compiles everything the env needs, as on a fresh install) before numba is imported: ``parallel_env(physics=...,
**set)``, ``reset(seed=0)``, one ``step`` with zero actions. Prints the wall and CPU time of that (CPU time is
what the machine's load does not change much: compare CPU times across runs), the number of numba compiles, and
the functions with the most compile CPU time of their own (numba's ``numba:compile`` events, each function's time less
that of the functions it compiled on the way; ``xK``: compiled K times, once per argument types). ``--set``
values are read as Python literals (``--set obstacles="((0,-1,0,1),)" --set radio_blocked_by_walls=True``).
``--pad K`` runs all of it K Python frames deeper (a caller's stack depth: on CPython 3.11-3.12 it decided
whether numba's compiles thrashed the frame stack's chunks, see ``swarm_relay_env.numba_cache``), and prints the
process's system CPU time and minor page faults beside it, where the thrashing shows.
"""

from __future__ import annotations

import argparse
import ast
import collections
import os
import sys
import tempfile
import time
from collections.abc import Callable

try:
    import resource
except ImportError:  # pragma: no cover - not on Windows
    resource = None  # type: ignore[assignment]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--physics", default="pymunk", choices=["pymunk", "kinematic"])
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="a RelayConfig field")
    ap.add_argument("--top", type=int, default=25, help="functions listed (default 25)")
    ap.add_argument("--cache", default=None, help="numba cache directory (default: a new empty one)")
    ap.add_argument("--pad", type=int, default=0, metavar="K", help="run K Python frames deeper (default 0)")
    args = ap.parse_args()
    kw = {"physics": args.physics}
    for item in args.set:
        key, _, value = item.partition("=")
        try:
            kw[key] = ast.literal_eval(value)
        except (ValueError, SyntaxError):
            kw[key] = value
    if "numba" in sys.modules:  # pragma: no cover
        raise SystemExit("numba was imported before NUMBA_CACHE_DIR could be set")
    os.environ["NUMBA_CACHE_DIR"] = args.cache or tempfile.mkdtemp(prefix="numba-cold-")
    from numba.core import event

    recs: list[tuple[float, float, str, str]] = []
    stack: list[list] = []

    class _Listener(event.Listener):
        def on_start(self, ev: event.Event) -> None:
            f = ev.data["dispatcher"].py_func
            stack.append([time.process_time(), 0.0, f"{f.__module__}.{f.__qualname__}", str(ev.data["args"])])

        def on_end(self, ev: event.Event) -> None:
            t0, child, name, sig = stack.pop()
            total = time.process_time() - t0
            if stack:
                stack[-1][1] += total
            recs.append((total - child, total, name, sig))

    event.register("numba:compile", _Listener())
    usage0 = resource.getrusage(resource.RUSAGE_SELF) if resource is not None else None
    t_wall, t_cpu = time.perf_counter(), time.process_time()
    _padded(args.pad, lambda: _first_step(kw))
    wall, cpu = time.perf_counter() - t_wall, time.process_time() - t_cpu
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    extra = ""
    if usage0 is not None:
        usage = resource.getrusage(resource.RUSAGE_SELF)
        extra = (f"; {usage.ru_stime - usage0.ru_stime:.2f} s system CPU, "
                 f"{usage.ru_minflt - usage0.ru_minflt} minor page faults (pad {args.pad})")
    print(f"{kw}: first reset + step {wall:.1f} s wall, {cpu:.1f} s CPU; {len(recs)} compiles, "
          f"{sum(r[0] for r in recs):.1f} s in them; load average {load:.1f}{extra}")
    count = collections.Counter(r[2] for r in recs)
    print("  self s  total s  function")
    for self_t, total, name, sig in sorted(recs, reverse=True)[:args.top]:
        print(f"{self_t:8.2f} {total:8.2f}  {name} x{count[name]}  {sig[:70]}")


def _first_step(kw: dict) -> None:
    import numpy as np

    from swarm_relay_env import swarm_relay_v0

    env = swarm_relay_v0.parallel_env(**kw)
    env.reset(seed=0)
    env.step({a: np.zeros(2, np.float32) for a in env.agents})


def _padded(k: int, fn: Callable[[], None]) -> None:
    """``fn()`` called ``k`` frames deeper than this call."""
    if k > 0:
        _padded(k - 1, fn)
    else:
        fn()


if __name__ == "__main__":
    main()
