"""Crossover: matching genes from either parent, disjoint/excess from the fitter, every I/O node kept."""

from __future__ import annotations

import numpy as np

from odneat import Genome, LinkGene, NodeGene, NodeType, OdneatConfig, crossover
from odneat.crossover import order_parents

IO = (
    NodeGene(0, NodeType.INPUT),
    NodeGene(1, NodeType.INPUT),
    NodeGene(2, NodeType.OUTPUT),
    NodeGene(3, NodeType.OUTPUT),
)


def make(gid: str, hidden: tuple[int, ...], links: list[tuple]) -> Genome:
    return Genome(
        gid, IO + tuple(NodeGene(h, NodeType.HIDDEN) for h in hidden), tuple(LinkGene(*lk) for lk in links)
    )


BEST = make("b", (), [(10, 0, 2, 1.0), (20, 1, 2, 2.0), (30, 0, 3, 3.0)])
WORST = make("w", (100,), [(10, 0, 2, -1.0), (20, 1, 2, -2.0), (40, 1, 100, -4.0), (50, 100, 3, -5.0)])


def test_disjoint_and_excess_come_from_the_fitter_parent_only() -> None:
    child = crossover(
        WORST, BEST, np.random.default_rng(0), OdneatConfig(), fitness_a=0.1, fitness_b=0.9, genome_id="0.7"
    )
    assert child.genome_id == "0.7"
    assert [lk.innovation for lk in child.links] == [10, 20, 30]
    assert child.links[2].weight == 3.0
    assert child.hidden_ids == ()  # node 100 only hangs off the worst parent's genes


def test_every_input_and_output_node_is_kept() -> None:
    sparse = make("s", (), [(10, 0, 2, 1.0)])  # inputs 1 and output 3 have no link
    child = crossover(
        sparse, WORST, np.random.default_rng(0), OdneatConfig(), fitness_a=1.0, fitness_b=0.0, genome_id="0.8"
    )
    assert child.input_ids == (0, 1) and child.output_ids == (2, 3)


def test_matching_genes_come_from_either_parent() -> None:
    n = 200
    nodes = (NodeGene(0, NodeType.INPUT),) + tuple(NodeGene(1 + k, NodeType.OUTPUT) for k in range(n))
    a = Genome("a", nodes, tuple(LinkGene(1000 + k, 0, 1 + k, 1.0) for k in range(n)))
    b = Genome("b", nodes, tuple(LinkGene(1000 + k, 0, 1 + k, -1.0) for k in range(n)))
    child = crossover(
        a, b, np.random.default_rng(1), OdneatConfig(), fitness_a=2.0, fitness_b=1.0, genome_id="c"
    )
    w = np.array([lk.weight for lk in child.links])
    assert set(np.unique(w)) == {-1.0, 1.0}
    assert 0.4 < np.mean(w == 1.0) < 0.6


def test_ties_go_to_the_parent_with_fewer_links() -> None:
    assert order_parents(WORST, 0.5, BEST, 0.5) == (BEST, WORST)
    assert order_parents(BEST, 0.5, WORST, 0.5) == (BEST, WORST)
    assert order_parents(WORST, 0.6, BEST, 0.5) == (WORST, BEST)
