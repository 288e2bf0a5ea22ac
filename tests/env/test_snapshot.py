"""The renderer draws a Snapshot (plain read-only data), never the env: taken from a single env or one arena of
the batched env, the same state draws the same picture."""

from __future__ import annotations

import numpy as np
import pytest

from swarm_relay_env import Snapshot, swarm_relay_v0

pytest.importorskip("pygame")


def test_snapshot_is_a_read_only_copy_and_draws_like_render():
    env = swarm_relay_v0.parallel_env(n_robots=6, render_mode="rgb_array", physics="kinematic")
    env.reset(seed=3)
    for _ in range(5):
        env.step({a: np.array([0.6, 0.4], dtype=np.float32) for a in env.agents})
    snap = env.snapshot(rays=True)
    assert isinstance(snap, Snapshot)
    assert snap.step == 5 and snap.poses.shape == (6, 3) and snap.ray_distances.shape[:2] == (6, 7)
    np.testing.assert_array_equal(snap.poses, env.poses)
    with pytest.raises(ValueError):
        snap.poses[0, 0] = 1.0  # read-only
    frame = env.render()
    from swarm_relay_env.render import Renderer

    r = Renderer(env.config, human=False)
    np.testing.assert_array_equal(r.draw(snap), frame)
    env.step({a: np.array([1.0, -1.0], dtype=np.float32) for a in env.agents})
    assert snap.step == 5  # the snapshot did not follow the env
    np.testing.assert_array_equal(r.draw(snap), frame)


def test_vector_snapshot_matches_the_single_env():
    venv = swarm_relay_v0.vector_env(num_envs=2, n_robots=5, physics="kinematic")
    venv.reset(seed=[11, 12])
    env = swarm_relay_v0.parallel_env(n_robots=5, physics="kinematic", render_mode="rgb_array")
    env.reset(seed=12)
    a = np.full((2, 5, 2), 0.5, dtype=np.float32)
    for _ in range(3):
        venv.step_arrays(a)
        env.step_arrays(a[1])
    from swarm_relay_env.render import Renderer

    np.testing.assert_array_equal(Renderer(venv.config, human=False).draw(venv.snapshot(1)), env.render())


def test_renderer_refuses_a_snapshot_of_another_config():
    env = swarm_relay_v0.parallel_env(n_robots=4, physics="kinematic")
    env.reset(seed=0)
    from swarm_relay_env.render import Renderer

    other = swarm_relay_v0.parallel_env(n_robots=4, physics="kinematic", arena="2x5").config
    with pytest.raises(ValueError, match="another config"):
        Renderer(other, human=False).draw(env.snapshot())
