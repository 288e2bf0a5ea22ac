"""Mutation operators (docs/odneat_algorithm.md §5.3): pure functions
``(genome, rng, config, ...) -> genome``.

:func:`mutate` applies every operator in the reference's fixed order, each with its own probability: add-link,
add-node, weight mutation. The input genome is never changed; an operator that does nothing returns its input.
New genes take ids from the robot's :class:`~odneat.innovation.InnovationCounter`.
"""

from __future__ import annotations

import numpy as np

from odneat.config import OdneatConfig
from odneat.genes import LinkGene, NodeGene, NodeType
from odneat.genome import Genome
from odneat.innovation import InnovationCounter

__all__ = ["add_link", "add_node", "mutate", "mutate_weights"]


def _node_id(node: NodeGene) -> int:
    return node.id


def _innovation(link: LinkGene) -> int:
    return link.innovation


def _sorted_links(links: tuple[LinkGene, ...] | list[LinkGene]) -> tuple[LinkGene, ...]:
    # genes from other robots may carry larger ids than this robot's next one
    return tuple(sorted(links, key=_innovation))


def add_link(
    genome: Genome, rng: np.random.Generator, config: OdneatConfig, innovations: InnovationCounter
) -> Genome:
    """Add one link with probability ``p_add_link``.

    Up to ``add_link_tries`` random pairs (source: any node; target: any non-input node; self-loops and
    recurrent links allowed) are drawn until one has no enabled link yet; the new link gets a fresh id and a
    U(-W, W) weight.
    """
    if rng.random() >= config.p_add_link:
        return genome
    nodes = genome.nodes
    targets = [n.id for n in nodes if n.type != NodeType.INPUT]
    existing = {(lk.from_id, lk.to_id) for lk in genome.links if lk.enabled}
    for _ in range(config.add_link_tries):
        src = nodes[int(rng.integers(len(nodes)))].id
        dst = targets[int(rng.integers(len(targets)))]
        if (src, dst) not in existing:
            w = float(rng.uniform(-config.weight_range, config.weight_range))
            link = LinkGene(innovations.next(), src, dst, w)
            return Genome(genome.genome_id, genome.nodes, _sorted_links(genome.links + (link,)))
    return genome


def add_node(
    genome: Genome, rng: np.random.Generator, config: OdneatConfig, innovations: InnovationCounter
) -> Genome:
    """Split a random enabled link ``a -> b`` (weight ``w``) with a new hidden node ``h``, with
    ``p_add_node``.

    ``"redirect"`` (the reference): the split gene keeps its innovation, is re-pointed to ``a -> h`` with
    weight 1.0, and a new gene ``h -> b`` gets weight ``w``: +1 node, +1 link. ``"neat"``: the split gene is
    disabled and new genes ``a -> h`` (1.0) and ``h -> b`` (``w``) are added: +1 node, +2 links. The node id
    is drawn before the link ids.
    """
    if rng.random() >= config.p_add_node:
        return genome
    enabled = [k for k, lk in enumerate(genome.links) if lk.enabled]
    if not enabled:
        return genome
    k = enabled[int(rng.integers(len(enabled)))]
    old = genome.links[k]
    h = innovations.next()
    node = NodeGene(h, NodeType.HIDDEN, config.node_bias)
    links = list(genome.links)
    if config.add_node_style == "redirect":
        links[k] = LinkGene(old.innovation, old.from_id, h, 1.0, True)
        links.append(LinkGene(innovations.next(), h, old.to_id, old.weight, True))
    else:
        links[k] = LinkGene(old.innovation, old.from_id, old.to_id, old.weight, False)
        links.append(LinkGene(innovations.next(), old.from_id, h, 1.0, True))
        links.append(LinkGene(innovations.next(), h, old.to_id, old.weight, True))
    nodes = tuple(sorted(genome.nodes + (node,), key=_node_id))
    return Genome(genome.genome_id, nodes, _sorted_links(links))


def mutate_weights(genome: Genome, rng: np.random.Generator, config: OdneatConfig) -> Genome:
    """Per enabled link, with probability ``p_weight_mutate``: re-draw the weight from U(-W, W) with
    probability ``p_weight_replace`` (``1 - p_weight_replace`` under ``reference_weight_replace_inverted``),
    else add U(-weight_perturb, weight_perturb) and clamp to [-W, W].
    """
    wr = config.weight_range
    p_change = config.p_weight_mutate
    p_replace = config.p_weight_replace
    inverted = config.reference_weight_replace_inverted
    wp = config.weight_perturb
    changed = False
    links = list(genome.links)
    for k, lk in enumerate(links):
        if not lk.enabled or rng.random() >= p_change:
            continue
        u = rng.random()
        # the reference tests `if (pWeightReplaced < rand)`: replace when u > p_replace
        replace = (u > p_replace) if inverted else (u < p_replace)
        # low + (high - low) * random() is how numpy's Generator.uniform draws a scalar: the same value and stream
        if replace:
            w = -wr + (wr - -wr) * rng.random()
        else:
            w = lk.weight + (-wp + (wp - -wp) * rng.random())
            w = min(max(w, -wr), wr)
        links[k] = LinkGene(lk.innovation, lk.from_id, lk.to_id, w, lk.enabled)
        changed = True
    if not changed:
        return genome
    return genome._same_structure(genome.genome_id, tuple(links))  # only weights changed


def mutate(
    genome: Genome, rng: np.random.Generator, config: OdneatConfig, innovations: InnovationCounter
) -> Genome:
    """Apply add-link, add-node and weight mutation in that order (every operator on every child, as in the
    reference: its global mutation probability is never checked)."""
    g = add_link(genome, rng, config, innovations)
    g = add_node(g, rng, config, innovations)
    return mutate_weights(g, rng, config)
