"""Cold start: compile every numba kernel a sweep's workers will run once, in the parent, before they start.

numba compiles a kernel the first time it is called with new argument types and, with ``cache=True``, writes
the result to disk. Worker processes are spawned fresh, so on a cold cache each of them compiled every kernel
itself, all at the same time (the same work once per worker, and racing to write the same cache files).
:func:`warm_up` runs, in the calling process, one short episode of each kind of task in the sweep (each
controller with its options and fidelity, through :func:`~swarm_relay.sweep.run_task`, the code path workers use),
so every kernel those episodes reach is compiled once and cached; the workers then load them from disk. With a
warm cache it only loads them too (about a second per kind).

Where the cache goes: numba writes it into ``__pycache__`` beside the package's sources and, where that is not
writable (a read-only site-packages), into its user-wide cache directory (``~/.cache/numba`` on Linux); the
environment variable ``NUMBA_CACHE_DIR`` overrides both. Spawned workers inherit the environment, so parent and
workers always agree on the place.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Sequence
from typing import Any

__all__ = ["WARM_UP_STEPS", "warm_up"]

#: Steps of each warm-up episode: enough for odNEAT to exchange genomes (its broadcast and tabu kernels first run
#: after a few hundred steps); the other controllers' kernels all run from the first step.
WARM_UP_STEPS = 400


def _kind(task: Any) -> tuple[Any, ...]:
    """What decides which kernels (and argument types) a task's episode compiles."""
    overrides = tuple((k, v) for k, v in task.overrides if k != "max_cycles")
    return task.controller, task.controller_options, task.fidelity, overrides


def warm_up(tasks: Sequence[Any], run_task: Callable[[Any], Any], steps: int = WARM_UP_STEPS) -> float:
    """Run one episode of at most ``steps`` steps per kind of task in ``tasks`` (:class:`swarm_relay.sweep.Task`)
    here, through ``run_task`` (the sweep's own: :func:`swarm_relay.sweep.run_task`); return the seconds taken.

    The episodes' results are discarded. A task kind whose episode fails is skipped (its workers will report the
    error with the task's label).
    """
    t0 = time.perf_counter()
    seen: set[tuple[Any, ...]] = set()
    for task in tasks:
        kind = _kind(task)
        if kind in seen:
            continue
        seen.add(kind)
        cycles = dict(task.overrides).get("max_cycles")
        short = min(steps, int(cycles)) if cycles is not None else steps
        tiny = dataclasses.replace(task, overrides=(*kind[3], ("max_cycles", short)))
        try:
            run_task(tiny)
        except Exception:  # noqa: BLE001, S112 - the real runs report it, with the task's label
            continue
    return time.perf_counter() - t0
