"""TorchRL: MAPPO on the batched env through ``swarm_relay_env.adapters.as_torchrl_env``.

The adapter is a TorchRL ``EnvBase`` with ``batch_size=[B]`` (B arenas stepped by one compiled call) and the agent
group ``"thymio"`` of shape ``[B, N]``. A shared actor (each robot acts on its own observation) and a centralised
critic (``MultiAgentMLP``, ``centralized=True``) train with TorchRL's ``MAPPOLoss`` on batches from its
``Collector``, which resets finished arenas through ``"_reset"``.

    pip install "swarm-relay[rl-libs]"
    python examples/torchrl_mappo.py [--arenas 4] [--robots 10] [--frames 4000] [--frames-per-batch 400]
"""

from __future__ import annotations

import argparse
import warnings
from typing import Any

import torch
from tensordict.nn import TensorDictModule
from tensordict.nn.distributions import NormalParamExtractor
from torch import nn

with warnings.catch_warnings():  # torchrl 0.15 warns about its own deprecated classes on import
    warnings.simplefilter("ignore", DeprecationWarning)
    from torchrl.collectors import Collector
    from torchrl.envs.utils import check_env_specs
    from torchrl.modules import MultiAgentMLP, ProbabilisticActor, TanhNormal
    from torchrl.objectives import MAPPOLoss

from swarm_relay_env import adapters, swarm_relay_v0


def make_env(arenas: int, robots: int, max_cycles: int):
    return adapters.as_torchrl_env(swarm_relay_v0.vector_env(num_envs=arenas, n_robots=robots, max_cycles=max_cycles))


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--arenas", type=int, default=4, help="B: arenas of the batched env")
    ap.add_argument("--robots", type=int, default=10)
    ap.add_argument("--max-cycles", type=int, default=500)
    ap.add_argument("--frames", type=int, default=4000, help="total env steps (each moves every arena)")
    ap.add_argument("--frames-per-batch", type=int, default=400)
    ap.add_argument("--epochs", type=int, default=4)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)

    torch.manual_seed(args.seed)  # a script may seed torch's global RNG (network init); library code never does
    env = make_env(args.arenas, args.robots, args.max_cycles)
    env.set_seed(args.seed)
    check_env_specs(env)
    n, obs_dim = args.robots, env.full_observation_spec["thymio", "observation"].shape[-1]
    actor_net = nn.Sequential(
        MultiAgentMLP(n_agent_inputs=obs_dim, n_agent_outputs=4, n_agents=n, centralized=False, share_params=True,
                      depth=2, num_cells=64, activation_class=nn.Tanh),
        NormalParamExtractor(),
    )
    actor = ProbabilisticActor(
        TensorDictModule(actor_net, in_keys=[("thymio", "observation")], out_keys=[("thymio", "loc"),
                                                                                   ("thymio", "scale")]),
        in_keys=[("thymio", "loc"), ("thymio", "scale")], out_keys=[("thymio", "action")],
        spec=env.full_action_spec["thymio", "action"], distribution_class=TanhNormal,
        distribution_kwargs={"low": -1.0, "high": 1.0}, return_log_prob=True,
    )
    critic = TensorDictModule(
        MultiAgentMLP(n_agent_inputs=obs_dim, n_agent_outputs=1, n_agents=n, centralized=True, share_params=True,
                      depth=2, num_cells=64, activation_class=nn.Tanh),
        in_keys=[("thymio", "observation")], out_keys=[("thymio", "state_value")],
    )
    loss = MAPPOLoss(actor, critic, entropy_coeff=0.001)
    loss.set_keys(action=("thymio", "action"), value=("thymio", "state_value"), reward=("thymio", "reward"),
                  done=("thymio", "done"), terminated=("thymio", "terminated"),
                  sample_log_prob=("thymio", "action_log_prob"))
    loss.make_value_estimator(gamma=0.99, lmbda=0.95)
    optim = torch.optim.Adam(loss.parameters(), lr=3e-4)
    collector = Collector(env, actor, frames_per_batch=args.frames_per_batch, total_frames=args.frames,
                          auto_register_policy_transforms=False)
    updates, frames, rewards = 0, 0, []
    for batch in collector:  # batch: [B, T] arena-steps, the group [B, T, N]
        with torch.no_grad():
            loss.value_estimator(batch, params=loss.critic_network_params, target_params=loss.target_critic_network_params)
        flat = batch.reshape(-1)
        for _ in range(args.epochs):
            out = loss(flat)
            total = out["loss_objective"] + out["loss_critic"] + out["loss_entropy"]
            optim.zero_grad()
            total.backward()
            nn.utils.clip_grad_norm_(loss.parameters(), 0.5)
            optim.step()
            updates += 1
        collector.update_policy_weights_()
        frames += batch.numel()
        rewards.append(float(batch["next", "thymio", "reward"].mean()))
    collector.shutdown()
    env.close()
    result = {"updates": updates, "frames": frames, "batch_shape": tuple(batch.batch_size),
              "group_shape": tuple(batch["thymio"].batch_size), "mean_reward": rewards}
    print(result)
    return result


if __name__ == "__main__":
    main()
