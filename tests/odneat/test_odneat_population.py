"""Population: speciation, sharing, eviction order (never the protected genome), roulette, tournaments."""

from __future__ import annotations

import numpy as np
import pytest

from odneat import Genome, Individual, LinkGene, NodeGene, NodeType, OdneatConfig, Population

NODES = (NodeGene(0, NodeType.INPUT), NodeGene(1, NodeType.INPUT), NodeGene(2, NodeType.OUTPUT))


def genome(gid: str, w: float) -> Genome:
    # same structure; |dw| = 10 gives distance 0.4 * 10 = 4 > 3, so w = 0 and w = 10 never share a species
    return Genome(gid, NODES, (LinkGene(3, 0, 2, w), LinkGene(4, 1, 2, w)))


def ind(gid: str, w: float, fitness: float) -> Individual:
    return Individual(genome(gid, w), fitness, 1, fitness)


def filled(cfg: OdneatConfig, members: list[tuple[str, float, float]]) -> Population:
    pop = Population(cfg)
    r = np.random.default_rng(0)
    for gid, w, f in members:
        assert pop.insert(ind(gid, w, f), r, protect=None) is None
    return pop


def test_speciation_first_fit_and_sharing() -> None:
    pop = filled(OdneatConfig(), [("a", 0.0, 3.0), ("b", 10.0, 1.5), ("c", 0.0, 3.0), ("d", 0.0, 3.0)])
    assert [len(s) for s in pop.species] == [3, 1]
    a, b = pop.get("a"), pop.get("b")
    assert a is not None and b is not None
    assert a.adjusted_fitness == pytest.approx(1.0) and b.adjusted_fitness == pytest.approx(1.5)
    assert pop.species_scores() == pytest.approx([1.0, 1.5])
    assert pop.species_probabilities() == pytest.approx([0.4, 0.6])
    assert sum(pop.species_probabilities()) == pytest.approx(1.0)
    assert pop.broadcast_probability("b") == pytest.approx(0.6)


def test_single_species_ablation() -> None:
    pop = filled(OdneatConfig(single_species=True), [("a", 0.0, 1.0), ("b", 10.0, 1.0)])
    assert len(pop.species) == 1
    assert pop.broadcast_probability("a") == 1.0


def test_one_species_broadcasts_with_probability_one() -> None:
    pop = filled(OdneatConfig(), [("a", 0.0, 0.2), ("c", 0.0, 0.7)])
    assert len(pop.species) == 1 and pop.broadcast_probability("a") == 1.0


def test_mean_normalisation_switch() -> None:
    members = [("a", 0.0, 3.0), ("b", 10.0, 1.5), ("c", 0.0, 3.0), ("d", 0.0, 3.0)]
    pop = filled(OdneatConfig(reference_mean_normalisation=True), members)
    # sum_F / K = 2.5 / 2: every species at or above the mean broadcasts with p = 1
    assert pop.broadcast_probability("a") == pytest.approx(0.8)
    assert pop.broadcast_probability("b") == 1.0


def test_eviction_ranks_by_adjusted_fitness() -> None:
    # raw fitness: a, c, d = 3.0 (adjusted 1.0 in a species of 3), b = 1.5 (adjusted 1.5 alone)
    pop = filled(
        OdneatConfig(pop_max=4), [("a", 0.0, 3.0), ("b", 10.0, 1.5), ("c", 0.0, 3.0), ("d", 0.0, 3.0)]
    )
    evicted = pop.insert(ind("e", 0.0, 3.6), np.random.default_rng(1), protect=None)
    # e joins species 1 (now adjusted 0.75 for a, c, d and 0.9 for e); b keeps 1.5 although its raw fitness is
    # the lowest: the first of the lowest adjusted goes
    assert evicted is not None and evicted.genome_id == "a"
    assert "b" in pop and len(pop) == 4


def test_eviction_never_touches_the_protected_genome() -> None:
    pop = filled(OdneatConfig(pop_max=3), [("active", 0.0, 0.01), ("x", 10.0, 5.0), ("y", 10.0, 6.0)])
    evicted = pop.insert(ind("z", 10.0, 7.0), np.random.default_rng(1), protect="active")
    assert evicted is not None and evicted.genome_id == "x"
    assert "active" in pop


