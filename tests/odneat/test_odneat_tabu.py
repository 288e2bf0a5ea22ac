"""Tabu list: rejection within the threshold, refresh on a match, expiry, capacity."""

from __future__ import annotations

from odneat import Genome, LinkGene, NodeGene, NodeType, OdneatConfig, TabuList

NODES = (NodeGene(0, NodeType.INPUT), NodeGene(1, NodeType.OUTPUT))


def genome(gid: str, w: float) -> Genome:
    return Genome(gid, NODES, (LinkGene(2, 0, 1, w),))


def test_rejects_within_threshold_only() -> None:
    tabu = TabuList(OdneatConfig())
    tabu.add(genome("bad", 0.0), now=0)
    assert tabu.check(genome("near", 2.4), now=1)  # distance 0.4 * 2.4 = 0.96 < 1.0
    assert not tabu.check(genome("far", 2.6), now=1)  # 1.04


def test_entries_expire_after_50_cycles_unrefreshed() -> None:
    tabu = TabuList(OdneatConfig())
    tabu.add(genome("bad", 0.0), now=10)
    assert tabu.find_similar(genome("x", 0.0), now=60) is not None  # timer 49 during cycle 60's receive
    assert tabu.find_similar(genome("x", 0.0), now=61) is None
    tabu.purge(61)
    assert len(tabu) == 0


def test_a_match_refreshes_the_entry() -> None:
    tabu = TabuList(OdneatConfig())
    tabu.add(genome("bad", 0.0), now=0)
    assert tabu.check(genome("x", 0.1), now=40)  # refreshed at 40
    assert tabu.check(genome("x", 0.1), now=90)
    assert not tabu.check(genome("x", 0.1), now=141)


def test_capacity_drops_the_oldest() -> None:
    tabu = TabuList(OdneatConfig(tabu_capacity=3, tabu_expiry=1000))
    for k in range(4):
        tabu.add(genome(f"g{k}", 3.0 * k), now=k)
    assert [e.genome.genome_id for e in tabu.entries] == ["g1", "g2", "g3"]
