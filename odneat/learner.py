"""The per-robot online loop of odNEAT (docs/odneat_algorithm.md §11): :class:`OdneatLearner`.

One control cycle, as the caller drives it::

    outputs = learner.act(inputs)             # 1. step the active network (no evolution state changes)
    ...                                       #    the task moves the robot and computes its energy
    learner.update_energy(energy=... | delta=...)   # 2. set or add; clamped to [e_min, e_max]
    msg = learner.end_step(received)          # 3. the evolution step below; deliver msg to robots in range

``end_step`` does, in this order:

a. receive (docs/odneat_algorithm.md §9.2): the genomes received since the last cycle, deduplicated by genome
   id (first copy wins), in arrival order. A genome already in the population (same id) gets one fitness
   sample equal to the sender's energy; with ``topological_equality`` one whose genes equal a member's
   (weights ignored) is dropped; otherwise one close to a tabu entry is rejected and refreshes it; otherwise
   it is inserted with the sender's fitness and sample count (the evicted genome enters the tabu list). The
   active genome is never evicted.
b. tabu timers tick (lazily: entries carry stamps, see :mod:`odneat.tabu`);
c. ``age += 1``; if ``energy <= e_min`` and ``age >= maturation_cycles`` the controller is replaced
   (docs/odneat_algorithm.md §10): parent species by roulette, two binary tournaments, crossover with
   ``p_crossover``, every mutation operator; the child gets a new id ``"<robot>.<k>"``, fitness 0 and sample
   count 0 (unless ``inherit_parent_fitness``), is inserted (protected), installed with
   ``energy = e_default``, ``age = 0`` and fresh activations, and gets one fitness sample of ``e_default``;
d. otherwise, every ``fitness_sample_every`` cycles, the active genome gets one fitness sample of the energy;
e. every ``broadcast_period`` cycles, with probability ``min(1, F_S / sum_F)`` of the active genome's species
   (0 when ``sum_F`` is 0) a :class:`~odneat.channel.GenomeMessage` is returned, else ``None``.

This is §11's cycle (send, receive, act, evaluate, replace) cut at a different point: the message returned by
``end_step`` of cycle ``t`` is §11's send at the start of cycle ``t + 1``, and the genomes passed to
``end_step`` of cycle ``t + 1`` are processed before that cycle's replacement test and fitness sample, as in
§11. During maturation the energy cannot fall below ``e_min`` (the clamp), so a young controller can recover.

A learner is a view onto one robot's row of an :class:`~odneat.swarm.OdneatSwarm`: ``OdneatLearner(...)`` makes
a one-robot swarm of its own, ``OdneatLearner.view(swarm, r)`` shows robot ``r`` of a group. Every step above
is the swarm's kernels (:mod:`odneat.kernels`) on that row, so a learner driven alone and the same robot in a
swarm give the same run bit for bit.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from odneat.channel import GenomeMessage
from odneat.config import OdneatConfig
from odneat.genome import Genome, Individual
from odneat.network import as_inputs
from odneat.population import Population
from odneat.swarm import OdneatSwarm
from odneat.tabu import TabuList

__all__ = ["OdneatLearner"]


class OdneatLearner:
    """odNEAT on one robot: internal population, tabu list, active controller and virtual energy.

    Args:
        robot_id: this robot's id in ``[0, 65535]``; it names genomes (``"<robot_id>.<k>"``) and is packed
            into every innovation id this robot creates.
        n_inputs: sensor inputs of the network (values in [0, 1]).
        n_outputs: network outputs (values in [0, 1]).
        config: the parameters.
        rng: this robot's own generator (spawn one per robot from one ``np.random.SeedSequence``).
    """

    def __init__(
        self, robot_id: int, n_inputs: int, n_outputs: int, config: OdneatConfig, rng: np.random.Generator
    ) -> None:
        if not isinstance(config, OdneatConfig):
            raise TypeError(f"config must be an OdneatConfig, got {type(config).__name__}")
        if not isinstance(rng, np.random.Generator):
            raise TypeError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
        self._bind(OdneatSwarm.from_generators([rng], n_inputs, n_outputs, config, robot_ids=[robot_id]), 0)

    @classmethod
    def view(cls, swarm: OdneatSwarm, row: int) -> OdneatLearner:
        """Robot ``row`` of ``swarm`` as a learner (a live view: its :meth:`end_step` finishes that robot's cycle
        alone, the other robots untouched)."""
        if not isinstance(swarm, OdneatSwarm):
            raise TypeError(f"swarm must be an OdneatSwarm, got {type(swarm).__name__}")
        learner = cls.__new__(cls)
        learner._bind(swarm, swarm._row(row))
        return learner

    def _bind(self, swarm: OdneatSwarm, row: int) -> None:
        self._swarm = swarm
        self._row = row
        self._a = swarm._a
        self.robot_id = swarm.robot_ids[row]
        self.n_inputs = swarm.n_inputs
        self.n_outputs = swarm.n_outputs
        self.config = swarm.config
        self._pop = Population.view(swarm._state, row)
        self._tabu = TabuList.view(swarm._state, row)

    # --- the per-cycle API ----------------------------------------------------------------------------------
    def act(self, inputs: ArrayLike) -> NDArray[np.float64]:
        """Step the active network once on ``inputs`` (``(n_inputs,)``); returns float64 outputs in [0, 1]."""
        out: NDArray[np.float64] = self._swarm._bank._forward_rows(as_inputs(inputs, 1, self.n_inputs), self._row)[0]
        return out

    def update_energy(self, energy: float | None = None, delta: float | None = None) -> float:
        """Set (``energy=``) or add to (``delta=``) the energy, clamped to [e_min, e_max]; returns it."""
        if (energy is None) == (delta is None):
            raise ValueError("update_energy takes exactly one of energy= (set) or delta= (add)")
        v = float(energy if energy is not None else delta)  # type: ignore[arg-type]
        return self._swarm._update_energy_row(self._row, v, energy is None)

    def end_step(self, received: Iterable[GenomeMessage] | None = None) -> GenomeMessage | None:
        """Finish the control cycle (see the module doc); returns the message to broadcast, or ``None``."""
        return self._swarm._end_step_row(self._row, received)

    # --- state ----------------------------------------------------------------------------------------------
    @property
    def swarm(self) -> OdneatSwarm:
        """The swarm whose row this learner is (its own one-robot swarm unless made by :meth:`view`)."""
        return self._swarm

    @property
    def row(self) -> int:
        """This robot's row in :attr:`swarm`."""
        return self._row

    @property
    def rng(self) -> np.random.Generator:
        """This robot's generator."""
        return self._swarm.rngs[self._row]

    @property
    def energy(self) -> float:
        """The active controller's energy."""
        return float(self._a.energy[self._row])

    @property
    def age(self) -> int:
        """Control cycles since the active controller was installed."""
        return int(self._a.age[self._row])

    @property
    def cycle(self) -> int:
        """Control cycles completed (``end_step`` calls)."""
        return int(self._a.cycle[self._row])

    @property
    def fitness(self) -> float:
        """The active genome's running-mean fitness."""
        a, r = self._a, self._row
        return float(a.pfit[r, a.act[r]])

    @property
    def active_genome(self) -> Genome:
        """The genome of the controller now driving the robot."""
        return self._swarm.active_genome(self._row)

    @property
    def active_individual(self) -> Individual:
        """The active genome's population record (fitness, sample count, energy, species), as of now."""
        return self._pop._individual(int(self._a.act[self._row]))

    @property
    def population(self) -> Population:
        """The internal population (a live view)."""
        return self._pop

    @property
    def tabu(self) -> TabuList:
        """The tabu list (a live view)."""
        return self._tabu

    @property
    def network_values(self) -> dict[int, float]:
        """Current activation of every node of the active network, by node id."""
        return self._swarm._bank.values(self._row)

    @property
    def stats(self) -> dict[str, Any]:
        """Counters and sizes (:meth:`OdneatSwarm.robot_stats <odneat.swarm.OdneatSwarm.robot_stats>`):
        controllers_generated (the initial one included), replacements, hidden_nodes and links (enabled) of the
        active genome, genomes_received / _accepted / _rejected_tabu / _known (a fitness sample added) /
        _dropped_duplicate (topological equality), broadcasts, species_count, population_size, energy, age,
        fitness, genome_id, cycle."""
        return self._swarm.robot_stats(self._row)

    def __repr__(self) -> str:
        return (
            f"OdneatLearner(robot_id={self.robot_id}, active={self.active_genome.genome_id!r}, "
            f"energy={self.energy:.4g}, age={self.age}, population={len(self._pop)})"
        )
