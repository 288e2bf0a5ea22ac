"""``physics='kinematic'``: the reference's kind of kinematics, compiled (docs/task.md §1), checked against
hand-computed motion, the arena and robot-overlap invariants, and the rest of the env (conformance,
determinism, array path)."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from swarm_relay_env import SwarmRelayEnv, make_config, swarm_relay_v0
from swarm_relay_env.physics import KINEMATIC_PASSES, KinematicPhysics

with warnings.catch_warnings():
    warnings.simplefilter("ignore", DeprecationWarning)
    from pettingzoo.test import api_test, parallel_api_test
from pettingzoo.utils.conversions import parallel_to_aec
from relay_testing import adversarial_actions

KIN = {"physics": "kinematic", "terminate_on_connection": False}


def _one(pose, **kw):
    env = swarm_relay_v0.parallel_env(n_robots=1, **KIN, **kw)
    env.reset(seed=0, options={"poses": [pose]})
    return env


def _drive(env, action, steps):
    infos = None
    for _ in range(steps):
        _, _, _, _, infos = env.step({a: np.array(action, np.float32) for a in env.agents})
    return infos


def test_straight_line_and_spin_are_exact():
    env = _one([0.0, 0.0, 0.0])
    assert isinstance(env._physics, KinematicPhysics)
    _drive(env, [1.0, 1.0], 10)  # 1 s at 0.2 m/s, no motor lag (no momentum in this model)
    x, y, h = env.poses[0]
    assert x == pytest.approx(0.2, abs=1e-12) and abs(y) < 1e-15 and h == 0.0
    assert env.metrics["distance_m"] == pytest.approx(0.2, abs=1e-12)
    env = _one([0.3, -0.4, 1.0])
    _drive(env, [-1.0, 1.0], 5)  # omega = 0.4 / 0.10 = 4 rad/s for 0.5 s
    x, y, h = env.poses[0]
    assert (x, y) == (0.3, -0.4) and h == pytest.approx(3.0, abs=1e-12)


def test_arc_is_the_exact_circle():
    # wheels (0.5, 1) x 0.2 m/s: v = 0.15 m/s, omega = 1 rad/s, radius 0.15 m; after 1 s the robot is at
    # (R sin 1, R (1 - cos 1)) with heading 1 rad, whatever the step count (the chord rule is exact for arcs)
    env = _one([0.0, 0.0, 0.0])
    _drive(env, [0.5, 1.0], 10)
    x, y, h = env.poses[0]
    assert x == pytest.approx(0.15 * math.sin(1.0), abs=1e-12)
    assert y == pytest.approx(0.15 * (1.0 - math.cos(1.0)), abs=1e-12)
    assert h == pytest.approx(1.0, abs=1e-12)
    # travelled distance: the 10 chords, 2 R sin(0.05) each
    assert env.metrics["distance_m"] == pytest.approx(10 * 2 * 0.15 * math.sin(0.05), abs=1e-12)


def test_wall_slide_and_reference_undo():
    # 4x4 arena: the centre's limit is x <= 2 - 0.08 = 1.92; heading into the right wall at 45 degrees
    sl = _one([1.9, 0.0, math.radians(45)])
    infos = _drive(sl, [1.0, 1.0], 30)
    x, y, _ = sl.poses[0]
    assert x == 1.92  # held on the boundary, exactly
    # 30 steps of 0.02 m at 45 degrees: y gains 0.02 sin 45 per step (the x part is cut off at the wall)
    assert y == pytest.approx(30 * 0.02 * math.sin(math.radians(45)), abs=1e-12)
    assert infos["thymio_0"]["collided"]
    ref = _one([1.9, 0.0, math.radians(45)], wall_contact="reference")
    infos = _drive(ref, [1.0, 1.0], 30)
    x, y, _ = ref.poses[0]
    # the first step ends at x = 1.9 + 0.0141, clear of the wall; the second would end at 1.928 > 1.92: undone,
    # and so is every later one (the robot is stuck where it touched the wall, as in the reference)
    c = 0.02 * math.cos(math.radians(45))
    assert x == pytest.approx(1.9 + c, abs=1e-12) and y == pytest.approx(c, abs=1e-12)
    assert infos["thymio_0"]["collided"]
    assert ref.metrics["distance_m"] == pytest.approx(0.02, abs=1e-12)


def test_reference_overlap_undoes_only_a_step_into_the_wall():
    # 'reference-overlap': a step that would put the centre beyond x = 1.92 is undone, but a robot within the
    # 1 mm contact band (touching, not overlapping) keeps its translation and can drive along the wall
    ov = _one([1.9, 0.0, math.radians(45)], wall_contact="reference-overlap")
    _drive(ov, [1.0, 1.0], 2)
    c = 0.02 * math.cos(math.radians(45))
    x, y, _ = ov.poses[0]
    assert x == pytest.approx(1.9 + c, abs=1e-12) and y == pytest.approx(c, abs=1e-12)  # the 2nd step: undone
    # in the band: 0.5 mm from the limit, driving straight up the wall (heading 90 degrees)
    for mode, moves in (("reference-overlap", True), ("reference", False)):
        env = _one([1.9195, 0.0, math.pi / 2], wall_contact=mode)
        infos = _drive(env, [1.0, 1.0], 10)
        x, y, _ = env.poses[0]
        assert infos["thymio_0"]["collided"]  # within 1 mm of the wall: in contact either way
        assert x == pytest.approx(1.9195, abs=1e-12)
        assert y == pytest.approx(0.2 if moves else 0.0, abs=1e-12), mode
    with pytest.raises(ValueError, match="needs physics='kinematic'"):
        swarm_relay_v0.parallel_env(wall_contact="reference-overlap")


def test_pushing_moves_both_by_half_the_overlap():
    env = swarm_relay_v0.parallel_env(n_robots=2, **KIN)
    env.reset(seed=0, options={"poses": [[0.0, 0.0, 0.0], [0.17, 0.0, 0.0]]})  # 1 cm gap
    _, _, _, _, infos = env.step({"thymio_0": np.array([1.0, 1.0], np.float32),
                                  "thymio_1": np.array([0.0, 0.0], np.float32)})
    # robot 0 moves 0.02 m: overlap 0.01 m, each pushed by half of it (plus 1e-7 m of clearance)
    p = env.poses
    assert p[0, 0] == pytest.approx(0.015, abs=1e-6) and p[1, 0] == pytest.approx(0.175, abs=1e-6)
    assert p[1, 0] - p[0, 0] >= 0.16
    assert infos["thymio_0"]["collided"] and infos["thymio_1"]["collided"]
    assert env.metrics["distance_m"] == pytest.approx(p[0, 0] + (p[1, 0] - 0.17), rel=1e-12)


@pytest.mark.parametrize("arena,wall_contact", [("4x4", "slide"), ("2x5", "reference")])
def test_robots_stay_inside_and_apart(arena, wall_contact):
    env = swarm_relay_v0.parallel_env(arena=arena, n_robots=20, wall_contact=wall_contact, **KIN)
    env.reset(seed=11)
    rng = np.random.default_rng(5)
    cfg = env.config
    hw, hh, r = cfg.arena_width_m / 2, cfg.arena_height_m / 2, cfg.robot_radius_m
    worst_wall, worst_pair = -1.0, 10.0
    for step in range(2000):
        env.step(adversarial_actions(step, env.agents, rng))
        p = env.poses
        worst_wall = max(worst_wall, float((np.abs(p[:, 0]) - (hw - r)).max()),
                         float((np.abs(p[:, 1]) - (hh - r)).max()))
        d = np.hypot(p[:, None, 0] - p[None, :, 0], p[:, None, 1] - p[None, :, 1])
        d[np.diag_indices(20)] = np.inf
        worst_pair = min(worst_pair, float(d.min()))
    assert worst_wall <= 0.0, worst_wall  # never beyond the boundary, not even by rounding
    # a crowd driven into a wall can need more than KINEMATIC_PASSES passes to separate: robots then overlap by
    # about a millimetre (measured: 1.1 mm in 4x4, 20 robots; pymunk: 10 mm in the same test, bound 2 cm)
    assert worst_pair > 2 * r - 2e-3, (worst_pair, KINEMATIC_PASSES)


def test_conformance_and_array_path():
    parallel_api_test(swarm_relay_v0.parallel_env(physics="kinematic", n_robots=6), num_cycles=200)
    api_test(parallel_to_aec(swarm_relay_v0.parallel_env(physics="kinematic", n_robots=6)), num_cycles=30)
    cfg = make_config(arena="2x5", n_robots=20, max_cycles=300, **KIN)
    a, b = SwarmRelayEnv(cfg), SwarmRelayEnv(cfg)
    a.reset(seed=4)
    b.reset_arrays(seed=4)
    rng = np.random.default_rng(1)
    for _ in range(300):
        acts = rng.uniform(-1, 1, (20, 2)).astype(np.float32)
        obs, rew, _, _, _ = a.step(dict(zip(a.agents, acts)))
        st = b.step_arrays(acts)
        assert np.array_equal(np.array([obs[k] for k in a.possible_agents]), st.observations)
        assert np.array_equal(np.array([rew[k] for k in a.possible_agents]), st.rewards)
        assert np.array_equal(a.poses, b.poses)
    assert a.metrics == b.metrics


def test_same_seed_same_episode_and_noise_path():
    def run(**kw):
        env = swarm_relay_v0.parallel_env(n_robots=15, arena="2x5", **KIN, **kw)
        env.reset(seed=9)
        rng = np.random.default_rng(2)
        trace = []
        for _ in range(500):
            env.step({a: rng.uniform(-1, 1, 2).astype(np.float32) for a in env.agents})
            trace.append(env.poses)
        return np.array(trace), env.metrics

    t1, m1 = run()
    t2, m2 = run()
    assert np.array_equal(t1, t2) and m1 == m2
    n1, _ = run(motor_noise_sd=0.05)  # the staged path (noise drawn between the stages)
    n2, _ = run(motor_noise_sd=0.05)
    assert np.array_equal(n1, n2) and not np.array_equal(n1, t1)


def test_config_rejects_unknown_physics():
    with pytest.raises(ValueError, match="physics='box2d'.*'pymunk', 'kinematic'"):
        make_config(physics="box2d")


def test_a_copied_kinematic_env_carries_on_identically_and_alone():
    import copy
    import pickle

    env = swarm_relay_v0.parallel_env(n_robots=10, arena="2x5", **KIN)
    env.reset(seed=3)
    rng = np.random.default_rng(0)
    acts = [rng.uniform(-1, 1, (10, 2)).astype(np.float32) for _ in range(200)]
    for a in acts[:100]:
        env.step_arrays(a)
    twins = [copy.deepcopy(env), pickle.loads(pickle.dumps(env))]
    before = env.poses
    for a in acts[100:]:
        for e in twins:
            e.step_arrays(a)
    assert np.array_equal(env.poses, before)  # the copies never write into the original's buffers
    for a in acts[100:]:
        env.step_arrays(a)
    for e in twins:
        assert np.array_equal(e.poses, env.poses) and e.metrics == env.metrics
