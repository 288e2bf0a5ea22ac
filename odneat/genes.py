"""Node and link genes (docs/odneat_algorithm.md §2.1-2.2): immutable records with the reference's equality
rules."""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

__all__ = ["LinkGene", "NodeGene", "NodeType"]


class NodeType(IntEnum):
    """Node kinds, numbered as in the reference code (the macro-neuron kinds 4-6 are not used)."""

    INPUT = 1
    OUTPUT = 2
    HIDDEN = 3


@dataclass(frozen=True)
class NodeGene:
    """A neuron: id, kind and fixed bias (added to the weighted input sum; input nodes ignore it)."""

    id: int
    type: NodeType
    bias: float = 1.0

    def same_gene(self, other: NodeGene) -> bool:
        """The reference's node equality: same id and same type (the bias is ignored)."""
        return self.id == other.id and self.type == other.type


@dataclass(frozen=True)
class LinkGene:
    """A connection ``from_id -> to_id`` with its innovation id (node and link ids share one id space)."""

    innovation: int
    from_id: int
    to_id: int
    weight: float
    enabled: bool = True

    def same_gene(self, other: LinkGene) -> bool:
        """The reference's link equality: same innovation, source and target; the weight is ignored."""
        return (
            self.innovation == other.innovation
            and self.from_id == other.from_id
            and self.to_id == other.to_id
        )

    @property
    def key(self) -> tuple[int, int, int]:
        """``(innovation, from_id, to_id)``: the identity used by :meth:`same_gene`."""
        return (self.innovation, self.from_id, self.to_id)
