"""Random walk, the paper's simplest baseline (docs/task.md §4).

Every ``pick_interval_steps`` (100 steps = 10 s) each robot draws one of four wheel-speed pairs, as factors of the
maximum wheel speed (0.2 m/s), and drives it until its next draw:

=========  ===============  ==========================
direction  (left, right)    motion
=========  ===============  ==========================
forward    (1, 1)           straight ahead, 0.2 m/s
backward   (-1, -1)         straight back, 0.2 m/s
left       (0.5, 1)         arc to the left (CCW)
right      (1, 0.5)         arc to the right (CW)
=========  ===============  ==========================

Picks happen at the robot's own steps 0, 100, 200, ... (a robot counts the steps it has acted; all robots start
together, so their picks coincide, as in the reference). A robot stops (wheels 0) on full connection: when it holds
both a home route and a sink route, i.e. it relays Home to Sink.

Two implementations with identical actions for the same seed:

* :class:`RandomWalk`: the swarm controller the CLI and sweeps use. Robot state lives in arrays indexed by robot
  (one direction, one generator per robot), and each robot's action depends only on its own row and its own
  ``infos`` entry, so it is decentralised while costing a few microseconds per step for the whole swarm.
* :class:`RandomWalkRobot`: the same logic as a per-robot :class:`~baselines.base.RobotController` (run it with
  :class:`~baselines.base.PerRobot`), for composition into other controllers and for on-robot code.

As a fixed policy over the ParallelEnv::

    policy = RandomWalk()
    obs, infos = env.reset(seed=3)
    policy.reset(env.agents, 3, env.config)
    while env.agents:
        obs, rew, term, trunc, infos = env.step(policy(obs, infos))
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from swarm_relay_env import FLAG_NAMES

from .base import Action, RobotController, SwarmController, robot_seed_sequences

__all__ = ["DIRECTIONS", "DIRECTION_NAMES", "PICK_INTERVAL_STEPS", "RandomWalk", "RandomWalkRobot",
           "has_full_connection"]

#: The four wheel-speed pairs (left, right) as fractions of the maximum wheel speed. docs/task.md §4.
DIRECTIONS: NDArray[np.float32] = np.array([[1.0, 1.0], [-1.0, -1.0], [0.5, 1.0], [1.0, 0.5]], dtype=np.float32)
DIRECTION_NAMES: tuple[str, ...] = ("forward", "backward", "left", "right")
#: Steps between two direction picks (10 s at dt = 0.1 s). docs/task.md §4.
PICK_INTERVAL_STEPS = 100
# rows of env.step_arrays' flags (swarm_relay_env.FLAG_NAMES)
_ON_HOME, _ON_SINK, _OPTIMAL = (FLAG_NAMES.index(f) for f in (
    "on_longest_home_route", "on_longest_sink_route", "in_optimal_range"))
_HAS_HOME, _HAS_SINK = FLAG_NAMES.index("has_home_route"), FLAG_NAMES.index("has_sink_route")


def has_full_connection(info: Mapping[str, Any]) -> bool:
    """True when this robot holds both a home and a sink route (it relays Home to Sink): its own radio knowledge."""
    return bool(info["home_route"]) and bool(info["sink_route"])


def _check_interval(pick_interval_steps: int) -> int:
    if isinstance(pick_interval_steps, bool) or not isinstance(pick_interval_steps, (int, np.integer)):
        raise TypeError(f"pick_interval_steps must be an int, got {type(pick_interval_steps).__name__}")
    if pick_interval_steps < 1:
        raise ValueError(f"pick_interval_steps must be >= 1, got {pick_interval_steps}")
    return int(pick_interval_steps)


class RandomWalk(SwarmController):
    """Random walk for the whole swarm, one independent walker per robot (vectorised over robots).

    Args:
        pick_interval_steps: steps between two direction picks (default 100 = 10 s).
        stop_on_connection: stop a robot that holds both routes (default True, as the reference).
    """

    name = "random-walk"

    def __init__(self, *, pick_interval_steps: int = PICK_INTERVAL_STEPS, stop_on_connection: bool = True) -> None:
        self.pick_interval_steps = _check_interval(pick_interval_steps)
        self.stop_on_connection = bool(stop_on_connection)
        self._agents: list[str] = []
        self._index: dict[str, int] = {}
        self._rngs: list[np.random.Generator] = []
        self._direction = np.zeros(0, dtype=np.int64)
        self._steps = np.zeros(0, dtype=np.int64)
        self._stopped_steps = 0

    # ------------------------------------------------------------------ protocol
    def reset(self, agents: Sequence[str], seed: int | None, env_config: Any = None) -> None:
        self._agents = list(agents)
        self._index = {a: i for i, a in enumerate(self._agents)}
        n = len(self._agents)
        self._rngs = [np.random.default_rng(ss) for ss in robot_seed_sequences(seed, n)]
        self._direction = np.zeros(n, dtype=np.int64)
        self._steps = np.zeros(n, dtype=np.int64)
        self._stopped_steps = 0

    def act(self, observations: Mapping[str, NDArray[np.float32]], infos: Mapping[str, dict]) -> dict[str, Action]:
        agents = self._agents_of(observations)
        stop = self.stop_on_connection
        hold = [stop and bool(i["home_route"]) and bool(i["sink_route"]) for i in map(infos.__getitem__, agents)]
        return self._finish(agents, hold)

    #: :meth:`act_arrays` drives every robot from ``env.step_arrays``' flags (the same actions as :meth:`act`)
    supports_arrays = True

    def act_arrays(
        self, observations: NDArray[np.float32], flags: NDArray[np.bool_], inboxes: list[list[tuple[int, Any]]] | None
    ) -> NDArray[np.float32]:
        """:meth:`act` for every robot from the arrays of ``env.step_arrays``; returns ``(N, 2)`` float32."""
        n = len(self._agents)
        if not self._index:
            raise RuntimeError(f"{type(self).__name__}.act_arrays needs reset(agents, seed, env_config) first")
        if np.shape(flags) != (len(FLAG_NAMES), n):
            raise ValueError(f"flags must have shape ({len(FLAG_NAMES)}, {n}) (env.step_arrays' flags), "
                             f"got {np.shape(flags)}")
        # the rows are masks: an int array would index robots by number instead (stopping the wrong robots)
        if not isinstance(flags, np.ndarray) or flags.dtype != np.bool_:
            raise TypeError(f"flags must be a bool array (env.step_arrays' flags), got "
                            f"{getattr(flags, 'dtype', type(flags).__name__)}")
        return self._walk(self._hold_rows(flags))

    def _hold_rows(self, flags: NDArray[np.bool_]) -> NDArray[np.bool_]:
        """Robots that stand still this step: those relaying Home to Sink (both routes), if ``stop_on_connection``."""
        if not self.stop_on_connection:
            return np.zeros(flags.shape[1], dtype=np.bool_)
        return flags[_HAS_HOME] & flags[_HAS_SINK]

    def summary(self) -> dict[str, Any]:
        return {"stopped_robot_steps": int(self._stopped_steps)}

    # ------------------------------------------------------------------ pieces shared with HomeRoute
    def _agents_of(self, observations: Mapping[str, Any]) -> list[str]:
        """The live agents, in the order of ``observations``; starts an episode if reset() was never called."""
        if not self._index and observations:  # used as a bare policy without reset(): start a fresh episode
            self.reset(list(observations), None)
        return list(observations)

    def _finish(self, agents: list[str], hold: list[bool]) -> dict[str, Action]:
        """Advance the walkers of ``agents`` one step; robots flagged in ``hold`` stand still this step."""
        if agents == self._agents:  # the usual case: every robot, in reset() order
            return dict(zip(agents, self._walk(np.array(hold, dtype=np.bool_))))
        k = self.pick_interval_steps
        steps, direction, rngs = self._steps, self._direction, self._rngs
        try:
            idx = np.fromiter((self._index[a] for a in agents), dtype=np.int64, count=len(agents))
        except KeyError as exc:
            raise KeyError(f"agent {exc.args[0]!r} was not in the agents given to reset()") from None
        for i in idx[steps[idx] % k == 0].tolist():
            direction[i] = rngs[i].integers(len(DIRECTIONS))
        steps[idx] += 1
        acts = DIRECTIONS[direction[idx]]
        if any(hold):
            mask = np.array(hold, dtype=np.bool_)
            acts[mask] = 0.0
            self._stopped_steps += int(mask.sum())
        return dict(zip(agents, acts))

    def _walk(self, hold: NDArray[np.bool_]) -> NDArray[np.float32]:
        """Advance every robot's walker one step (reset() order); robots flagged in ``hold`` stand still."""
        k = self.pick_interval_steps
        steps, direction, rngs = self._steps, self._direction, self._rngs
        for i in np.flatnonzero(steps % k == 0).tolist():
            direction[i] = rngs[i].integers(len(DIRECTIONS))
        steps += 1
        acts = DIRECTIONS[direction]  # a fresh array: callers may keep the returned rows
        n_hold = int(np.count_nonzero(hold))
        if n_hold:
            acts[hold] = 0.0
            self._stopped_steps += n_hold
        return acts


