"""TorchRL: wrap swarm_relay_v0 with ``PettingZooWrapper`` and collect a rollout as a TensorDict.

All robots form one TorchRL agent group (``"thymio"``), so observations come as ``(steps, N, 17)``, actions as
``(steps, N, 2)`` and rewards as ``(steps, N, 1)``; ``return_state=True`` adds the global ``state`` for centralised
critics. TorchRL turns every ``infos`` entry into a fixed-shape tensor, so :class:`NumericInfos` keeps only the
scalar per-robot flags (neighbour lists, routes, inbox and the metrics dict vary in size).

    pip install "swarm-relay[rl]" torchrl
    python examples/torchrl_rollout.py [--steps 50] [--robots 10] [--arena 2x5]
"""

from __future__ import annotations

import argparse
import warnings
from typing import Any

import torch
from pettingzoo.utils.wrappers import BaseParallelWrapper
from torchrl.envs.libs.pettingzoo import PettingZooWrapper

from swarm_relay_env import swarm_relay_v0

#: The infos entries TorchRL can stack (one bool per robot).
NUMERIC_INFO_KEYS = ("in_home_range", "in_sink_range", "on_longest_home_route", "on_longest_sink_route",
                     "in_optimal_range", "collided")


class NumericInfos(BaseParallelWrapper):
    """Keep only fixed-size numeric ``infos`` entries, as TorchRL's PettingZooWrapper requires."""

    def _strip(self, infos: dict[str, dict[str, Any]]) -> dict[str, dict[str, Any]]:
        return {a: {k: float(info[k]) for k in NUMERIC_INFO_KEYS} for a, info in infos.items()}

    def reset(self, seed=None, options=None):
        obs, infos = self.env.reset(seed=seed, options=options)
        return obs, self._strip(infos)

    def step(self, actions):
        obs, rewards, terms, truncs, infos = self.env.step(actions)
        return obs, rewards, terms, truncs, self._strip(infos)


def make_env(arena: str, robots: int, max_cycles: int, seed: int) -> PettingZooWrapper:
    par = NumericInfos(swarm_relay_v0.parallel_env(arena=arena, n_robots=robots, max_cycles=max_cycles))
    with warnings.catch_warnings():
        # TorchRL warns that it was tested with PettingZoo 1.24.3; this project uses 1.27 (verified by the tests).
        warnings.filterwarnings("ignore", message="PettingZoo in TorchRL is tested", category=UserWarning)
        return PettingZooWrapper(env=par, return_state=True, use_mask=False, seed=seed)


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--arena", default="2x5", choices=["2x5", "4x4"])
    ap.add_argument("--robots", type=int, default=10)
    ap.add_argument("--steps", type=int, default=50, help="rollout length")
    ap.add_argument("--max-cycles", type=int, default=10_000)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)

    env = make_env(args.arena, args.robots, args.max_cycles, args.seed)
    gen = torch.Generator().manual_seed(args.seed)

    def policy(td):  # uniform random wheel speeds for every robot of the group (a TorchRL policy is td -> td)
        shape = env.full_action_spec["thymio", "action"].shape
        td["thymio", "action"] = torch.rand(shape, generator=gen) * 2 - 1
        return td

    td = env.rollout(args.steps, policy=policy)
    env.close()
    out = {
        "group_map": dict(env.group_map),
        "batch_size": tuple(td.batch_size),
        "observation": tuple(td["thymio", "observation"].shape),
        "action": tuple(td["thymio", "action"].shape),
        "reward": tuple(td["next", "thymio", "reward"].shape),
        "state": tuple(td["state"].shape),
        "done_any": bool(td["next", "done"].any()),
    }
    print(out)
    return out


if __name__ == "__main__":
    main()
