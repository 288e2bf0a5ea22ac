"""Imported by a forkserver (``set_forkserver_preload``): one tiny episode compiles or loads every kernel a sweep
worker uses, so that workers forked from the server start at once (tests that start many workers)."""

from __future__ import annotations

from swarm_relay.sweep import SweepSpec, make_tasks, run_task

for _task in make_tasks(SweepSpec(controllers=("home-route", "random-walk"), arenas=("2x5",), robots=(4,), runs=1,
                                  overrides={"max_cycles": 5})):
    run_task(_task)