class RandomWalkRobot(RobotController):
    """The random walk of one robot (see the module docstring); same actions as :class:`RandomWalk`."""

    def __init__(self, *, pick_interval_steps: int = PICK_INTERVAL_STEPS, stop_on_connection: bool = True) -> None:
        self.pick_interval_steps = _check_interval(pick_interval_steps)
        self.stop_on_connection = bool(stop_on_connection)
        self.robot_index = -1
        self._rng: np.random.Generator | None = None
        self._direction = 0
        self._steps = 0

    def reset(self, robot_index: int, rng: np.random.Generator, env_config: Any = None) -> None:
        self.robot_index = robot_index
        self._rng = rng
        self._direction = 0
        self._steps = 0

    def walk(self) -> Action:
        """Advance the walker one step and return its wheel fractions (also while the robot stands still)."""
        if self._rng is None:
            raise RuntimeError("RandomWalkRobot.reset() must be called before act()")
        if self._steps % self.pick_interval_steps == 0:
            self._direction = int(self._rng.integers(len(DIRECTIONS)))
        self._steps += 1
        return DIRECTIONS[self._direction].copy()

    def act(self, observation: NDArray[np.float32], info: dict) -> Action:
        action = self.walk()
        if self.stop_on_connection and has_full_connection(info):
            action[:] = 0.0
        return action
