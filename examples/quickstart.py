"""Quickstart: random wheel speeds in the paper's default arena (4x4, 20 robots), printing the episode metrics.

    python examples/quickstart.py [--arena 2x5] [--robots 15] [--steps 10000] [--seed 0]
"""

from __future__ import annotations

import argparse

from swarm_relay_env import swarm_relay_v0


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--arena", default="4x4", choices=["2x5", "4x4"])
    ap.add_argument("--robots", type=int, default=20)
    ap.add_argument("--steps", type=int, default=10_000, help="max_cycles of the episode")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)

    env = swarm_relay_v0.parallel_env(arena=args.arena, n_robots=args.robots, max_cycles=args.steps)
    obs, infos = env.reset(seed=args.seed)
    for agent in env.agents:  # the spaces are seeded separately from the env
        env.action_space(agent).seed(args.seed)
    print(f"{len(env.agents)} agents, observation {env.observation_space(env.agents[0]).shape}, "
          f"columns {env.layout.names}")
    while env.agents:
        actions = {a: env.action_space(a).sample() for a in env.agents}
        obs, rewards, terminations, truncations, infos = env.step(actions)  # noqa: RUF059 - the API, spelled out
    print(env.metrics)
    return env.metrics


if __name__ == "__main__":
    main()
