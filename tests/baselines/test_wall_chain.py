"""The wall-chain controller (the PPO recipe's teacher): its rule by hand, both loops alike, and it builds a relay."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from baselines import make_controller
from baselines.evaluate import run_episode
from baselines.wall_chain import WallChain, wall_chain_actions
from swarm_relay_env import paper_preset
from swarm_relay_env.observations import layout_for

L = layout_for("ir+comm")


def _obs(**cols):
    o = np.zeros((1, L.size), dtype=np.float32)
    for k, v in cols.items():
        o[0, L.index(k)] = v
    return o


@pytest.mark.parametrize(("cols", "collided", "want"), [
    ({}, False, (1.0, 0.9)),                                                     # nothing: wide right arc
    ({"ir_front_right": 0.45}, False, (1.0, 1.0)),                               # wall on the right at target
    ({"ir_front_right": 0.65}, False, (0.6, 1.0)),                               # too close: left
    ({"ir_front_right": 0.25}, False, (1.0, 0.6)),                               # too far: right
    ({"ir_front_centre": 0.5}, False, (-0.6, 0.6)),                              # wall ahead: turn left
    ({}, True, (0.3, 1.0)),                                                      # bumped into a robot: veer left
    ({"ir_front_centre": 0.6}, True, (-0.6, 0.6)),                               # bumped into the wall ahead
    ({"on_longest_home_route": 1, "in_optimal_range": 1}, True, (0.0, 0.0)),    # hold the chain's place
    ({"full_connection": 1, "ir_front_centre": 0.9}, False, (0.0, 0.0)),         # relays Home to Sink
])
def test_rule_by_hand(cols, collided, want):
    np.testing.assert_allclose(wall_chain_actions(_obs(**cols), np.array([collided]))[0], want, atol=1e-6)


def test_both_loops_give_the_same_episode_and_it_connects():
    cfg = dataclasses.replace(paper_preset("2x5", 20), physics="kinematic", max_cycles=1500)
    fast, slow = make_controller("wall-chain"), WallChain()
    slow.supports_arrays = False
    a, b = run_episode(fast, cfg, 2).to_dict(), run_episode(slow, cfg, 2).to_dict()
    a.pop("wall_time_s"), b.pop("wall_time_s")
    assert a == b
    assert a["connected"] and a["time_to_connectivity"] < 1500


def test_bad_options_and_modes_are_refused():
    with pytest.raises(ValueError, match="action_repeat must be an int >= 1"):
        WallChain(action_repeat=0)
    with pytest.raises(ValueError, match="target must be a finite number"):
        WallChain(target=float("nan"))
    with pytest.raises(ValueError, match="observation_mode='ir\\+comm'"):
        WallChain().reset(["thymio_0"], 0, dataclasses.replace(paper_preset("2x5", 1), observation_mode="ir"))
    with pytest.raises(ValueError, match="17 columns"):
        wall_chain_actions(np.zeros((2, 7), np.float32), np.zeros(2, bool))
