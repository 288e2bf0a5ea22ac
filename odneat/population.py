"""A robot's internal population (docs/odneat_algorithm.md §6, §5.1): species, fitness sharing, insertion and
eviction, parent selection.

* Speciation: species are kept in creation order; a genome joins the first species whose representative (a
  member drawn at random at every test) is closer than ``compat_threshold``, else it founds a new species.
  Species are never re-speciated; an empty species is deleted.
* Sharing: a member's adjusted fitness is ``fitness / |S|``; the species score is the mean adjusted fitness
  ``F_S = (sum_i fitness_i / |S|) / |S|``; ``sum_F`` is the sum over species in creation order.
* Capacity ``pop_max``: by default a genome is added first and then the member with the lowest adjusted
  fitness is evicted (the new one included); ``jbot_eviction_order`` evicts first. The protected (active)
  genome is never evicted; ties go to the first found, in species order then member order.
* Parents: species by roulette on ``F_S`` (uniform when ``sum_F = 0``), then two independent binary
  tournaments on raw fitness (draws with replacement, ties to the second draw).

:class:`Population` is a view onto one row of a :class:`~odneat.state.SwarmState` (a robot's row in its
swarm, or a one-row state of its own for ``Population(config)``); the rules above are the kernels of
:mod:`odneat.kernels`, the same code the swarm runs. Members come out as :class:`~odneat.genome.Individual`
records read at the time of the call (a snapshot: read again to see later changes); species as live views.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from odneat import kernels as K
from odneat.config import OdneatConfig
from odneat.genome import Genome, Individual, check_records
from odneat.state import SwarmState

__all__ = ["Population", "Species"]


class Species:
    """A species of a :class:`Population` (a live view): its local id and its members in insertion order. A species
    that no longer exists (its last member left) has no members, size 0 and score 0."""

    __slots__ = ("_pop", "species_id")

    def __init__(self, pop: Population, species_id: int) -> None:
        self._pop = pop
        self.species_id = species_id

    def _index(self) -> int:
        """The species' index in creation order, -1 if it no longer exists."""
        a, r = self._pop._state.arrays, self._pop._row
        hit = np.flatnonzero(a.sp_id[r, : a.n_sp[r]] == self.species_id)
        return int(hit[0]) if hit.shape[0] else -1

    def _slots(self) -> list[int]:
        a, r = self._pop._state.arrays, self._pop._row
        q = self._index()
        return [] if q < 0 else a.sp_mem[r, q, : a.sp_n[r, q]].tolist()

    def __len__(self) -> int:
        a, r = self._pop._state.arrays, self._pop._row
        q = self._index()
        return 0 if q < 0 else int(a.sp_n[r, q])

    @property
    def members(self) -> list[Individual]:
        """The members in insertion order."""
        return [self._pop._individual(s, self) for s in self._slots()]

    @property
    def score(self) -> float:
        """Mean adjusted fitness of the members."""
        a, r = self._pop._state.arrays, self._pop._row
        q = self._index()
        return 0.0 if q < 0 else float(K._score(r, q, a.sp_n, a.sp_mem, a.pfit))

    def __repr__(self) -> str:
        return f"Species(id={self.species_id}, size={len(self)})"


