"""Wall chain: a hand-written local controller that builds the relay along the arena's walls (ours, not the paper's).

Home and Sink sit in opposite corners, so the walls give two paths from Home to Sink: along the bottom wall and up
the right one, or up the left wall and along the top; either is 7-8 m long, which 7-8 robots 1 m apart span. Every
robot follows the wall it finds with the wall on its right (counter-clockwise round the arena: east along the
bottom wall, north along the right wall, so every robot takes the same path) and stops where the paper's heuristic
stops (docs/task.md §4): when it is on the longest home route and no robot of that route is within 0.7 m, or when
it relays Home to Sink. A robot that bumps into something its IR does not show (another robot: in the paper's
configuration the IR sees walls only) veers left for one decision to pass it.

Per decision (held for ``action_repeat`` env steps), from the robot's own observation (mode ``"ir+comm"``) and its
``collided`` flag only, in priority order:

===========================================  ==================================================================
condition                                    wheels (left, right), fractions of 0.2 m/s
===========================================  ==================================================================
on longest home route and in optimal range,  (0, 0): hold the position
or full connection
bumped, no IR reading above 0.5              (0.3, 1): veer left round the robot
front IR (17, 0, -17 degrees) above 0.3      (-0.6, 0.6): turn left on the spot
right-side IR above 0.02                     keep it at ``target``: (1 - k e, 1) when too close (e > 0),
                                             (1, 1 + k e) when too far, e = reading - target, clipped
nothing                                      (1, ``curve``): a wide right arc until a wall is found
===========================================  ==================================================================

It is the teacher that the PPO recipe's behaviour cloning starts from (``baselines.ppo``, docs/rl.md); the
learned arm is compared with it there. :func:`wall_chain_actions` is the rule as a function of arrays (the
training code labels its samples with it); :class:`WallChain` is the controller (``--controller wall-chain``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from swarm_relay_env import FLAG_NAMES
from swarm_relay_env.observations import layout_for

from .base import Action, SwarmController

__all__ = ["WallChain", "wall_chain_actions"]

_L = layout_for("ir+comm")
_ON_LONG, _IN_OPT, _FULL = (_L.index(c) for c in ("on_longest_home_route", "in_optimal_range", "full_connection"))
_COLLIDED = FLAG_NAMES.index("collided")


def wall_chain_actions(obs: NDArray[np.float32], collided: NDArray[np.bool_], *, target: float = 0.45,
                       k: float = 2.0, curve: float = 0.9) -> NDArray[np.float32]:
    """The wall chain's wheel fractions ``(M, 2)`` for observations ``obs`` ``(M, 17)`` (mode ``"ir+comm"``) and
    bump flags ``collided`` ``(M,)`` (see the module docstring)."""
    obs = np.asarray(obs, dtype=np.float32)
    if obs.ndim != 2 or obs.shape[1] != _L.size:
        raise ValueError(f"wall chain needs observations of mode 'ir+comm' ({_L.size} columns), got {obs.shape}")
    ir = obs[:, _L.ir]
    front = ir[:, 1:4].max(axis=1)
    right = np.maximum(ir[:, 4], ir[:, 3] * 0.7)
    a = np.empty((obs.shape[0], 2), dtype=np.float32)
    a[:] = (1.0, curve)
    wall = right > 0.02
    turn = np.clip(k * (right - target), -1.0, 1.0)
    a[wall, 0] = 1.0 - np.clip(turn[wall], 0.0, 1.0)
    a[wall, 1] = 1.0 + np.clip(turn[wall], -1.0, 0.0)
    a[front > 0.3] = (-0.6, 0.6)
    a[np.asarray(collided, dtype=np.bool_) & (ir.max(axis=1) < 0.5)] = (0.3, 1.0)
    hold = ((obs[:, _ON_LONG] > 0.5) & (obs[:, _IN_OPT] > 0.5)) | (obs[:, _FULL] > 0.5)
    a[hold] = 0.0
    return a


class WallChain(SwarmController):
    """The wall chain for every robot (see the module docstring); decisions held for ``action_repeat`` steps."""

    name = "wall-chain"
    supports_arrays = True

    def __init__(self, *, action_repeat: int = 4, target: float = 0.45, k: float = 2.0, curve: float = 0.9) -> None:
        if isinstance(action_repeat, bool) or not isinstance(action_repeat, int) or action_repeat < 1:
            raise ValueError(f"action_repeat must be an int >= 1, got {action_repeat!r}")
        for name, v in (("target", target), ("k", k), ("curve", curve)):
            if not isinstance(v, (int, float)) or not np.isfinite(v):
                raise ValueError(f"{name} must be a finite number, got {v!r}")
        self.action_repeat, self.target, self.k, self.curve = action_repeat, float(target), float(k), float(curve)
        self._t = 0
        self._held: NDArray[np.float32] | None = None
        self._held_dict: dict[str, Action] = {}

    def reset(self, agents: Sequence[str], seed: int | None, env_config: Any) -> None:
        mode = getattr(env_config, "observation_mode", "ir+comm")
        if mode != "ir+comm":
            raise ValueError(f"wall chain needs observation_mode='ir+comm', the env has {mode!r}")
        self._t, self._held, self._held_dict = 0, None, {}

    def _rule(self, obs: NDArray[np.float32], collided: NDArray[np.bool_]) -> NDArray[np.float32]:
        return wall_chain_actions(obs, collided, target=self.target, k=self.k, curve=self.curve)

    def act(self, observations: Mapping[str, NDArray[np.float32]], infos: Mapping[str, dict]) -> dict[str, Action]:
        agents = list(observations)
        t, self._t = self._t, self._t + 1
        if t % self.action_repeat and all(a in self._held_dict for a in agents):
            return {a: self._held_dict[a] for a in agents}
        if not agents:
            return {}
        a = self._rule(np.stack([observations[x] for x in agents]),
                       np.array([bool(infos[x]["collided"]) for x in agents]))
        self._held_dict = dict(zip(agents, a))
        return dict(self._held_dict)

    def act_arrays(self, observations: NDArray[np.float32], flags: NDArray[np.bool_],
                   inboxes: list[list[tuple[int, Any]]] | None) -> NDArray[np.float32]:
        t, self._t = self._t, self._t + 1
        if t % self.action_repeat and self._held is not None:
            return self._held.copy()
        self._held = self._rule(observations, np.asarray(flags)[_COLLIDED])
        return self._held.copy()

    def summary(self) -> dict[str, Any]:
        return {"action_repeat": self.action_repeat, "target": self.target, "k": self.k, "curve": self.curve}
