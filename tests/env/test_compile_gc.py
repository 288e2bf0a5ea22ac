"""The garbage collector is paused while numba compiles the project's kernels (swarm_relay_env.numba_cache)."""

from __future__ import annotations

import gc
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import numba as nb
import pytest
from numba.core import event

from swarm_relay_env import numba_cache


def _kernel(module: str, body: str = "return x + 1") -> Callable[..., Any]:
    """A new, uncached njit function whose ``__module__`` is ``module`` (nothing compiled yet)."""
    ns: dict[str, Any] = {"__name__": module}
    exec(f"def probe(x):\n    {body}\n", ns)  # noqa: S102 - a fixed test source
    return nb.njit(cache=False)(ns["probe"])


class _Recorder(event.Listener):
    """Whether the collector was on at each compile's start (registered after the package's own listener, so
    it sees what that one did)."""

    def __init__(self) -> None:
        self.at_start: list[tuple[str, bool]] = []

    def on_start(self, ev: event.Event) -> None:
        self.at_start.append((ev.data["dispatcher"].py_func.__module__, gc.isenabled()))

    def on_end(self, ev: event.Event) -> None:
        pass


@contextmanager
def _recording() -> Iterator[_Recorder]:
    rec = _Recorder()
    with event.install_listener("numba:compile", rec):
        yield rec


def test_a_project_kernel_compiles_with_the_collector_paused_and_it_runs_again_after() -> None:
    assert gc.isenabled()
    probe = _kernel("swarm_relay_env._gc_probe")
    with _recording() as rec:
        assert probe(1) == 2
    assert rec.at_start and rec.at_start[0] == ("swarm_relay_env._gc_probe", False)
    assert gc.isenabled()


def test_other_code_compiles_with_the_collector_as_it_is() -> None:
    probe = _kernel("someone_elses_package.mod")
    with _recording() as rec:
        assert probe(1) == 2
    assert rec.at_start[0] == ("someone_elses_package.mod", True)
    assert gc.isenabled()


def test_a_compile_that_raises_turns_the_collector_back_on() -> None:
    bad = _kernel("odneat._gc_probe", "return x.no_such_attribute")
    with pytest.raises(nb.core.errors.TypingError):
        bad(1)
    assert gc.isenabled()
    probe = _kernel("baselines._gc_probe")  # the depth count is back to 0: the next compile pauses again
    with _recording() as rec:
        probe(1)
    assert rec.at_start[0] == ("baselines._gc_probe", False)
    assert gc.isenabled()


def test_a_collector_turned_off_by_the_caller_stays_off() -> None:
    probe = _kernel("swarm_relay._gc_probe")
    gc.disable()
    try:
        probe(1)
        assert not gc.isenabled()
    finally:
        gc.enable()


def test_the_pause_can_be_switched_off() -> None:
    probe = _kernel("swarm_relay_env._gc_probe_off")
    numba_cache.pause_gc_while_compiling(False)
    try:
        with _recording() as rec:
            probe(1)
    finally:
        numba_cache.pause_gc_while_compiling(True)
    assert rec.at_start[0] == ("swarm_relay_env._gc_probe_off", True)
