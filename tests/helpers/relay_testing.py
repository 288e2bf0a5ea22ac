"""Helpers shared by several test files (on sys.path through pytest's ``pythonpath`` setting in pyproject.toml).

The test directories are not packages (no ``__init__.py``: with ``--import-mode=importlib`` a test package named
``baselines`` would shadow the installed ``baselines`` package), so test files cannot import each other; what they
share lives here, under a name no installed package uses.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np


def record(controller: str, arena: str, n: int, seed: int, t: int, *, connected: bool = True, distance: float = 1.0,
           collisions: int = 0, version: str = "0.0.0+test", fidelity: str = "default") -> dict:
    """A valid results record with the given numbers."""
    return {
        "controller": controller, "arena": arena, "n_robots": n, "seed": seed, "run": seed - 2,
        "code_version": version, "env_version": version, "fidelity": fidelity, "connected": connected,
        "time_to_connectivity": t, "max_cycles": 10_000, "steps": t, "distance_m": distance,
        "collisions": collisions, "wall_time_s": 0.0, "extra": {},
    }


def write_results(path: Path, records: list[dict]) -> Path:
    lines = [json.dumps({"format": "swarm-relay-results", "version": 1, "created": "2026-01-01T00:00:00+00:00"})]
    lines += [json.dumps(r) for r in records]
    path.write_text("\n".join(lines) + "\n")
    return path


def adversarial_actions(step, agents, rng):
    phase = (step // 50) % 4
    if phase == 0:  # everybody full speed ahead
        return {a: np.array([1.0, 1.0], np.float32) for a in agents}
    if phase == 1:  # random extremes, changing every step
        return {a: rng.choice([-1.0, 1.0], 2).astype(np.float32) for a in agents}
    if phase == 2:  # spin in place
        return {a: np.array([-1.0, 1.0], np.float32) for a in agents}
    return {a: np.array([-1.0, -1.0], np.float32) for a in agents}


def _die_unless_marked(marker: str, value: object) -> object:
    """Unpickled in a sweep's worker process: the first time (no ``marker`` file yet) the worker kills itself with
    SIGKILL, as the out-of-memory killer would; later times this returns ``value``. ``marker=''``: always dies."""
    import os
    import signal

    if marker and os.path.exists(marker):
        return value
    if marker:
        Path(marker).touch()
    os.kill(os.getpid(), signal.SIGKILL)
    return value  # pragma: no cover - never reached


class KillsItsWorker:
    """A controller-option value that kills the worker process unpickling it (once per marker file, or always)."""

    def __init__(self, marker: str, value: object) -> None:
        self.marker, self.value = marker, value

    def __repr__(self) -> str:
        return f"KillsItsWorker({self.marker!r}, {self.value!r})"

    def __reduce__(self):
        return _die_unless_marked, (self.marker, self.value)
