"""Stable-Baselines3 PPO on the batched env through ``swarm_relay_env.adapters.as_sb3_vec_env``.

The adapter is an SB3 ``VecEnv`` with one slot per robot of every arena of ``swarm_relay_v0.vector_env`` (B arenas
stepped by one compiled call): every robot is a sample stream of the same policy (parameter sharing). It resets an
arena inside the step that ends its episode, as SB3 expects, and ``PPO(..., seed=...)`` seeds it.

    pip install "swarm-relay[rl-libs]"
    python examples/sb3_ppo.py [--steps 20000] [--robots 10] [--arena 2x5] [--arenas 2] [--out ppo_sb3.zip]
"""

from __future__ import annotations

import argparse
from typing import Any

from stable_baselines3 import PPO

from swarm_relay_env import adapters, swarm_relay_v0


def make_vec_env(arena: str, robots: int, max_cycles: int, arenas: int):
    """The SB3 VecEnv: ``arenas`` arenas x ``robots`` slots."""
    return adapters.as_sb3_vec_env(swarm_relay_v0.vector_env(num_envs=arenas, arena=arena, n_robots=robots,
                                                             max_cycles=max_cycles))


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--arena", default="2x5", choices=["2x5", "4x4"])
    ap.add_argument("--robots", type=int, default=10)
    ap.add_argument("--max-cycles", type=int, default=2000, help="training episode cap (steps)")
    ap.add_argument("--arenas", type=int, default=2, help="arenas of the batched env")
    ap.add_argument("--steps", type=int, default=20_000, help="SB3 total_timesteps (robot-transitions)")
    ap.add_argument("--n-steps", type=int, default=256, help="SB3 rollout length per slot")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=None, help="save the SB3 model here (.zip)")
    args = ap.parse_args(argv)

    vec = make_vec_env(args.arena, args.robots, args.max_cycles, args.arenas)
    model = PPO("MlpPolicy", vec, n_steps=args.n_steps, batch_size=min(256, args.n_steps * vec.num_envs),
                n_epochs=4, learning_rate=3e-4, gamma=0.995, device="cpu", seed=args.seed, verbose=0)
    model.learn(total_timesteps=args.steps)
    if args.out:
        model.save(args.out)

    # Act with the trained policy for a short stretch (all robots of all arenas in one batch).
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
