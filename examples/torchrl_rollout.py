"""TorchRL's generic route: the plain ParallelEnv in ``PettingZooWrapper``, one env, a rollout as a TensorDict.

All robots form one TorchRL agent group (``"thymio"``), so observations come as ``(steps, N, 17)``, actions as
``(steps, N, 2)`` and rewards as ``(steps, N, 1)``; ``return_state=True`` adds the global ``state`` for centralised
critics. TorchRL turns every ``infos`` entry into a fixed-shape tensor, so ``adapters.numeric_infos`` keeps the
fixed-size numbers only (flags, neighbour count, metrics; neighbour lists, routes and inboxes vary in size).
For training, the batched env's own adapter (``adapters.as_torchrl_env``, examples/torchrl_mappo.py) is faster:
B arenas in one compiled call instead of one env through PettingZoo's dicts.

    pip install "swarm-relay[rl]" torchrl
    python examples/torchrl_rollout.py [--steps 50] [--robots 10] [--arena 2x5]
"""

from __future__ import annotations

import argparse
import warnings
from typing import Any

import torch
from torchrl.envs.libs.pettingzoo import PettingZooWrapper

from swarm_relay_env import adapters, swarm_relay_v0


def make_env(arena: str, robots: int, max_cycles: int, seed: int) -> PettingZooWrapper:
    par = adapters.numeric_infos(swarm_relay_v0.parallel_env(arena=arena, n_robots=robots, max_cycles=max_cycles))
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
