"""Interior walls (``RelayConfig.obstacles``): validation, the ray-capsule geometry, an IR reading computed by
hand, both physics colliding with them, the placement avoiding them and the renderer drawing them."""

from __future__ import annotations

import math

import numpy as np
import pytest

from swarm_relay_env import RelayConfig, swarm_relay_v0
from swarm_relay_env.obstacles import obstacle_array, ray_capsule, rectangle
from swarm_relay_env.sensors import SensorGeometry, ir_readings

#: a vertical wall at x = 0.2 from y = -0.5 to 0.5, 0.04 m thick: its left face is at x = 0.18
WALL = ((0.2, -0.5, 0.2, 0.5),)
R = 0.08  # robot radius
HT = 0.02  # half the default thickness


def test_defaults_have_no_walls():
    cfg = RelayConfig()
    assert cfg.obstacles == () and cfg.obstacle_thickness_m == 0.04
    a = obstacle_array(cfg)
    assert a.shape == (0, 5) and not a.flags.writeable


@pytest.mark.parametrize(("walls", "err", "match"), [
    (((0.0, 0.0, 3.0, 0.0),), ValueError, r"obstacles\[0\].*inside the arena"),
    (((0.0, 0.0, 0.0, 0.0),), ValueError, r"obstacles\[0\].*two distinct end points"),
    (((0.0, 0.0, 1.0, 0.0), (0.0, math.nan, 1.0, 0.0)), ValueError, r"obstacles\[1\].*finite"),
    (((0.0, 0.0, 1.0),), TypeError, r"obstacles\[0\] must be 4 numbers"),
    ((("a", 0.0, 1.0, 0.0),), TypeError, r"obstacles\[0\] must be 4 numbers"),
    ("wall", TypeError, r"obstacles must be a sequence"),
])
def test_bad_walls_are_refused(walls, err, match):
    with pytest.raises(err, match=match):
        RelayConfig(obstacles=walls)


def test_walls_are_normalised_and_rectangle_has_four_sides():
    cfg = RelayConfig(obstacles=[[0, 0, 1, 0]] + list(rectangle(0.5, 0.5, -0.5, 1.0)))
    assert cfg.obstacles[0] == (0.0, 0.0, 1.0, 0.0)
    assert cfg.obstacles[1:] == ((-0.5, 0.5, 0.5, 0.5), (0.5, 0.5, 0.5, 1.0), (0.5, 1.0, -0.5, 1.0),
                                 (-0.5, 1.0, -0.5, 0.5))
    with pytest.raises(ValueError, match="obstacle_thickness_m"):
        RelayConfig(obstacles=WALL, obstacle_thickness_m=0.0)


def test_ray_capsule_by_hand():
    seg = np.array([1.0, -1.0, 1.0, 1.0, 0.1])
    assert ray_capsule(0.0, 0.0, 1.0, 0.0, seg) == pytest.approx(0.9, abs=1e-15)  # the long side
    # at 45 degrees the side face x = 0.9 is reached at t = 0.9 / cos 45
    c = math.sqrt(0.5)
    assert ray_capsule(0.0, 0.0, c, c, seg) == pytest.approx(0.9 / c, abs=1e-12)
    # along the segment's own line: the end disc around (1, 0), entered at t = 0.9
    assert ray_capsule(0.0, 0.0, 1.0, 0.0, np.array([1.0, 0.0, 2.0, 0.0, 0.1])) == pytest.approx(0.9, abs=1e-15)
    # passing 0.05 above the end (1, 0.5) of a wall ending there: the disc of radius 0.1, entered at
    # t = 1 - sqrt(0.1^2 - 0.05^2)
    t = ray_capsule(0.0, 0.55, 1.0, 0.0, np.array([1.0, -1.0, 1.0, 0.5, 0.1]))
    assert t == pytest.approx(1.0 - math.sqrt(0.01 - 0.0025), abs=1e-12)
    assert ray_capsule(0.0, 0.7, 1.0, 0.0, np.array([1.0, -1.0, 1.0, 0.5, 0.1])) == math.inf  # misses
    assert ray_capsule(0.0, 0.0, -1.0, 0.0, seg) == math.inf  # behind the origin
    assert ray_capsule(0.95, 0.0, 1.0, 0.0, seg) == 0.0  # starts inside


