"""Compatibility distance: hand-computed excess, disjoint and mean weight difference; the 0/0 guards."""

from __future__ import annotations

import math

import pytest

from odneat import (
    Genome,
    LinkGene,
    NodeGene,
    NodeType,
    OdneatConfig,
    compatibility_distance,
    compatibility_terms,
)


def make(gid: str, hidden: tuple[int, ...], links: list[tuple]) -> Genome:
    nodes = [
        NodeGene(0, NodeType.INPUT),
        NodeGene(1, NodeType.INPUT),
        NodeGene(2, NodeType.OUTPUT),
        NodeGene(3, NodeType.OUTPUT),
    ] + [NodeGene(h, NodeType.HIDDEN) for h in hidden]
    return Genome(gid, tuple(nodes), tuple(LinkGene(*lk) for lk in links))


# A: 10, 20, 30, 50 (1->3), 80;  B: 10, 20, 40, 50 (0->3: same innovation, other source), 90, 95
A = make(
    "a", (100,), [(10, 0, 2, 1.0), (20, 1, 2, -2.0), (30, 0, 3, 0.3), (50, 1, 3, 0.7), (80, 0, 100, 1.0)]
)
B = make(
    "b",
    (101,),
    [
        (10, 0, 2, 0.5),
        (20, 1, 2, 1.0),
        (40, 1, 3, 0.1),
        (50, 0, 3, 0.2),
        (90, 0, 101, 1.0),
        (95, 101, 2, 1.0),
    ],
)


def test_hand_computed_terms() -> None:
    # r = min(80, 95) = 80. Matching: 10, 20 (|dw| = 0.5, 3.0). Disjoint (< 80): 30, 40, and 50 counted once.
    # Excess (>= 80): 80, 90, 95. N = max(5, 6) = 6.
    t = compatibility_terms(A, B)
    assert (t.excess, t.disjoint, t.matching, t.n) == (3, 3, 2, 6)
    assert t.mean_weight_diff == pytest.approx(1.75)


def test_hand_computed_distance() -> None:
    # 1.0 * 3/6 + 1.0 * 3/6 + 0.4 * 1.75 = 1.7
    assert compatibility_distance(A, B, OdneatConfig()) == pytest.approx(1.7)
    assert compatibility_distance(B, A, OdneatConfig()) == pytest.approx(1.7)
    cfg = OdneatConfig(c_excess=2.0, c_disjoint=0.5, c_weight=1.0)
    # 2 * 0.5 + 0.5 * 0.5 + 1.75 = 3.0
    assert compatibility_distance(A, B, cfg) == pytest.approx(3.0)


def test_disabled_links_do_not_count() -> None:
    a2 = make(
        "a2",
        (100,),
        [
            (10, 0, 2, 1.0),
            (20, 1, 2, -2.0),
            (30, 0, 3, 0.3),
            (50, 1, 3, 0.7),
            (60, 1, 100, 4.0, False),
            (80, 0, 100, 1.0),
        ],
    )
    assert compatibility_terms(a2, B) == compatibility_terms(A, B)


def test_identical_genomes_are_at_zero() -> None:
    assert compatibility_distance(A, A.with_id("a-copy"), OdneatConfig()) == 0.0


def test_no_matching_gene_guard() -> None:
    a = make("a", (), [(10, 0, 2, 1.0)])
    b = make("b", (), [(20, 1, 3, 5.0)])
    # r = 10: both genes are >= r, so excess; N = 1; M = 0 -> no weight term (not NaN)
    assert compatibility_terms(a, b)[:4] == (2, 0, 0, 1)
    assert compatibility_distance(a, b, OdneatConfig()) == pytest.approx(2.0)
    assert math.isinf(compatibility_distance(a, b, OdneatConfig(reference_nan_distance=True)))


def test_empty_link_lists_guard() -> None:
    empty = make("e", (), [])
    assert compatibility_distance(empty, empty.with_id("e2"), OdneatConfig()) == 0.0
    two = make("t", (), [(10, 0, 2, 1.0), (20, 1, 3, 1.0)])
    # r = -inf: every gene of the other genome is excess; N = 2
    assert compatibility_distance(empty, two, OdneatConfig()) == pytest.approx(1.0)
