"""Regression tests of the env-level hardening items: each input below once crashed the process or corrupted
results; now it works or is refused with a clear error. The crashing ones run in a subprocess, so that a
regression fails the test instead of killing pytest."""

from __future__ import annotations

import copy
import dataclasses
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from swarm_relay_env import make_config, swarm_relay_v0


def _run_isolated(code: str, timeout: float = 120.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True,
                          timeout=timeout, check=False)


@pytest.mark.parametrize("physics", ["kinematic", "pymunk"])
def test_reset_in_one_thread_while_another_steps_is_refused_not_a_crash(physics):
    out = _run_isolated(f"""
        import sys, threading, numpy as np
        from swarm_relay_env import swarm_relay_v0
        sys.setswitchinterval(1e-6)  # hand the GIL over as often as possible
        env = swarm_relay_v0.parallel_env(n_robots=20, physics={physics!r}, terminate_on_connection=False)
        env.reset_arrays(seed=0)
        refused = [0, 0]
        stop = False
        def resetter():
            k = 0
            while not stop:
                try:
                    env.reset(seed=k % 5, options={{"poses": None}} if k % 2 else None)
                except RuntimeError as exc:
                    assert "in use by another thread" in str(exc), exc
                    refused[0] += 1
                k += 1
        t = threading.Thread(target=resetter)
        t.start()
        a = np.zeros((20, 2), np.float32)
        for k in range(3000):
            try:
                env.step_arrays(a)
            except RuntimeError as exc:
                msg = str(exc)
                assert "in use by another thread" in msg or "episode is over" in msg or "reset" in msg, msg
                refused[1] += 1
        stop = True
        t.join()
        print("ok", refused)
    """)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.startswith("ok")


def test_config_is_fixed_for_the_env_life():
    env = swarm_relay_v0.parallel_env(n_robots=2, physics="kinematic")
    env.reset(seed=0)
    with pytest.raises(AttributeError, match="fixed for the env's life"):
        env.config = dataclasses.replace(env.config, n_robots=50)
    assert env.config.n_robots == 2
    env.step_arrays(np.zeros((2, 2)))


@pytest.mark.parametrize("physics", ["kinematic", "pymunk"])
def test_writing_into_network_arrays_cannot_reach_the_kernels(physics):
    out = _run_isolated(f"""
        import numpy as np
        from swarm_relay_env import swarm_relay_v0
        env = swarm_relay_v0.parallel_env(n_robots=20, physics={physics!r}, terminate_on_connection=False,
                                          comm_range_m=1.3)
        env.reset(seed=0)
        refused = 0
        for _ in range(30):
            env.step({{a: np.zeros(2) for a in env.agents}})
            net = env.network
            for name, value in (("length", 10**7), ("route", 10**9)):
                try:
                    getattr(net, name)[...] = value
                except ValueError as exc:
                    assert "read-only" in str(exc)
                    refused += 1
            mine = net.length.copy()  # a copy is the caller's own: writing into it changes nothing
            mine[...] = 10**7
        print("ok", refused, int(env.network.length.max()) < 20)
    """)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.split() == ["ok", "60", "True"]


def test_infos_metrics_are_a_copy_per_step():
    env = swarm_relay_v0.parallel_env(n_robots=4, physics="kinematic", terminate_on_connection=False)
    env.reset(seed=3)
    kept = []
    for _ in range(3):
        _, _, _, _, infos = env.step({a: np.ones(2) for a in env.agents})
        kept.append(infos["thymio_0"]["metrics"])
        assert infos["thymio_0"]["metrics"] is infos["thymio_3"]["metrics"]  # one dict per step, shared
    assert [m["step"] for m in kept] == [1, 2, 3]
    before = env.metrics["collisions"]
    kept[-1]["collisions"] = 10**6
    assert env.metrics["collisions"] == before


def test_step_none_and_odd_dtypes():
    env = swarm_relay_v0.parallel_env(n_robots=3, physics="kinematic")
    env.reset(seed=0)
    with pytest.raises(TypeError, match="got None"):
        env.step(None)
    with pytest.raises(TypeError, match="got None"):
        env.step_arrays(None)
    ref = swarm_relay_v0.parallel_env(n_robots=3, physics="kinematic")
    ref.reset(seed=0)
    act = np.array([[0.5, -0.25], [1.0, 0.75], [-1.0, 0.125]])  # exact in float16
    for dtype in (np.float16, ">f4", ">f8", "<f2", np.int8, ">i4"):
        got = env.step_arrays(act.astype(dtype) if np.dtype(dtype).kind == "f" else (act * 2).astype(dtype))
        want = ref.step_arrays(act if np.dtype(dtype).kind == "f" else (act * 2).astype(np.int64))
        assert got.observations.tobytes() == want.observations.tobytes(), dtype
    d16 = {a: np.array([0.5, 0.5], np.float16) for a in env.agents}
    env.step(d16)
    with pytest.raises(TypeError, match="real numbers"):
        env.step_arrays(np.array([["a", "b"]] * 3))


def test_editing_agents_is_refused_before_the_step_is_applied():
    env = swarm_relay_v0.parallel_env(n_robots=3, physics="kinematic")
    env.reset(seed=0)
    poses = env.poses
    env.agents.remove("thymio_1")
    with pytest.raises(RuntimeError, match="env.agents was edited"):
        env.step({a: np.ones(2) for a in env.agents})
    with pytest.raises(RuntimeError, match="env.agents was edited"):
        env.step_arrays(np.ones((3, 2)))
    assert env.step_count == 0
    np.testing.assert_array_equal(env.poses, poses)
    env.reset(seed=0)
    env.step({a: np.ones(2) for a in env.agents})


def test_copy_copy_is_an_independent_deep_copy_and_pymunk_refuses():
    env = swarm_relay_v0.parallel_env(n_robots=4, physics="kinematic", terminate_on_connection=False)
    env.reset(seed=2)
    twin = copy.copy(env)
    before = twin.poses
    for _ in range(10):
        env.step_arrays(np.ones((4, 2)))
    np.testing.assert_array_equal(twin.poses, before)  # not shared
    assert twin.step_count == 0 and env.step_count == 10
    pym = swarm_relay_v0.parallel_env(n_robots=4)
    copy.copy(pym)  # nothing to share before reset
    pym.reset(seed=0)
    for how in (copy.copy, copy.deepcopy):
        with pytest.raises(TypeError, match="pymunk"):
            how(pym)


def test_numpy_integers_and_floats_are_accepted_in_configs():
    cfg = make_config(n_robots=np.int64(5), max_cycles=np.int32(100), comm_range_m=np.float64(1.5),
                      ir_detects_robots=np.bool_(True))
    assert cfg.n_robots == 5 and type(cfg.n_robots) is int and type(cfg.max_cycles) is int
    assert type(cfg.ir_detects_robots) is bool
    assert cfg == make_config(n_robots=5, max_cycles=100, comm_range_m=1.5, ir_detects_robots=True)
    env = swarm_relay_v0.parallel_env(n_robots=np.int64(5))
    assert len(env.possible_agents) == 5
    with pytest.raises(TypeError, match="n_robots must be an int"):
        make_config(n_robots=np.float64(5.0))
