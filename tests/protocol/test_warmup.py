"""The cold-start warm-up (swarm_relay/warmup.py): its plan, its helper process, what each part compiles, and the
records of a sweep it ran before."""

from __future__ import annotations

import functools
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from swarm_relay import sweep, warmup
from swarm_relay.results import read_results
from swarm_relay.sweep import SweepSpec, make_tasks, run_sweep

REPO = Path(__file__).resolve().parents[2]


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


def _reproduce_tasks(**kw):
    return make_tasks(SweepSpec(controllers=("random-walk", "home-route", "odneat"), fidelity="paper", runs=2,
                                **kw))


def test_the_plan_compiles_the_env_beside_the_controllers_kernels() -> None:
    p = warmup.plan(_reproduce_tasks(overrides={"max_cycles": 5000}), steps=9)
    # part 1: the random walk once per env config (odNEAT's arm has its own: a step's delay, motor noise)
    assert [t.controller for t in p.env] == ["random-walk", "random-walk"]
    assert [dict(t.arm_overrides) for t in p.env] == [{}, {"actuation_delay_steps": 1, "motor_noise_sd": 0.05}]
    assert p.controllers == (("odneat", ()),)  # part 2: the only controller with kernels of its own
    assert [t.controller for t in p.episodes] == ["home-route", "odneat"]  # part 3: the random walk ran in 1
    assert all(dict(t.overrides)["max_cycles"] == 9 for t in (*p.env, *p.episodes))
    assert "helper process): odneat" in p.describe()
    assert warmup.plan(make_tasks(SweepSpec(controllers=("home-route",), runs=1))).controllers == ()


@pytest.mark.parametrize("start_method", ["spawn", "forkserver", "fork"])
def test_parallel_warm_up_runs_part_2_once_in_a_helper_process(tmp_path: Path, start_method: str) -> None:
    import relay_warm_probe

    probe = tmp_path / "probe.jsonl"
    note = functools.partial(relay_warm_probe.note_kernels_call, path=str(probe))
    ran = []
    warmup.warm_up(_reproduce_tasks(overrides={"max_cycles": 5}), ran.append, workers=2, start_method=start_method,
                   compile_kernels=note)
    calls = [json.loads(line) for line in probe.read_text().splitlines()]
    assert [c["controllers"] for c in calls] == [[["odneat"]]]  # once, all controllers with kernels
    assert calls[0]["pid"] != os.getpid()
    assert [t.controller for t in ran] == ["random-walk", "random-walk", "home-route", "odneat"]
    probe.unlink()
    ran.clear()
    warmup.warm_up(_reproduce_tasks(overrides={"max_cycles": 5}), ran.append, workers=1, compile_kernels=note)
    assert json.loads(probe.read_text())["pid"] == os.getpid()  # workers=1: all here
    assert len(ran) == 4


def test_a_helper_that_dies_is_reported_and_its_part_runs_here() -> None:
    import relay_warm_probe

    ran = []
    dies = functools.partial(relay_warm_probe.exit_with_status, status=3)
    with pytest.warns(RuntimeWarning, match=r"helper process \(odneat's kernels\) exited with status 3"):
        warmup.warm_up(_reproduce_tasks(overrides={"max_cycles": 5}), ran.append, workers=2, start_method="spawn",
                       compile_kernels=dies)
    assert [t.controller for t in ran] == ["random-walk", "random-walk", "home-route", "odneat"]  # part 3 as ever


def test_odneat_compile_kernels_reaches_every_part_and_leaves_episodes_unchanged() -> None:
    from baselines import make_controller
    from baselines.evaluate import run_episode
    from swarm_relay_env import make_config

    c = make_controller("odneat")
    assert c.compile_kernels() is True
    s = c.summary()
    assert s["broadcasts"] > 0 and s["genomes_accepted"] > 0 and s["genomes_known"] > 0
    assert s["replacements"] > 0 and s["controllers_generated"] > 8  # selection, crossover, mutation ran
    cfg = make_config(arena="2x5", n_robots=6, max_cycles=300, physics="kinematic")
    assert run_episode(c, cfg, 4).to_dict() | {"wall_time_s": 0} == \
        run_episode(make_controller("odneat"), cfg, 4).to_dict() | {"wall_time_s": 0}
    assert make_controller("home-route").compile_kernels() is False


def test_the_two_parallel_parts_call_disjoint_kernels(tmp_path: Path) -> None:
    """Parts 1 and 2 at the same time, each in a fresh process, on a new empty numba cache (as the warm-up runs them
    on a cold one, so that every function compiled on the way counts, callees included): the compiled functions
    each called share none, and part 2 calls only odNEAT's."""
    prog = ("import json, sys, relay_warm_probe\n"
            "from swarm_relay import sweep, warmup\n"
            "p = warmup.plan(sweep.make_tasks(sweep.SweepSpec(controllers=('random-walk', 'odneat'), runs=1, "
            "fidelity='paper')), steps=30)\n"
            "if sys.argv[1] == '1':\n"
            "    [sweep.run_task(t) for t in p.env]\n"
            "else:\n"
            "    warmup.compile_controller_kernels(p.controllers)\n"
            "print(json.dumps(relay_warm_probe.called_kernels()))\n")
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "numba"),
           "PYTHONPATH": os.pathsep.join([str(REPO), str(REPO / "tests" / "helpers"), os.environ.get("PYTHONPATH", "")])}
    procs = [subprocess.Popen([sys.executable, "-c", prog, part], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              text=True, env=env, cwd=REPO) for part in ("1", "2")]
    outs = [p.communicate() for p in procs]
    assert [p.returncode for p in procs] == [0, 0], [err[-2000:] for _, err in outs]
    env_part, kernels_part = (set(json.loads(out.splitlines()[-1])) for out, _ in outs)
    assert "swarm_relay_env.fused.batch_step" in env_part
    assert any(k.startswith("swarm_relay_env.comms.") for k in env_part)  # a callee: compiled here, not loaded
    assert {"baselines.odneat_controller._quiet_act", "odneat.network._forward", "odneat.kernels._receive",
            "odneat.kernels._select_parents"} <= kernels_part
    assert not env_part & kernels_part
    assert all(k.startswith(("odneat.", "baselines.odneat_controller.")) for k in kernels_part)


def test_a_parallel_sweep_with_the_warm_up_gives_the_serial_records(tmp_path: Path) -> None:
    spec = SweepSpec(controllers=("random-walk", "odneat"), arenas=("2x5",), robots=(4,), runs=2, fidelity="paper",
                     overrides={"max_cycles": 60})
    run_sweep(spec, tmp_path / "pool.jsonl", workers=2, progress=False, batch=1)
    run_sweep(spec, tmp_path / "serial.jsonl", workers=1, progress=False, batch=1)

    def comparable(path: Path) -> list[dict]:
        return sorted(({k: v for k, v in r.items() if k not in ("wall_time_s", "finished")}
                       for r in read_results(path).records), key=lambda r: (r["controller"], r["seed"]))

    assert comparable(tmp_path / "pool.jsonl") == comparable(tmp_path / "serial.jsonl")
