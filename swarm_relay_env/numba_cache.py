"""numba's on-disk cache and kernels that compile in code from other modules: :func:`depend_on`.

numba keys a cached function on its own source file only (its modification time and size), so a kernel that
calls kernels of another module keeps running their old code after that module changes. :func:`depend_on` folds
the content of those modules into the stamp numba checks, so an edit anywhere a kernel compiles in makes its cache
stale. It relies on numba internals (``dispatcher._cache._cache_file._source_stamp``); where they differ it does
nothing and caching stays as numba does it. (:mod:`odneat.numba_cache` is the same guard for the odneat package,
which does not import this one.)

It also pauses Python's cyclic garbage collector while numba compiles a kernel of this project
(:func:`pause_gc_while_compiling`, on from import): numba's compiler allocates millions of short-lived objects, and
the collector's passes over them were 7-8 % of a cold first step's CPU time (docs/performance.md). The same
listener counts the time those compiles take (:func:`project_compile_seconds`) and calls the callbacks of
:func:`on_first_compile` before the first: the ``swarm-relay`` commands say so when a run starts compiling.

And it runs each compile that a call from Python starts on a fresh stretch of CPython's frame stack
(:func:`compile_on_fresh_stack`): CPython 3.11 and 3.12 keep Python frames in 16 KB chunks and free a chunk as soon
as its first frame returns, so a deep recursion that keeps crossing a chunk's end (numba's IR copies do) maps and
unmaps memory at every crossing (CPython issue gh-142183, fixed in later 3.13 and 3.14 releases). Whether that
happens depended on how deep the caller's stack was, and cost 1-5 s of a cold first step (docs/performance.md).
"""

from __future__ import annotations

import functools
import gc
import hashlib
import threading
import time
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from types import ModuleType
from typing import Any

from numba.core import event as _event
from numba.core.dispatcher import Dispatcher as _Dispatcher

__all__ = ["PROJECT_PACKAGES", "compile_on_fresh_stack", "depend_on", "on_first_compile", "pause_gc_while_compiling",
           "project_compile_seconds"]

#: the packages whose kernels compile with the garbage collector paused (:func:`pause_gc_while_compiling`)
PROJECT_PACKAGES = ("swarm_relay_env", "swarm_relay", "odneat", "baselines")


def depend_on(kernels: Iterable[Any], modules: Iterable[ModuleType]) -> None:
    """Make the cached ``kernels`` stale whenever the source of one of ``modules`` changes."""
    stamp = hashlib.sha256(b"".join(Path(m.__file__).read_bytes() for m in modules if m.__file__)).hexdigest()
    for kernel in kernels:
        cache_file = getattr(getattr(kernel, "_cache", None), "_cache_file", None)
        if cache_file is not None and hasattr(cache_file, "_source_stamp"):
            cache_file._source_stamp = (cache_file._source_stamp, stamp)


class _CompileWatch(_event.Listener):
    """Listens to numba's ``numba:compile`` events (numba's public event API) for the outermost compile of a function
    defined in one of :data:`PROJECT_PACKAGES`: its start disables the collector, if it was on
    (:func:`pause_gc_while_compiling`), and first calls the callbacks of :func:`on_first_compile`; its end (numba
    sends it whether the compile succeeded or raised) turns the collector back on and adds the compile's wall time
    to :func:`project_compile_seconds`. Compiles nested in it (the kernels it calls, numba's own overloads) only
    count depth. numba sends these events while it holds its compiler lock, one compile at a time per process; the
    depth is kept per thread all the same."""

    def __init__(self) -> None:
        self.enabled = True
        self.seconds = 0.0
        self.first: list[Callable[[], object]] = []
        self._local = threading.local()

    def on_start(self, ev: _event.Event) -> None:
        loc = self._local
        depth = getattr(loc, "depth", 0)
        loc.depth = depth + 1
        if depth == 0:
            func = getattr(ev.data.get("dispatcher"), "py_func", None) if isinstance(ev.data, dict) else None
            module = getattr(func, "__module__", None) or ""
            loc.ours = module.split(".", 1)[0] in PROJECT_PACKAGES
            if loc.ours and self.first:
                callbacks, self.first = self.first, []
                for callback in callbacks:
                    try:
                        callback()
                    except Exception:  # noqa: BLE001, S110 - a notice must never fail the compile it announces
                        pass
            loc.paused = loc.ours and self.enabled and gc.isenabled()
            if loc.paused:
                gc.disable()
            loc.t0 = time.perf_counter()

    def on_end(self, ev: _event.Event) -> None:
        loc = self._local
        loc.depth = getattr(loc, "depth", 1) - 1
        if loc.depth == 0:
            if getattr(loc, "ours", False):
                loc.ours = False
                self.seconds += time.perf_counter() - loc.t0
            if getattr(loc, "paused", False):
                loc.paused = False
                gc.enable()


