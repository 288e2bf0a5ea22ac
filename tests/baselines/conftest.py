"""Fixtures of the baselines tests: tiny sweeps. No global seeding.

The record helpers (``record``, ``write_results``) are in ``tests/helpers/relay_testing.py``.
"""

from __future__ import annotations

import pytest


@pytest.fixture
def tiny_overrides() -> dict:
    """Episodes of at most 40 steps: sweeps finish in milliseconds per run."""
    return {"max_cycles": 40}
