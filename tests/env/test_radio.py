"""The log-distance radio model and route-message loss (swarm_relay_env.radio), hand-computed."""
from __future__ import annotations

import math

import numpy as np
import pytest

from swarm_relay_env import swarm_relay_v0
from swarm_relay_env.comms import NetworkState, compute_network
from swarm_relay_env.config import RelayConfig
from swarm_relay_env.radio import kernel_params, link_exists, pair_index, received_power_dbm, threshold_dbm

LOG = {"radio_model": "log-distance", "physics": "kinematic"}


def test_path_loss_at_given_distances():
    # P0 = -40 dBm at d0 = 1 m, n = 2.5: 10 m loses 25 dB, 0.1 m gains 25 dB, 2 m loses 25 log10(2) = 7.526 dB
    p = received_power_dbm([1.0, 10.0, 0.1, 2.0], p0_dbm=-40.0, exponent=2.5, d0_m=1.0)
    assert p == pytest.approx([-40.0, -65.0, -15.0, -40.0 - 25.0 * math.log10(2.0)])
    assert received_power_dbm(4.0, p0_dbm=-30.0, exponent=2.0, d0_m=2.0, shadow_db=3.0) == pytest.approx(
        -30.0 - 20.0 * math.log10(2.0) + 3.0)


def test_default_threshold_gives_the_median_range_comm_range():
    cfg = RelayConfig(**LOG, comm_range_m=1.5)
    assert threshold_dbm(cfg) == pytest.approx(-40.0 - 25.0 * math.log10(1.5))
    assert link_exists([1.49, 1.5, 1.51], cfg).tolist() == [True, True, False]
    # a fade of +25 log10(2) dB doubles the range of one link (d <= 3 m), a fade of as much down halves it
    up = 25.0 * math.log10(2.0) + 1e-9
    assert link_exists([2.99, 3.01, 0.74, 0.76], cfg, [up, up, -up, -up]).tolist() == [True, False, True, False]


def test_a_link_exists_at_the_threshold_and_not_past_it():
    # threshold -47.5 dBm: range 10^(7.5 / 25) = 10^0.3 = 1.9953 m without shadowing
    cfg = RelayConfig(**LOG, radio_threshold_dbm=-47.5, radio_shadowing_sd_db=0.0)
    r = 10.0 ** 0.3
    pos = np.array([[0.0, 0.0], [r - 1e-6, 0.0], [0.0, r + 1e-6], [-1.0, -1.0]])
    home, sink = (-1.0, -1.0 - r + 1e-6), (5.0, 5.0)
    shadow = np.zeros((6, 6))
    net = compute_network(pos, home, sink, 1.0, 0.7, "exact", radio=kernel_params(cfg), shadow=shadow)
    assert net.adj[0, 1] and net.adj[1, 0] and not net.adj[0, 2]
    assert net.dist[0, 1] == pytest.approx(r - 1e-6)
    assert net.in_range[0].tolist() == [False, False, False, True] and not net.in_range[1].any()
    # a shadowing of +1 dB on the pair (0, 2) (both directions) brings it in; -1 dB on (0, 1) takes that out
    shadow[0, 2] = shadow[2, 0] = 1.0
    shadow[0, 1] = shadow[1, 0] = -1.0
    net = compute_network(pos, home, sink, 1.0, 0.7, "exact", radio=kernel_params(cfg), shadow=shadow)
    assert net.adj[0, 2] and net.adj[2, 0] and not net.adj[0, 1]


def test_the_env_links_by_the_model_robots_and_stations():
    # two robots 1.2 m apart in a 4x4 arena with the median range 1 m and no shadowing: no link; at 0.9 m: linked
    cfg = dict(**LOG, n_robots=3, radio_shadowing_sd_db=0.0)
    for gap, linked in ((1.2, False), (0.9, True)):
        env = swarm_relay_v0.parallel_env(**cfg)
        poses = [[0.0, 0.0, 0.0], [gap, 0.0, 0.0], [-1.3, -1.3, 0.0]]  # robot 2: 0.99 m from Home
        env.reset(seed=0, options={"poses": poses})
        net = env._core.network(0)
        assert bool(net.adj[0, 1]) is linked
        assert net.in_range[0].tolist() == [False, False, True]


