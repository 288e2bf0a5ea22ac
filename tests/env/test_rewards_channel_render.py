"""Reward values on known layouts, the broadcast channel, infos, and rendering."""

from __future__ import annotations

import math

import numpy as np
import pytest

from swarm_relay_env import HOME, SINK, swarm_relay_v0
from swarm_relay_env.rewards import step_rewards

U = np.array([1.0, 1.0]) / math.sqrt(2.0)
CHAIN = [(*(np.array([-2.0, -2.0]) + d * U), math.pi / 4) for d in (0.9, 1.8, 2.7, 3.6, 4.5, 5.4)]
ZERO = np.zeros(2, np.float32)


def test_connected_layout_pays_success_and_terminates():
    env = swarm_relay_v0.parallel_env(n_robots=6, routing="exact")
    env.reset(seed=0, options={"poses": CHAIN})
    _, rew, term, trunc, infos = env.step({a: ZERO for a in env.agents})
    # phi was 1 at reset and stays 1; success bonus 10; no contacts
    assert all(r == pytest.approx(10.0, abs=1e-12) for r in rew.values())
    assert all(term.values()) and not any(trunc.values())
    assert env.agents == []
    assert infos["thymio_0"]["metrics"]["first_connection_step"] == 1
    assert infos["thymio_5"]["sink_route"] == (SINK,)
    assert infos["thymio_5"]["home_route"] == (HOME, 0, 1, 2, 3, 4)
    assert infos["thymio_2"]["neighbours"] == (1, 3)
    assert infos["thymio_2"]["neighbour_distances"] == pytest.approx((0.9, 0.9))


def test_disconnected_layout_rewards():
    env = swarm_relay_v0.parallel_env(n_robots=2)
    # robot 0 in Home's range (phi = 0.151843), robot 1 touching the east wall (collision penalty 0.01)
    env.reset(seed=0, options={"poses": [[-1.5, -1.5, 0.0], [1.92, 0.0, 0.0]]})
    _, rew, term, _, infos = env.step({a: ZERO for a in env.agents})
    assert rew["thymio_0"] == pytest.approx(0.0, abs=1e-12)
    assert rew["thymio_1"] == pytest.approx(-0.01, abs=1e-12)
    assert infos["thymio_1"]["collided"] and not infos["thymio_0"]["collided"]
    assert not any(term.values())
    assert env._phi == pytest.approx(0.151843, abs=1e-6)


def test_shaping_is_potential_difference():
    r = step_rewards(swarm_relay_v0.SwarmRelayEnv(n_robots=2).config, 0.2, 0.5, False, np.array([False, True]))
    assert r.tolist() == pytest.approx([0.3, 0.29])
    env = swarm_relay_v0.parallel_env(n_robots=1, reward_time=0.5, reward_shaping_gamma=0.9)
    r = step_rewards(env.config, 0.2, 0.5, True, np.array([False]))
    assert r[0] == pytest.approx(0.9 * 0.5 - 0.2 + 10.0 - 0.5)


def test_broadcast_delivered_next_step_in_range_only():
    env = swarm_relay_v0.parallel_env(n_robots=3, broadcast_range_m=0.5, terminate_on_connection=False)
    env.reset(seed=0, options={"poses": [[0, 0, 0], [0.4, 0, 0], [1.5, 0, 0]]})
    env.broadcast("thymio_0", {"genome": 1})
    _, _, _, _, infos = env.step({a: ZERO for a in env.agents})
    assert infos["thymio_1"]["inbox"] == [(0, {"genome": 1})]
    assert infos["thymio_2"]["inbox"] == [] and infos["thymio_0"]["inbox"] == []
    _, _, _, _, infos = env.step({a: ZERO for a in env.agents})
    assert infos["thymio_1"]["inbox"] == []  # delivered once
    # unlimited range (default) reaches everyone; loss 1.0 reaches no one
    for loss, expect in ((0.0, 2), (1.0, 0)):
        e = swarm_relay_v0.parallel_env(n_robots=3, broadcast_loss=loss)
        e.reset(seed=0, options={"poses": [[0, 0, 0], [0.4, 0, 0], [1.5, 0, 0]]})
        e.broadcast("thymio_2", "hi")
        _, _, _, _, inf = e.step({a: ZERO for a in e.agents})
        assert sum(len(inf[a]["inbox"]) for a in inf) == expect


def test_rgb_array_frame(tmp_path):
    env = swarm_relay_v0.parallel_env(render_mode="rgb_array", n_robots=6, render_ir=True)
    env.reset(seed=0, options={"poses": CHAIN})
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert frame.shape[0] > 300 and frame.shape[1] > 300
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 5  # not blank
    env.close()
    assert swarm_relay_v0.parallel_env(n_robots=2).render_mode is None


def test_import_opens_no_window():
    import subprocess
    import sys

    code = "import sys, swarm_relay_env; from swarm_relay_env import swarm_relay_v0; print('pygame' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_env_rewards_are_step_rewards_bit_for_bit():
    """The env computes phi and the rewards inline; they equal the public functions exactly, every step."""
    from swarm_relay_env import make_config
    from swarm_relay_env.comms import connectivity_progress

    cfg = make_config(arena="2x5", n_robots=20, reward_time=0.003, reward_shaping_gamma=0.97, reward_success=5.0,
                      terminate_on_connection=False, max_cycles=3000)
    env = swarm_relay_v0.SwarmRelayEnv(cfg)
    env.reset(seed=5)
    rng = np.random.default_rng(0)

    def phi_now():
        return connectivity_progress(env.network.closest_to_sink_m, cfg.home_sink_distance_m, cfg.comm_range_m)

    phi_prev = phi_now()
    values = set()
    for step in range(1, 3001):
        if step % 100 == 1:  # a random walk: new wheel speeds every 10 s
            acts = {a: rng.choice([-1.0, 0.5, 1.0], 2).astype(np.float32) for a in env.agents}
        _, rew, _, _, infos = env.step(acts)
        phi = phi_now()
        first = env.metrics["first_connection_step"] == step
        collided = np.array([infos[a]["collided"] for a in env.possible_agents])
        expected = step_rewards(cfg, phi_prev, phi, first, collided)
        got = np.array([rew[a] for a in env.possible_agents])
        assert np.array_equal(got, expected), step
        values.update(got.tolist())
        phi_prev = phi
    assert len(values) > 50 and env.metrics["first_connection_step"] is not None  # shaping, contacts, success
