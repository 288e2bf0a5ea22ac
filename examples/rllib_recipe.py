"""RLlib (new API stack): PPO with one shared module for every robot on swarm_relay_v0.

RLlib 2.60 pins ``gymnasium==1.2.2``; swarm-relay needs only ``gymnasium>=1.0``, so both install together. Keep RLlib
in its own virtual environment if another tool needs a newer gymnasium (docs/rl.md has the recipe).

``ParallelPettingZooEnv`` wraps the ParallelEnv as a ``MultiAgentEnv``; ``policy_mapping_fn`` maps every robot to
the single module ``"shared"`` (parameter sharing).

    pip install "swarm-relay[rl]" "ray[rllib]==2.60.0"
    python examples/rllib_recipe.py [--iterations 2] [--robots 10] [--arena 2x5]
"""

from __future__ import annotations

import argparse
from typing import Any

import ray
from ray.rllib.algorithms.ppo import PPOConfig
from ray.rllib.core.rl_module.multi_rl_module import MultiRLModuleSpec
from ray.rllib.core.rl_module.rl_module import RLModuleSpec
from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv
from ray.tune.registry import register_env

from swarm_relay_env import swarm_relay_v0

ENV_NAME = "swarm_relay_v0"


def env_creator(env_config: dict[str, Any]) -> ParallelPettingZooEnv:
    """RLlib's env factory: ``env_config`` holds swarm_relay_v0 arguments (arena, n_robots, max_cycles, ...)."""
    return ParallelPettingZooEnv(swarm_relay_v0.parallel_env(**env_config))


def build_config(arena: str, robots: int, max_cycles: int, seed: int, batch: int) -> PPOConfig:
    return (
        PPOConfig()
        .environment(ENV_NAME, env_config={"arena": arena, "n_robots": robots, "max_cycles": max_cycles})
        .multi_agent(policies={"shared"}, policy_mapping_fn=lambda agent_id, episode, **kw: "shared")
        .rl_module(rl_module_spec=MultiRLModuleSpec(rl_module_specs={"shared": RLModuleSpec()}))
        .env_runners(num_env_runners=0)  # sample in the driver: enough for a smoke run on 2 cores
        .training(train_batch_size_per_learner=batch, minibatch_size=min(128, batch), num_epochs=2, lr=3e-4,
                  gamma=0.995)
        .debugging(seed=seed)
    )


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--arena", default="2x5", choices=["2x5", "4x4"])
    ap.add_argument("--robots", type=int, default=10)
    ap.add_argument("--max-cycles", type=int, default=2000)
    ap.add_argument("--iterations", type=int, default=2)
    ap.add_argument("--batch", type=int, default=400, help="env steps per training iteration")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)

    register_env(ENV_NAME, env_creator)
    started = not ray.is_initialized()
    if started:
        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    algo = build_config(args.arena, args.robots, args.max_cycles, args.seed, args.batch).build_algo()
    try:
        result: dict[str, Any] = {}
        for _ in range(args.iterations):
            result = algo.train()
        env_steps = int(result.get("env_runners", {}).get("num_env_steps_sampled_lifetime", 0))
        module = algo.get_module("shared")  # the one module every robot is mapped to
        out = {"iterations": args.iterations, "env_steps": env_steps, "shared_module": type(module).__name__}
    finally:
        algo.stop()
        if started:
            ray.shutdown()
    print(out)
    return out


if __name__ == "__main__":
    main()
