"""Crossover (docs/odneat_algorithm.md §5.2): a pure function of two parent genomes and their raw fitness.

The fitter parent (on equal fitness: the one with fewer links; then the first) is ``best``. Matching link
genes (same innovation, source and target) come from either parent with probability 1/2, with that parent's
weight and enabled flag; disjoint and excess genes come from ``best`` only. The child keeps every input and
output node of ``best`` (the reference would drop unlinked ones, docs/odneat_algorithm.md §13-P9) plus the
end-points of its links. There is no weight averaging and no NEAT "disable with 0.75".
"""

from __future__ import annotations

import numpy as np

from odneat.config import OdneatConfig
from odneat.genes import LinkGene, NodeGene, NodeType
from odneat.genome import Genome

__all__ = ["crossover", "order_parents"]


def order_parents(a: Genome, fitness_a: float, b: Genome, fitness_b: float) -> tuple[Genome, Genome]:
    """``(best, worst)``: higher raw fitness first; ties go to fewer links, then to ``a``."""
    if fitness_a > fitness_b:
        return a, b
    if fitness_b > fitness_a:
        return b, a
    if len(b.links) < len(a.links):
        return b, a
    return a, b


def crossover(
    a: Genome,
    b: Genome,
    rng: np.random.Generator,
    config: OdneatConfig,
    *,
    fitness_a: float,
    fitness_b: float,
    genome_id: str,
) -> Genome:
    """The child of parents ``a`` and ``b`` (raw fitness ``fitness_a``/``fitness_b``), named ``genome_id``."""
    del config  # no crossover parameter beyond p_crossover, which the caller applies
    best, worst = order_parents(a, fitness_a, b, fitness_b)
    worst_by_innov = {lk.innovation: lk for lk in worst.links}
    nodes_of: dict[int, NodeGene] = {}
    for n in worst.nodes:
        nodes_of[n.id] = n
    for n in best.nodes:  # the fitter parent's copy wins
        nodes_of[n.id] = n
    links: list[LinkGene] = []
    for lk in best.links:
        other = worst_by_innov.get(lk.innovation)
        if other is not None and other.same_gene(lk) and rng.random() < 0.5:
            links.append(other)
        else:
            links.append(lk)
    keep = {n.id for n in best.nodes if n.type != NodeType.HIDDEN}
    for lk in links:
        keep.add(lk.from_id)
        keep.add(lk.to_id)
    nodes = tuple(nodes_of[nid] for nid in sorted(keep))
    return Genome(genome_id, nodes, tuple(links))
