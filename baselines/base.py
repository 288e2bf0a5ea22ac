"""The one small protocol every controller implements, and the registry that makes a controller one line.

A controller acts for the whole swarm but must be *decentralised*: robot i's action may depend only on robot i's
own observation, its own ``infos`` entry (neighbours, routes, inbox: what its radio told it) and its own internal
state. Controllers never read ``env.poses``, ``env.network`` or ``env.state()``; the evaluation loop hands them
only ``observations`` and ``infos`` (or, to a controller with ``supports_arrays``, the same per-robot facts as the
arrays of ``env.step_arrays``: observations, flags, inboxes).

* :class:`SwarmController`: the protocol (``reset``, ``act``, ``outgoing``, ``on_episode_end``, ``summary``);
  calling it is ``policy(observations, infos) -> actions``, so RL users can evaluate against it directly.
* :class:`RobotController` + :class:`PerRobot`: write the per-robot logic once; ``PerRobot`` runs one instance per
  robot with its own generator spawned from the episode seed.
The registry (:func:`~baselines.controllers.register_controller`, :func:`~baselines.controllers.make_controller`)
is in :mod:`baselines.controllers`.
"""

from __future__ import annotations

import abc
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "PerRobot",
    "RobotController",
    "SwarmController",
    "robot_seed_sequences",
]

Action = NDArray[np.float32]


class SwarmController(abc.ABC):
    """Acts for every live robot from what each robot could know."""

    name: str = "controller"
    #: True if the controller reads ``infos[agent]['inbox']`` / emits messages (the env channel).
    uses_channel: bool = False
    #: True if the controller implements :meth:`act_arrays`; :func:`baselines.evaluate.run_episode` then drives
    #: the env through ``env.step_arrays`` (no per-agent dicts; the same episode, bit for bit).
    supports_arrays: bool = False

    @abc.abstractmethod
    def reset(self, agents: Sequence[str], seed: int | None, env_config: Any) -> None:
        """Start an episode. ``env_config`` is the scenario (robot specs, ranges), never the world state."""

    @abc.abstractmethod
    def act(self, observations: Mapping[str, NDArray[np.float32]], infos: Mapping[str, dict]) -> dict[str, Action]:
        """Actions for every agent in ``observations`` (wheel fractions in [-1, 1])."""

    def act_arrays(
        self, observations: NDArray[np.float32], flags: NDArray[np.bool_], inboxes: list[list[tuple[int, Any]]] | None
    ) -> NDArray[np.floating]:
        """Optional batched form of :meth:`act` for every robot at once (set :attr:`supports_arrays`).

        ``observations`` ``(N, obs_dim)``, ``flags`` ``(6, N)`` (rows ``swarm_relay_env.FLAG_NAMES``) and
        ``inboxes`` (robot i's inbox at index i, or None) are what ``env.step_arrays`` returns; the result is an
        ``(N, 2)`` array of wheel fractions. Row i may depend only on row / column / entry i (decentralised), and
        must equal what :meth:`act` returns for robot i from the same inputs.
        """
        raise NotImplementedError(f"{type(self).__name__} has no act_arrays: use act(observations, infos)")

    def outgoing(self) -> dict[str, Any]:
        """Messages to broadcast after the last ``act``: {agent: payload}. Default: none."""
        return {}

    def on_episode_end(self) -> None:
        """Called once after the episode's last step (e.g. odNEAT writes its final networks). Default: nothing."""

    def summary(self) -> dict[str, Any]:
        """Controller-specific numbers for the run summary (e.g. odNEAT's genomes exchanged)."""
        return {}

    def __call__(self, observations: Mapping[str, NDArray[np.float32]], infos: Mapping[str, dict]) -> dict[str, Action]:
        return self.act(observations, infos)

    def compile_kernels(self) -> bool:
        """Compile (or load from numba's disk cache) the compiled kernels of this controller's own, without an env:
        an episode on made-up inputs, enough steps to reach every kernel a real episode runs. Returns False when
        the controller has none (the default); the controller must be :meth:`reset` again before real use.

        The cold-start warm-up (:mod:`swarm_relay.warmup`) runs this in a process of its own while another one
        compiles the env's kernels, so it must call no kernel of the env's (nor of another controller's): only
        the controller's own.
        """
        return False


class RobotController(abc.ABC):
    """Per-robot logic; one instance per robot, each with its own generator."""

    @abc.abstractmethod
    def reset(self, robot_index: int, rng: np.random.Generator, env_config: Any) -> None: ...

    @abc.abstractmethod
    def act(self, observation: NDArray[np.float32], info: dict) -> Action: ...


#: Spawn-key prefix of controller streams. The env spawns its own streams from ``SeedSequence(seed)`` (spawn keys
#: (0,), (1,), ...); a controller spawning from the same sequence would get the *same* streams (robot 0's walk would
#: replay the placement draws), so controller streams live under a distinct key.
CONTROLLER_SPAWN_KEY = 0x0C7A11E5


def robot_seed_sequences(seed: int | None, n: int) -> list[np.random.SeedSequence]:
    """One independent seed sequence per robot for a controller, derived from the episode ``seed``.

    Independent of the env's own streams for the same seed; ``seed=None`` draws fresh OS entropy.
    """
    root = np.random.SeedSequence(seed, spawn_key=(CONTROLLER_SPAWN_KEY,))
    return root.spawn(n)


class PerRobot(SwarmController):
    """A swarm of independent :class:`RobotController` instances (generators spawned from the episode seed)."""

    def __init__(self, factory: Callable[[], RobotController], name: str) -> None:
        self._factory = factory
        self.name = name
        self.robots: dict[str, RobotController] = {}

    def reset(self, agents: Sequence[str], seed: int | None, env_config: Any) -> None:
        children = robot_seed_sequences(seed, len(agents))
        self.robots = {}
        for i, (agent, ss) in enumerate(zip(agents, children)):
            robot = self._factory()
            robot.reset(i, np.random.default_rng(ss), env_config)
            self.robots[agent] = robot

    def act(self, observations: Mapping[str, NDArray[np.float32]], infos: Mapping[str, dict]) -> dict[str, Action]:
        robots = self.robots
        return {a: robots[a].act(o, infos[a]) for a, o in observations.items()}
