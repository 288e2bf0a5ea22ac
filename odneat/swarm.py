"""All robots of a group at once: :class:`OdneatSwarm`.

The swarm owns one :class:`~odneat.learner.OdneatLearner` per robot, each with its own generator spawned from
``np.random.SeedSequence(seed)``. Their per-cycle state lives in rows of shared arrays, so one
:meth:`~OdneatSwarm.act_all` evaluates every network in one numba call and one kernel call does every robot's
per-cycle bookkeeping in :meth:`~OdneatSwarm.end_step_all`; per-robot Python runs only on events (received
genomes, broadcast cycles, replacements). Driving the learners one by one with the same inputs, energies and
inboxes gives bit-identical results.
"""

from __future__ import annotations

import numbers
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from odneat.channel import GenomeMessage
from odneat.config import OdneatConfig
from odneat.genome import Genome
from odneat.learner import OdneatLearner, _apply_energy, tick_rows
from odneat.network import NetworkBank, as_inputs

__all__ = ["OdneatSwarm", "SwarmState", "check_robot_ids", "spawn_generators"]


def spawn_generators(n: int, seed: int | np.random.SeedSequence) -> list[np.random.Generator]:
    """``n`` independent generators spawned from ``SeedSequence(seed)`` (the swarm's robots use these)."""
    if isinstance(seed, np.random.SeedSequence):
        ss = seed
    elif isinstance(seed, numbers.Integral) and not isinstance(seed, bool):
        ss = np.random.SeedSequence(int(seed))
    else:
        raise TypeError(f"seed must be an int or a numpy.random.SeedSequence, got {seed!r}")
    return [np.random.default_rng(child) for child in ss.spawn(n)]


def check_robot_ids(n_robots: int, robot_ids: Sequence[int] | None) -> list[int]:
    """``robot_ids`` (default ``0 .. n_robots - 1``) as a list, after checking ``n_robots`` and that they are distinct."""
    if isinstance(n_robots, bool) or not isinstance(n_robots, numbers.Integral) or n_robots < 1:
        raise ValueError(f"n_robots must be an int >= 1, got {n_robots!r}")
    ids = list(range(n_robots)) if robot_ids is None else list(robot_ids)
    if len(ids) != n_robots or len(set(ids)) != n_robots:
        raise ValueError(f"robot_ids must be {n_robots} distinct ints, got {robot_ids!r}")
    return ids


class SwarmState:
    """What :class:`OdneatSwarm` and :class:`~odneat.compiled.CompiledSwarm` share: the robots' energies, ages and
    cycles as arrays, one network bank, and the API on them."""

    def _init_state(self, n_robots: int, n_inputs: int, n_outputs: int, config: OdneatConfig,
                    robot_ids: list[int]) -> None:
        self.config = config
        self.robot_ids = robot_ids
        self.n_robots = n_robots
        self.n_inputs = n_inputs
        self.n_outputs = n_outputs
        self._energy = np.zeros(n_robots, dtype=np.float64)
        self._age = np.zeros(n_robots, dtype=np.int64)
        self._cycle = np.zeros(n_robots, dtype=np.int64)
        self._flags = np.zeros(n_robots, dtype=np.int64)
        self._bank = NetworkBank(n_robots, n_inputs, n_outputs, config.activation_slope)
        self._all_delta = np.ones(n_robots, dtype=np.bool_)
        self._no_delta = np.zeros(n_robots, dtype=np.bool_)

    def act_all(self, inputs: ArrayLike) -> NDArray[np.float64]:
        """Step every robot's network once; ``inputs`` has shape ``(n_robots, n_inputs)``, the result
        ``(n_robots, n_outputs)`` (float64 in [0, 1])."""
        return self._bank.forward(as_inputs(inputs, self.n_robots, self.n_inputs), 0)

    def update_energies(self, values: ArrayLike, *, is_delta: bool | ArrayLike = False) -> None:
        """Set (or, where ``is_delta``, add) every robot's energy, clamped to [e_min, e_max]."""
        v = np.ascontiguousarray(values, dtype=np.float64)
        if v.shape != (self.n_robots,):
            raise ValueError(f"energy values must have shape ({self.n_robots},), got {np.shape(values)}")
        if isinstance(is_delta, (bool, np.bool_)):
            mask = self._all_delta if is_delta else self._no_delta
        else:
            mask = np.ascontiguousarray(is_delta, dtype=np.bool_)
            if mask.shape != (self.n_robots,):
                raise ValueError(
                    f"is_delta must be a bool or have shape ({self.n_robots},), got {np.shape(is_delta)}"
                )
        bad = _apply_energy(self._energy, v, mask, self.config.e_min, self.config.e_max)
        if bad >= 0:
            raise ValueError(f"energy value of robot {bad} is NaN")

    def _check_inboxes(self, inboxes: Sequence[Any]) -> None:
        if len(inboxes) != self.n_robots:
            raise ValueError(f"inboxes must have one entry per robot ({self.n_robots}), got {len(inboxes)}")

    def _check_received(self, messages: Sequence[Any], received: Any) -> NDArray[np.bool_]:
        rec = np.asarray(received)
        if rec.dtype != np.bool_ or rec.shape != (len(messages), self.n_robots):
            raise ValueError(f"received must be a bool array of shape ({len(messages)}, {self.n_robots}) "
                             f"(messages x robots), got {rec.dtype} {rec.shape}")
        for msg in messages:
            if not isinstance(msg, GenomeMessage):
                raise TypeError(f"messages must be GenomeMessage, got {type(msg).__name__}")
        return rec

    def end_step_packed(
        self,
        energy_or_deltas: ArrayLike | None,
        messages: Sequence[GenomeMessage],
        received: ArrayLike,
        *,
        is_delta: bool | ArrayLike = False,
    ) -> list[GenomeMessage | None]:
        """:meth:`end_step_all` with the swarm's inboxes given once: robot i's inbox is every ``messages[k]``
        with ``received[k, i]`` (a ``(len(messages), n_robots)`` bool array), in order of k. The same results
        as passing those lists; a broadcast channel that delivers one message to many robots is cheaper so."""
        rec = self._check_received(messages, received)
        boxes = [[messages[k] for k in np.flatnonzero(rec[:, i]).tolist()] for i in range(self.n_robots)]
        return self.end_step_all(energy_or_deltas, boxes, is_delta=is_delta)

    @property
    def energies(self) -> NDArray[np.float64]:
        """Every robot's energy (a copy)."""
        return self._energy.copy()

    @property
    def ages(self) -> NDArray[np.int64]:
        """Every robot's controller age in cycles (a copy)."""
        return self._age.copy()


