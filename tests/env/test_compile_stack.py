"""Compiles started from Python run on a fresh chunk of CPython's frame stack (numba_cache.compile_on_fresh_stack).

CPython 3.11-3.12 free a frame-stack chunk as soon as its first frame returns, so a deep recursion that keeps
crossing a chunk's end maps and unmaps memory each time (gh-142183); numba's compiles did, by 1-5 s, depending
on the caller's depth. These tests check the mechanism (what frame a compile runs from, that every kernel module
uses it); the time it saves is measured by benchmarks/bench_compile.py --pad (docs/performance.md).
"""

from __future__ import annotations

import importlib
import pkgutil
import sys
from collections.abc import Callable
from types import FrameType, ModuleType
from typing import Any

import numba as nb
import pytest
from numba.core import event
from numba.core.dispatcher import Dispatcher

import odneat
import odneat.numba_cache as odneat_cache
import swarm_relay_env
from swarm_relay_env import numba_cache


def _kernel(module: str) -> Any:
    """A new, uncached njit function whose ``__module__`` is ``module`` (nothing compiled yet)."""
    ns: dict[str, Any] = {"__name__": module}
    exec("def probe(x):\n    return x + 1\n", ns)  # noqa: S102 - a fixed test source
    return nb.njit(cache=False)(ns["probe"])


class _Stacks(event.Listener):
    """The Python frames under each outermost compile's start."""

    def __init__(self) -> None:
        self.stacks: list[list[FrameType]] = []

    def on_start(self, ev: event.Event) -> None:
        frames = []
        f: FrameType | None = sys._getframe()
        while f is not None:
            frames.append(f)
            f = f.f_back
        self.stacks.append(frames)

    def on_end(self, ev: event.Event) -> None:
        pass


@pytest.mark.parametrize(("cache", "package"), [(numba_cache, "swarm_relay_env"), (odneat_cache, "odneat")])
def test_a_compile_from_python_runs_under_the_big_frame_and_a_compiled_call_does_not(
        cache: ModuleType, package: str) -> None:
    probe = _kernel(f"{package}._stack_probe")
    cache.compile_on_fresh_stack({"probe": probe})
    hook = vars(probe)["_compile_for_args"]
    cache.compile_on_fresh_stack({"probe": probe})  # idempotent: not wrapped twice
    assert vars(probe)["_compile_for_args"] is hook
    code = cache._on_fresh_stack.__code__
    assert code.co_stacksize >= cache.FRESH_STACK_SLOTS
    # more than a 16 KB chunk of 8-byte slots: the frame cannot share the caller's chunk
    assert cache.FRESH_STACK_SLOTS * 8 > 16 * 1024
    rec = _Stacks()
    with event.install_listener("numba:compile", rec):
        assert probe(1) == 2  # compiles (int64)
        assert probe(2) == 3  # compiled: no compile, no hook
        assert probe(1.5) == 2.5  # compiles again (float64)
    assert len(rec.stacks) == 2
    for frames in rec.stacks:
        assert any(f.f_code is code for f in frames), "the compile did not run from the fresh-stack frame"


def test_other_code_is_left_alone() -> None:
    probe = _kernel("someone_elses_package.mod")
    numba_cache.compile_on_fresh_stack({"probe": probe})
    odneat_cache.compile_on_fresh_stack({"probe": probe})
    assert "_compile_for_args" not in vars(probe)
    assert probe(1) == 2


def _project_modules() -> list[ModuleType]:
    import baselines

    mods = []
    for pkg in (swarm_relay_env, odneat, baselines):
        for info in pkgutil.walk_packages(pkg.__path__, pkg.__name__ + "."):
            try:
                mods.append(importlib.import_module(info.name))
            except ImportError as exc:  # an optional extra missing (torch, pygame, ...): that module is skipped
                missing = exc if isinstance(exc, ModuleNotFoundError) else (exc.__cause__ or exc.__context__)
                name = getattr(missing, "name", None) if isinstance(missing, ModuleNotFoundError) else None
                if name is None or name.split(".")[0] in {"swarm_relay_env", "odneat", "baselines"}:
                    raise
    return mods


def test_every_kernel_of_every_project_module_compiles_on_a_fresh_stack() -> None:
    """A module that defines kernels and forgets ``compile_on_fresh_stack(globals())`` fails here."""
    hooks: dict[str, Callable[..., Any]] = {
        "swarm_relay_env": numba_cache._on_fresh_stack, "baselines": numba_cache._on_fresh_stack,
        "odneat": odneat_cache._on_fresh_stack}
    checked = 0
    missing = []
    for mod in _project_modules():
        for name, obj in vars(mod).items():
            if not isinstance(obj, Dispatcher) or obj.py_func.__module__ != mod.__name__:
                continue
            checked += 1
            hook = vars(obj).get("_compile_for_args")
            if getattr(hook, "func", None) is not hooks[mod.__name__.split(".")[0]]:
                missing.append(f"{mod.__name__}.{name}")
    assert checked > 50
    assert not missing, f"kernels without compile_on_fresh_stack: {missing}"
