"""swarm_relay_env.adapters without torch: the Gymnasium VectorEnv (one sub-env per robot) and numeric_infos.

The SB3 and TorchRL adapters (and training runs on every adapter) are tested in tests/rl/test_rl_libraries.py.
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from gymnasium.vector import AutoresetMode
from gymnasium.wrappers.vector import RecordEpisodeStatistics

from swarm_relay_env import FLAG_NAMES, adapters, swarm_relay_v0


def _venv(b=2, n=4, max_cycles=12, physics="kinematic", **kw):
    return swarm_relay_v0.vector_env(num_envs=b, n_robots=n, max_cycles=max_cycles, physics=physics, **kw)


def test_gymnasium_vector_is_the_batched_env_flattened_by_robot():
    g = adapters.as_gymnasium_vector(_venv())
    ref = _venv()
    assert g.num_envs == 8 and g.single_observation_space.shape == (17,) and g.single_action_space.shape == (2,)
    assert g.observation_space.shape == (8, 17) and g.action_space.shape == (8, 2)
    assert g.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    obs, info = g.reset(seed=3)
    r_obs, _ = ref.reset(seed=3)
    np.testing.assert_array_equal(obs, r_obs.reshape(8, 17))
    assert info["arena"].tolist() == [0] * 4 + [1] * 4 and info["robot"].tolist() == [0, 1, 2, 3] * 2
    rng = np.random.default_rng(0)
    ends = 0
    for t in range(30):  # two episode ends (max_cycles 12) and the next-step autoresets after them
        a = rng.uniform(-1, 1, (8, 2)).astype(np.float32)
        obs, rew, term, trunc, info = g.step(a)
        st = ref.step_arrays(a.reshape(2, 4, 2))
        np.testing.assert_array_equal(obs, st.observations.reshape(8, 17))
        np.testing.assert_array_equal(rew, st.rewards.reshape(8))
        assert term.tolist() == np.repeat(st.terminated, 4).tolist()
        assert trunc.tolist() == np.repeat(st.truncated, 4).tolist()
        for j, name in enumerate(FLAG_NAMES):
            assert info[name].tolist() == st.flags[:, j, :].reshape(8).tolist() and info["_" + name].all()
        assert info["step"].tolist() == np.repeat(st.metrics["step"], 4).tolist()
        ends += int(trunc.any())
        if t in (12, 25):  # the step after the truncation: the first observation of the next episode, reward 0
            assert (rew == 0).all() and (info["step"] == 0).all()
    assert ends == 2
    with pytest.raises(ValueError, match=r"shape \(8, 2\)"):
        g.step(np.zeros((2, 4, 2)))
    with pytest.raises(ValueError, match="one seed per arena"):
        g.reset(seed=[1, 2, 3])
    g.close()


def test_gymnasium_vector_without_autoreset_takes_a_mask_per_robot():
    g = adapters.as_gymnasium_vector(_venv(max_cycles=5, autoreset_mode="disabled"))
    assert g.metadata["autoreset_mode"] == AutoresetMode.DISABLED
    g.reset(seed=0)
    for _ in range(5):
        *_, trunc, info = g.step(np.zeros((8, 2)))
    assert trunc.all()
    _, info = g.reset(options={"reset_mask": np.array([False] * 4 + [True] * 4)})
    assert info["step"].tolist() == [5] * 4 + [0] * 4
    with pytest.raises(ValueError, match="all robots of an arena alike"):
        g.reset(options={"reset_mask": np.array([True] + [False] * 7)})


def test_gymnasium_vector_wrappers_work():
    """Gymnasium's own vector wrappers run on it: episode statistics per robot."""
    g = RecordEpisodeStatistics(adapters.as_gymnasium_vector(_venv(max_cycles=10)))
    g.reset(seed=1)
    seen = []
    for _ in range(12):
        _, _, _, _, info = g.step(np.full((8, 2), 0.4))
        if "episode" in info:
            seen.append(info["episode"]["l"][info["_episode"]].tolist())
    assert seen == [[10] * 8]
    assert "arena_episode" in info  # the env's own count, not RecordEpisodeStatistics' "episode"


def test_adapters_need_the_batched_env():
    with pytest.raises(TypeError, match="vector_env"):
        adapters.as_gymnasium_vector(swarm_relay_v0.parallel_env(n_robots=3))
    with pytest.raises(TypeError, match="parallel_env"):
        adapters.numeric_infos(_venv())


def test_numeric_infos_are_fixed_size_numbers():
    env = swarm_relay_v0.parallel_env(n_robots=4, max_cycles=20, physics="kinematic")
    plain = swarm_relay_v0.parallel_env(n_robots=4, max_cycles=20, physics="kinematic")
    wrapped = adapters.numeric_infos(env)
    obs, infos = wrapped.reset(seed=2)
    p_obs, p_infos = plain.reset(seed=2)
    rng = np.random.default_rng(1)
    for _ in range(20):
        assert set(infos) == set(wrapped.agents)
        for agent, info in infos.items():
            assert tuple(info) == adapters.NUMERIC_INFO_NAMES
            assert all(isinstance(v, (bool, int, float)) for v in info.values())
            ref = p_infos[agent]
            assert info["neighbours"] == len(ref["neighbours"])
            assert info["has_home_route"] == bool(ref["home_route"]) and info["collided"] == ref["collided"]
            m = ref["metrics"]
            assert info["first_connection_step"] == (-1 if m["first_connection_step"] is None
                                                     else m["first_connection_step"])
            assert info["step"] == m["step"] and info["distance_m"] == m["distance_m"]
        for a in obs:
            np.testing.assert_array_equal(obs[a], p_obs[a])
        act = {a: rng.uniform(-1, 1, 2).astype(np.float32) for a in wrapped.agents}
        obs, rew, _, _, infos = wrapped.step(act)
        p_obs, p_rew, _, _, p_infos = plain.step(act)
        assert rew == p_rew
    np.testing.assert_array_equal(wrapped.state(), plain.state())


def test_adapters_import_without_torch():
    """Importing the adapters (and building the Gymnasium one) never imports torch, SB3 or TorchRL."""
    code = ("import sys; from swarm_relay_env import adapters, swarm_relay_v0; "
            "adapters.as_gymnasium_vector(swarm_relay_v0.vector_env(num_envs=1, n_robots=2)); "
            "bad = [m for m in ('torch', 'stable_baselines3', 'torchrl') if m in sys.modules]; "
            "assert not bad, bad")
    subprocess.run([sys.executable, "-c", code], check=True)


@pytest.mark.parametrize("physics", ["pymunk", "kinematic"])
def test_arena_states_are_the_single_envs_state(physics):
    venv = _venv(b=3, n=5, max_cycles=30, physics=physics)
    singles = [swarm_relay_v0.parallel_env(n_robots=5, max_cycles=30, physics=physics) for _ in range(3)]
    obs, _ = venv.reset(seed=4)
    for b, e in enumerate(singles):
        e.reset(seed=4 + b)
    rng = np.random.default_rng(2)
    for _ in range(15):
        states = adapters.arena_states(venv, obs)
        assert states.shape == (3, 5 * 21) and states.dtype == np.float32
        for b, e in enumerate(singles):
            np.testing.assert_array_equal(states[b], e.state())
        a = rng.uniform(-1, 1, (3, 5, 2))
        obs = venv.step_arrays(a).observations
        for b, e in enumerate(singles):
            e.step_arrays(a[b])