def test_ar1_shadowing_follows_the_documented_draws():
    cfg = RelayConfig(**LOG, n_robots=4, radio_shadowing_sd_db=4.0, radio_shadowing_corr=0.8)
    env = swarm_relay_v0.parallel_env(config=cfg)
    env.reset(seed=11)
    # the radio stream is the last child of the episode's seed sequence (place, motor, IR, channel, radio)
    rng = np.random.default_rng(np.random.SeedSequence(11).spawn(5)[-1])
    iu = np.triu_indices(6, 1)
    x = rng.standard_normal(iu[0].size) * 4.0
    assert np.array_equal(env._core.shadow[0], x)  # pairs in triu_indices(N + 2, 1) order
    assert [pair_index(i, j, 6) for i, j in zip(*iu)] == list(range(iu[0].size)) and pair_index(4, 1, 6) == 7
    for _ in range(3):
        env.step({a: np.zeros(2, np.float32) for a in env.agents})
        x = 0.8 * x + math.sqrt(1.0 - 0.8 * 0.8) * 4.0 * rng.standard_normal(iu[0].size)
        assert np.array_equal(env._core.shadow[0], x)


def _run_single(cfg, seed, steps, rng):
    env = swarm_relay_v0.parallel_env(config=cfg)
    env.reset(seed=seed)
    out = []
    for t in range(steps):
        obs, *_ = env.step({a: rng[t, i] for i, a in enumerate(env.agents)})
        out.append((np.stack([obs[a] for a in env.agents]), env._core.adj[0].copy()))
    return out


def test_same_seed_same_run_single_and_vector_env():
    cfg = RelayConfig(**LOG, n_robots=8, route_loss=0.3, radio_shadowing_corr=0.5)
    acts = np.random.default_rng(5).uniform(-1, 1, (30, 8, 2)).astype(np.float32)
    a = _run_single(cfg, 4, 30, acts)
    b = _run_single(cfg, 4, 30, acts)
    venv = swarm_relay_v0.vector_env(2, config=cfg)
    venv.reset(seed=[9, 4])
    fades = 0
    for t in range(30):
        obs = venv.step(np.stack([acts[t], acts[t]]))[0]
        assert np.array_equal(a[t][0], b[t][0]) and np.array_equal(a[t][1], b[t][1])
        assert np.array_equal(obs[1], a[t][0]) and np.array_equal(venv._core.adj[1], a[t][1])
        if t:
            fades += int((a[t][1] != a[t - 1][1]).sum())
    assert fades > 0  # links faded in or out


def test_route_loss_on_a_drawn_chain():
    # Home (-2, -2) - r0 - r1 - r2 - Sink along the diagonal, 0.9 m apart: r0 hears Home, r2 hears Sink
    step = 0.9 / math.sqrt(2.0)
    pos = np.array([[-2.0 + step * (k + 1), -2.0 + step * (k + 1)] for k in range(3)])
    home, sink = (-2.0, -2.0), (-2.0 + 4 * step, -2.0 + 4 * step)
    nets = {}
    for name, lost in (("none", np.zeros((3, 3), bool)), ("1 misses 0", np.eye(3, k=-1, dtype=bool) & False)):
        if name != "none":
            lost[1, 0] = True  # r1 does not hear r0's routes
        prev = NetworkState.empty(3)
        for _ in range(2):
            prev = compute_network(pos, home, sink, 1.0, 0.7, "propagate", previous=prev, lost=lost)
        nets[name] = prev
    full, lossy = nets["none"], nets["1 misses 0"]
    assert full.home_route(1) == (-1, 0) and full.sink_route(1) == (-2, 2)
    assert lossy.home_route(1) == () and lossy.sink_route(1) == (-2, 2)  # only the message 0 -> 1 was lost
    assert lossy.home_route(0) == (-1,) and lossy.connected and full.connected  # links and connectivity stay


def test_env_route_loss_one_loses_every_route_message():
    cfg = RelayConfig(n_robots=10, physics="kinematic", route_loss=1.0)
    env = swarm_relay_v0.parallel_env(config=cfg)
    env.reset(seed=2)
    for _ in range(20):
        env.step({a: np.ones(2, np.float32) * 0.3 for a in env.agents})
        net = env._core.network(0)
        routed = net.length >= 0
        assert np.array_equal(routed, net.in_range)  # only station beacons: routes of length 0


def test_radio_options_are_validated():
    with pytest.raises(ValueError, match="need radio_model='log-distance'"):
        RelayConfig(radio_shadowing_sd_db=2.0)
    with pytest.raises(ValueError, match="route_loss needs routing"):
        RelayConfig(route_loss=0.1, routing="exact")
    with pytest.raises(ValueError, match="radio_model"):
        RelayConfig(radio_model="rayleigh")
    with pytest.raises(ValueError, match="radio_shadowing_corr"):
        RelayConfig(radio_model="log-distance", radio_shadowing_corr=1.5)
