"""The cold-start warm-up: one short episode per kind of task, in the calling process, results discarded."""

from __future__ import annotations

from swarm_relay import sweep, warmup
from swarm_relay.sweep import SweepSpec, make_tasks


def test_warm_up_runs_one_short_episode_per_kind() -> None:
    tasks = make_tasks(SweepSpec(controllers=("random-walk", "home-route"), arenas=("2x5", "4x4"), robots=(10, 20),
                                 runs=3, overrides={"max_cycles": 5000}))
    ran = []
    def fake(t):
        ran.append(t)
        return {}

    assert warmup.warm_up(tasks, fake, steps=7) >= 0.0
    assert [t.controller for t in ran] == ["random-walk", "home-route"]  # one per controller, in sweep order
    assert all(dict(t.overrides)["max_cycles"] == 7 for t in ran)
    ran.clear()
    warmup.warm_up(make_tasks(SweepSpec(controllers=("random-walk",), robots=(10,), runs=1,
                                        overrides={"max_cycles": 3})), fake, steps=400)
    assert [dict(t.overrides)["max_cycles"] for t in ran] == [3]  # never longer than the sweep's own episodes


def test_warm_up_compiles_for_real_and_ignores_failures() -> None:
    tasks = make_tasks(SweepSpec(controllers=("random-walk",), arenas=("4x4",), robots=(10,), runs=2,
                                 overrides={"max_cycles": 3}))
    assert warmup.warm_up(tasks, sweep.run_task) > 0.0  # a real (3-step) episode
    warmup.warm_up(tasks, lambda t: 1 / 0)  # a failing kind is left to the workers to report
