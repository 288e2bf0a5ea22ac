"""Genome JSON: round trips, clear errors for malformed, foreign and wrong-version files; pickling."""

from __future__ import annotations

import json
import pickle
from pathlib import Path

import numpy as np
import pytest

from odneat import (
    GenomeMessage,
    InnovationCounter,
    OdneatConfig,
    genome_from_json,
    genome_to_json,
    initial_genome,
    load_genome,
    mutate,
    save_genome,
)
from odneat.genome import Individual
from odneat.serialization import GenomeFormatError, genome_to_dict, individual_from_dict, individual_to_dict


def evolved():
    cfg = OdneatConfig(p_add_node=1.0, p_add_link=1.0, add_node_style="neat")
    g = initial_genome(3, 2, np.random.default_rng(0), cfg, "2.5")
    return mutate(g, np.random.default_rng(1), cfg, InnovationCounter(2))


def test_json_round_trip(tmp_path: Path) -> None:
    g = evolved()
    assert g.n_hidden == 1 and any(not lk.enabled for lk in g.links)
    assert genome_from_json(genome_to_json(g)) == g
    path = tmp_path / "g.json"
    save_genome(g, path)
    assert load_genome(path) == g
    d = json.loads(path.read_text())
    assert d["format"] == "odneat-genome" and d["version"] == 1


def test_individual_round_trip() -> None:
    rec = Individual(evolved(), 0.25, 9, 0.5)
    back = individual_from_dict(json.loads(json.dumps(individual_to_dict(rec))))
    assert (back.genome, back.fitness, back.updates_count, back.energy) == (rec.genome, 0.25, 9, 0.5)


def test_invalid_json(tmp_path: Path) -> None:
    path = tmp_path / "bad.json"
    path.write_text("{not json")
    with pytest.raises(ValueError, match=r"bad.json: not an odNEAT genome: invalid JSON"):
        load_genome(path)



@pytest.mark.parametrize("doc", ["[" * 100_000 + "]" * 100_000, '{"format": ' * 50_000 + "1" + "}" * 50_000])
def test_deeply_nested_json_is_a_format_error(tmp_path: Path, doc: str) -> None:
    """Nesting deeper than the parser's recursion limit raised RecursionError (hardening #9)."""
    with pytest.raises(GenomeFormatError, match="nested too deeply"):
        genome_from_json(doc)
    path = tmp_path / "deep.json"
    path.write_text(doc)
    with pytest.raises(GenomeFormatError, match=r"deep.json: not an odNEAT genome: .*nested too deeply"):
        load_genome(path)


def test_binary_file(tmp_path: Path) -> None:
    path = tmp_path / "blob.json"
    path.write_bytes(b"\xff\xfe\x00\x81")
    with pytest.raises(ValueError, match="not an odNEAT genome"):
        load_genome(path)


@pytest.mark.parametrize(
    ("doc", "message"),
    [
        ([1, 2, 3], "expected a JSON object, got list"),
        ({"format": "neat-python", "version": 1}, "'format' is 'neat-python', expected 'odneat-genome'"),
        ({"nodes": []}, "'format' is None"),
        (
            {"format": "odneat-genome", "version": 2},
            "unsupported odNEAT genome version 2; this odneat reads version 1",
        ),
        ({"format": "odneat-genome"}, "unsupported odNEAT genome version None"),
    ],
)
def test_foreign_and_wrong_version(doc: object, message: str) -> None:
    with pytest.raises(GenomeFormatError, match=message):
        genome_from_json(json.dumps(doc))


def test_malformed_contents() -> None:
    good = genome_to_dict(evolved())
    d = dict(good)
    del d["links"]
    with pytest.raises(ValueError, match="genome has no 'links' field"):
        genome_from_json(json.dumps(d))
    d = json.loads(json.dumps(good))
    d["links"][0]["to"] = 12345
    with pytest.raises(ValueError, match="unknown node"):
        genome_from_json(json.dumps(d))
    d = json.loads(json.dumps(good))
    d["nodes"][0]["type"] = "bias"
    with pytest.raises(ValueError, match=r"nodes\[0\].type must be one of"):
        genome_from_json(json.dumps(d))
    d = json.loads(json.dumps(good))
    d["links"][1]["weight"] = "heavy"
    with pytest.raises(ValueError, match=r"links\[1\].weight has the wrong type"):
        genome_from_json(json.dumps(d))
    d = json.loads(json.dumps(good))
    d["links"][0]["enabled"] = 1
    with pytest.raises(ValueError, match=r"links\[0\].enabled has the wrong type"):
        genome_from_json(json.dumps(d))


def test_messages_and_genomes_pickle() -> None:
    g = evolved()
    g.link_matrix()  # fill the derived cache; it must not travel
    m = GenomeMessage(
        sender_id=2,
        genome=g,
        fitness=0.5,
        updates_count=3,
        adjusted_fitness=0.25,
        energy=0.1,
        species_id=1,
        sent_cycle=40,
    )
    back = pickle.loads(pickle.dumps(m))
    assert back == m and back.genome_id == "2.5"
    assert back.genome._cache == {}
