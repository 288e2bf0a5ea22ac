"""Mutation operators: both add-node styles, add-link, weight mutation (fixed and inverted test), purity."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from odneat import (
    Genome,
    InnovationCounter,
    LinkGene,
    NodeGene,
    NodeType,
    OdneatConfig,
    add_link,
    add_node,
    initial_genome,
    mutate,
    mutate_weights,
)
from odneat.innovation import max_initial_id


def rng(seed: int = 0) -> np.random.Generator:
    return np.random.default_rng(seed)


def test_add_node_redirect_gives_one_node_one_link() -> None:
    cfg = OdneatConfig(p_add_node=1.0, add_node_style="redirect")
    g = initial_genome(2, 1, rng(), cfg, "0.1")
    before = copy.deepcopy(g)
    child = add_node(g, rng(1), cfg, InnovationCounter(0))
    assert g == before  # pure
    assert (child.n_hidden, len(child.nodes), len(child.links)) == (1, 4, 3)
    h = child.hidden_ids[0]
    assert h > max_initial_id(2, 1)
    old = {lk.innovation: lk for lk in g.links}
    redirected = [lk for lk in child.links if lk.innovation in old and lk.to_id == h]
    assert len(redirected) == 1
    split = old[redirected[0].innovation]
    assert redirected[0].from_id == split.from_id and redirected[0].weight == 1.0
    new = [lk for lk in child.links if lk.innovation not in old]
    assert len(new) == 1 and (new[0].from_id, new[0].to_id, new[0].weight) == (h, split.to_id, split.weight)
    assert new[0].innovation > h  # node id drawn first; node and link ids never collide
    assert all(lk.enabled for lk in child.links)


def test_add_node_neat_gives_one_node_two_links_one_disabled() -> None:
    cfg = OdneatConfig(p_add_node=1.0, add_node_style="neat")
    g = initial_genome(2, 1, rng(), cfg, "0.1")
    child = add_node(g, rng(1), cfg, InnovationCounter(0))
    assert (child.n_hidden, len(child.links)) == (1, 4)
    disabled = [lk for lk in child.links if not lk.enabled]
    assert len(disabled) == 1
    original = next(lk for lk in g.links if lk.innovation == disabled[0].innovation)
    assert disabled[0].key == original.key and disabled[0].weight == original.weight
    h = child.hidden_ids[0]
    into = next(lk for lk in child.links if lk.to_id == h)
    out = next(lk for lk in child.links if lk.from_id == h)
    assert (into.from_id, into.weight) == (original.from_id, 1.0)
    assert (out.to_id, out.weight) == (original.to_id, original.weight)


def test_add_link_adds_a_new_pair_never_into_an_input() -> None:
    cfg = OdneatConfig(p_add_link=1.0)
    g = initial_genome(
        1, 1, rng(), cfg, "0.1"
    )  # only 0 -> 1 exists; the one free pair is the self-loop 1 -> 1
    child = add_link(g, rng(2), cfg, InnovationCounter(4))
    assert len(child.links) == 2
    new = child.links[-1]
    assert (new.from_id, new.to_id) == (1, 1) and -10 <= new.weight <= 10
    assert new.innovation > max_initial_id(1, 1) and new.innovation & 0xFFFF == 4
    # no free pair left: 30 tries fail and the genome comes back unchanged
    assert add_link(child, rng(3), cfg, InnovationCounter(4)) is child


def test_zero_probabilities_change_nothing() -> None:
    cfg = OdneatConfig(p_add_link=0.0, p_add_node=0.0, p_weight_mutate=0.0)
    g = initial_genome(3, 2, rng(), cfg, "0.1")
    assert mutate(g, rng(5), cfg, InnovationCounter(0)) is g


def zero_weight_genome(n_in: int, n_out: int, w: float = 0.0) -> Genome:
    nodes = tuple(
        [NodeGene(i, NodeType.INPUT) for i in range(n_in)]
        + [NodeGene(n_in + j, NodeType.OUTPUT) for j in range(n_out)]
    )
    links = tuple(
        LinkGene(n_in + n_out + i * n_out + j, i, n_in + j, w) for i in range(n_in) for j in range(n_out)
    )
    return Genome("z.1", nodes, links)


@pytest.mark.parametrize(("inverted", "lo", "hi"), [(False, 0.02, 0.08), (True, 0.85, 0.95)])
def test_weight_replacement_rate(inverted: bool, lo: float, hi: float) -> None:
    # all weights 0: a perturbation stays within 0.5, a replacement from U(-10, 10) leaves it with p = 0.95
    cfg = OdneatConfig(p_weight_mutate=1.0, p_weight_replace=0.05, reference_weight_replace_inverted=inverted)
    g = zero_weight_genome(50, 40)
    child = mutate_weights(g, rng(11), cfg)
    big = np.mean([abs(lk.weight) > 0.5 for lk in child.links])
    assert lo < big < hi


def test_perturbation_is_clamped_to_the_weight_range() -> None:
    cfg = OdneatConfig(p_weight_mutate=1.0, p_weight_replace=0.0)
    child = mutate_weights(zero_weight_genome(10, 10, w=10.0), rng(3), cfg)
    w = np.array([lk.weight for lk in child.links])
    assert (w <= 10.0).all() and (w >= 9.5).all() and (w == 10.0).any()


def test_mutation_rate_per_link() -> None:
    cfg = OdneatConfig(p_weight_mutate=0.3, p_weight_replace=0.0)
    g = zero_weight_genome(40, 40)
    changed = np.mean([lk.weight != 0.0 for lk in mutate_weights(g, rng(4), cfg).links])
    assert 0.26 < changed < 0.34


def test_genes_from_other_robots_stay_sorted() -> None:
    # a received genome carries a hidden node from robot 9 with a larger id than robot 0's next id
    cfg = OdneatConfig(p_add_node=1.0)
    donor = add_node(initial_genome(2, 1, rng(), cfg, "9.1"), rng(1), cfg, InnovationCounter(9, start=50))
    child = add_node(donor, rng(2), cfg, InnovationCounter(0))
    assert [n.id for n in child.nodes] == sorted(n.id for n in child.nodes)
    assert [lk.innovation for lk in child.links] == sorted(lk.innovation for lk in child.links)
