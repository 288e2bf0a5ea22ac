"""Stable-Baselines3 PPO on swarm_relay_v0 through SuperSuit (one shared policy for every robot).

SuperSuit's ``pettingzoo_env_to_vec_env_v1`` turns the ParallelEnv into a vector env with one slot per robot (every
robot is a sample stream of the same policy: parameter sharing), and ``concat_vec_envs_v1`` stacks copies of it
into an SB3 ``VecEnv``. All robots of an episode end together (on connection or at ``max_cycles``), which is what
SuperSuit's Markov vector env needs.

    pip install "swarm-relay[rl]" stable-baselines3 supersuit
    python examples/sb3_supersuit.py [--steps 20000] [--robots 10] [--arena 2x5] [--copies 2] [--out ppo_sb3.zip]
"""

from __future__ import annotations

import argparse
from typing import Any

import supersuit as ss
from stable_baselines3 import PPO
from stable_baselines3.common.utils import set_random_seed

from swarm_relay_env import swarm_relay_v0


def make_vec_env(arena: str, robots: int, max_cycles: int, copies: int, seed: int):
    """The SB3 VecEnv: ``copies`` env copies x ``robots`` slots."""
    env = swarm_relay_v0.parallel_env(arena=arena, n_robots=robots, max_cycles=max_cycles)
    vec = ss.pettingzoo_env_to_vec_env_v1(env)
    vec = ss.concat_vec_envs_v1(vec, copies, num_cpus=0, base_class="stable_baselines3")
    # SuperSuit's SB3 wrapper has no seed() (so PPO(seed=...) fails): seed the copies once through the wrapped
    # ConcatVecEnv (copy i gets seed + i); the env's later unseeded resets continue its seeded stream.
    vec.venv.reset(seed=seed)
    return vec


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--arena", default="2x5", choices=["2x5", "4x4"])
    ap.add_argument("--robots", type=int, default=10)
    ap.add_argument("--max-cycles", type=int, default=2000, help="training episode cap (steps)")
    ap.add_argument("--copies", type=int, default=2, help="env copies concatenated by SuperSuit")
    ap.add_argument("--steps", type=int, default=20_000, help="SB3 total_timesteps (robot-transitions)")
    ap.add_argument("--n-steps", type=int, default=256, help="SB3 rollout length per slot")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=None, help="save the SB3 model here (.zip)")
    args = ap.parse_args(argv)

    vec = make_vec_env(args.arena, args.robots, args.max_cycles, args.copies, args.seed)
    set_random_seed(args.seed)  # SB3's seeding of torch/numpy (a script may seed globals; library code never does)
    model = PPO("MlpPolicy", vec, n_steps=args.n_steps, batch_size=min(256, args.n_steps * vec.num_envs),
                n_epochs=4, learning_rate=3e-4, gamma=0.995, device="cpu", verbose=0)
    model.learn(total_timesteps=args.steps)
    if args.out:
        model.save(args.out)

    # Act with the trained policy for one short episode (all robots in one batch).
    obs = vec.reset()
    total = 0.0
    for _ in range(50):
        actions, _ = model.predict(obs, deterministic=True)
        obs, rewards, _dones, _infos = vec.step(actions)
        total += float(rewards.mean())
    vec.close()
    out = {"timesteps": int(model.num_timesteps), "num_envs": int(vec.num_envs),
           "observation_shape": tuple(model.observation_space.shape), "mean_reward_50_steps": total}
    print(out)
    return out


if __name__ == "__main__":
    main()