def test_ir_reading_of_an_interior_wall_by_hand():
    # Robot at the origin, heading 0: the front-centre mount is at x = 0.08, 0.10 m from the wall's face at x = 0.18.
    # Rays at 0, +-15, +-30, +-45 deg hit at 0.10 / cos(angle) = 0.1, 0.103528, 0.115470, 0.141421 (all within
    # the wall's extent |y| <= 0.5): values (0.18 - d) / 0.18 = 0.444444, 0.424847 (x2), 0.358499 (x2), 0.214326.
    # Reading = mean of the 4 largest = (0.444444 + 2 * 0.424847 + 0.358499) / 4 = 0.413159.
    cfg = RelayConfig(obstacles=WALL)
    r = ir_readings(np.array([[0.0, 0.0, 0.0]]), SensorGeometry(cfg))[0]
    assert r[2] == pytest.approx(0.413159, abs=2e-6)
    assert r[1] == pytest.approx(r[3], abs=1e-12) and r[1] > 0 and r[5] == 0.0 and r[6] == 0.0
    # the same gap to the arena's wall at x = 2 (centre at x = 1.82) reads the same
    arena = ir_readings(np.array([[1.82, 0.0, 0.0]]), SensorGeometry(RelayConfig()))[0]
    np.testing.assert_allclose(r, arena, atol=1e-12)
    # facing away from it, only the rear sensors see it; without walls nothing is seen
    back = ir_readings(np.array([[0.0, 0.0, math.pi]]), SensorGeometry(cfg))[0]
    assert back[5] > 0 and back[:5].max() == 0.0
    assert not ir_readings(np.array([[0.0, 0.0, 0.0]]), SensorGeometry(RelayConfig())).any()


def _one(physics, pose, **kw):
    env = swarm_relay_v0.parallel_env(n_robots=1, physics=physics, terminate_on_connection=False,
                                      obstacles=WALL, **kw)
    env.reset(seed=0, options={"poses": [pose]})
    return env


def _drive(env, action, steps):
    infos = None
    for _ in range(steps):
        _, _, _, _, infos = env.step({a: np.array(action, np.float32) for a in env.agents})
    return infos


@pytest.mark.parametrize(("physics", "wall_contact", "stop_x"), [
    ("kinematic", "slide", 0.10), ("pymunk", "slide", 0.10), ("kinematic", "reference", 0.08),
    ("pymunk", "reference", 0.095)])
def test_a_robot_driven_at_a_wall_stops_at_it(physics, wall_contact, stop_x):
    # from x = -0.3 at full speed: it reaches the wall (centre at 0.18 - 0.08 = 0.10) after 20 steps of 0.02 m;
    # with 'reference' the step that touches the wall is undone, so it stays where the last free step left it:
    # x = 0.08 (kinematic: step 19); pymunk's motor acts from the second substep of the first step (that step
    # moves 0.015 m), so there the last free step ends at -0.3 + 0.015 + 19 * 0.02 = 0.095
    env = _one(physics, [-0.3, 0.0, 0.0], wall_contact=wall_contact)
    infos = _drive(env, [1.0, 1.0], 40)
    x, y, _ = env.poses[0]
    assert x <= 0.2 - HT - R + 1e-4 and x == pytest.approx(stop_x, abs=2e-3)
    assert abs(y) < 1e-3
    assert infos["thymio_0"]["collided"]


def test_kinematic_slides_along_a_wall_and_reference_undoes():
    c = 0.02 * math.cos(math.radians(45))
    sl = _one("kinematic", [0.08, 0.0, math.radians(45)])
    _drive(sl, [1.0, 1.0], 10)
    x, y, _ = sl.poses[0]
    assert x == pytest.approx(0.2 - HT - R - 1e-7, abs=1e-9)  # pushed out along the normal: held at the face
    assert y == pytest.approx(10 * c, abs=1e-9)  # the wall's normal is x: the y part of every step is kept
    ref = _one("kinematic", [0.08, 0.0, math.radians(45)], wall_contact="reference")
    _drive(ref, [1.0, 1.0], 10)
    # the first step ends at x = 0.0941, 0.0059 m short of touching the wall (x = 0.10): kept; the second would
    # end at x = 0.1083, overlapping it: undone, and so is every later one (stuck where it touched, as at walls)
    x, y, _ = ref.poses[0]
    assert x == pytest.approx(0.08 + c, abs=1e-12) and y == pytest.approx(c, abs=1e-12)


@pytest.mark.parametrize("physics", ["kinematic", "pymunk"])
def test_robots_never_overlap_walls(physics):
    walls = (*rectangle(-0.3, -0.3, 0.3, 0.3), (-1.9, 0.9, 1.0, 0.9), (1.2, -1.9, 1.2, 0.5))
    env = swarm_relay_v0.parallel_env(n_robots=20, physics=physics, terminate_on_connection=False,
                                      max_cycles=300, obstacles=walls)
    env.reset(seed=3)
    segs = obstacle_array(env.config)
    rng = np.random.default_rng(0)
    tol = 1e-9 if physics == "kinematic" else 3e-3  # pymunk: contacts resolve over substeps (collision slop)
    worst = np.inf
    for step in range(300):
        if step % 20 == 0:
            act = rng.uniform(-0.3, 1.0, (20, 2)).astype(np.float32)  # mostly forward, turning
        env.step({a: act[i] for i, a in enumerate(env.agents)})
        p = env.poses[:, :2]
        a, b = segs[None, :, 0:2], segs[None, :, 2:4]
        e = b - a
        u = np.clip(np.sum((p[:, None] - a) * e, axis=2) / np.sum(e * e, axis=2), 0.0, 1.0)
        d = np.linalg.norm(p[:, None] - (a + u[:, :, None] * e), axis=2) - R - segs[None, :, 4]
        worst = min(worst, float(d.min()))
    assert worst >= -tol
    assert worst < 0.01  # they did reach the walls


