"""Bad input raises a clear error naming what was wrong and what is allowed."""

from __future__ import annotations

import numpy as np
import pytest

from swarm_relay_env import RelayConfig, swarm_relay_v0


@pytest.fixture
def env():
    e = swarm_relay_v0.parallel_env(n_robots=3)
    e.reset(seed=0)
    return e


def ok_actions(e):
    return {a: np.zeros(2, np.float32) for a in e.agents}


def test_step_before_reset():
    e = swarm_relay_v0.parallel_env(n_robots=3)
    with pytest.raises(RuntimeError, match="reset"):
        e.step({})
    with pytest.raises(RuntimeError, match="reset"):
        e.state()


@pytest.mark.parametrize(
    "bad,exc,match",
    [
        (np.zeros(3, np.float32), ValueError, r"shape \(3,\): expected \(2,\)"),
        (np.zeros((2, 1), np.float32), ValueError, r"expected \(2,\)"),
        (np.array([np.nan, 0.0], np.float32), ValueError, "finite"),
        (np.array([np.inf, 0.0]), ValueError, "finite"),
        (np.array(["a", "b"]), TypeError, "real numbers"),
        (np.array([1 + 1j, 0]), TypeError, "real numbers"),
    ],
)
def test_bad_action_values(env, bad, exc, match):
    acts = ok_actions(env)
    acts["thymio_1"] = bad
    with pytest.raises(exc, match=match):
        env.step(acts)


def test_missing_and_unknown_agents(env):
    acts = ok_actions(env)
    del acts["thymio_2"]
    with pytest.raises(KeyError, match="missing actions for \\['thymio_2'\\]"):
        env.step(acts)
    acts = ok_actions(env)
    acts["thymio_9"] = np.zeros(2, np.float32)
    with pytest.raises(KeyError, match="unknown or inactive agents \\['thymio_9'\\]"):
        env.step(acts)
    with pytest.raises(TypeError, match="dict"):
        env.step([np.zeros(2)] * 3)
    with pytest.raises(KeyError, match="unknown agent"):
        env.observation_space("robot_0")


def test_out_of_range_actions_are_clipped(env):
    a = ok_actions(env)
    b = {k: v + 5.0 for k, v in a.items()}
    c = {k: np.ones(2, np.float32) for k in a}
    e2 = swarm_relay_v0.parallel_env(n_robots=3)
    e2.reset(seed=0)
    env.step(b)
    e2.step(c)
    assert np.array_equal(env.poses, e2.poses)


@pytest.mark.parametrize(
    "kwargs,exc,match",
    [
        ({"n_robot": 3}, TypeError, "did you mean 'n_robots'"),
        ({"n_robots": 0}, ValueError, r"n_robots=0 is invalid: allowed is an integer in \[1, 1000\]"),
        ({"n_robots": 2.5}, TypeError, "n_robots must be an int"),
        ({"arena": "3x3"}, ValueError, "arena='3x3' is unknown: allowed values are '2x5', '4x4'"),
        ({"routing": "bfs"}, ValueError, "allowed values are 'propagate', 'sequential', 'exact'"),
        ({"observation_mode": "rgb"}, ValueError, "allowed values are 'ir', 'ir\\+comm'"),
        ({"comm_range_m": -1.0}, ValueError, "comm_range_m=-1.0 is invalid"),
        ({"dt_s": float("nan")}, ValueError, "dt_s=nan is invalid"),
        ({"ir_detects_robots": 1}, TypeError, "True or False"),
        ({"broadcast_loss": 1.5}, ValueError, "broadcast_loss=1.5 is invalid"),
        ({"render_mode": "window"}, ValueError, "render_mode='window' is unknown"),
        ({"ir_top_k": 9}, ValueError, "ir_top_k=9 is invalid"),
        ({"n_robots": 900}, ValueError, "do not fit"),
    ],
)
def test_invalid_config(kwargs, exc, match):
    with pytest.raises(exc, match=match):
        swarm_relay_v0.parallel_env(**kwargs)


def test_config_is_frozen_and_keyword_only():
    cfg = RelayConfig()
    with pytest.raises(AttributeError):
        cfg.n_robots = 3  # type: ignore[misc]
    with pytest.raises(TypeError):
        RelayConfig(4.0)  # type: ignore[misc]


def test_bad_reset_input():
    e = swarm_relay_v0.parallel_env(n_robots=2)
    with pytest.raises(ValueError, match=r"shape \(2, 3\)"):
        e.reset(seed=0, options={"poses": [[0, 0, 0]]})
    with pytest.raises(ValueError, match="not inside the arena"):
        e.reset(seed=0, options={"poses": [[0, 0, 0], [1.95, 0, 0]]})
    with pytest.raises(ValueError, match="robots 0 and 1 overlap"):
        e.reset(seed=0, options={"poses": [[0, 0, 0], [0.1, 0, 0]]})
    with pytest.raises(ValueError, match="seed must be a non-negative int"):
        e.reset(seed=-1)
    with pytest.raises(ValueError, match="seed must be"):
        e.reset(seed="1")  # type: ignore[arg-type]


def test_step_after_episode_end_and_broadcast_checks():
    e = swarm_relay_v0.parallel_env(n_robots=2, max_cycles=2)
    e.reset(seed=0)
    with pytest.raises(KeyError, match="unknown agent"):
        e.broadcast("nobody", 1)
    e.step(ok_actions(e))
    e.step(ok_actions(e))
    assert e.agents == []
    with pytest.raises(RuntimeError, match="episode is over"):
        e.step({})
    with pytest.raises(ValueError, match="not live"):
        e.broadcast("thymio_0", 1)
