"""Robots never leave the arena or pass through each other, whatever the actions (docs/task.md §1)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from relay_testing import adversarial_actions

from swarm_relay_env import swarm_relay_v0

# pymunk resolves contacts over a few substeps (no continuous collision detection): a robot driving into a wall
# at full speed overlaps it by at most about v * substep = 5 mm before it is pushed out; a crowd pushing one robot
# into a corner adds a little. These bounds are far below the robot radius (80 mm).
WALL_TOL = 0.006
ROBOT_TOL = 0.02


@pytest.mark.parametrize("arena,n,wall_contact", [("4x4", 20, "slide"), ("2x5", 20, "reference")])
def test_robots_stay_inside_and_apart(arena, n, wall_contact):
    env = swarm_relay_v0.parallel_env(arena=arena, n_robots=n, terminate_on_connection=False,
                                      wall_contact=wall_contact)
    env.reset(seed=11)
    rng = np.random.default_rng(5)
    cfg = env.config
    hw, hh, r = cfg.arena_width_m / 2, cfg.arena_height_m / 2, cfg.robot_radius_m
    worst_wall, worst_pair = 0.0, 10.0
    for step in range(2000):
        env.step(adversarial_actions(step, env.agents, rng))
        p = env.poses
        worst_wall = max(worst_wall, float((np.abs(p[:, 0]) - (hw - r)).max()), float((np.abs(p[:, 1]) - (hh - r)).max()))
        d = np.hypot(p[:, None, 0] - p[None, :, 0], p[:, None, 1] - p[None, :, 1])
        d[np.diag_indices(n)] = np.inf
        worst_pair = min(worst_pair, float(d.min()))
    assert worst_wall < WALL_TOL, worst_wall
    assert worst_pair > 2 * r - ROBOT_TOL, worst_pair
    assert env._physics.clamped_total == 0  # the last-resort clamp never had to act


def test_differential_drive_kinematics():
    env = swarm_relay_v0.parallel_env(n_robots=1, terminate_on_connection=False)
    env.reset(seed=0, options={"poses": [[0.0, 0.0, 0.0]]})
    # The motor reaches its commanded speed after one substep (25 ms; see physics.py), so 1 s at full speed
    # (40 substeps) covers 39 substeps * 0.025 s * 0.2 m/s = 0.195 m (damping leaves a 3e-8 residue).
    for _ in range(10):
        env.step({"thymio_0": np.array([1.0, 1.0], np.float32)})
    x, y, h = env.poses[0]
    assert x == pytest.approx(0.195, abs=1e-6) and abs(y) < 1e-9 and abs(h) < 1e-9
    # spin: omega = (vr - vl) / 0.10 = 4 rad/s; 0.5 s = 20 substeps, 19 of them at full speed -> 1.9 rad
    env.reset(seed=0, options={"poses": [[0.0, 0.0, 0.0]]})
    for _ in range(5):
        env.step({"thymio_0": np.array([-1.0, 1.0], np.float32)})
    x, y, h = env.poses[0]
    assert math.hypot(x, y) < 1e-9 and h == pytest.approx(1.9, abs=1e-6)


def test_distance_counts_pushes_and_collisions_flagged():
    env = swarm_relay_v0.parallel_env(n_robots=2, terminate_on_connection=False)
    # robot 0 drives into robot 1 and pushes it; robot 1's motors are off
    _, infos = env.reset(seed=0, options={"poses": [[0.0, 0.0, 0.0], [0.2, 0.0, 0.0]]})
    assert not infos["thymio_0"]["collided"]
    moved1 = []
    for _ in range(40):
        _, _, _, _, infos = env.step({"thymio_0": np.array([1.0, 1.0], np.float32),
                                      "thymio_1": np.array([0.0, 0.0], np.float32)})
        moved1.append(env.poses[1, 0])
    assert moved1[-1] > 0.25  # pushed
    assert infos["thymio_0"]["collided"] and infos["thymio_1"]["collided"]
    m = env.metrics
    # both robots moved along x only: the distance is the sum of their net displacements
    expected = (env.poses[0, 0] - 0.0) + (env.poses[1, 0] - 0.2)
    assert m["distance_m"] == pytest.approx(expected, rel=1e-6)
    assert m["collisions"] > 0


def test_reference_wall_contact_undoes_translation():
    env = swarm_relay_v0.parallel_env(n_robots=1, terminate_on_connection=False, wall_contact="reference")
    env.reset(seed=0, options={"poses": [[1.9, 0.0, math.radians(45)]]})  # heading into the wall at 45 degrees
    for _ in range(30):
        env.step({"thymio_0": np.array([1.0, 1.0], np.float32)})
    x_ref, y_ref, _ = env.poses[0]
    env2 = swarm_relay_v0.parallel_env(n_robots=1, terminate_on_connection=False, wall_contact="slide")
    env2.reset(seed=0, options={"poses": [[1.9, 0.0, math.radians(45)]]})
    for _ in range(30):
        env2.step({"thymio_0": np.array([1.0, 1.0], np.float32)})
    _, y_sl, _ = env2.poses[0]
    assert y_sl > 0.3  # sliding along the wall
    assert y_ref < 0.05  # stuck where it touched the wall
    assert x_ref <= 1.92 + 1e-9
