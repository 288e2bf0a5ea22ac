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
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from odneat.config import OdneatConfig
from odneat.distance import _distance
from odneat.genome import Genome, Individual

__all__ = ["Population", "Species"]


class Species:
    """A species: its local id and its members in insertion order (score cached until a member changes)."""

    __slots__ = ("_score", "members", "species_id")

    def __init__(self, species_id: int) -> None:
        self.species_id = species_id
        self.members: list[Individual] = []
        self._score: float | None = None

    def __len__(self) -> int:
        return len(self.members)

    def __repr__(self) -> str:
        return f"Species(id={self.species_id}, size={len(self.members)})"

    def invalidate(self) -> None:
        """Forget the cached score (call after a member's fitness changed)."""
        self._score = None

    @property
    def score(self) -> float:
        """Mean adjusted fitness of the members."""
        s = self._score
        if s is None:
            size = len(self.members)
            total = 0.0
            for ind in self.members:
                total += ind.fitness / size
            s = total / size
            self._score = s
        return s


class Population:
    """The internal population of one robot: at most ``config.pop_max`` individuals grouped in species."""

    def __init__(self, config: OdneatConfig) -> None:
        self.config = config
        self.species: list[Species] = []
        self._by_id: dict[str, Individual] = {}
        self._next_species_id = 0

    # --- queries --------------------------------------------------------------------------------------------
    def __len__(self) -> int:
        return len(self._by_id)

    def __contains__(self, genome_id: object) -> bool:
        return genome_id in self._by_id

    def __iter__(self) -> Iterator[Individual]:
        """Individuals in species order, then member order."""
        for s in self.species:
            yield from s.members

    def get(self, genome_id: str) -> Individual | None:
        """The individual holding ``genome_id``, or ``None``."""
        return self._by_id.get(genome_id)

    def contains_topology(self, genome: Genome) -> bool:
        """Whether a member has the same genes as ``genome``, weights ignored (the reference's equality)."""
        key = genome.topology_key
        return any(ind.genome.topology_key == key for ind in self._by_id.values())

    def species_scores(self) -> list[float]:
        """``F_S`` of every species, in creation order."""
        return [s.score for s in self.species]

    def total_score(self) -> float:
        """``sum_F``, divided by the number of species under ``reference_mean_normalisation``."""
        total = 0.0
        for s in self.species:
            total += s.score
        if self.config.reference_mean_normalisation and self.species:
            total /= len(self.species)
        return total

    def species_probabilities(self) -> list[float]:
        """Roulette probability of each species: ``F_S / sum_F`` (uniform when ``sum_F`` is 0)."""
        scores = self.species_scores()
        total = sum(scores)
        if total <= 0.0:
            return [1.0 / len(scores)] * len(scores)
        return [f / total for f in scores]

    def broadcast_probability(self, genome_id: str) -> float:
        """``min(1, F_S / sum_F)`` for the species of ``genome_id`` (0 when ``sum_F`` is 0)."""
        ind = self._by_id[genome_id]
        total = self.total_score()
        if total <= 0.0 or ind.species is None:
            return 0.0
        return min(1.0, ind.species.score / total)

    # --- changes --------------------------------------------------------------------------------------------
    def add_sample(self, ind: Individual, energy: float) -> None:
        """One fitness sample: ``n += 1``, ``fitness += (energy - fitness) / n`` (a running mean)."""
        n = ind.updates_count + 1
        ind.updates_count = n
        ind.fitness += (energy - ind.fitness) / n
        if ind.species is not None:
            ind.species._score = None

    def _speciate(self, ind: Individual, rng: np.random.Generator) -> Species:
        cfg = self.config
        if cfg.single_species and self.species:
            return self.species[0]
        if not cfg.single_species:
            a = ind.genome.link_matrix()
            for s in self.species:
                members = s.members
                rep = members[0] if len(members) == 1 else members[int(rng.integers(len(members)))]
                d = _distance(
                    a,
                    rep.genome.link_matrix(),
                    cfg.c_excess,
                    cfg.c_disjoint,
                    cfg.c_weight,
                    cfg.reference_nan_distance,
                )
                if d < cfg.compat_threshold:
                    return s
        s = Species(self._next_species_id)
        self._next_species_id += 1
        self.species.append(s)
        return s

    def _add(self, ind: Individual, rng: np.random.Generator) -> None:
        if ind.genome_id in self._by_id:
            raise ValueError(f"genome {ind.genome_id} is already in the population")
        s = self._speciate(ind, rng)
        s.members.append(ind)
        s._score = None
        ind.species = s
        self._by_id[ind.genome_id] = ind

    def remove(self, genome_id: str) -> Individual:
        """Take ``genome_id`` out of the population (deleting its species if it empties)."""
        ind = self._by_id.pop(genome_id)
        s = ind.species
        assert s is not None
        s.members.remove(ind)
        s._score = None
        if not s.members:
            self.species.remove(s)
        ind.species = None
        return ind

    def worst(self, protect: str | None) -> Individual | None:
        """The member with the lowest adjusted fitness other than ``protect`` (first found on ties)."""
        worst: Individual | None = None
        worst_adj = 0.0
        for s in self.species:
            size = len(s.members)
            for ind in s.members:
                if ind.genome.genome_id == protect:
                    continue
                adj = ind.fitness / size
                if worst is None or adj < worst_adj:
                    worst, worst_adj = ind, adj
        return worst

    def insert(self, ind: Individual, rng: np.random.Generator, protect: str | None) -> Individual | None:
        """Speciate and add ``ind``, keeping at most ``pop_max`` members; returns the evicted individual.

        The individual with id ``protect`` (the active genome) is never evicted. With the default order the
        evicted one may be ``ind`` itself.
        """
        cap = self.config.pop_max
        evicted: Individual | None = None
        if self.config.jbot_eviction_order and len(self._by_id) >= cap:
            evicted = self.worst(protect)
            if evicted is not None:
                self.remove(evicted.genome_id)
        self._add(ind, rng)
        if len(self._by_id) > cap:  # the default order, or nothing but the protected genome was evictable
            evicted = self.worst(protect)
            if evicted is not None:
                self.remove(evicted.genome_id)
        return evicted

    # --- selection ------------------------------------------------------------------------------------------
    def choose_species(self, rng: np.random.Generator) -> Species:
        """Roulette over the species scores (one species: no draw; ``sum_F = 0``: uniform)."""
        species = self.species
        if not species:
            raise ValueError("the population is empty")
        if len(species) == 1:
            return species[0]
        scores = self.species_scores()
        total = self.total_score()
        if total <= 0.0:
            return species[int(rng.integers(len(species)))]
        u = rng.random() * total
        acc = 0.0
        for s, f in zip(species, scores):
            acc += f
            if u < acc:
                return s
        return species[-1]

    @staticmethod
    def tournament(members: list[Individual], rng: np.random.Generator) -> Individual:
        """Binary tournament on raw fitness: two uniform draws with replacement, ties to the second."""
        a = members[int(rng.integers(len(members)))]
        b = members[int(rng.integers(len(members)))]
        return a if a.fitness > b.fitness else b

    def select_parents(self, rng: np.random.Generator) -> list[Individual]:
        """One parent (a one-member species) or two tournament winners (possibly the same individual)."""
        s = self.choose_species(rng)
        if len(s.members) == 1:
            return [s.members[0]]
        return [self.tournament(s.members, rng), self.tournament(s.members, rng)]
