"""Cold start: compile every numba kernel a sweep's workers will run once, before they start, on two cores.

numba compiles a kernel the first time it is called with new argument types and, with ``cache=True``, writes
the result to disk. Worker processes are spawned fresh, so on a cold cache each of them compiled every kernel
itself, all at the same time (the same work once per worker, and racing to write the same cache files).
:func:`warm_up` compiles them first, each once, and the workers then load them from disk. With a warm cache it
only loads them (about a second per kind of task).

The plan (:func:`plan`, :class:`WarmUpPlan`), in three parts:

1. **The env's kernels**, in the calling process: one short episode (at most :data:`WARM_UP_STEPS` steps) of
   each distinct env config of the sweep (fidelity mode, overrides, the arm's own overrides), driven by the
   random walk, which has no compiled kernels of its own, through the workers' code path
   (:func:`~swarm_relay.sweep.run_task`).
2. **The controllers' own kernels**, at the same time, in one helper process (with ``workers >= 2``): each
   controller of the sweep whose :meth:`~baselines.base.SwarmController.compile_kernels` has some (odNEAT) runs
   its made-up episode, without an env.
3. **Every kind of task** (each controller with its options and env config), in the calling process after both
   ended: one short episode through ``run_task`` (the kinds part 1 ran already are not run again). This only loads
   from the cache, but compiles, once, whatever parts 1 and 2 missed (a kernel a controller runs only with a
   real env, a new env variant).

Why no two processes ever compile the same kernel: parts 1 and 2 are the only ones that run at the same time,
and they compile disjoint sets of functions by construction. Part 1 runs the env and the random walk, whose code
calls no controller's kernels; part 2 runs only ``compile_kernels`` methods, which by their contract call no
kernel of the env's nor of another controller's (odNEAT's calls only those of ``odneat`` and
``baselines.odneat_controller``, which no other code calls), and all of them run one after the other in the one
helper process. numba keeps each function's cache in files of its own (named by module, function and line), so
the two processes never write the same file. Part 3 and the workers start only after the helper has exited.
``tests/protocol/test_warmup.py`` checks on a cold cache that the two processes compiled no function in common.

Where the cache goes: numba writes it into ``__pycache__`` beside the package's sources and, where that is not
writable (a read-only site-packages), into its user-wide cache directory (``~/.cache/numba`` on Linux); the
environment variable ``NUMBA_CACHE_DIR`` overrides both. Spawned workers inherit the environment, so parent,
helper and workers always agree on the place.
"""

from __future__ import annotations

import dataclasses
import time
import warnings
from collections.abc import Callable, Sequence
from typing import Any

__all__ = ["ENV_DRIVER", "WARM_UP_STEPS", "WarmUpPlan", "compile_controller_kernels", "describe_kind", "kinds",
           "plan", "warm_up"]

#: Steps of each warm-up episode: enough for odNEAT to exchange genomes (its broadcast and tabu kernels first run
#: after a few hundred steps); the other controllers' kernels all run from the first step. (odNEAT's replacement
#: kernels first run after ``maturation_cycles``, 500 steps: its ``compile_kernels`` covers them.)
WARM_UP_STEPS = 400

#: The controller that drives the env's warm-up episodes (part 1): it has no compiled kernels of its own.
ENV_DRIVER = "random-walk"


def _kind(task: Any) -> tuple[Any, ...]:
    """What decides which kernels (and argument types) a task's episode compiles."""
    overrides = tuple((k, v) for k, v in task.overrides if k != "max_cycles")
    return task.controller, task.controller_options, task.fidelity, overrides, task.arm_overrides, task.scenario


def _env_key(task: Any) -> tuple[Any, ...]:
    """What decides which of the env's kernels a task's episode compiles (its env config but size and arena)."""
    return _kind(task)[2:]


def kinds(tasks: Sequence[Any]) -> dict[tuple[Any, ...], list[Any]]:
    """``tasks`` by kind (what decides which kernels their episodes compile), in the order of each kind's first."""
    out: dict[tuple[Any, ...], list[Any]] = {}
    for t in tasks:
        out.setdefault(_kind(t), []).append(t)
    return out


def describe_kind(kind: tuple[Any, ...]) -> str:
    """``controller (fidelity key=value ...)`` of a kind (:func:`kinds`' keys)."""
    controller, options, fidelity, overrides, arm, scenario = kind
    extra = "".join(f" {k}={v!r}" for k, v in (*options, *overrides, *arm))
    return f"{controller} ({fidelity}{extra}{f' scenario {scenario}' if scenario else ''})"


def _short(task: Any, steps: int, **changes: Any) -> Any:
    cycles = dict(task.overrides).get("max_cycles")
    short = min(steps, int(cycles)) if cycles is not None else steps
    overrides = tuple((k, v) for k, v in task.overrides if k != "max_cycles")
    return dataclasses.replace(task, overrides=(*overrides, ("max_cycles", short)), **changes)


