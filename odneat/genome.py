"""Genomes (plain, immutable gene data) and the mutable evaluation record each population keeps per genome.

A :class:`Genome` is the structure only: its id ``"<robot>.<k>"`` (docs/odneat_algorithm.md §2.3), node genes
sorted by id and link genes sorted by innovation. Being immutable it is shared, not copied, between robots and
messages. What changes while a genome is evaluated (fitness, sample count, last energy, species) is a
population's (its arrays, :mod:`odneat.state`); an :class:`Individual` is that record as a plain object: what
:meth:`Population.insert <odneat.population.Population.insert>` takes and what a population's queries return.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from odneat.genes import LinkGene, NodeGene, NodeType
from odneat.innovation import initial_link_id, initial_node_ids

if TYPE_CHECKING:
    from odneat.config import OdneatConfig
    from odneat.population import Species

__all__ = [
    "MAX_GENE_ID",
    "Genome",
    "Individual",
    "check_records",
    "genome_id_for",
    "initial_genome",
    "is_finite_real",
    "is_int_in",
]


def genome_id_for(robot_id: int, k: int) -> str:
    """The id of robot ``robot_id``'s ``k``-th controller (``k`` starts at 1 for the initial genome)."""
    return f"{robot_id}.{k}"


#: node ids and innovations stay below this: the kernels compare them as float64 (:meth:`Genome.link_matrix`)
MAX_GENE_ID = 2**53


def is_finite_real(value: object) -> bool:
    """Whether ``value`` is a finite real number (an int or float, numpy's included; not a bool). Plain floats and
    ints are answered without the ``numbers`` ABC checks (a few hundred ns each): hot paths check every received
    genome's records with it."""
    t = type(value)
    if t is float or t is int:
        return math.isfinite(value)  # type: ignore[arg-type]
    return not isinstance(value, bool) and isinstance(value, numbers.Real) and math.isfinite(value)


def is_int_in(value: object, lo: int, hi: int) -> bool:
    """Whether ``value`` is an int (numpy's included; not a bool) with ``lo <= value < hi``."""
    if type(value) is int:
        return lo <= value < hi  # type: ignore[operator]
    return not isinstance(value, bool) and isinstance(value, numbers.Integral) and lo <= value < hi


def check_records(label: str, rec: object) -> None:
    """Raise ValueError unless ``rec``'s ``fitness`` and ``energy`` are finite numbers and its ``updates_count`` an
    int in [0, 2**53] (the population's records are float64): an :class:`Individual` entering a population, a
    received message. ``label`` starts the message (``"genome 3.1"``)."""
    for name in ("fitness", "energy"):
        v = getattr(rec, name)
        if not is_finite_real(v):
            raise ValueError(f"{label}: {name} must be a finite number, got {v!r}")
    c = rec.updates_count  # type: ignore[attr-defined]
    if not is_int_in(c, 0, 2**53 + 1):
        raise ValueError(f"{label}: updates_count must be an int in [0, 2**53], got {c!r}")


def _check_id(genome_id: str, what: str, value: object) -> None:
    if not is_int_in(value, 0, MAX_GENE_ID):
        raise ValueError(f"genome {genome_id}: {what} must be an int in [0, 2**53), got {value!r}")


def _check_finite(genome_id: str, what: str, value: object) -> None:
    if not is_finite_real(value):
        raise ValueError(f"genome {genome_id}: {what} must be a finite number, got {value!r}")


#: ``Genome._cache`` entries that depend on the genes' structure only (not on weights)
_STRUCTURE_CACHE = frozenset({"ids1", "ids2", "ids3", "n_enabled", "topology"})


