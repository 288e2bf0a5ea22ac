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


# ------------------------------------------------------------------ the compile watch: time spent, first-compile notice
def test_project_compile_seconds_counts_project_compiles_only_and_once_per_nesting() -> None:
    before = numba_cache.project_compile_seconds()
    other = _kernel("someone_elses_package.timed", "s = 0\n    for i in range(x):\n        s += i\n    return s")
    assert other(3) == 3
    assert numba_cache.project_compile_seconds() == before  # another package's compile is not counted
    inner = _kernel("swarm_relay_env._watch_inner")
    ns: dict[str, Any] = {"__name__": "swarm_relay_env._watch_outer", "inner": inner}
    exec("def outer(x):\n    return inner(x) * 2\n", ns)  # noqa: S102 - a fixed test source
    outer = nb.njit(cache=False)(ns["outer"])
    with _recording() as rec:
        t0 = numba_cache.project_compile_seconds()
        assert outer(1) == 4
        spent = numba_cache.project_compile_seconds() - t0
    assert [m for m, _ in rec.at_start] == ["swarm_relay_env._watch_outer", "swarm_relay_env._watch_inner"]
    assert spent > 0.0
    assert outer(2) == 6  # compiled: no compile, nothing added
    assert numba_cache.project_compile_seconds() == t0 + spent


def test_on_first_compile_calls_back_once_before_the_next_project_compile() -> None:
    calls: list[str] = []
    numba_cache.on_first_compile(lambda: calls.append("notice"))
    assert _kernel("someone_elses_package.first")(1) == 2
    assert calls == []  # only a compile of the project's kernels announces itself
    with _recording() as rec:
        assert _kernel("swarm_relay_env._first_probe")(1) == 2
        calls.append(f"compiled {rec.at_start[0][0]}")
    assert calls == ["notice", "compiled swarm_relay_env._first_probe"]
    assert _kernel("swarm_relay_env._second_probe")(1) == 2
    assert calls == ["notice", "compiled swarm_relay_env._first_probe"]  # once


def test_a_failing_notice_does_not_fail_the_compile_and_a_non_callable_is_refused() -> None:
    def boom() -> None:
        raise RuntimeError("a notice that fails")

    numba_cache.on_first_compile(boom)
    assert _kernel("swarm_relay_env._boom_probe")(4) == 5
    with pytest.raises(TypeError, match="callback must be callable"):
        numba_cache.on_first_compile("print")  # type: ignore[arg-type]


def test_the_cli_announces_its_first_compile_on_stderr_once(capsys: pytest.CaptureFixture[str]) -> None:
    from swarm_relay import cli

    cli._announce_compiles()
    cli._announce_compiles()  # (a second command in the same process: still one notice)
    assert _kernel("swarm_relay._cli_probe")(1) == 2
    assert _kernel("swarm_relay._cli_probe_2")(1) == 2
    captured = capsys.readouterr()
    assert captured.err.count(cli.COMPILE_NOTICE) == 1
    assert captured.out == ""
