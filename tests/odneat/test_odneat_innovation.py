"""Innovation ids: robot-local, strictly increasing, unique across robots; the initial genome's fixed ids."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from odneat import InnovationCounter, OdneatConfig, OdneatLearner, initial_genome
from odneat.innovation import MAX_ROBOT_ID, initial_link_id, max_initial_id, robot_of


def test_ids_strictly_increasing_in_a_tight_loop() -> None:
    c = InnovationCounter(3)
    ids = [c.next() for _ in range(20_000)]
    assert all(b > a for a, b in itertools.pairwise(ids))
    assert len(set(ids)) == len(ids)
    assert min(ids) > max_initial_id(100, 100)
    assert {robot_of(i) for i in ids} == {3}


def test_ids_unique_across_robots() -> None:
    seen: set[int] = set()
    for robot in (0, 1, 2, 17, MAX_ROBOT_ID):
        c = InnovationCounter(robot)
        ids = {c.next() for _ in range(2_000)}
        assert not ids & seen
        seen |= ids


def test_robot_id_is_validated() -> None:
    with pytest.raises(ValueError, match="robot_id must be in"):
        InnovationCounter(MAX_ROBOT_ID + 1)
    with pytest.raises(TypeError, match="robot_id must be an int"):
        InnovationCounter("a")  # type: ignore[arg-type]


def test_initial_genome_ids_follow_the_reference_layout() -> None:
    g = initial_genome(7, 2, np.random.default_rng(0), OdneatConfig(), "0.1")
    assert g.input_ids == tuple(range(7)) and g.output_ids == (7, 8)
    assert [lk.innovation for lk in g.links] == list(range(9, 9 + 14))
    assert initial_link_id(3, 1, 7, 2) == 7 + 2 + 3 * 2 + 1
    link = next(lk for lk in g.links if lk.innovation == 16)
    assert (link.from_id, link.to_id) == (3, 8)
    assert all(-10.0 <= lk.weight <= 10.0 for lk in g.links)


def test_initial_genome_ids_are_the_same_on_every_robot() -> None:
    cfg = OdneatConfig()
    a = OdneatLearner(0, 7, 2, cfg, np.random.default_rng(1)).active_genome
    b = OdneatLearner(5, 7, 2, cfg, np.random.default_rng(2)).active_genome
    assert a.genome_id == "0.1" and b.genome_id == "5.1"
    assert [lk.key for lk in a.links] == [lk.key for lk in b.links]
    assert a.nodes == b.nodes
    assert [lk.weight for lk in a.links] != [lk.weight for lk in b.links]