class Population:
    """The internal population of one robot: at most ``config.pop_max`` individuals grouped in species.

    ``Population(config)`` is an empty population of its own; a robot's population is
    :attr:`OdneatLearner.population <odneat.learner.OdneatLearner.population>` or
    :meth:`OdneatSwarm.population <odneat.swarm.OdneatSwarm.population>`.
    """

    def __init__(self, config: OdneatConfig) -> None:
        if not isinstance(config, OdneatConfig):
            raise TypeError(f"config must be an OdneatConfig, got {type(config).__name__}")
        self._bind(SwarmState(1, config), 0)

    @classmethod
    def view(cls, state: SwarmState, row: int) -> Population:
        """The population of row ``row`` of ``state``."""
        if not isinstance(state, SwarmState):
            raise TypeError(f"state must be a SwarmState, got {type(state).__name__}")
        pop = cls.__new__(cls)
        pop._bind(state, state.check_row(row))
        return pop

    def _bind(self, state: SwarmState, row: int) -> None:
        self._state = state
        self._row = row
        self.config = state.config
        self._species_views: dict[int, Species] = {}

    # --- queries --------------------------------------------------------------------------------------------
    def __len__(self) -> int:
        return int(self._state.arrays.n_pop[self._row])

    def __contains__(self, genome_id: object) -> bool:
        return isinstance(genome_id, str) and self._state.slot_of(self._row, genome_id) >= 0

    def __iter__(self) -> Iterator[Individual]:
        """Individuals in species order, then member order."""
        for s in self.species:
            yield from s.members

    def __repr__(self) -> str:
        return f"Population(size={len(self)}, species={len(self.species)})"

    @property
    def species(self) -> list[Species]:
        """The species in creation order."""
        a, r = self._state.arrays, self._row
        views = self._species_views
        out = []
        for sid in a.sp_id[r, : a.n_sp[r]].tolist():
            v = views.get(sid)
            if v is None:
                v = views[sid] = Species(self, sid)
            out.append(v)
        return out

    def get(self, genome_id: str) -> Individual | None:
        """The individual holding ``genome_id``, or ``None``."""
        slot = self._state.slot_of(self._row, genome_id)
        return None if slot < 0 else self._individual(slot)

    def contains_topology(self, genome: Genome) -> bool:
        """Whether a member has the same genes as ``genome``, weights ignored (the reference's equality)."""
        key = genome.topology_key
        return any(ind.genome.topology_key == key for ind in self)

    def species_scores(self) -> list[float]:
        """``F_S`` of every species, in creation order."""
        a, r = self._state.arrays, self._row
        return [float(K._score(r, q, a.sp_n, a.sp_mem, a.pfit)) for q in range(int(a.n_sp[r]))]

    def total_score(self) -> float:
        """``sum_F``, divided by the number of species under ``reference_mean_normalisation``."""
        a, r = self._state.arrays, self._row
        return float(K._total_score(r, a.n_sp, a.sp_n, a.sp_mem, a.pfit, self.config.reference_mean_normalisation))

    def species_probabilities(self) -> list[float]:
        """Roulette probability of each species: ``F_S / sum_F`` (uniform when ``sum_F`` is 0)."""
        scores = self.species_scores()
        a, r = self._state.arrays, self._row
        total = float(K._total_score(r, a.n_sp, a.sp_n, a.sp_mem, a.pfit, False))
        if total <= 0.0:
            return [1.0 / len(scores)] * len(scores)
        return [f / total for f in scores]

    def broadcast_probability(self, genome_id: str) -> float:
        """``min(1, F_S / sum_F)`` for the species of ``genome_id`` (0 when ``sum_F`` is 0)."""
        a, r = self._state.arrays, self._row
        return float(K._broadcast_p(r, self._slot(genome_id), a.pspid, a.sp_id, a.sp_n, a.sp_mem, a.n_sp, a.pfit,
                                    self.config.reference_mean_normalisation))

    def worst(self, protect: str | None) -> Individual | None:
        """The member with the lowest adjusted fitness other than ``protect`` (first found on ties)."""
        a, r = self._state.arrays, self._row
        s = int(K._worst(r, self._protect(protect), a.pfit, a.sp_n, a.sp_mem, a.n_sp))
        return None if s < 0 else self._individual(s)

    # --- changes --------------------------------------------------------------------------------------------
    def insert(self, ind: Individual, rng: np.random.Generator, protect: str | None) -> Individual | None:
        """Speciate and add ``ind`` (its genome, fitness, sample count and energy), keeping at most ``pop_max``
        members; returns the evicted individual (as it was when evicted) or ``None``.

        The individual with id ``protect`` (the active genome) is never evicted. With the default order the
        evicted one may be ``ind`` itself.
        """
        if not isinstance(ind, Individual):
            raise TypeError(f"insert takes an Individual, got {type(ind).__name__}")
        if not isinstance(rng, np.random.Generator):
            raise TypeError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
        if ind.genome_id in self:
            raise ValueError(f"genome {ind.genome_id} is already in the population")
        check_records(f"genome {ind.genome_id}", ind)
        st, r = self._state, self._row
        protect_slot = self._protect(protect)
        slot = st.new_slot(r, ind.genome, float(ind.fitness), int(ind.updates_count), float(ind.energy))
        a = st.arrays
        evicted = int(K._insert(r, slot, protect_slot, rng, a.pid, a.pfit, a.pspid, a.plinks, a.pnl, a.sp_id, a.sp_n,
                                a.sp_mem, a.n_sp, a.next_sp, a.n_pop, a.ip, a.fp))
        return None if evicted < 0 else self._individual(evicted, None)

    def remove(self, genome_id: str) -> Individual:
        """Take ``genome_id`` out of the population (deleting its species if it empties); returns its record."""
        slot = self._slot(genome_id)
        a, r = self._state.arrays, self._row
        if slot == a.act[r]:
            raise ValueError(f"genome {genome_id} is the active genome: it cannot be removed")
        K._remove(r, slot, a.pid, a.pspid, a.sp_id, a.sp_n, a.sp_mem, a.n_sp, a.n_pop)
        return self._individual(slot, None)

    # --- selection ------------------------------------------------------------------------------------------
    def choose_species(self, rng: np.random.Generator) -> Species:
        """Roulette over the species scores (one species: no draw; ``sum_F = 0``: uniform)."""
        a, r = self._state.arrays, self._row
        if a.n_sp[r] == 0:
            raise ValueError("the population is empty")
        q = int(K._choose_species(r, rng, a.pfit, a.sp_n, a.sp_mem, a.n_sp, self.config.reference_mean_normalisation))
        return self.species[q]

    def select_parents(self, rng: np.random.Generator) -> list[Individual]:
        """One parent (a one-member species) or two tournament winners (possibly the same individual)."""
        return [self._individual(s) for s in self._select_slots(rng)]

    # --- internals ------------------------------------------------------------------------------------------
    def _select_slots(self, rng: np.random.Generator) -> list[int]:
        a, r = self._state.arrays, self._row
        if a.n_sp[r] == 0:
            raise ValueError("the population is empty")
        out = np.empty(2, dtype=np.int64)
        k = K._select_parents(r, rng, a.pfit, a.sp_n, a.sp_mem, a.n_sp, self.config.reference_mean_normalisation, out)
        return out[:k].tolist()

    def _slot(self, genome_id: str) -> int:
        slot = self._state.slot_of(self._row, genome_id)
        if slot < 0:
            raise KeyError(f"genome {genome_id!r} is not in the population")
        return slot

    def _protect(self, protect: str | None) -> int:
        return -1 if protect is None else self._state.slot_of(self._row, protect)

    def _individual(self, slot: int, species: Species | None | bool = True) -> Individual:
        """The record in ``slot``; ``species`` True: the slot's species (looked up), else as given."""
        st, r = self._state, self._row
        a = st.arrays
        if species is True:
            sid = int(a.pspid[r, slot])
            species = self._species_views.get(sid)
            if species is None:
                species = self._species_views[sid] = Species(self, sid)
        active = slot == a.act[r] and a.pid[r, slot] >= 0
        energy = float(a.energy[r] if active else a.pen[r, slot])
        return Individual(st.slot_genome(r, slot), float(a.pfit[r, slot]), int(a.pcnt[r, slot]), energy,
                          species=species)  # type: ignore[arg-type]
