"""The env works in the RL libraries people use (swarm_relay_env.adapters); each example in examples/ runs with a
tiny budget, each adapter trains a few updates.

Stable-Baselines3 and TorchRL are in the rl-libs test environment; RLlib is optional (it pins an older gymnasium)
and its test is skipped unless ``ray[rllib]`` is importable.
"""

from __future__ import annotations

import importlib.util

import pytest


def _venv(b=2, n=4, max_cycles=50, **kw):
    from swarm_relay_env import swarm_relay_v0

    return swarm_relay_v0.vector_env(num_envs=b, n_robots=n, max_cycles=max_cycles, **kw)


# ------------------------------------------------------------------------------------------------ Gymnasium
def test_cleanrl_style_ppo_trains_on_the_gymnasium_adapter(load_example):
    out = load_example("gymnasium_ppo").main(["--arenas", "2", "--robots", "4", "--max-cycles", "30",
                                              "--updates", "3", "--num-steps", "16"])
    assert out["num_envs"] == 8 and out["robot_steps"] == 3 * 16 * 8
    assert out["episodes"] == 8  # 48 steps with 30-step episodes: every robot of both arenas finished one


# ------------------------------------------------------------------------------------------------ SB3
def test_sb3_ppo_trains_on_the_adapter_and_is_seeded(load_example):
    pytest.importorskip("stable_baselines3", reason="stable-baselines3 is not installed")
    ex = load_example("sb3_ppo")
    args = ["--steps", "512", "--robots", "4", "--arenas", "2", "--n-steps", "32", "--max-cycles", "40"]
    out = ex.main(args)
    assert out["timesteps"] >= 512  # two rollouts of 32 x 8 robot-transitions (an episode end), 4 epochs each
    assert out["num_envs"] == 8 and out["observation_shape"] == (17,)
    again = ex.main(args)
    assert again["mean_reward_50_steps"] == out["mean_reward_50_steps"]  # PPO(seed=0) reproduces the run


def test_sb3_vec_env_resets_arenas_in_the_step_that_ends_them():
    pytest.importorskip("stable_baselines3", reason="stable-baselines3 is not installed")
    import numpy as np

    from swarm_relay_env import adapters

    vec = adapters.as_sb3_vec_env(_venv(max_cycles=10, physics="kinematic"))
    ref = _venv(max_cycles=10, physics="kinematic", autoreset_mode="disabled")
    assert vec.num_envs == 8 and vec.action_space.shape == (2,) and vec.observation_space.shape == (17,)
    assert vec.seed(7) == [7 + k for k in range(8)]
    obs = vec.reset()
    np.testing.assert_array_equal(obs, ref.reset(seed=[7, 11])[0].reshape(8, 17))  # arena b: slot b * 4's seed
    act = np.full((8, 2), 0.3, dtype=np.float32)
    for t in range(10):
        obs, rew, dones, infos = vec.step(act)
        st = ref.step_arrays(act.reshape(2, 4, 2))
        np.testing.assert_array_equal(rew, st.rewards.reshape(8).astype(np.float32))
        if t < 9:
            assert not dones.any() and infos == [{}] * 8
            np.testing.assert_array_equal(obs, st.observations.reshape(8, 17))
    assert dones.all()
    for k in range(8):
        np.testing.assert_array_equal(infos[k]["terminal_observation"], st.observations.reshape(8, 17)[k])
        assert infos[k]["TimeLimit.truncated"] is True
    # the returned observation is already the next episode's first: each arena's next seed of its sequence
    np.testing.assert_array_equal(obs, ref.reset()[0].reshape(8, 17))
    assert vec.get_attr("num_envs") == [2] * 8 and vec.env_is_wrapped(object) == [False] * 8
    with pytest.raises(ValueError, match=r"shape \(8, 2\)"):
        vec.step(np.zeros((2, 4, 2)))
    vec.close()


# ------------------------------------------------------------------------------------------------ TorchRL
@pytest.fixture
def torchrl_quiet():
    pytest.importorskip("torchrl", reason="torchrl is not installed")
    import warnings

    with warnings.catch_warnings():  # torchrl 0.15 warns about its own deprecated classes on import
        warnings.simplefilter("ignore", DeprecationWarning)
        import torchrl.collectors
        import torchrl.objectives  # noqa: F401


def test_torchrl_adapter_passes_check_env_specs_and_resets_by_arena(torchrl_quiet):
    import numpy as np
    from torchrl.envs.utils import check_env_specs

    from swarm_relay_env import adapters

    env = adapters.as_torchrl_env(_venv(b=3, max_cycles=8, physics="kinematic"))
    assert tuple(env.batch_size) == (3,)
    assert tuple(env.full_observation_spec["thymio"].shape) == (3, 4)
    assert tuple(env.full_action_spec["thymio", "action"].shape) == (3, 4, 2)
    assert tuple(env.full_reward_spec["thymio", "reward"].shape) == (3, 4, 1)
    assert tuple(env.full_observation_spec["state"].shape) == (3, 4 * 21)
    env.set_seed(5)
    check_env_specs(env, seed=5)
    env.set_seed(5)
    td = env.rollout(20, break_when_any_done=False)  # episodes end at steps 8 and 16; rollout resets them
    assert tuple(td.batch_size) == (3, 20) and tuple(td["thymio", "observation"].shape) == (3, 20, 4, 17)
    done = td["next", "done"].squeeze(-1)
    assert done[:, 7].all() and done[:, 15].all() and done.sum() == 6
    assert td["next", "thymio", "done"].squeeze(-1).all(-1).equal(done)
    ref = _venv(b=3, max_cycles=8, physics="kinematic", autoreset_mode="disabled")
    first = ref.reset(seed=5)[0]
    np.testing.assert_array_equal(td["thymio", "observation"][:, 0].numpy(), first)
    for t in range(8):
        st = ref.step_arrays(td["thymio", "action"][:, t].numpy())
        np.testing.assert_array_equal(td["next", "thymio", "observation"][:, t].numpy(), st.observations)
        np.testing.assert_array_equal(td["next", "thymio", "reward"][:, t, :, 0].numpy(),
                                      st.rewards.astype(np.float32))
    np.testing.assert_array_equal(td["thymio", "observation"][:, 8].numpy(), ref.reset()[0])  # the reset episode
    # a partial reset resets the marked arenas only
    import torch
    from tensordict import TensorDict

    before = env.venv.metrics["step"].copy()
    out = env.reset(TensorDict({"_reset": torch.tensor([[False], [True], [False]])}, batch_size=[3]))
    assert env.venv.metrics["step"].tolist() == [before[0], 0, before[2]]
    assert tuple(out["thymio", "observation"].shape) == (3, 4, 17)
    env.close()


