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

The hot per-cycle state (energy, age, active fitness and sample count, cycle count) lives in small numpy
arrays updated by one compiled kernel; the learner's Python code runs only on events (received genomes, a
broadcast cycle, a replacement). :class:`~odneat.swarm.OdneatSwarm` rebinds these arrays to rows of its own so
that one kernel call serves all robots, with bit-identical results.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import TYPE_CHECKING, Any

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

from odneat.channel import GenomeMessage
from odneat.config import OdneatConfig
from odneat.crossover import crossover
from odneat.genome import Genome, Individual, genome_id_for, initial_genome
from odneat.innovation import InnovationCounter, check_io_sizes
from odneat.mutation import mutate
from odneat.network import NetworkBank, as_inputs, compile_genome
from odneat.population import Population
from odneat.tabu import TabuList

if TYPE_CHECKING:
    from odneat.swarm import OdneatSwarm

__all__ = ["FLAG_BROADCAST", "FLAG_REPLACE", "OdneatLearner"]

FLAG_REPLACE = 1
FLAG_BROADCAST = 2


@numba.njit(cache=True)
def _tick(
    energy: np.ndarray,
    age: np.ndarray,
    cycle: np.ndarray,
    flags: np.ndarray,
    act: np.ndarray,
    fit: np.ndarray,
    n: np.ndarray,
    e_min: float,
    maturation_cycles: int,
    sample_every: int,
    broadcast_period: int,
) -> int:  # pragma: no cover - compiled
    """Age, replacement test, fitness sample and broadcast-cycle test for every row; returns #flagged rows.

    Row ``r``'s active genome has its fitness and sample count at ``fit[r, act[r]]`` and ``n[r, act[r]]``
    (a learner's hot state: ``(R, 1)`` views with ``act`` 0; :class:`~odneat.compiled.CompiledSwarm`: its
    population slots)."""
    count = 0
    for i in range(energy.shape[0]):
        a = age[i] + 1
        age[i] = a
        c = cycle[i] + 1
        cycle[i] = c
        f = 0
        if energy[i] <= e_min and a >= maturation_cycles:
            f = 1
        elif c % sample_every == 0:
            s = act[i]
            m = n[i, s] + 1
            n[i, s] = m
            fit[i, s] += (energy[i] - fit[i, s]) / m
        if broadcast_period > 0 and c % broadcast_period == 0:
            f |= 2
        flags[i] = f
        if f != 0:
            count += 1
    return count


_ACT0: dict[int, np.ndarray] = {}  # zeros per row count: the active "slot" 0 of per-row state (never written)


def tick_rows(
    energy: np.ndarray, age: np.ndarray, cycle: np.ndarray, flags: np.ndarray, fit: np.ndarray, n: np.ndarray,
    args: tuple[float, int, int, int],
) -> int:
    """:func:`_tick` on per-row hot state (``fit`` and ``n`` of shape ``(R,)``, the active genome's)."""
    rows = energy.shape[0]
    act = _ACT0.get(rows)
    if act is None:
        act = _ACT0[rows] = np.zeros(rows, dtype=np.int64)
    return _tick(energy, age, cycle, flags, act, fit.reshape(rows, 1), n.reshape(rows, 1), *args)


