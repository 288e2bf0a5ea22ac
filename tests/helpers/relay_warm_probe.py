"""What the cold-start warm-up's processes run (tests/protocol/test_warmup.py): a stand-in for its part 2 that
notes which process ran it, and the compiled functions a process has called (compiled or loaded)."""

from __future__ import annotations

import json
import os
import sys
from collections.abc import Sequence
from typing import Any


def note_kernels_call(controllers: Sequence[Any], path: str) -> None:
    """Part 2's stand-in: append this process's id and ``controllers`` to the file ``path`` (given as an argument,
    not through the environment: a forkserver started earlier in the test session has the environment of then)."""
    with open(path, "a", encoding="utf-8") as fh:
        fh.write(json.dumps({"pid": os.getpid(), "controllers": [list(c[:1]) for c in controllers]}) + "\n")


def exit_with_status(controllers: Sequence[Any], status: int) -> None:
    """Part 2's stand-in for a helper that dies (as one does when the script that started the sweep re-runs in it
    and exits): exit with ``status`` at once."""
    sys.exit(status)


def called_kernels(prefixes: Sequence[str] = ("swarm_relay_env", "odneat", "baselines", "swarm_relay")) -> list[str]:
    """``module.function`` of every numba dispatcher in the loaded modules under ``prefixes`` that has a compiled
    version in this process (compiled here or loaded from the disk cache), sorted."""
    from numba.core.dispatcher import Dispatcher

    out = set()
    for name, mod in list(sys.modules.items()):
        if mod is None or name.split(".")[0] not in prefixes:
            continue
        for value in list(vars(mod).values()):
            if isinstance(value, Dispatcher) and value.signatures:
                out.add(f"{value.py_func.__module__}.{value.py_func.__qualname__}")
    return sorted(out)
