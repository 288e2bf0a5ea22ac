"""Reward for RL users (the paper has none; the heuristic and odNEAT controllers ignore it).

For robot i at step t (weights from :class:`~swarm_relay_env.config.RelayConfig`):

    r_i = reward_success * [Home and Sink became connected at step t for the first time]
        + reward_shaping * (gamma * phi_t - phi_{t-1})
        - reward_collision * [robot i ended step t touching a wall or another robot]
        - reward_time

* ``phi`` is the **connectivity progress** potential in [0, 1]: with D the Home-Sink distance, R the communication
  range and c the smallest distance to Sink among Home and the robots connected to Home through the graph,
  ``phi = clip(1 - (c - R) / (D - R), 0, 1)``. It is 0 while Home's component gets no closer to Sink than Home
  itself and 1 exactly when the graph connects Home and Sink. Being potential-based (Ng, Harada, Russell 1999),
  the shaping term does not change which policies are optimal for discount ``gamma``. ``phi`` before the first
  step is the value at reset.
* The first three terms are team terms (equal for every robot); the collision and time terms are per robot.
* Defaults: success 10, shaping 1, collision 0.01, time 0, gamma 1.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from .config import RelayConfig

__all__ = ["reward_pair", "step_rewards", "team_reward"]


def team_reward(cfg: RelayConfig, phi_prev: float, phi: float, first_connection: bool) -> float:
    """The part of the reward shared by every robot."""
    r = cfg.reward_shaping * (cfg.reward_shaping_gamma * phi - phi_prev)
    if first_connection:
        r += cfg.reward_success
    return float(r - cfg.reward_time)


def reward_pair(cfg: RelayConfig, phi_prev: float, phi: float, first_connection: bool) -> tuple[float, float]:
    """The two values a robot's reward can take this step: (not in contact, in contact)."""
    team = team_reward(cfg, phi_prev, phi, first_connection)
    return team, float(team - cfg.reward_collision)


def step_rewards(
    cfg: RelayConfig, phi_prev: float, phi: float, first_connection: bool, collided: NDArray[np.bool_]
) -> NDArray[np.float64]:
    """Per-robot rewards (N,) for one step."""
    free, hit = reward_pair(cfg, phi_prev, phi, first_connection)
    return np.where(collided, hit, free)