@numba.njit(cache=True)
def _apply_energy(
    energy: np.ndarray, values: np.ndarray, is_delta: np.ndarray, e_min: float, e_max: float
) -> int:  # pragma: no cover - compiled
    """``energy := clamp(values or energy + values)`` per row; returns the first NaN row or -1."""
    for i in range(energy.shape[0]):
        if math.isnan(values[i]):
            return i
    for i in range(energy.shape[0]):
        e = energy[i] + values[i] if is_delta[i] else values[i]
        energy[i] = min(max(e, e_min), e_max)
    return -1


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
        check_io_sizes(n_inputs, n_outputs)
        self._innov = InnovationCounter(robot_id)  # validates robot_id
        self.robot_id = robot_id
        self.n_inputs = n_inputs
        self.n_outputs = n_outputs
        self.config = config
        self.rng = rng
        self._pop = Population(config)
        self.tabu = TabuList(config)
        # hot state: 1-element arrays (rows of an OdneatSwarm's arrays once bound)
        self._energy = np.zeros(1, dtype=np.float64)
        self._age = np.zeros(1, dtype=np.int64)
        self._fit = np.zeros(1, dtype=np.float64)
        self._n = np.zeros(1, dtype=np.int64)
        self._cycle = np.zeros(1, dtype=np.int64)
        self._flags = np.zeros(1, dtype=np.int64)
        self._bank = NetworkBank(1, n_inputs, n_outputs, config.activation_slope)
        self._row = 0
        self._swarm: OdneatSwarm | None = None
        self._e_min = float(config.e_min)
        self._e_max = float(config.e_max)
        self._tick_args = (
            float(config.e_min),
            int(config.effective_maturation_cycles),
            int(config.fitness_sample_every),
            int(config.broadcast_period) if config.exchange else 0,
        )
        # counters
        self._k = 1
        self._replacements = 0
        self._received = 0
        self._accepted = 0
        self._rejected_tabu = 0
        self._known = 0
        self._dropped_duplicate = 0
        self._broadcasts = 0
        genome = initial_genome(n_inputs, n_outputs, rng, config, genome_id_for(robot_id, 1))
        ind = Individual(genome, 0.0, 0, config.e_default)
        self._pop.insert(ind, rng, protect=genome.genome_id)
        self._active = ind
        self._install(ind)

    # --- the per-cycle API ----------------------------------------------------------------------------------
    def act(self, inputs: ArrayLike) -> NDArray[np.float64]:
        """Step the active network once on ``inputs`` (``(n_inputs,)``); returns float64 outputs in [0, 1]."""
        out: NDArray[np.float64] = self._bank.forward(as_inputs(inputs, 1, self.n_inputs), self._row)[0]
        return out

    def update_energy(self, energy: float | None = None, delta: float | None = None) -> float:
        """Set (``energy=``) or add to (``delta=``) the energy, clamped to [e_min, e_max]; returns it."""
        if (energy is None) == (delta is None):
            raise ValueError("update_energy takes exactly one of energy= (set) or delta= (add)")
        v = float(energy if energy is not None else delta)  # type: ignore[arg-type]
        if math.isnan(v):
            raise ValueError("update_energy got NaN")
        e = v if energy is not None else float(self._energy[0]) + v
        e = min(max(e, self._e_min), self._e_max)
        self._energy[0] = e
        return e

    def end_step(self, received: Iterable[GenomeMessage] | None = None) -> GenomeMessage | None:
        """Finish the control cycle (see the module doc); returns the message to broadcast, or ``None``."""
        if received:
            self._receive(received)
        if tick_rows(self._energy, self._age, self._cycle, self._flags, self._fit, self._n, self._tick_args):
            return self._after_tick(int(self._flags[0]))
        return None

    # --- state ----------------------------------------------------------------------------------------------
    @property
    def energy(self) -> float:
        """The active controller's energy."""
        return float(self._energy[0])

    @property
    def age(self) -> int:
        """Control cycles since the active controller was installed."""
        return int(self._age[0])

    @property
    def cycle(self) -> int:
        """Control cycles completed (``end_step`` calls)."""
        return int(self._cycle[0])

    @property
    def fitness(self) -> float:
        """The active genome's running-mean fitness."""
        return float(self._fit[0])

    @property
    def active_genome(self) -> Genome:
        """The genome of the controller now driving the robot."""
        return self._active.genome

    @property
    def active_individual(self) -> Individual:
        """The active genome's population record (fitness, sample count, energy, species)."""
        self._pull()
        return self._active

    @property
    def population(self) -> Population:
        """The internal population (with the active genome's fitness brought up to date)."""
        self._pull()
        return self._pop

    @property
    def network_values(self) -> dict[int, float]:
        """Current activation of every node of the active network, by node id."""
        return self._bank.values(self._row)

    @property
    def stats(self) -> dict[str, Any]:
        """Counters and sizes: controllers_generated (the initial one included), replacements, hidden_nodes
        and links (enabled) of the active genome, genomes_received / _accepted / _rejected_tabu / _known (a
        fitness sample added) / _dropped_duplicate (topological equality), broadcasts, species_count,
        population_size, energy, age, fitness, genome_id, cycle."""
        self._pull()
        g = self._active.genome
        return {
            "controllers_generated": self._k,
            "replacements": self._replacements,
            "hidden_nodes": g.n_hidden,
            "links": g.n_enabled_links,
            "genomes_received": self._received,
            "genomes_accepted": self._accepted,
            "genomes_rejected_tabu": self._rejected_tabu,
            "genomes_known": self._known,
            "genomes_dropped_duplicate": self._dropped_duplicate,
            "broadcasts": self._broadcasts,
            "species_count": len(self._pop.species),
            "population_size": len(self._pop),
            "energy": self.energy,
            "age": self.age,
            "fitness": self.fitness,
            "genome_id": g.genome_id,
            "cycle": self.cycle,
        }

    def __repr__(self) -> str:
        return (
            f"OdneatLearner(robot_id={self.robot_id}, active={self._active.genome_id!r}, "
            f"energy={self.energy:.4g}, age={self.age}, population={len(self._pop)})"
        )

    # --- internals ------------------------------------------------------------------------------------------
    def _pull(self) -> None:
        """Copy the hot per-cycle state into the active genome's record."""
        ind = self._active
        ind.fitness = float(self._fit[0])
        ind.updates_count = int(self._n[0])
        ind.energy = float(self._energy[0])
        s = ind.species
        if s is not None:
            s._score = None

    def _push(self) -> None:
        """Copy the active genome's fitness and sample count back into the hot state."""
        ind = self._active
        self._fit[0] = ind.fitness
        self._n[0] = ind.updates_count

    def _install(self, ind: Individual) -> None:
        cfg = self.config
        self._active = ind
        self._bank.install(self._row, compile_genome(ind.genome))
        self._energy[0] = cfg.e_default
        self._age[0] = 0
        ind.energy = cfg.e_default
        self._pop.add_sample(ind, cfg.e_default)
        self._push()

    def _tabu_clock(self, *, in_receive: bool) -> int:
        if self.config.tabu_expiry_policy == "last_k_received":
            return self._received
        # during receive the cycle counter has not yet advanced to the cycle being completed
        return int(self._cycle[0]) + (1 if in_receive else 0)

    def _receive(self, received: Iterable[GenomeMessage]) -> None:
        cfg = self.config
        if not cfg.exchange:
            return
        if isinstance(received, GenomeMessage):
            raise TypeError("received must be a list of GenomeMessage, got a single GenomeMessage")
        self._pull()
        pop = self._pop
        by_id = pop._by_id
        rng = self.rng
        active_id = self._active.genome.genome_id
        topological = cfg.topological_equality
        use_tabu = cfg.tabu
        tabu = self.tabu
        # the tabu clock: the cycle being completed, or (last_k_received) the genomes received so far
        by_received = cfg.tabu_expiry_policy == "last_k_received"
        clock = int(self._cycle[0]) + 1
        seen: set[str] = set()
        seen_topologies: set[Any] = set()
        for msg in received:
            if not isinstance(msg, GenomeMessage):
                raise TypeError(f"received items must be GenomeMessage, got {type(msg).__name__}")
            genome = msg.genome
            gid = genome.genome_id
            if gid in seen:
                continue
            if topological:
                key = genome.topology_key
                if key in seen_topologies:
                    continue
                seen_topologies.add(key)
            seen.add(gid)
            self._received += 1
            ind = by_id.get(gid)
            if ind is not None:
                # Population.add_sample, inlined: this is the common path of every broadcast cycle
                n = ind.updates_count + 1
                ind.updates_count = n
                ind.fitness += (msg.energy - ind.fitness) / n
                s = ind.species
                if s is not None:
                    s._score = None
                self._known += 1
                continue
            if topological and pop.contains_topology(genome):
                self._dropped_duplicate += 1
                continue
            if by_received:
                clock = self._received  # == self._tabu_clock(in_receive=True)
            if use_tabu and tabu.check(genome, clock):
                self._rejected_tabu += 1
                continue
            new = Individual(genome, float(msg.fitness), int(msg.updates_count), float(msg.energy))
            evicted = pop.insert(new, rng, protect=active_id)
            if evicted is not new:
                self._accepted += 1
            if evicted is not None and use_tabu:
                tabu.add(evicted.genome, clock)
        self._push()

    def _after_tick(self, flags: int) -> GenomeMessage | None:
        self._pull()
        if flags & FLAG_REPLACE:
            self._replace()
            out = self._maybe_broadcast() if flags & FLAG_BROADCAST else None
            self._push()
            return out
        return self._maybe_broadcast()  # a broadcast cycle only: the hot state is unchanged, nothing to push

    def _replace(self) -> None:
        cfg = self.config
        pop = self._pop
        rng = self.rng
        old = self._active
        self._k += 1
        child_id = genome_id_for(self.robot_id, self._k)
        parents = pop.select_parents(rng)
        crossed = False
        if len(parents) == 2 and cfg.p_crossover > 0.0 and rng.random() < cfg.p_crossover:
            a, b = parents
            child = crossover(
                a.genome, b.genome, rng, cfg, fitness_a=a.fitness, fitness_b=b.fitness, genome_id=child_id
            )
            crossed = True
        else:
            child = parents[0].genome.with_id(child_id)
        child = mutate(child, rng, cfg, self._innov)
        if cfg.inherit_parent_fitness and not crossed:
            fitness, count = parents[0].fitness, parents[0].updates_count
        else:
            fitness, count = 0.0, 0
        now = self._tabu_clock(in_receive=False)
        if cfg.tabu and cfg.tabu_add_failed_active:
            self.tabu.add(old.genome, now)
        ind = Individual(child, fitness, count, cfg.e_default)
        evicted = pop.insert(ind, rng, protect=child_id)
        if evicted is not None and cfg.tabu:
            self.tabu.add(evicted.genome, now)
        self._replacements += 1
        self._install(ind)

    def _maybe_broadcast(self) -> GenomeMessage | None:
        ind = self._active
        p = self._pop.broadcast_probability(ind.genome.genome_id)
        if not self.rng.random() < p:
            return None
        self._broadcasts += 1
        s = ind.species
        return GenomeMessage(
            sender_id=self.robot_id,
            genome=ind.genome,
            fitness=ind.fitness,
            updates_count=ind.updates_count,
            adjusted_fitness=ind.adjusted_fitness,
            energy=ind.energy,
            species_id=-1 if s is None else s.species_id,
            sent_cycle=int(self._cycle[0]),
        )

    def _bind(self, swarm: OdneatSwarm, row: int) -> None:
        """Move the hot state and the network into row ``row`` of ``swarm``'s arrays."""
        sl = slice(row, row + 1)
        for name in ("_energy", "_age", "_fit", "_n", "_cycle", "_flags"):
            target = getattr(swarm, name)[sl]
            target[:] = getattr(self, name)
            setattr(self, name, target)
        old_bank, old_row = self._bank, self._row
        net = compile_genome(self._active.genome)
        swarm._bank.install(row, net)
        k = net.n_slots
        swarm._bank.act[row, :k] = old_bank.act[old_row, :k]
        self._bank, self._row, self._swarm = swarm._bank, row, swarm