class OdneatSwarm(SwarmState):
    """One odNEAT learner per robot, stepped together.

    Args:
        n_robots: number of robots; robot ``i`` has robot id ``robot_ids[i]`` (default ``i``).
        n_inputs, n_outputs: network sizes (the same for every robot).
        config: the parameters (shared).
        seed: an int or a SeedSequence; robot ``i`` uses ``SeedSequence(seed).spawn(n_robots)[i]``.
        robot_ids: optional distinct robot ids.
    """

    def __init__(
        self,
        n_robots: int,
        n_inputs: int,
        n_outputs: int,
        config: OdneatConfig,
        seed: int | np.random.SeedSequence,
        *,
        robot_ids: Sequence[int] | None = None,
    ) -> None:
        ids = check_robot_ids(n_robots, robot_ids)
        rngs = spawn_generators(n_robots, seed)
        self.learners: tuple[OdneatLearner, ...] = tuple(
            OdneatLearner(rid, n_inputs, n_outputs, config, rng) for rid, rng in zip(ids, rngs)
        )
        self._init_state(n_robots, n_inputs, n_outputs, config, ids)
        self._fit = np.zeros(n_robots, dtype=np.float64)
        self._n = np.zeros(n_robots, dtype=np.int64)
        for row, learner in enumerate(self.learners):
            learner._bind(self, row)
        self._tick_args = self.learners[0]._tick_args

    def __setstate__(self, state: dict[str, Any]) -> None:
        # pickling copies numpy views apart: re-point every learner's hot state at the swarm's rows
        self.__dict__.update(state)
        for row, learner in enumerate(self.learners):
            for name in ("_energy", "_age", "_fit", "_n", "_cycle", "_flags"):
                setattr(learner, name, getattr(self, name)[row : row + 1])
            learner._bank, learner._row, learner._swarm = self._bank, row, self

    def end_step_all(
        self,
        energy_or_deltas: ArrayLike | None = None,
        inboxes: Sequence[Sequence[GenomeMessage] | None] | None = None,
        *,
        is_delta: bool | ArrayLike = False,
    ) -> list[GenomeMessage | None]:
        """Apply the energies, then :meth:`OdneatLearner.end_step` for every robot.

        Args:
            energy_or_deltas: ``(n_robots,)`` new energies, or additions where ``is_delta`` (a bool for all
                robots or an ``(n_robots,)`` mask); ``None`` leaves the energies unchanged.
            inboxes: per robot, the messages received since the last cycle (``None`` or empty: none).
        Returns:
            per robot, the message it broadcasts this cycle or ``None``.
        """
        if energy_or_deltas is not None:
            self.update_energies(energy_or_deltas, is_delta=is_delta)
        learners = self.learners
        if inboxes is not None:
            self._check_inboxes(inboxes)
            for learner, box in zip(learners, inboxes):
                if box:
                    learner._receive(box)
        out: list[GenomeMessage | None] = [None] * self.n_robots
        if tick_rows(self._energy, self._age, self._cycle, self._flags, self._fit, self._n, self._tick_args):
            flags = self._flags
            for i in np.flatnonzero(flags).tolist():
                out[i] = learners[i]._after_tick(int(flags[i]))
        return out

    @property
    def fitnesses(self) -> NDArray[np.float64]:
        """Every robot's active-genome fitness (a copy)."""
        return self._fit.copy()

    def active_genome(self, robot: int) -> Genome:
        """The genome now driving robot ``robot`` (row index)."""
        return self.learners[robot].active_genome

    def population_genomes(self, robot: int) -> list[Genome]:
        """Robot ``robot``'s population: the genomes of its species (creation order), members in insertion order."""
        return [ind.genome for ind in self.learners[robot].population]

    def stats(self) -> list[dict[str, Any]]:
        """:attr:`OdneatLearner.stats` of every robot."""
        return [learner.stats for learner in self.learners]
