"""Genome files: JSON with a format tag and a version (``{"format": "odneat-genome", "version": 1, ...}``).

A file that is not JSON, not an odNEAT genome, of another version, or structurally broken raises a
``ValueError`` that says which. Optional evaluation fields (fitness, sample count, energy) round-trip too.
"""

from __future__ import annotations

import json
import math
import os
from typing import Any

from odneat.genes import LinkGene, NodeGene, NodeType
from odneat.genome import Genome, Individual

__all__ = [
    "FORMAT",
    "VERSION",
    "GenomeFormatError",
    "genome_from_dict",
    "genome_from_json",
    "genome_to_dict",
    "genome_to_json",
    "individual_from_dict",
    "individual_to_dict",
    "load_genome",
    "save_genome",
]

FORMAT = "odneat-genome"


class GenomeFormatError(ValueError):
    """A genome file or dict that is not valid JSON, not an odNEAT genome, of another version, or broken."""


VERSION = 1


def genome_to_dict(genome: Genome) -> dict[str, Any]:
    """The JSON-ready dict of ``genome``."""
    return {
        "format": FORMAT,
        "version": VERSION,
        "genome_id": genome.genome_id,
        "nodes": [{"id": n.id, "type": NodeType(n.type).name.lower(), "bias": n.bias} for n in genome.nodes],
        "links": [
            {
                "innovation": lk.innovation,
                "from": lk.from_id,
                "to": lk.to_id,
                "weight": lk.weight,
                "enabled": lk.enabled,
            }
            for lk in genome.links
        ],
    }


def individual_to_dict(ind: Individual) -> dict[str, Any]:
    """:func:`genome_to_dict` plus ``fitness``, ``updates_count`` and ``energy``."""
    d = genome_to_dict(ind.genome)
    d["fitness"] = ind.fitness
    d["updates_count"] = ind.updates_count
    d["energy"] = ind.energy
    return d


def _field(d: dict[str, Any], key: str, types: type | tuple[type, ...], where: str) -> Any:
    if key not in d:
        raise GenomeFormatError(f"malformed odNEAT genome: {where} has no {key!r} field")
    value = d[key]
    if isinstance(value, bool) and bool not in (types if isinstance(types, tuple) else (types,)):
        raise GenomeFormatError(f"malformed odNEAT genome: {where}.{key} must be {types}, got {value!r}")
    if not isinstance(value, types):
        raise GenomeFormatError(
            f"malformed odNEAT genome: {where}.{key} has the wrong type ({type(value).__name__})"
        )
    if isinstance(value, float) and not math.isfinite(value):
        raise GenomeFormatError(f"malformed odNEAT genome: {where}.{key} must be finite, got {value!r}")
    return value


def _number(d: dict[str, Any], key: str, where: str) -> float:
    """The int or float field ``key`` as a finite float (an int too large for a float is refused)."""
    value = _field(d, key, (int, float), where)
    try:
        return float(value)
    except OverflowError:
        raise GenomeFormatError(f"malformed odNEAT genome: {where}.{key} must be finite, got an int of "
                                f"{len(str(abs(value)))} digits") from None


def _check_header(d: Any) -> None:
    if not isinstance(d, dict):
        raise GenomeFormatError(f"not an odNEAT genome: expected a JSON object, got {type(d).__name__}")
    if d.get("format") != FORMAT:
        raise GenomeFormatError(f"not an odNEAT genome: 'format' is {d.get('format')!r}, expected {FORMAT!r}")
    version = d.get("version")
    if version != VERSION or isinstance(version, bool):
        raise GenomeFormatError(
            f"unsupported odNEAT genome version {version!r}; this odneat reads version {VERSION}"
        )


def genome_from_dict(d: Any) -> Genome:
    """The genome stored in ``d`` (see :func:`genome_to_dict`); ValueError if it is not a valid one."""
    _check_header(d)
    genome_id = _field(d, "genome_id", str, "genome")
    nodes_raw = _field(d, "nodes", list, "genome")
    links_raw = _field(d, "links", list, "genome")
    kinds = {t.name.lower(): t for t in NodeType}
    nodes = []
    for k, n in enumerate(nodes_raw):
        where = f"nodes[{k}]"
        if not isinstance(n, dict):
            raise GenomeFormatError(f"malformed odNEAT genome: {where} must be an object")
        kind = _field(n, "type", str, where)
        if kind not in kinds:
            raise GenomeFormatError(
                f"malformed odNEAT genome: {where}.type must be one of {sorted(kinds)}, got {kind!r}"
            )
        nodes.append(
            NodeGene(_field(n, "id", int, where), kinds[kind], _number(n, "bias", where))
        )
    links = []
    for k, lk in enumerate(links_raw):
        where = f"links[{k}]"
        if not isinstance(lk, dict):
            raise GenomeFormatError(f"malformed odNEAT genome: {where} must be an object")
        links.append(
            LinkGene(
                _field(lk, "innovation", int, where),
                _field(lk, "from", int, where),
                _field(lk, "to", int, where),
                _number(lk, "weight", where),
                _field(lk, "enabled", bool, where),
            )
        )
    try:
        return Genome(
            genome_id,
            tuple(sorted(nodes, key=lambda n: n.id)),
            tuple(sorted(links, key=lambda lk: lk.innovation)),
        )
    except (ValueError, TypeError) as exc:
        raise GenomeFormatError(f"malformed odNEAT genome: {exc}") from exc


def individual_from_dict(d: Any) -> Individual:
    """The genome of ``d`` with its optional ``fitness``/``updates_count``/``energy`` (default 0)."""
    genome = genome_from_dict(d)
    fitness = _number(d, "fitness", "genome") if "fitness" in d else 0.0
    count = int(_field(d, "updates_count", int, "genome")) if "updates_count" in d else 0
    if not 0 <= count <= 2**53:
        raise GenomeFormatError(f"malformed odNEAT genome: genome.updates_count must be in [0, 2**53], got {count}")
    energy = _number(d, "energy", "genome") if "energy" in d else 0.0
    return Individual(genome, fitness, count, energy)


def genome_to_json(genome: Genome, *, indent: int | None = 2) -> str:
    """``genome`` as a JSON string."""
    return json.dumps(genome_to_dict(genome), indent=indent)


def genome_from_json(text: str) -> Genome:
    """Parse a genome from a JSON string; ValueError if the text is not JSON or not a valid genome."""
    try:
        d = json.loads(text)
    except json.JSONDecodeError as exc:
        raise GenomeFormatError(f"not an odNEAT genome: invalid JSON ({exc})") from exc
    except RecursionError:  # the parser recurses per nesting level; a genome is 3 levels deep
        raise GenomeFormatError("not an odNEAT genome: the JSON is nested too deeply") from None
    return genome_from_dict(d)


def save_genome(genome: Genome, path: str | os.PathLike[str]) -> None:
    """Write ``genome`` to ``path`` as JSON."""
    with open(path, "w", encoding="utf-8") as f:
        f.write(genome_to_json(genome))
        f.write("\n")


def load_genome(path: str | os.PathLike[str]) -> Genome:
    """Read a genome written by :func:`save_genome`; ValueError naming the file if it is not a valid one."""
    try:
        with open(path, encoding="utf-8") as f:
            text = f.read()
    except UnicodeDecodeError as exc:
        raise GenomeFormatError(f"{os.fspath(path)}: not an odNEAT genome (not UTF-8 text)") from exc
    try:
        return genome_from_json(text)
    except ValueError as exc:
        raise GenomeFormatError(f"{os.fspath(path)}: {exc}") from exc
