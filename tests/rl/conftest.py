"""Fixtures for the RL tests: tiny PPO configurations (a few robots, short episodes, a few updates)."""

from __future__ import annotations

import pytest

torch = pytest.importorskip("torch", reason="the rl extra (torch) is not installed")


@pytest.fixture
def tiny_config(tmp_path):
    """A PPO config that trains 4 updates of 2 x 16 steps on 3-4 robots in about a second, in this process."""
    from baselines.ppo import LEGACY_RECIPE, PPOConfig

    def make(**overrides):
        kw = {**LEGACY_RECIPE,"seed": 3, "total_steps": 128, "num_envs": 2, "scenarios": ("2x5:4", "4x4:3"),
              "max_cycles": 40, "num_steps": 16, "action_repeat": 1, "actor_hidden": (16, 16), "critic_hidden": (16,),
              "eval_interval": 2, "eval_scenarios": ("2x5:4",), "eval_max_cycles": 30, "checkpoint_interval": 1,
              "out_dir": str(tmp_path / "run")}
        kw.update(overrides)
        return PPOConfig(**kw)

    return make