_WATCH = _CompileWatch()
_event.register("numba:compile", _WATCH)


def pause_gc_while_compiling(on: bool = True) -> None:
    """Whether numba compiles the project's kernels with Python's cyclic garbage collector paused (on from import).

    About 1 s less CPU on a cold cache (the collector's own time in an env's first step: 1.4-1.7 s before, 0.4-0.55
    s after; the first ``swarm-relay`` run after an install gains as much per process that compiles), for a peak
    memory about 80 MB higher during that compile; the collector runs again as
    soon as the compile ends (or raises), and a collector someone else turned off stays off. ``False``: numba
    compiles with the collector as it is. Process-wide; it changes nothing a kernel computes."""
    _WATCH.enabled = bool(on)


def project_compile_seconds() -> float:
    """Wall seconds this process has spent so far in numba compiles of the kernels of :data:`PROJECT_PACKAGES`
    (outermost compiles only, so nothing is counted twice; loads from numba's disk cache are not compiles).
    ``swarm-relay run`` reports it beside an episode's wall time: on a cold cache most of a first run's."""
    return _WATCH.seconds


def on_first_compile(callback: Callable[[], object]) -> None:
    """Call ``callback()`` once, just before the next compile of a kernel of :data:`PROJECT_PACKAGES` in this
    process starts (never if every kernel loads from numba's disk cache): the ``swarm-relay`` commands print a
    notice then, so that a first run's half a minute of compiling is not taken for a hang. An exception it raises is
    ignored (a notice must not fail the compile). A callback already waiting is not added again."""
    if not callable(callback):
        raise TypeError(f"on_first_compile: callback must be callable, got {type(callback).__name__}")
    if callback not in _WATCH.first:
        _WATCH.first.append(callback)


#: value-stack slots given to :func:`_on_fresh_stack`'s frame (8 bytes each): more than a 16 KB chunk holds, so
#: CPython 3.11-3.12 put the frame at the start of a new chunk of 256 KB (the next power of two), and the compile
#: called from it has about 120 KB of that chunk to itself: no chunk's end inside numba's recursions. (A larger
#: stack size than the code needs is always safe; the unused pages are never touched.)
FRESH_STACK_SLOTS = 17_000


def _on_fresh_stack(compile_for_args: Any, /, *args: Any, **kwargs: Any) -> Any:
    """Call ``compile_for_args(*args, **kwargs)`` from a frame too big for the current stack chunk."""
    return compile_for_args(*args, **kwargs)


_on_fresh_stack.__code__ = _on_fresh_stack.__code__.replace(
    co_stacksize=max(_on_fresh_stack.__code__.co_stacksize, FRESH_STACK_SLOTS))


def compile_on_fresh_stack(namespace: Mapping[str, Any]) -> None:
    """Make the numba dispatchers among ``namespace``'s values that are defined in :data:`PROJECT_PACKAGES` (a
    kernel module passes its ``globals()``) compile on a fresh stack chunk when a call from Python finds no
    compiled version for its argument types.

    numba's C dispatcher looks ``_compile_for_args`` up on the dispatcher object when a call matches no compiled
    version, so an attribute of the instance wraps it: calls that find a compiled version do not pass through it
    (no cost per call), and the compiles nested in a compile (the kernels a kernel calls) run in the outer one's
    stack. Idempotent; where numba's internals differ it does nothing. It changes nothing a kernel computes."""
    for obj in list(namespace.values()):
        if not isinstance(obj, _Dispatcher) or "_compile_for_args" in vars(obj):
            continue
        module = getattr(getattr(obj, "py_func", None), "__module__", None) or ""
        bound = getattr(obj, "_compile_for_args", None)
        if module.split(".", 1)[0] in PROJECT_PACKAGES and callable(bound):
            obj._compile_for_args = functools.partial(_on_fresh_stack, bound)
