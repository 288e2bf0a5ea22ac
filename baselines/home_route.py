"""Pre-programmed "longest home route" controller, the paper's hand-written baseline (docs/task.md §4).

Each step, each robot decides from its own radio knowledge (its ``infos`` entry):

1. on the longest home route **and** on the longest sink route: stand still (it is part of the relay);
2. else on the longest home route **and** in optimal range (no neighbour on that route within 0.7 m): stop
   (it extends the chain at a useful spacing);
3. else: random walk exactly as :mod:`baselines.random_walk` (a new direction every 100 steps, the four direction
   factors, stop on full connection).

The random-walk clock keeps running while a robot stands still, so a robot that leaves the route resumes the
direction of its walker's current 100-step period (its picks stay at steps 0, 100, 200, ...). The flags come
from ``infos[agent]``: ``on_longest_home_route``, ``on_longest_sink_route``, ``in_optimal_range`` (what the env's
radio model tells that robot; see :mod:`swarm_relay_env.comms` for how routes propagate).

:class:`HomeRoute` is the vectorised swarm controller; :class:`HomeRouteRobot` the same logic for one robot.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .base import Action
from .random_walk import _ON_HOME, _ON_SINK, _OPTIMAL, PICK_INTERVAL_STEPS, RandomWalk, RandomWalkRobot

__all__ = ["HomeRoute", "HomeRouteRobot", "holds_position"]


def holds_position(info: Mapping[str, Any]) -> bool:
    """Rules 1 and 2: the robot is on the longest home route and either on the longest sink route or in optimal
    range."""
    return bool(info["on_longest_home_route"]) and bool(info["on_longest_sink_route"] or info["in_optimal_range"])


class HomeRoute(RandomWalk):
    """The pre-programmed "longest home route" controller for the whole swarm (vectorised over robots).

    Args:
        pick_interval_steps: steps between two random-walk direction picks (default 100 = 10 s).
        stop_on_connection: the random walk's stop rule (default True).
    """

    name = "home-route"

    def __init__(self, *, pick_interval_steps: int = PICK_INTERVAL_STEPS, stop_on_connection: bool = True) -> None:
        super().__init__(pick_interval_steps=pick_interval_steps, stop_on_connection=stop_on_connection)
        self._holding_steps = 0

    def reset(self, agents, seed, env_config=None) -> None:  # type: ignore[override]
        super().reset(agents, seed, env_config)
        self._holding_steps = 0

    def act(self, observations: Mapping[str, NDArray[np.float32]], infos: Mapping[str, dict]) -> dict[str, Action]:
        agents = self._agents_of(observations)
        stop = self.stop_on_connection
        hold = []
        holding = 0
        for i in map(infos.__getitem__, agents):  # rules 1 and 2 (holds_position), then the walk's stop rule
            h = bool(i["on_longest_home_route"]) and bool(i["on_longest_sink_route"] or i["in_optimal_range"])
            holding += h
            hold.append(h or (stop and bool(i["home_route"]) and bool(i["sink_route"])))
        self._holding_steps += holding
        return self._finish(agents, hold)

    def _hold_rows(self, flags: NDArray[np.bool_]) -> NDArray[np.bool_]:
        """Rules 1 and 2 from the flags rows, then the walk's stop rule (as :meth:`act`)."""
        h = flags[_ON_HOME] & (flags[_ON_SINK] | flags[_OPTIMAL])
        self._holding_steps += int(np.count_nonzero(h))
        return h | super()._hold_rows(flags)

    def summary(self) -> dict[str, Any]:
        return {**super().summary(), "holding_robot_steps": int(self._holding_steps)}


class HomeRouteRobot(RandomWalkRobot):
    """The pre-programmed controller of one robot; same actions as :class:`HomeRoute`."""

    def act(self, observation: NDArray[np.float32], info: dict) -> Action:
        action = super().act(observation, info)  # advances the walker's clock in every case
        if holds_position(info):
            action[:] = 0.0
        return action