def test_placement_avoids_walls_and_says_when_it_cannot():
    # a wall straight through the placement square (x, y in [-1.4, -0.76] in the 4x4 arena)
    env = swarm_relay_v0.parallel_env(n_robots=10, physics="kinematic", obstacles=((-1.5, -1.1, -0.7, -1.1),))
    env.reset(seed=5)
    p = env.poses
    assert (np.abs(p[:, 1] + 1.1) >= R + HT).all()
    with pytest.raises(ValueError, match=r"robots \[0\] overlap an interior wall"):
        env.reset(seed=0, options={"poses": [[-1.0, -1.1, 0.0]] + [[0.4 * i - 1.8, 1.0, 0.0] for i in range(9)]})
    # walls every 0.12 m across the whole square leave no room for a disc of 0.16 m
    rows = tuple((-1.5, y, -0.6, y) for y in np.arange(-1.5, -0.6, 0.12))
    env = swarm_relay_v0.parallel_env(n_robots=10, physics="kinematic", obstacles=rows)
    with pytest.raises(ValueError, match="cannot place 10 robots"):
        env.reset(seed=0)


def test_render_draws_walls():
    pytest.importorskip("pygame")
    frames = []
    for walls in ((), WALL):
        env = swarm_relay_v0.parallel_env(render_mode="rgb_array", n_robots=2, obstacles=walls)
        env.reset(seed=0, options={"poses": [[-1.0, -1.0, 0.0], [1.0, 1.0, 0.0]]})
        frames.append(env.render())
        env.close()
    diff = np.any(frames[0] != frames[1], axis=2)
    _, xs = np.nonzero(diff)
    assert len(xs) > 50
    # the difference is a vertical line at x = 0.2 m (to the right of the arena's centre)
    assert xs.max() - xs.min() < 10 and abs(xs.mean() - frames[0].shape[1] / 2) > 5


def test_a_link_behind_a_wall_is_blocked():
    from swarm_relay_env.comms import compute_network

    # two robots 0.6 m apart on either side of the wall at x = 0.2, a third beside the first, and Home at the
    # corner (-2, -2)
    pos = np.array([[0.0, 0.0], [0.5, 0.0], [-0.5, 0.0], [-1.4, -1.4]])
    walls = obstacle_array(RelayConfig(obstacles=WALL))
    free = compute_network(pos, (-2.0, -2.0), (2.0, 2.0), walls=None)
    cut = compute_network(pos, (-2.0, -2.0), (2.0, 2.0), walls=walls)
    assert free.adj[0, 1] and free.adj[1, 0]
    assert not cut.adj[0, 1] and not cut.adj[1, 0] and cut.dist[0, 1] == 0.0
    assert cut.adj[0, 2] and cut.adj[2, 0]  # the same side: kept
    assert (cut.adj == cut.adj.T).all()
    # robot-station links: a wall between Home and robot 3 cuts it
    home_wall = obstacle_array(RelayConfig(obstacles=((-1.9, -1.5, -1.5, -1.9),)))
    assert compute_network(pos, (-2.0, -2.0), (2.0, 2.0)).in_range[0, 3]
    assert not compute_network(pos, (-2.0, -2.0), (2.0, 2.0), walls=home_wall).in_range[0, 3]


def test_the_env_cuts_links_only_with_radio_blocked_by_walls():
    poses = [[0.0, 0.0, 0.0], [0.5, 0.0, 0.0], [-0.5, 0.0, 0.0]]
    for blocked in (False, True):
        env = swarm_relay_v0.parallel_env(n_robots=3, physics="kinematic", obstacles=WALL,
                                          radio_blocked_by_walls=blocked)
        _, infos = env.reset(seed=0, options={"poses": poses})
        ids = infos["thymio_0"]["neighbours"]  # robot ids
        assert (1 in ids) is (not blocked) and 2 in ids
        assert env.network.adj[0, 1] is not blocked