@dataclasses.dataclass(frozen=True)
class WarmUpPlan:
    """What :func:`warm_up` runs (see the module docstring): ``env`` (part 1: short episodes driven by
    :data:`ENV_DRIVER`, one per env config), ``controllers`` (part 2: ``(name, options)`` whose
    ``compile_kernels`` has kernels to compile), ``episodes`` (part 3: one short task per kind not run in part 1)."""

    env: tuple[Any, ...]
    controllers: tuple[tuple[str, tuple[tuple[str, Any], ...]], ...]
    episodes: tuple[Any, ...]

    def describe(self) -> str:
        def kinds_of(ts: Sequence[Any]) -> str:
            return "; ".join(describe_kind(_kind(t)) for t in ts) or "none"

        ctrls = "; ".join(f"{c}{dict(o) if o else ''}" for c, o in self.controllers) or "none"
        return (f"1. env: {kinds_of(self.env)}\n2. controller kernels (beside 1, in a helper process): {ctrls}\n"
                f"3. episodes: {kinds_of(self.episodes)}")


def _has_kernels(name: str, options: tuple[tuple[str, Any], ...]) -> bool:
    from baselines import make_controller
    from baselines.base import SwarmController

    try:
        controller = make_controller(name, **dict(options))
    except Exception:  # noqa: BLE001 - not buildable: its runs report why
        return False
    return type(controller).compile_kernels is not SwarmController.compile_kernels


def plan(tasks: Sequence[Any], steps: int = WARM_UP_STEPS) -> WarmUpPlan:
    """The warm-up of ``tasks`` (:class:`swarm_relay.sweep.Task`), episodes of at most ``steps`` steps."""
    env: dict[tuple[Any, ...], Any] = {}
    controllers: dict[tuple[str, tuple[tuple[str, Any], ...]], None] = {}
    episodes = []
    for kind, group in kinds(tasks).items():
        task = group[0]
        key = _env_key(task)
        if key not in env:
            env[key] = _short(task, steps, controller=ENV_DRIVER, controller_options=())
        if _kind(env[key]) == kind:  # this kind is the env's driver itself: part 1 runs it
            continue
        if (task.controller, task.controller_options) not in controllers and _has_kernels(
                task.controller, task.controller_options):
            controllers[(task.controller, task.controller_options)] = None
        episodes.append(_short(task, steps))
    return WarmUpPlan(tuple(env.values()), tuple(controllers), tuple(episodes))


def compile_controller_kernels(controllers: Sequence[tuple[str, tuple[tuple[str, Any], ...]]]) -> None:
    """Part 2 of the warm-up: ``compile_kernels`` of each ``(name, options)``, one after the other. A controller
    that fails is skipped (its runs report the error)."""
    from baselines import make_controller

    for name, options in controllers:
        try:
            make_controller(name, **dict(options)).compile_kernels()
        except Exception:  # noqa: BLE001, S112 - the real runs report it, with the task's label
            continue


def _run_all(run_task: Callable[[Any], Any], tasks: Sequence[Any]) -> None:
    for t in tasks:
        try:
            run_task(t)
        except Exception:  # noqa: BLE001, S112 - the real runs report it, with the task's label
            continue


def warm_up(tasks: Sequence[Any], run_task: Callable[[Any], Any], steps: int = WARM_UP_STEPS, *,
            workers: int = 1, start_method: str = "spawn",
            compile_kernels: Callable[[Sequence[Any]], None] = compile_controller_kernels) -> float:
    """Compile what the runs of ``tasks`` (:class:`swarm_relay.sweep.Task`) will run (:func:`plan`), episodes of at
    most ``steps`` steps through ``run_task`` (the sweep's own: :func:`swarm_relay.sweep.run_task`); return the
    seconds taken.

    With ``workers >= 2`` the controllers' kernels compile in a helper process (``start_method``: 'spawn',
    'forkserver' or 'fork', as the sweep's workers) while this one compiles the env's; with 1, everything runs
    here, one after the other. The episodes' results are discarded; a part that fails is skipped (the workers
    will report the error with the task's label); a helper that exits with a non-zero status is reported
    (``RuntimeWarning``: part 3 then compiles what it left, here). ``compile_kernels``: what part 2 runs (tests
    replace it).
    """
    import multiprocessing as mp

    t0 = time.perf_counter()
    p = plan(tasks, steps)
    helper = None
    if p.controllers:
        if workers >= 2:
            helper = mp.get_context(start_method).Process(target=compile_kernels, args=(p.controllers,),
                                                          name="swarm-relay-warm-up", daemon=True)
            helper.start()  # before this process compiles anything: a forked helper inherits no half-done work
        else:
            compile_kernels(p.controllers)
    try:
        _run_all(run_task, p.env)
    except BaseException:  # an interrupt: the helper goes too
        if helper is not None:
            helper.kill()
        raise
    finally:
        if helper is not None:
            helper.join()
    if helper is not None and helper.exitcode != 0:  # part 3 compiles what it left, here: slower, the same results
        names = ", ".join(name for name, _ in p.controllers)
        warnings.warn(f"the warm-up's helper process ({names}'s kernels) exited with status {helper.exitcode}; "
                      "they compile in this process instead (a slower cold start, the same results). A script "
                      "that starts a sweep must run it under `if __name__ == '__main__':` (spawned processes "
                      "import the script)", RuntimeWarning, stacklevel=2)
    _run_all(run_task, p.episodes)
    return time.perf_counter() - t0