@dataclass(frozen=True)
class Genome:
    """NEAT genome: ``genome_id``, ``nodes`` (sorted by id) and ``links`` (sorted by innovation).

    Validated on construction: node ids and innovations ints in [0, 2**53) (exact in the float64 link matrices the
    kernels compare), unique node ids, at least one input and one output, links between existing nodes and never
    into an input, unique innovations that do not collide with node ids, finite biases and weights.
    """

    genome_id: str
    nodes: tuple[NodeGene, ...]
    links: tuple[LinkGene, ...]
    _cache: dict[str, Any] = field(default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not isinstance(self.genome_id, str) or not self.genome_id:
            raise ValueError(f"genome_id must be a non-empty str, got {self.genome_id!r}")
        nodes, links = tuple(self.nodes), tuple(self.links)
        object.__setattr__(self, "nodes", nodes)
        object.__setattr__(self, "links", links)
        kinds: dict[int, NodeType] = {}
        last = -1
        for n in nodes:
            if not isinstance(n, NodeGene):
                raise TypeError(f"genome {self.genome_id}: nodes must be NodeGene, got {n!r}")
            _check_id(self.genome_id, "node id", n.id)
            _check_finite(self.genome_id, f"node {n.id}: bias", n.bias)
            if n.id <= last:
                raise ValueError(
                    f"genome {self.genome_id}: node ids must be unique and sorted, got {n.id} after {last}"
                )
            last = n.id
            kinds[n.id] = n.type if type(n.type) is NodeType else NodeType(n.type)
        if NodeType.INPUT not in kinds.values() or NodeType.OUTPUT not in kinds.values():
            raise ValueError(f"genome {self.genome_id}: needs at least one input and one output node")
        last = -1
        for link in links:
            if not isinstance(link, LinkGene):
                raise TypeError(f"genome {self.genome_id}: links must be LinkGene, got {link!r}")
            _check_id(self.genome_id, "link innovation", link.innovation)
            _check_finite(self.genome_id, f"link {link.innovation}: weight", link.weight)
            if link.innovation <= last:
                raise ValueError(
                    f"genome {self.genome_id}: link innovations must be unique and sorted, got "
                    f"{link.innovation} after {last}"
                )
            last = link.innovation
            if link.innovation in kinds:
                raise ValueError(
                    f"genome {self.genome_id}: link innovation {link.innovation} collides with a node id"
                )
            if link.from_id not in kinds or link.to_id not in kinds:
                raise ValueError(
                    f"genome {self.genome_id}: link {link.innovation} connects unknown node "
                    f"{link.from_id} -> {link.to_id}"
                )
            if kinds[link.to_id] == NodeType.INPUT:
                raise ValueError(
                    f"genome {self.genome_id}: link {link.innovation} targets input node {link.to_id}"
                )

    def __reduce__(self) -> tuple[Any, ...]:
        # the derived caches (numpy arrays) are rebuilt on demand, so they do not travel
        return (Genome, (self.genome_id, self.nodes, self.links))

    def with_id(self, genome_id: str) -> Genome:
        """The same genes under another genome id."""
        if not isinstance(genome_id, str) or not genome_id:
            raise ValueError(f"genome_id must be a non-empty str, got {genome_id!r}")
        return self._same_structure(genome_id, self.links)

    def _same_structure(self, genome_id: str, links: tuple[LinkGene, ...]) -> Genome:
        """A genome with this one's nodes and ``links``, which must differ from this genome's links in weights
        at most (same innovations, end-points and enabled flags, in the same order): the checks of
        ``__post_init__`` cannot fail then, so they are skipped."""
        g = object.__new__(Genome)
        object.__setattr__(g, "genome_id", genome_id)
        object.__setattr__(g, "nodes", self.nodes)
        object.__setattr__(g, "links", links)
        # what depends on the structure only carries over; the weights' caches (links matrix, network) do not
        object.__setattr__(g, "_cache", {k: v for k, v in self._cache.items() if k in _STRUCTURE_CACHE})
        return g

    def _ids(self, kind: NodeType) -> tuple[int, ...]:
        key = f"ids{int(kind)}"
        ids = self._cache.get(key)
        if ids is None:
            ids = tuple(n.id for n in self.nodes if n.type == kind)
            self._cache[key] = ids
        return ids

    @property
    def input_ids(self) -> tuple[int, ...]:
        """Input node ids in ascending order; input ``k`` of the sensor vector feeds ``input_ids[k]``."""
        return self._ids(NodeType.INPUT)

    @property
    def output_ids(self) -> tuple[int, ...]:
        """Output node ids in ascending order; output ``k`` of the network is ``output_ids[k]``."""
        return self._ids(NodeType.OUTPUT)

    @property
    def hidden_ids(self) -> tuple[int, ...]:
        """Hidden node ids in ascending order."""
        return self._ids(NodeType.HIDDEN)

    @property
    def n_inputs(self) -> int:
        """Number of input nodes."""
        return len(self.input_ids)

    @property
    def n_outputs(self) -> int:
        """Number of output nodes."""
        return len(self.output_ids)

    @property
    def n_hidden(self) -> int:
        """Number of hidden nodes."""
        return len(self.hidden_ids)

    @property
    def n_enabled_links(self) -> int:
        """Number of enabled link genes."""
        n = self._cache.get("n_enabled")
        if n is None:
            n = sum(1 for link in self.links if link.enabled)
            self._cache["n_enabled"] = n
        return n

    @property
    def max_id(self) -> int:
        """The largest node id or innovation in the genome."""
        return max([n.id for n in self.nodes] + [link.innovation for link in self.links])

    @property
    def topology_key(self) -> tuple[frozenset[tuple[int, int, int]], frozenset[tuple[int, int]]]:
        """The reference's equality key: link genes (innovation, from, to) and node genes (id, type)."""
        key = self._cache.get("topology")
        if key is None:
            key = (
                frozenset(link.key for link in self.links),
                frozenset((n.id, int(n.type)) for n in self.nodes),
            )
            self._cache["topology"] = key
        return key

    def link_matrix(self) -> np.ndarray:
        """Enabled links as an ``(L, 4)`` float64 array ``[innovation, from, to, weight]`` (for distances)."""
        arr = self._cache.get("link_matrix")
        if arr is None:
            rows = [
                (float(lk.innovation), float(lk.from_id), float(lk.to_id), lk.weight)
                for lk in self.links
                if lk.enabled
            ]
            arr = np.array(rows, dtype=np.float64).reshape(len(rows), 4)
            arr.setflags(write=False)
            self._cache["link_matrix"] = arr
        return arr


@dataclass(slots=True, eq=False)
class Individual:
    """One genome in a robot's internal population with its evaluation state (docs/odneat_algorithm.md §2.3).

    ``fitness`` is the running mean of ``updates_count`` energy samples; ``energy`` the most recent energy
    (for a received genome: the sender's energy when it sent); ``species`` is local and set by the population.
    A population hands these out as snapshots: the values when it was asked (its species a live view).
    """

    genome: Genome
    fitness: float = 0.0
    updates_count: int = 0
    energy: float = 0.0
    species: Species | None = field(default=None, repr=False)

    @property
    def genome_id(self) -> str:
        """The genome's id."""
        return self.genome.genome_id

    @property
    def adjusted_fitness(self) -> float:
        """Shared fitness: ``fitness / |species|`` (``fitness`` when not in a species)."""
        n = 0 if self.species is None else len(self.species)
        return self.fitness if n == 0 else self.fitness / n


def initial_genome(
    n_inputs: int, n_outputs: int, rng: np.random.Generator, config: OdneatConfig, genome_id: str
) -> Genome:
    """Inputs fully connected to outputs with the deterministic ids of docs/odneat_algorithm.md §4 and
    U(-W, W) weights.

    Node ids: inputs ``0..I-1``, outputs ``I..I+O-1``; link ``i -> j`` has id ``I + O + i*O + j``. The weights
    are drawn in that (input-major) order from ``rng``.
    """
    in_ids, out_ids = initial_node_ids(n_inputs, n_outputs)
    bias = config.node_bias
    nodes = tuple(
        [NodeGene(i, NodeType.INPUT, bias) for i in in_ids]
        + [NodeGene(o, NodeType.OUTPUT, bias) for o in out_ids]
    )
    w = rng.uniform(-config.weight_range, config.weight_range, size=n_inputs * n_outputs)
    links = tuple(
        LinkGene(initial_link_id(i, j, n_inputs, n_outputs), i, out_ids[j], float(w[i * n_outputs + j]))
        for i in range(n_inputs)
        for j in range(n_outputs)
    )
    return Genome(genome_id, nodes, links)
