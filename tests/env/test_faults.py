"""Faults (``fault_*``): what each kind does to a drawn chain, the schedules, the channel, determinism, copies."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest

from swarm_relay_env import RelayConfig, swarm_relay_v0
from swarm_relay_env.faults import FAULT_NAMES

# six robots 0.8 m apart on the 4x4 diagonal (each a cut vertex), two far away: connected from step 1
U = np.array([1.0, 1.0]) / math.sqrt(2.0)
CHAIN = np.array([(*(np.array([-2.0, -2.0]) + U * 0.8 * (k + 1)), 0.0) for k in range(6)]
                 + [(-1.8, 1.8, 0.0), (1.8, -1.8, 0.0)])


def chain_env(**kw):
    base = {"scenario": "maintenance-4x4", "n_robots": 8, "physics": "kinematic", "max_cycles": 12}
    env = swarm_relay_v0.parallel_env(**{**base, **kw})
    env.reset(seed=0, options={"poses": CHAIN})
    return env


@pytest.mark.parametrize(("kw", "message"), [
    ({"fault_count": 2}, "need a fault_kind"),
    ({"fault_kind": "robot"}, "needs fault_hazard > 0, or fault_count >= 1"),
    ({"fault_kind": "robot", "fault_count": 1, "fault_at_step": 3, "fault_after_connection_steps": 3},
     "exactly one of fault_at_step and fault_after_connection_steps"),
    ({"fault_kind": "robot", "fault_hazard": 0.1, "fault_count": 1}, "either fault_hazard"),
    ({"fault_kind": "laser"}, "fault_kind='laser' is invalid: allowed values are 'none', 'robot', 'radio', 'wheel'"),
    ({"fault_kind": "robot", "fault_count": 21, "fault_at_step": 3}, "fault_count=21 is invalid"),
    ({"fault_kind": "robot", "fault_count": 1, "fault_at_step": 0}, "fault_at_step=0 is invalid"),
    ({"fault_kind": "robot", "fault_hazard": 1.5}, "fault_hazard=1.5 is invalid"),
    ({"fault_kind": "robot", "fault_hazard": 0.1, "fault_targets": "sink"}, "fault_targets='sink' is invalid"),
])
def test_fault_options_are_validated(kw, message):
    with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(")", r"\)")):
        RelayConfig(**kw)


def test_a_failed_chain_robot_stops_and_falls_silent():
    env = chain_env(fault_kind="robot", fault_count=1, fault_at_step=5, fault_targets="chain")
    poses, neighbours = [], []
    while env.agents:
        _, _, _, _, infos = env.step({a: np.array([1.0, 1.0]) for a in env.agents})
        poses.append(env.poses)
        neighbours.append({a: infos[a]["neighbours"] for a in env.agents})
    codes = env.faults
    (dead,) = np.flatnonzero(codes)
    assert FAULT_NAMES[codes[dead]] == "robot" and dead < 6  # a chain member
    np.testing.assert_array_equal(poses[3][dead], poses[-1][dead])  # stands still from step 5 on
    assert not np.array_equal(poses[2][dead], poses[3][dead])  # it drove until then
    assert dead in neighbours[3][f"thymio_{dead + 1 if dead < 5 else dead - 1}"]
    assert all(dead not in nb for nb in neighbours[4].values()) and neighbours[4][f"thymio_{dead}"] == ()
    m = env.maintenance
    assert m["failures"] == 1 and m["breaking_failures"] == 1 and m["repair_steps"] == [None]
    assert m["first_connection_step"] == 1 and m["connected_fraction"] == pytest.approx(4 / 12)


def test_a_radio_failure_keeps_the_robot_driving():
    env = chain_env(fault_kind="radio", fault_count=1, fault_at_step=3, fault_targets="chain")
    before = None
    while env.agents:
        env.step_arrays(np.ones((8, 2)))
        if env.step_count == 3:
            before = env.poses
    (silent,) = np.flatnonzero(env.faults)
    assert FAULT_NAMES[env.faults[silent]] == "radio"
    assert np.hypot(*(env.poses[silent, :2] - before[silent, :2])) == pytest.approx(9 * 0.02)  # 0.2 m/s, 9 steps
    net = env.network
    assert not net.adj[silent].any() and not net.in_range[:, silent].any() and not net.connected


def test_a_stuck_wheel_turns_the_robot():
    """One wheel stuck at 0, the other at 0.2 m/s: omega = +-0.2 / 0.1 = +-2 rad/s, 0.2 rad per step."""
    env = chain_env(fault_kind="wheel", fault_count=1, fault_at_step=2)
    h = []
    while env.agents:
        env.step_arrays(np.ones((8, 2)))
        h.append(env.poses[:, 2])
    (i,) = np.flatnonzero(env.faults)
    sign = 1.0 if FAULT_NAMES[env.faults[i]] == "wheel-left" else -1.0  # left stuck: turns left (CCW)
    assert h[0][i] == pytest.approx(0.0) and h[1][i] == pytest.approx(sign * 0.2)
    assert h[2][i] - h[1][i] == pytest.approx(sign * 0.2)
    others = np.delete(np.arange(8), i)
    assert np.allclose(np.array(h)[:, others], 0.0)


def test_failures_after_the_first_connection_on_a_schedule():
    env = chain_env(fault_kind="robot", fault_count=3, fault_after_connection_steps=3, fault_interval_steps=2)
    counts = []
    while env.agents:
        env.step_arrays(np.zeros((8, 2)))
        counts.append(int(np.count_nonzero(env.faults)))
    # first connection at step 1: failures at steps 4, 6, 8
    assert counts == [0, 0, 0, 1, 1, 2, 2, 3, 3, 3, 3, 3]
    assert env.maintenance["failures"] == 3


def test_nothing_fails_in_an_episode_that_never_connects():
    env = swarm_relay_v0.parallel_env(n_robots=5, physics="kinematic", max_cycles=30, terminate_on_connection=False,
                                      fault_kind="robot", fault_count=2, fault_after_connection_steps=1)
    env.reset(seed=1)
    while env.agents:
        env.step_arrays(np.zeros((5, 2)))
    assert not env.faults.any()


def test_silent_radios_neither_send_nor_receive_broadcasts():
    env = chain_env(fault_kind="robot", fault_count=1, fault_at_step=1, fault_targets="chain")
    env.step_arrays(np.zeros((8, 2)))
    (dead,) = np.flatnonzero(env.faults)
    other = (dead + 1) % 8
    env.broadcast(f"thymio_{dead}", "from the dead")
    env.broadcast(f"thymio_{other}", "hello")
    _, _, _, _, infos = env.step({a: np.zeros(2) for a in env.agents})
    assert infos[f"thymio_{dead}"]["inbox"] == []
    for a in env.agents:
        assert all(p != "from the dead" for _, p in infos[a]["inbox"])
    assert infos[f"thymio_{(other + 1) % 8 if (other + 1) % 8 != dead else (other + 2) % 8}"]["inbox"] == [
        (other, "hello")]


def hazard_run(seed: int, n_steps: int = 150):
    kw = {"n_robots": 12, "physics": "kinematic", "max_cycles": n_steps, "terminate_on_connection": False,
          "fault_kind": "robot", "fault_hazard": 0.002}
    env = swarm_relay_v0.parallel_env(**kw)
    env.reset(seed=seed)
    rng = np.random.default_rng(9)
    acts = rng.uniform(-1, 1, (n_steps, 12, 2))
    codes = []
    for a in acts:
        env.step_arrays(a)
        codes.append(env.faults)
    return np.array(codes), env.poses, acts, kw


def test_faults_are_deterministic_and_the_batch_draws_the_same():
    c1, p1, acts, kw = hazard_run(3)
    c2, p2, _, _ = hazard_run(3)
    np.testing.assert_array_equal(c1, c2)
    np.testing.assert_array_equal(p1, p2)
    assert 0 < np.count_nonzero(c1[-1]) < 12  # some robots failed, not all
    c3, _, _, _ = hazard_run(4)
    assert not np.array_equal(c1, c3)
    venv = swarm_relay_v0.vector_env(2, autoreset_mode="disabled", **kw)
    venv.reset(seed=[4, 3])
    for t, a in enumerate(acts):
        venv.step_arrays(np.stack([a, a]))
        np.testing.assert_array_equal(venv.faults[1], c1[t])
    np.testing.assert_array_equal(venv.poses[1], p1)


def test_a_copy_carries_the_fault_state():
    env = chain_env(fault_kind="robot", fault_hazard=0.05, max_cycles=40)
    for _ in range(10):
        env.step_arrays(np.ones((8, 2)))
    twin = copy.deepcopy(env)
    for _ in range(20):
        env.step_arrays(np.ones((8, 2)))
        twin.step_arrays(np.ones((8, 2)))
    np.testing.assert_array_equal(env.faults, twin.faults)
    np.testing.assert_array_equal(env.poses, twin.poses)
    assert env.maintenance == twin.maintenance


def test_pictures_show_failed_robots():
    import dataclasses

    env = chain_env(fault_kind="robot", fault_count=1, fault_at_step=1, render_mode="rgb_array")
    env.step_arrays(np.zeros((8, 2)))
    snap = env.snapshot()
    np.testing.assert_array_equal(snap.faults, env.faults)
    assert not snap.faults.flags.writeable
    with pytest.raises(ValueError, match=r"Snapshot.faults must have shape \(8,\)"):
        dataclasses.replace(snap, faults=np.zeros(3, dtype=np.int64))
    img = env.render()
    healthy = env._renderer.draw(dataclasses.replace(snap, faults=np.zeros(8, dtype=np.int64)))
    assert img.shape == healthy.shape and (img != healthy).any()  # the failed robot is drawn differently
    assert chain_env().snapshot().faults is None
