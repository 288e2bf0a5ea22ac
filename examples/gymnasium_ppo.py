"""A CleanRL-style PPO on ``swarm_relay_env.adapters.as_gymnasium_vector``: gymnasium vector code, unchanged.

The adapter is a Gymnasium ``VectorEnv`` of ``B * N`` sub-envs, one per robot of every arena of the batched env
(``swarm_relay_v0.vector_env``), so one shared policy acts for every robot; Gymnasium's own vector wrappers
(``RecordEpisodeStatistics`` here) work on it. The loop is the usual one of CleanRL's ``ppo_continuous_action.py``
(rollout, GAE, clipped surrogate over minibatches), cut to the bone; its next-step autoreset is Gymnasium's.

    pip install "swarm-relay[rl]"
    python examples/gymnasium_ppo.py [--arenas 4] [--robots 10] [--updates 10] [--num-steps 128]
"""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np
import torch
from gymnasium.wrappers.vector import RecordEpisodeStatistics
from torch import nn

from swarm_relay_env import adapters, swarm_relay_v0


class Agent(nn.Module):
    def __init__(self, obs_dim: int) -> None:
        super().__init__()
        self.critic = nn.Sequential(nn.Linear(obs_dim, 64), nn.Tanh(), nn.Linear(64, 1))
        self.mean = nn.Sequential(nn.Linear(obs_dim, 64), nn.Tanh(), nn.Linear(64, 2))
        self.log_std = nn.Parameter(torch.full((2,), -0.5))

    def dist(self, obs: torch.Tensor) -> torch.distributions.Normal:
        return torch.distributions.Normal(self.mean(obs), self.log_std.exp())


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--arenas", type=int, default=4)
    ap.add_argument("--robots", type=int, default=10)
    ap.add_argument("--max-cycles", type=int, default=1000)
    ap.add_argument("--updates", type=int, default=10)
    ap.add_argument("--num-steps", type=int, default=128, help="rollout length per sub-env (robot)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)

    envs = RecordEpisodeStatistics(adapters.as_gymnasium_vector(
        swarm_relay_v0.vector_env(num_envs=args.arenas, n_robots=args.robots, max_cycles=args.max_cycles)))
    torch.manual_seed(args.seed)  # a script may seed torch's global RNG; library code never does
    k, d = envs.num_envs, envs.single_observation_space.shape[0]
    agent = Agent(d)
    opt = torch.optim.Adam(agent.parameters(), lr=3e-4, eps=1e-5)
    T, gamma, lam = args.num_steps, 0.99, 0.95
    obs_b, act_b, logp_b = torch.zeros(T, k, d), torch.zeros(T, k, 2), torch.zeros(T, k)
    rew_b, done_b, val_b = torch.zeros(T, k), torch.zeros(T, k), torch.zeros(T, k)
    obs, _ = envs.reset(seed=args.seed)
    next_obs, next_done = torch.from_numpy(obs), torch.zeros(k)
    episodes: list[float] = []
    for _update in range(args.updates):
        for t in range(T):
            with torch.no_grad():
                dist = agent.dist(next_obs)
                action = dist.sample()
                obs_b[t], act_b[t], logp_b[t] = next_obs, action, dist.log_prob(action).sum(-1)
                val_b[t], done_b[t] = agent.critic(next_obs).squeeze(-1), next_done
            obs, reward, term, trunc, info = envs.step(action.clamp(-1, 1).numpy())
            rew_b[t] = torch.from_numpy(reward.astype(np.float32))
            next_obs, next_done = torch.from_numpy(obs), torch.from_numpy((term | trunc).astype(np.float32))
            if "episode" in info:
                episodes += info["episode"]["r"][info["_episode"]].tolist()
        # GAE. Next-step autoreset: the step after a robot's episode ended only resets it (its action is ignored,
        # reward 0): that step cuts the chain (live = 0 for the last real step) and is left out of the loss.
        with torch.no_grad():
            adv, last = torch.zeros(T, k), torch.zeros(k)
            next_v = agent.critic(next_obs).squeeze(-1)
            for t in reversed(range(T)):
                live = 1.0 - (next_done if t == T - 1 else done_b[t + 1])
                v_next = next_v if t == T - 1 else val_b[t + 1]
                last = rew_b[t] + gamma * v_next * live - val_b[t] + gamma * lam * live * last
                adv[t] = last
            ret = adv + val_b
        b_obs, b_act, b_logp = obs_b.reshape(T * k, d), act_b.reshape(T * k, 2), logp_b.reshape(-1)
        b_adv, b_ret = adv.reshape(-1), ret.reshape(-1)
        real = torch.nonzero(done_b.reshape(-1) == 0).squeeze(-1)  # not a reset step
        for _epoch in range(4):
            for idx in real[torch.randperm(real.numel())].chunk(4):
                dist = agent.dist(b_obs[idx])
                ratio = (dist.log_prob(b_act[idx]).sum(-1) - b_logp[idx]).exp()
                a = (b_adv[idx] - b_adv[idx].mean()) / (b_adv[idx].std() + 1e-8)
                pg = torch.max(-a * ratio, -a * ratio.clamp(0.8, 1.2)).mean()
                v_loss = 0.5 * ((agent.critic(b_obs[idx]).squeeze(-1) - b_ret[idx]) ** 2).mean()
                opt.zero_grad()
                (pg + 0.5 * v_loss - 0.001 * dist.entropy().sum(-1).mean()).backward()
                nn.utils.clip_grad_norm_(agent.parameters(), 0.5)
                opt.step()
    envs.close()
    out = {"updates": args.updates, "robot_steps": args.updates * T * k, "num_envs": k,
           "episodes": len(episodes), "mean_episode_return": float(np.mean(episodes)) if episodes else None}
    print(out)
    return out


if __name__ == "__main__":
    main()
