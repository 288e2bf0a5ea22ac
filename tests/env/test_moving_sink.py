"""A moving Sink (swarm_relay_env.sink): hand-computed positions, determinism, a chain that breaks."""
from __future__ import annotations

import math

import numpy as np
import pytest

from swarm_relay_env import swarm_relay_v0
from swarm_relay_env.config import RelayConfig
from swarm_relay_env.sink import path_position

PATH = ((2.0, 2.0), (2.0, 0.0), (0.0, 0.0))


def test_path_positions_loop_and_ping_pong():
    pts = np.array(PATH)
    assert path_position(pts, 0.0, "loop") == pytest.approx((2.0, 2.0))
    assert path_position(pts, 1.0, "loop") == pytest.approx((2.0, 1.0))
    assert path_position(pts, 2.5, "loop") == pytest.approx((1.5, 0.0))
    # loop: the closing segment (0, 0) -> (2, 2); 1 m along it after 4 m
    h = 1.0 / math.sqrt(2.0)
    assert path_position(pts, 5.0, "loop") == pytest.approx((h, h))
    total = 4.0 + math.sqrt(8.0)  # the closed path's length
    assert path_position(pts, total + 1.0, "loop") == pytest.approx((2.0, 1.0))
    # ping-pong: 4 m forth, then back: 5 m is 1 m back from (0, 0); 9 m is 1 m into the second round
    assert path_position(pts, 5.0, "ping-pong") == pytest.approx((1.0, 0.0))
    assert path_position(pts, 8.0, "ping-pong") == pytest.approx((2.0, 2.0))
    assert path_position(pts, 9.0, "ping-pong") == pytest.approx((2.0, 1.0))


def _env(**kw):
    cfg = {"physics": "kinematic", "n_robots": 3, "sink_motion": "path", "sink_path": PATH, "sink_speed_mps": 0.1}
    cfg.update(kw)
    return swarm_relay_v0.parallel_env(**cfg)


def test_the_env_sink_follows_its_path_at_the_set_speed():
    env = _env(terminate_on_connection=False)
    env.reset(seed=0)
    assert env.snapshot().sink_xy == (2.0, 2.0)
    zero = {a: np.zeros(2, np.float32) for a in env.agents}
    for t in range(1, 251):  # 0.1 m/s x 0.1 s = 0.01 m a step
        env.step(zero)
        if t in (1, 100, 250):
            want = {1: (2.0, 1.99), 100: (2.0, 1.0), 250: (1.5, 0.0)}[t]
            assert env.snapshot().sink_xy == pytest.approx(want, abs=1e-12)


def test_random_waypoint_is_seeded_and_moves_at_its_speed():
    cfg = RelayConfig(physics="kinematic", n_robots=4, sink_motion="random-waypoint", sink_speed_mps=0.3)
    runs = []
    for seed in (5, 5, 6):
        env = swarm_relay_v0.parallel_env(config=cfg)
        env.reset(seed=seed)
        xs = [env.snapshot().sink_xy]
        for _ in range(60):
            env.step({a: np.full(2, 0.5, np.float32) for a in env.agents})
            xs.append(env.snapshot().sink_xy)
        runs.append(np.array(xs))
    assert np.array_equal(runs[0], runs[1]) and not np.array_equal(runs[0], runs[2])
    assert tuple(runs[0][0]) == cfg.sink_xy
    steps = np.hypot(*np.diff(runs[0], axis=0).T)
    assert (steps <= 0.03 + 1e-12).all() and np.isclose(steps, 0.03).mean() > 0.8
    assert (np.abs(runs[0]) <= 2.0 + 1e-12).all()
    venv = swarm_relay_v0.vector_env(2, config=cfg)
    venv.reset(seed=[1, 5])
    for t in range(60):
        venv.step(np.full((2, 4, 2), 0.5, np.float32))
        assert venv.snapshot(1).sink_xy == tuple(runs[0][t + 1])


