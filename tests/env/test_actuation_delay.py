"""``actuation_delay_steps``: a command reaches the wheels k control steps later, as state the env carries."""

from __future__ import annotations

import copy
import pickle

import numpy as np
import pytest

from swarm_relay_env import swarm_relay_v0

POSES = [[0.0, 0.0, 0.0], [0.5, 0.5, np.pi / 2]]


def _env(**kw):
    kw.setdefault("n_robots", 2)
    return swarm_relay_v0.parallel_env(terminate_on_connection=False, max_cycles=500, **kw)


def test_one_step_delay_by_hand():
    # kinematic physics: a robot driving both wheels at v moves exactly v * dt straight ahead in one step
    env = _env(physics="kinematic", actuation_delay_steps=1)
    env.reset(seed=0, options={"poses": POSES})
    p0 = env.poses
    fwd = {"thymio_0": np.array([1.0, 1.0]), "thymio_1": np.array([0.5, 0.5])}
    stop = {a: np.zeros(2) for a in env.agents}
    env.step(fwd)  # issued now, applied next step: the wheels stand still this step
    np.testing.assert_array_equal(env.poses, p0)
    assert env.metrics["distance_m"] == 0.0
    env.step(stop)  # the first command drives this step
    p2 = env.poses
    np.testing.assert_allclose(p2[0], [0.02, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(p2[1], [0.5, 0.51, np.pi / 2], atol=1e-12)
    assert env.metrics["distance_m"] == pytest.approx(0.03, abs=1e-12)
    env.step(fwd)  # the stop command lands now
    np.testing.assert_array_equal(env.poses, p2)


@pytest.mark.parametrize("physics", ["pymunk", "kinematic"])
@pytest.mark.parametrize("k", [1, 3])
def test_delay_equals_shifted_actions(physics, k):
    """Delay k with actions a_t is the undelayed env driven by k zero actions, then a_0, a_1, ... (motor noise
    included: it is drawn when a command reaches the wheels)."""
    rng = np.random.default_rng(5)
    acts = rng.uniform(-1.2, 1.2, (120, 20, 2)).astype(np.float32)
    shifted = np.concatenate([np.zeros((k, 20, 2), dtype=np.float32), acts[:-k]])
    runs = []
    for delay, seq in ((k, acts), (0, shifted)):
        env = _env(n_robots=20, physics=physics, actuation_delay_steps=delay, motor_noise_sd=0.05)
        env.reset(seed=3)
        rec = []
        for a in seq:
            out = env.step_arrays(a)
            rec.append((out.observations.tobytes(), out.rewards.tobytes(), env.poses.tobytes()))
        rec.append(repr(env.metrics))
        runs.append(rec)
    assert runs[0] == runs[1]


@pytest.mark.parametrize("physics", ["pymunk", "kinematic"])
def test_delay_step_equals_step_arrays(physics):
    rng = np.random.default_rng(1)
    acts = rng.uniform(-1, 1, (80, 6, 2))
    runs = []
    for use_arrays in (False, True):
        env = _env(n_robots=6, physics=physics, actuation_delay_steps=2)
        env.reset(seed=7)
        rec = []
        for a in acts:
            if use_arrays:
                obs = env.step_arrays(a).observations
            else:
                obs = np.stack(list(env.step(dict(zip(env.agents, a)))[0].values()))
            rec.append((obs.tobytes(), env.poses.tobytes()))
        runs.append(rec)
    assert runs[0] == runs[1]


def test_reset_clears_the_queue():
    env = _env(physics="kinematic", actuation_delay_steps=2)
    env.reset(seed=0, options={"poses": POSES})
    env.step({a: np.ones(2) for a in env.agents})
    env.step({a: np.ones(2) for a in env.agents})
    env.reset(seed=0, options={"poses": POSES})
    p0 = env.poses
    for _ in range(2):
        env.step({a: np.zeros(2) for a in env.agents})
    np.testing.assert_array_equal(env.poses, p0)  # the queued commands of the last episode are gone


@pytest.mark.parametrize("how", ["deepcopy", "pickle"])
def test_copies_carry_the_queued_commands(how):
    rng = np.random.default_rng(2)
    acts = rng.uniform(-1, 1, (60, 5, 2))
    env = _env(n_robots=5, physics="kinematic", actuation_delay_steps=3)
    env.reset(seed=4)
    for a in acts[:30]:
        env.step_arrays(a)
    twin = copy.deepcopy(env) if how == "deepcopy" else pickle.loads(pickle.dumps(env))
    for a in acts[30:]:
        o1 = env.step_arrays(a).observations.copy()
        o2 = twin.step_arrays(a).observations.copy()
        np.testing.assert_array_equal(o1, o2)
        np.testing.assert_array_equal(env.poses, twin.poses)


def test_invalid_action_raises_at_once_and_changes_nothing():
    env = _env(physics="kinematic", actuation_delay_steps=1)
    env.reset(seed=0, options={"poses": POSES})
    env.step({a: np.ones(2) for a in env.agents})
    p1, queued = env.poses, env._delayed.copy()
    with pytest.raises(ValueError, match="finite"):
        env.step({"thymio_0": np.array([np.nan, 0.0]), "thymio_1": np.zeros(2)})
    with pytest.raises(ValueError, match="finite"):
        env.step_arrays(np.array([[np.inf, 0.0], [0.0, 0.0]]))
    np.testing.assert_array_equal(env.poses, p1)
    np.testing.assert_array_equal(env._delayed, queued)
    assert env.step_count == 1


def test_delay_is_validated():
    with pytest.raises(ValueError, match="actuation_delay_steps"):
        _env(actuation_delay_steps=-1)
    with pytest.raises(TypeError, match="actuation_delay_steps"):
        _env(actuation_delay_steps=1.5)


def test_zero_delay_keeps_the_version_hash():
    """Records of runs from before the field existed keep their keys: at 0 the field is left out of the hash,
    which is then the hash of the config as it was before (every other field)."""
    import dataclasses

    from swarm_relay.results import config_hash, env_version
    from swarm_relay_env import make_config

    base = make_config(arena="4x4", n_robots=20)
    old = dataclasses.asdict(base)
    from swarm_relay.results import _FIELDS_ADDED_LATER

    for k in ("arena_width_m", "arena_height_m", "n_robots", *_FIELDS_ADDED_LATER):
        del old[k]
    assert env_version(base, fidelity="default").endswith("+" + config_hash({"env": old, "fidelity": "default"}))
    delayed = make_config(arena="4x4", n_robots=20, actuation_delay_steps=1)
    assert env_version(base, fidelity="default") != env_version(delayed, fidelity="default")
