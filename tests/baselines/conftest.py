"""Fixtures of the baselines tests: tiny sweeps and a hand-made results file. No global seeding."""

from __future__ import annotations

import json
from pathlib import Path

import pytest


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


@pytest.fixture
def tiny_overrides() -> dict:
    """Episodes of at most 40 steps: sweeps finish in milliseconds per run."""
    return {"max_cycles": 40}