@pytest.mark.filterwarnings("ignore:PettingZoo in TorchRL is tested:UserWarning")
def test_mappo_trains_on_the_torchrl_adapter(load_example, torchrl_quiet):
    out = load_example("torchrl_mappo").main(["--arenas", "2", "--robots", "4", "--max-cycles", "30",
                                              "--frames", "200", "--frames-per-batch", "100", "--epochs", "2"])
    assert out["updates"] == 4 and out["frames"] == 200  # two collector batches crossing episode ends
    assert out["batch_shape"] == (2, 50) and out["group_shape"] == (2, 50, 4)


@pytest.mark.filterwarnings("ignore:PettingZoo in TorchRL is tested:UserWarning")
def test_pettingzoo_wrapper_works_on_the_plain_env_with_numeric_infos(load_example, torchrl_quiet):
    ex = load_example("torchrl_rollout")
    out = ex.main(["--steps", "12", "--robots", "4", "--max-cycles", "30"])
    assert out["group_map"] == {"thymio": [f"thymio_{i}" for i in range(4)]}
    assert out["batch_size"] == (12,)
    assert out["observation"] == (12, 4, 17) and out["action"] == (12, 4, 2) and out["reward"] == (12, 4, 1)
    assert out["state"] == (12, 4 * (4 + 17))
    env = ex.make_env("2x5", 4, 30, seed=1)
    obs_spec = env.full_observation_spec["thymio", "observation"]
    assert tuple(obs_spec.shape) == (4, 17)
    act_spec = env.full_action_spec["thymio", "action"]
    assert tuple(act_spec.shape) == (4, 2)
    assert float(act_spec.space.low.min()) == -1.0 and float(act_spec.space.high.max()) == 1.0
    td = env.rollout(5)
    assert obs_spec.is_in(td["thymio", "observation"][0])
    assert td["next", "thymio", "info", "neighbours"].shape == (5, 4)  # the infos, stacked as tensors
    env.close()


def test_rllib_recipe(load_example):
    pytest.importorskip("ray.rllib", reason="ray[rllib] is not installed (it pins gymnasium 1.2.2: see docs/rl.md)")
    out = load_example("rllib_recipe").main(["--iterations", "1", "--robots", "3", "--max-cycles", "40"])
    assert out["iterations"] == 1 and out["env_steps"] > 0 and out["shared_module"] != "NoneType"


def test_ppo_train_cli_smoke(tmp_path):
    pytest.importorskip("torch", reason="the rl extra (torch) is not installed")
    from baselines import ppo
    from swarm_relay import train_ppo as ppo_train

    out = tmp_path / "cli"
    args = ["--total-steps", "64", "--num-envs", "2", "--scenarios", "2x5:3", "4x4:2",
            "--max-cycles", "32", "--num-steps", "8", "--action-repeat", "2", "--actor-hidden", "8",
            "--critic-hidden", "8", "--eval-interval", "2", "--eval-scenarios", "2x5:3", "--eval-max-cycles", "20",
            "--out-dir", str(out), "--export", str(tmp_path / "policy.pt"), "--no-progress"]
    assert ppo_train.cli_main(args) == 0
    ck = ppo.load_checkpoint(out / "final.pt", require_training_state=True)
    assert ck["update"] == 2 and ck["config"]["scenarios"] == ["2x5:3", "4x4:2"]
    assert ck["arch"]["actor_hidden"] == [8] and ck["arch"]["action_repeat"] == 2
    ppo.PPOController(tmp_path / "policy.pt")
    # --resume continues with the stored config; a larger --total-steps adds updates.
    assert ppo_train.cli_main(["--resume", str(out / "final.pt"), "--total-steps", "128", "--no-progress",
                               "--eval-interval", "0"]) == 0
    assert ppo.load_checkpoint(out / "final.pt")["update"] == 4
    if importlib.util.find_spec("tensorboard") is not None:
        assert ppo_train.cli_main(args[:-3] + ["--out-dir", str(tmp_path / "tb"), "--tensorboard",
                                               "--no-progress"]) == 0
        assert any((tmp_path / "tb" / "tb").iterdir())


def test_ppo_train_cli_rejects_bad_input(tmp_path, capsys):
    pytest.importorskip("torch", reason="the rl extra (torch) is not installed")
    from swarm_relay import train_ppo as ppo_train

    with pytest.raises(SystemExit):
        ppo_train.cli_main(["--scenarios", "9x9:3"])
    assert "arena:robots" in capsys.readouterr().err
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"truncated")
    with pytest.raises(SystemExit):
        ppo_train.cli_main(["--resume", str(bad)])
    assert "truncated or corrupt" in capsys.readouterr().err
