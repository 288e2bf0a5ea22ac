"""``env.step_arrays``: the same step as ``env.step`` without the per-agent dicts."""

from __future__ import annotations

import numpy as np
import pytest

from swarm_relay_env import FLAG_NAMES, SwarmRelayEnv, make_config


def _info_flag(info: dict, name: str) -> bool:
    return bool(info[name[4:]]) if name.startswith("has_") else info[name]  # has_home_route: a home route


def _pair(**kw):
    cfg = make_config(**kw)
    return SwarmRelayEnv(cfg), SwarmRelayEnv(cfg)


@pytest.mark.parametrize(
    "kw",
    [
        {"arena": "2x5", "n_robots": 20, "max_cycles": 300, "terminate_on_connection": False},
        {"arena": "4x4", "n_robots": 10, "max_cycles": 200, "motor_noise_sd": 0.05, "broadcast_loss": 0.3},  # staged
        {"arena": "2x5", "n_robots": 15, "max_cycles": 200, "ir_noise_sd": 0.05, "broadcast_range_m": 0.8},
    ],
)
def test_step_arrays_equals_step(kw):
    a, b = _pair(**kw)
    obs, infos = a.reset(seed=4)
    start = b.reset_arrays(seed=4)
    agents = a.possible_agents
    np.testing.assert_array_equal(start.observations, np.stack([obs[x] for x in agents]))
    for k, name in enumerate(FLAG_NAMES):
        assert start.flags[k].tolist() == [_info_flag(infos[x], name) for x in agents]
    rng = np.random.default_rng(0)
    steps = 0
    delivered = 0
    seen_home_route = np.zeros(len(agents), dtype=bool)
    while a.agents:
        act = rng.uniform(-1.2, 1.2, (len(agents), 2)).astype(np.float32)  # some clipped
        if steps % 7 == 0:  # a few broadcasts, delivered in the next step
            for i in (0, 3):
                a.broadcast(agents[i], ("msg", steps, i))
                b.broadcast(agents[i], ("msg", steps, i))
        obs, rew, term, trunc, infos = a.step(dict(zip(agents, act)))
        s = b.step_arrays(act)
        steps += 1
        np.testing.assert_array_equal(s.observations, np.stack([obs[x] for x in agents]))
        assert s.rewards.tolist() == [rew[x] for x in agents]
        assert s.terminated == term[agents[0]] and s.truncated == trunc[agents[0]]
        for k, name in enumerate(FLAG_NAMES):
            assert s.flags[k].tolist() == [_info_flag(infos[x], name) for x in agents]
        seen_home_route |= s.flags[6]
        boxes = s.inboxes if s.inboxes is not None else [[] for _ in agents]
        assert boxes == [infos[x]["inbox"] for x in agents]
        delivered += sum(map(len, boxes))
        assert a.metrics == b.metrics
    assert not b.agents and steps == kw["max_cycles"]
    assert delivered > 0
    assert seen_home_route.any()  # the route rows are not trivially False
    np.testing.assert_array_equal(a.poses, b.poses)


def test_step_arrays_accepts_int_and_float64_and_keeps_the_observation():
    a, b = _pair(n_robots=5)
    a.reset(seed=1)
    b.reset_arrays(seed=1)
    act = np.array([[1, 0], [0, 1], [-1, 1], [1, 1], [0, 0]])
    obs, *_ = a.step(dict(zip(a.possible_agents, act)))
    first = b.step_arrays(act)
    np.testing.assert_array_equal(first.observations, np.stack(list(obs.values())))
    kept = first.observations.copy()
    b.step_arrays(act.astype(np.float64))
    np.testing.assert_array_equal(first.observations, kept)  # a new array every step: callers may keep it


def test_step_arrays_errors_say_what_is_allowed():
    env = SwarmRelayEnv(make_config(n_robots=3, max_cycles=2))
    with pytest.raises(RuntimeError, match="reset"):
        env.step_arrays(np.zeros((3, 2)))
    env.reset_arrays(seed=0)
    with pytest.raises(ValueError, match=r"shape \(3, 2\)"):
        env.step_arrays(np.zeros((2, 2)))
    with pytest.raises(TypeError, match="real numbers"):
        env.step_arrays(np.array([["a", "b"]] * 3))
    bad = np.zeros((3, 2))
    bad[1, 0] = np.nan
    with pytest.raises(ValueError, match="finite"):
        env.step_arrays(bad)
    assert env.step_count == 0  # the rejected actions did not step the world
    env.step_arrays([[0, 0]] * 3)  # array-likes work
    env.step_arrays(np.zeros((3, 2)))
    with pytest.raises(RuntimeError, match="episode is over"):
        env.step_arrays(np.zeros((3, 2)))
    env.reset_arrays(seed=0)
    env.agents = env.agents[:2]
    with pytest.raises(RuntimeError, match="every agent live"):
        env.step_arrays(np.zeros((3, 2)))