def test_default_order_may_evict_the_newcomer_jbot_order_never_does() -> None:
    members = [("a", 0.0, 5.0), ("b", 0.0, 5.0)]
    pop = filled(OdneatConfig(pop_max=2), members)
    evicted = pop.insert(ind("new", 0.0, 0.1), np.random.default_rng(1), protect="a")
    assert evicted is not None and evicted.genome_id == "new" and "new" not in pop
    pop = filled(OdneatConfig(pop_max=2, jbot_eviction_order=True), members)
    evicted = pop.insert(ind("new", 0.0, 0.1), np.random.default_rng(1), protect="a")
    assert evicted is not None and evicted.genome_id == "b" and "new" in pop and len(pop) == 2


def test_empty_species_are_deleted() -> None:
    pop = filled(OdneatConfig(), [("a", 0.0, 1.0), ("b", 10.0, 1.0)])
    pop.remove("b")
    assert len(pop.species) == 1


def test_roulette_frequencies_follow_the_scores() -> None:
    pop = filled(OdneatConfig(), [("a", 0.0, 3.0), ("b", 10.0, 1.5), ("c", 0.0, 3.0), ("d", 0.0, 3.0)])
    r = np.random.default_rng(3)
    picks = [pop.choose_species(r) is pop.species[1] for _ in range(4000)]
    assert np.mean(picks) == pytest.approx(0.6, abs=0.03)


def test_roulette_with_zero_scores_is_uniform() -> None:
    pop = filled(OdneatConfig(), [("a", 0.0, 0.0), ("b", 10.0, 0.0)])
    assert pop.species_probabilities() == [0.5, 0.5]
    assert pop.broadcast_probability("a") == 0.0
    r = np.random.default_rng(3)
    assert np.mean([pop.choose_species(r) is pop.species[0] for _ in range(2000)]) == pytest.approx(
        0.5, abs=0.05
    )


def test_binary_tournament_on_raw_fitness_ties_to_the_second_draw() -> None:
    # one species of three: a (1.0), b (2.0), c (2.0); each tournament draws two members with replacement and
    # keeps the fitter, the second on ties: the winners follow from the generator's draws, computed here by hand
    pop = filled(OdneatConfig(), [("a", 0.0, 1.0), ("b", 0.0, 2.0), ("c", 0.0, 2.0)])
    fitness = {"a": 1.0, "b": 2.0, "c": 2.0}
    names = ["a", "b", "c"]
    seen_ties = 0
    for seed in range(40):
        draws = np.random.default_rng(seed)
        want = []
        for _ in range(2):
            x, y = names[int(draws.integers(0, 3))], names[int(draws.integers(0, 3))]
            want.append(x if fitness[x] > fitness[y] else y)
            seen_ties += fitness[x] == fitness[y] and x != y
        got = [p.genome_id for p in pop.select_parents(np.random.default_rng(seed))]  # one species: no roulette draw
        assert got == want, seed
    assert seen_ties > 0  # the tie rule was exercised


def test_one_member_species_gives_one_parent() -> None:
    pop = filled(OdneatConfig(), [("a", 0.0, 1.0)])
    assert [p.genome_id for p in pop.select_parents(np.random.default_rng(0))] == ["a"]
    pop = filled(OdneatConfig(), [("a", 0.0, 1.0), ("b", 0.0, 2.0)])
    assert len(pop.select_parents(np.random.default_rng(0))) == 2


def test_duplicate_ids_are_refused() -> None:
    pop = filled(OdneatConfig(), [("a", 0.0, 1.0)])
    with pytest.raises(ValueError, match="already in the population"):
        pop.insert(ind("a", 0.0, 1.0), np.random.default_rng(0), protect=None)


def test_records_are_snapshots_and_species_live_views() -> None:
    pop = filled(OdneatConfig(), [("a", 0.0, 1.0), ("b", 10.0, 2.0)])
    b = pop.get("b")
    assert b is not None and b.species is pop.species[1] and len(b.species) == 1 and b.adjusted_fitness == 2.0
    removed = pop.remove("b")
    assert (removed.genome_id, removed.fitness, removed.species) == ("b", 2.0, None)
    # b's species is gone: the old record's view of it is empty, and its adjusted fitness its raw fitness
    assert len(b.species) == 0 and b.species.members == [] and b.species.score == 0.0 and b.adjusted_fitness == 2.0
    assert "b" not in pop and pop.get("b") is None and [s.species_id for s in pop.species] == [0]
    with pytest.raises(KeyError, match="not in the population"):
        pop.remove("b")
