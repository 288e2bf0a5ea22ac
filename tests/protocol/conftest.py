"""Fixtures of the protocol tests (swarm_relay: sweeps, results, report, CLI): tiny sweeps. No global seeding.

The record helpers (``record``, ``write_results``) are in ``tests/helpers/relay_testing.py``.
"""

from __future__ import annotations

import pytest


@pytest.fixture
def tiny_overrides() -> dict:
    """Episodes of at most 40 steps: sweeps finish in milliseconds per run."""
    return {"max_cycles": 40}


@pytest.fixture
def warm_forkserver() -> str:
    """The start method ``"forkserver"`` with a server that has run one tiny episode (tests/helpers/
    relay_warm_workers.py): workers forked from it start in milliseconds, not the seconds a spawned one takes, for
    tests that start many workers. The pool logic is the same for every start method."""
    import multiprocessing as mp

    mp.get_context("forkserver").set_forkserver_preload(["relay_warm_workers"])
    return "forkserver"
