"""IR readings for placed robots and walls, against values computed by hand (docs/task.md §2)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from swarm_relay_env import RelayConfig, swarm_relay_v0
from swarm_relay_env.sensors import SensorGeometry, ir_readings

CFG = RelayConfig()  # 4 x 4 arena: walls at x, y = +-2


def read(poses, **kw):
    cfg = RelayConfig(**kw) if kw else CFG
    return ir_readings(np.array(poses, dtype=np.float64), SensorGeometry(cfg))


def test_far_from_walls_reads_zero():
    assert np.array_equal(read([[0.0, 0.0, 0.3]]), np.zeros((1, 7)))


def test_front_centre_facing_wall():
    # Centre at x = 1.83, heading 0: front-centre mount at x = 1.91, 0.09 m from the wall at x = 2.
    # Rays at 0, +-15, +-30, +-45 deg hit at 0.09 / cos(angle): values 0.5, 0.482362 (x2), 0.422650 (x2), 0.292893.
    # Reading = mean of the 4 largest = (0.5 + 2 * 0.482362 + 0.422650) / 4 = 0.4718435.
    r = read([[1.83, 0.0, 0.0]])[0]
    assert r[2] == pytest.approx(0.4718435, abs=2e-6)
    # the two 17-degree sensors see the wall symmetrically; the rear sensors see nothing
    assert r[1] == pytest.approx(r[3], abs=1e-12)
    assert r[1] > 0 and r[5] == 0.0 and r[6] == 0.0


def test_rear_sensors_facing_away_from_wall():
    # Heading pi at x = 1.85: rear mount (159 deg) lies at world angle -21 deg, x = 1.85 + 0.08 cos 21 = 1.924686;
    # gap 0.075314 m, rays look along +x: values 0.581591, 0.566831 (x2), 0.516863 -> mean 0.558029.
    r = read([[1.85, 0.0, math.pi]])[0]
    assert r[5] == pytest.approx(0.558029, abs=2e-6)
    assert r[6] == pytest.approx(r[5], abs=1e-12)
    assert r[:5].max() == 0.0


def test_robots_invisible_by_default_and_visible_when_enabled():
    poses = [[0.0, 0.0, 0.0], [0.3, 0.0, 0.0]]
    assert read(poses)[0].max() == 0.0
    # With ir_detects_robots: the front-centre mount is at x = 0.08; the other disc's surface at x = 0.22.
    # Ray 0: d = 0.14 -> 0.222222. Rays +-15: t = 0.22 cos15 - sqrt(0.08^2 - (0.22 sin15)^2) = 0.156308 -> 0.131621.
    # Rays +-30 and +-45 miss. Mean of 4 largest = (0.222222 + 2 * 0.131616 + 0) / 4 = 0.121363.
    r = read(poses, ir_detects_robots=True)[0]
    assert r[2] == pytest.approx(0.121363, abs=2e-6)


def test_touching_wall_reads_high_and_bounds():
    r = read([[2.0 - 0.08, 0.0, 0.0]])[0]  # disc touching the wall: the mount point is on the wall
    assert r[2] == pytest.approx(1.0, abs=1e-9)
    rng = np.random.default_rng(3)
    poses = np.column_stack([rng.uniform(-1.92, 1.92, 500), rng.uniform(-1.92, 1.92, 500),
                             rng.uniform(-math.pi, math.pi, 500)])
    vals = read(poses)
    assert vals.min() >= 0.0 and vals.max() <= 1.0


def test_env_observation_holds_the_readings():
    env = swarm_relay_v0.parallel_env(n_robots=2)
    obs, _ = env.reset(seed=0, options={"poses": [[1.83, 0.0, 0.0], [0.0, 0.0, 0.0]]})
    assert obs["thymio_0"][2] == pytest.approx(0.4718435, abs=2e-6)
    assert obs["thymio_0"].dtype == np.float32