def test_a_drawn_chain_breaks_when_the_sink_moves_away():
    # 5 robots on the Home-Sink diagonal, D / 6 = 0.943 m apart: connected; the Sink goes down the right wall at
    # 0.05 m a step, and leaves the last robot (1.333, 1.333) when (0.667 - 0.05 t)^2 + 0.667^2 > 1: from step 29
    d = math.hypot(4.0, 4.0) / 6.0 / math.sqrt(2.0)
    poses = [[-2.0 + d * k, -2.0 + d * k, 0.0] for k in range(1, 6)]
    env = _env(n_robots=5, sink_path=((2.0, 2.0), (2.0, -2.0)), sink_speed_mps=0.5, terminate_on_connection=False,
               track_maintenance=True, max_cycles=60)
    env.reset(seed=0, options={"poses": poses})
    zero = {a: np.zeros(2, np.float32) for a in env.agents}
    connected = []
    for _ in range(40):
        env.step(zero)
        connected.append(env.snapshot().network.connected)
    t_break = 1 + connected.index(False)
    g = 2.0 - (-2.0 + 5 * d)  # the last robot's offset from the Sink's corner on each axis
    want = math.floor((g + math.sqrt(1.0 - g * g)) / 0.05) + 1
    assert t_break == want == 29
    assert all(connected[:28]) and not any(connected[28:])
    m = env.maintenance
    assert m["disconnections"] == 1 and m["disconnected_at_end"]


def test_sink_options_are_validated():
    with pytest.raises(ValueError, match="need sink_motion"):
        RelayConfig(sink_speed_mps=0.2)
    with pytest.raises(ValueError, match="at least two"):
        RelayConfig(sink_motion="path")
    with pytest.raises(ValueError, match="outside the arena"):
        RelayConfig(sink_motion="path", sink_path=((0.0, 0.0), (3.0, 0.0)))
    with pytest.raises(ValueError, match="sink_path_mode"):
        RelayConfig(sink_motion="path", sink_path=PATH, sink_path_mode="bounce")


def test_the_sinks_own_range():
    # a robot 1.2 m from the Sink's corner: out of the default 1 m range, in a 1.5 m Sink range; Home unchanged
    poses = [[2.0 - 1.2 / math.sqrt(2.0), 2.0 - 1.2 / math.sqrt(2.0), 0.0], [-1.4, -1.4, 0.0]]
    for rng, want in ((None, [False, False]), (1.5, [True, False])):
        env = swarm_relay_v0.parallel_env(physics="kinematic", n_robots=2, sink_range_m=rng)
        env.reset(seed=0, options={"poses": poses})
        net = env.snapshot().network
        assert net.in_range[1].tolist() == want and net.in_range[0].tolist() == [False, True]
    with pytest.raises(ValueError, match="disc model"):
        RelayConfig(radio_model="log-distance", sink_range_m=1.5)


def test_maintenance_takes_the_sink_where_it_is():
    # the Sink comes from its corner to 0.9 m from Home along the diagonal at 0.5 m/s (0.05 m a step): the
    # stations link directly (no relay needed, k* = 0) from the step it is within 1 m of Home, and stay linked
    home = (-2.0, -2.0)
    near = (-2.0 + 0.9 / math.sqrt(2.0), -2.0 + 0.9 / math.sqrt(2.0))
    env = _env(n_robots=3, sink_path=((2.0, 2.0), near), sink_path_mode="ping-pong", sink_speed_mps=0.5,
               terminate_on_connection=False, track_maintenance=True, max_cycles=200, maintenance_sample_steps=1)
    # the robots parked in a row along the bottom wall, far from both stations' line of approach
    env.reset(seed=0, options={"poses": [[0.5 + 0.4 * k, -1.8, 0.0] for k in range(3)]})
    zero = {a: np.zeros(2, np.float32) for a in env.agents}
    steps_linked = []
    for t in range(1, 111):
        env.step(zero)
        sx, sy = env.snapshot().sink_xy
        if math.hypot(sx - home[0], sy - home[1]) <= 1.0:
            steps_linked.append(t)
            assert env.snapshot().network.connected
    first = steps_linked[0]
    assert first == math.ceil((math.hypot(4.0, 4.0) - 1.0) / 0.05)  # 94: the kernel links them directly
    m = env.maintenance
    assert m["first_connection_step"] == first and m["min_relays"] == 5
    linked = [s for s in m["samples"] if s[0] in steps_linked]
    assert len(linked) == len(steps_linked) >= 3
    assert all(s[1] and s[4] == 0 for s in linked)  # connected, no robot in use: Home-Sink directly
    # it moves away again (ping-pong) and the chain is gone: only the linked samples are connected ones, and
    # there k* is 0 (the Sink is within range of Home), not the starting corner's 5
    assert [s[0] for s in m["samples"] if s[1]] == steps_linked
    assert m["relays_over_min_mean"] == 0.0
