"""The broadcast channel's per-step deliveries (:class:`swarm_relay_env.channel.Inboxes`)."""

from __future__ import annotations

import numpy as np
import pytest

from swarm_relay_env import SwarmRelayEnv, make_config
from swarm_relay_env.channel import Inboxes


def test_inboxes_is_a_sequence_of_lists_built_once():
    msgs = [(0, "a"), (2, "b")]
    rec = np.array([[False, True, True], [True, True, False]])
    box = Inboxes(msgs, rec)
    assert len(box) == 3 and bool(box)
    assert box == [[(2, "b")], [(0, "a"), (2, "b")], [(0, "a")]]
    assert box[1] is box[1] and box[-1] == [(0, "a")] and box[0:2] == [[(2, "b")], [(0, "a"), (2, "b")]]
    assert not Inboxes(msgs, np.zeros((2, 3), dtype=bool)) and list(Inboxes(msgs, np.zeros((2, 3), bool))) == [[]] * 3
    assert box != [[], [], []]
    with pytest.raises(ValueError, match=r"received must have shape \(2, n_robots\)"):
        Inboxes(msgs, np.ones((3, 3), dtype=bool))


def test_deliveries_follow_range_and_loss_with_the_envs_stream():
    cfg = make_config(n_robots=6, broadcast_range_m=0.5, broadcast_loss=0.25, terminate_on_connection=False)
    env = SwarmRelayEnv(cfg)
    env.reset_arrays(seed=3)
    env.broadcast("thymio_4", "x")
    env.broadcast("thymio_1", "y")
    pos_before = env.poses
    chan = np.random.default_rng(np.random.SeedSequence(3).spawn(4)[3])  # the env's channel stream (reset)
    st = env.step_arrays(np.zeros((6, 2)))
    assert np.array_equal(env.poses, pos_before)  # motors off: delivery positions are the ones above
    draws = chan.random((2, 6))  # message by message, one draw per robot
    d = np.hypot(*(pos_before[:, None, :2] - pos_before[None, :, :2]).transpose(2, 0, 1))
    for k, (sender, payload) in enumerate([(4, "x"), (1, "y")]):
        for i in range(6):
            expected = i != sender and d[sender, i] <= 0.5 and draws[k, i] >= 0.25
            assert ((sender, payload) in st.inboxes[i]) == expected
            assert st.inboxes.received[k, i] == expected
    assert st.inboxes.messages == [(4, "x"), (1, "y")]
