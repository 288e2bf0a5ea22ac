"""The env works in the RL libraries people use; each example in examples/ runs with a tiny budget.

Stable-Baselines3 + SuperSuit and TorchRL are in the dev/rl test environment; RLlib is optional (it pins an older
gymnasium) and its test is skipped unless ``ray[rllib]`` is importable.
"""

from __future__ import annotations

import importlib.util

import pytest


def test_sb3_ppo_learns_through_supersuit(load_example):
    pytest.importorskip("stable_baselines3", reason="stable-baselines3 is not installed")
    pytest.importorskip("supersuit", reason="supersuit is not installed")
    out = load_example("sb3_supersuit").main(["--steps", "2048", "--robots", "4", "--copies", "2", "--n-steps", "64",
                                      "--max-cycles", "100"])
    assert out["timesteps"] >= 2048  # a few thousand robot-transitions, several PPO updates, no error
    assert out["num_envs"] == 8 and out["observation_shape"] == (17,)


def test_sb3_vec_env_matches_the_spaces(load_example):
    pytest.importorskip("stable_baselines3", reason="stable-baselines3 is not installed")
    pytest.importorskip("supersuit", reason="supersuit is not installed")
    vec = load_example("sb3_supersuit").make_vec_env("4x4", 3, 20, 1, seed=0)
    obs = vec.reset()
    assert obs.shape == (3, 17) and obs.dtype.name == "float32"
    assert vec.action_space.shape == (2,) and float(vec.action_space.low[0]) == -1.0
    assert ((obs >= 0) & (obs <= 1)).all()
    vec.close()


@pytest.mark.filterwarnings("ignore:PettingZoo in TorchRL is tested:UserWarning")
def test_torchrl_rollout_has_the_expected_specs(load_example):
    pytest.importorskip("torchrl", reason="torchrl is not installed")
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
    env.close()


def test_rllib_recipe(load_example):
    pytest.importorskip("ray.rllib", reason="ray[rllib] is not installed (it pins gymnasium 1.2.2: see docs/rl.md)")
    out = load_example("rllib_recipe").main(["--iterations", "1", "--robots", "3", "--max-cycles", "40"])
    assert out["iterations"] == 1 and out["env_steps"] > 0 and out["shared_module"] != "NoneType"


def test_ppo_train_cli_smoke(tmp_path):
    pytest.importorskip("torch", reason="the rl extra (torch) is not installed")
    from baselines import ppo, ppo_train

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
    from baselines import ppo_train

    with pytest.raises(SystemExit):
        ppo_train.cli_main(["--scenarios", "9x9:3"])
    assert "arena:robots" in capsys.readouterr().err
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"truncated")
    with pytest.raises(SystemExit):
        ppo_train.cli_main(["--resume", str(bad)])
    assert "truncated or corrupt" in capsys.readouterr().err