def test_map_files(tmp_path):
    from swarm_relay_env.maps import MapError, load_map, map_names, parse_map

    assert map_names() == ["corridor-1x10", "l-corridor", "maze", "room-door"]
    ov = parse_map("# a room\narena 4 2  # W H\nthickness 0.05\nwall 1 0 1 1.5\nrect 3 1 3.5 1.5\nplacement 0.1 0.5\n")
    assert ov["arena_width_m"] == 4.0 and ov["arena_height_m"] == 2.0 and ov["obstacle_thickness_m"] == 0.05
    # map coordinates are from the Home corner; the config's from the arena's centre
    assert ov["obstacles"][0] == (-1.0, -1.0, -1.0, 0.5) and len(ov["obstacles"]) == 5
    assert (ov["placement_offset_m"], ov["placement_span_m"]) == (0.1, 0.5)
    cfg = RelayConfig(**ov)
    assert cfg.obstacles[0] == (-1.0, -1.0, -1.0, 0.5)
    bad = tmp_path / "bad.map"
    for text, match in (("arena 4 4\nwall 1 2 3\n", r"bad.map, line 2: 'wall' takes 4 numbers"),
                        ("arena 4 4\n\n# x\nwal 1 2 3 4\n", r"bad.map, line 4: unknown statement 'wal'"),
                        ("wall 1 1 2 2\narena 4 4\n", r"bad.map, line 1: 'wall' before 'arena"),
                        ("arena 4 4\nwall 1 1 5 1\n", r"bad.map, line 2: the point \(5, 1\) is outside"),
                        ("arena 4 x\n", r"bad.map, line 1: 'arena' takes 2 numbers"),
                        ("# nothing\n", r"bad.map: no 'arena W H' line")):
        bad.write_text(text)
        with pytest.raises(MapError, match=match):
            load_map(bad)
    with pytest.raises(MapError, match="neither a shipped map"):
        load_map("no-such-map")
    good = tmp_path / "good.map"
    good.write_text("arena 2 5\nwall 1 2 1 3\n")
    env = swarm_relay_v0.parallel_env(map=str(good), n_robots=5, physics="kinematic")
    assert env.config.arena_width_m == 2.0 and env.config.obstacles == ((0.0, -0.5, 0.0, 0.5),)
    with pytest.raises(ValueError, match="either arena"):
        swarm_relay_v0.parallel_env(map="maze", arena="2x5")


def test_map_scenarios():
    from swarm_relay_env.scenarios import get_scenario

    cor = get_scenario("corridor-1x10").config()
    assert (cor.arena_width_m, cor.arena_height_m) == (1.0, 10.0) and cor.min_relays >= 9 and cor.n_robots > 10
    for name in ("l-corridor", "room-door", "maze"):
        cfg = get_scenario(name).config()
        assert cfg.obstacles and cfg.radio_blocked_by_walls
    env = swarm_relay_v0.parallel_env(scenario="maze", physics="kinematic")
    env.reset(seed=0)
    segs = obstacle_array(env.config)
    p = env.poses
    for x0, y0, x1, y1, ht in segs:  # the maze's walls are vertical
        near = (np.abs(p[:, 0] - x0) < R + ht) & (p[:, 1] >= min(y0, y1) - R - ht) & (p[:, 1] <= max(y0, y1) + R + ht)
        assert not near.any()


@pytest.mark.parametrize("physics", ["kinematic", "pymunk"])
def test_batched_arenas_with_walls_equal_single_envs(physics):
    kw = {"n_robots": 8, "physics": physics, "terminate_on_connection": False, "max_cycles": 100,
          "map": "room-door", "radio_blocked_by_walls": True}
    venv = swarm_relay_v0.vector_env(2, **kw)
    venv.reset(seed=[4, 9])
    singles = [swarm_relay_v0.parallel_env(**kw) for _ in range(2)]
    for env, s in zip(singles, (4, 9), strict=True):
        env.reset(seed=s)
    rng = np.random.default_rng(1)
    for _ in range(40):
        act = rng.uniform(-1, 1, (2, 8, 2))
        venv.step(act)
        for b, env in enumerate(singles):
            env.step_arrays(act[b])
    for b, env in enumerate(singles):
        assert venv.poses[b].tobytes() == env.poses.tobytes()
        assert (venv.network(b).adj == env.network.adj).all()


def test_walls_block_links_of_the_log_distance_radio_too():
    env = swarm_relay_v0.parallel_env(n_robots=3, physics="kinematic", obstacles=WALL, radio_blocked_by_walls=True,
                                      radio_model="log-distance", radio_shadowing_sd_db=0.0)
    env.reset(seed=0, options={"poses": [[0.0, 0.0, 0.0], [0.5, 0.0, 0.0], [-0.5, 0.0, 0.0]]})
    adj = env.network.adj
    assert not adj[0, 1] and not adj[1, 0] and adj[0, 2] and adj[2, 0]
