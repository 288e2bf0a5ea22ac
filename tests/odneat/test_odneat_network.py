"""Network: exact outputs of hand-built genomes, update order, recurrent-link timing, persistence, mapping."""

from __future__ import annotations

import math

import numpy as np
import pytest

from odneat import (
    Genome,
    LinkGene,
    Network,
    NetworkBank,
    NodeGene,
    NodeType,
    OdneatConfig,
    compile_genome,
    outputs_to_wheel_speeds,
)


def sig(x: float, slope: float = 4.9) -> float:
    return 1.0 / (1.0 + math.exp(-slope * x))


def one_link(w: float, bias: float = 1.0) -> Genome:
    return Genome(
        "t.1",
        (NodeGene(0, NodeType.INPUT, bias), NodeGene(1, NodeType.OUTPUT, bias)),
        (LinkGene(2, 0, 1, w),),
    )


def test_one_link_network_exact_output() -> None:
    net = Network(one_link(0.5))
    out = net.step([0.8])
    assert out.dtype == np.float64 and out.shape == (1,)
    # sigmoid(4.9 * (0.5 * 0.8 + 1)) = 0.998952185134983
    assert out[0] == pytest.approx(sig(0.5 * 0.8 + 1.0), rel=1e-14)
    assert out[0] == pytest.approx(0.998952185134983, rel=1e-12)


def test_slope_and_bias_parameters() -> None:
    # weight 0: only the fixed bias +1 acts; slope 1 gives the classic 0.731
    assert Network(one_link(0.0), OdneatConfig(activation_slope=1.0)).step([0.3])[0] == pytest.approx(
        0.7310585786300049, rel=1e-12
    )
    assert Network(one_link(0.0, bias=0.0)).step([0.3])[0] == pytest.approx(0.5)


def hidden_genome(extra: list[LinkGene]) -> Genome:
    nodes = (NodeGene(0, NodeType.INPUT), NodeGene(1, NodeType.OUTPUT), NodeGene(100, NodeType.HIDDEN))
    links = [LinkGene(2, 0, 100, 1.0), LinkGene(200, 100, 1, 1.0)] + extra
    return Genome("t.2", nodes, tuple(sorted(links, key=lambda lk: lk.innovation)))


def test_self_loop_reads_last_cycle_value() -> None:
    g = hidden_genome([LinkGene(300, 100, 100, 2.0)])
    net = Network(g)
    assert compile_genome(g).recurrent == frozenset({300})
    x = 0.5
    h1 = sig(1 + x + 2.0 * 0.0)
    o1 = sig(1 + h1)
    assert net.step([x])[0] == pytest.approx(o1, rel=1e-14)
    h2 = sig(1 + x + 2.0 * h1)
    o2 = sig(1 + h2)
    assert net.step([x])[0] == pytest.approx(o2, rel=1e-14)
    assert net.values[100] == pytest.approx(h2, rel=1e-14)


def test_backward_link_from_output_is_one_cycle_late() -> None:
    g = hidden_genome([LinkGene(300, 1, 100, -3.0)])
    net = Network(g)
    # depth: output 0, hidden 1 -> the hidden node is updated first and reads the output's previous value
    assert compile_genome(g).evaluation_order == (100, 1)
    assert compile_genome(g).recurrent == frozenset({300})
    x = 0.2
    h1 = sig(1 + x)
    o1 = sig(1 + h1)
    assert net.step([x])[0] == pytest.approx(o1, rel=1e-14)
    h2 = sig(1 + x - 3.0 * o1)
    assert net.step([x])[0] == pytest.approx(sig(1 + h2), rel=1e-14)


def test_feed_forward_chain_is_current_within_one_cycle() -> None:
    g = hidden_genome([])
    assert compile_genome(g).recurrent == frozenset()
    assert Network(g).step([1.0])[0] == pytest.approx(sig(1 + sig(1 + 1.0)), rel=1e-14)


def test_update_order_deep_first_unreached_hidden_first_then_outputs_by_id() -> None:
    nodes = (
        NodeGene(0, NodeType.INPUT),
        NodeGene(1, NodeType.OUTPUT),
        NodeGene(2, NodeType.OUTPUT),
        NodeGene(100, NodeType.HIDDEN),
        NodeGene(101, NodeType.HIDDEN),
        NodeGene(102, NodeType.HIDDEN),
    )
    links = (
        LinkGene(3, 0, 101, 1.0),
        LinkGene(4, 101, 100, 1.0),
        LinkGene(5, 100, 2, 1.0),
        LinkGene(6, 0, 102, 1.0),
        LinkGene(7, 2, 1, 1.0),
    )
    net = compile_genome(Genome("t.3", nodes, links))
    # 102 reaches no output; 101 has depth 2, 100 depth 1; outputs 1 and 2 by id (2 -> 1 is then recurrent)
    assert net.evaluation_order == (102, 101, 100, 1, 2)
    assert net.recurrent == frozenset({7})


def test_disabled_links_are_ignored() -> None:
    g = Genome(
        "t.4", (NodeGene(0, NodeType.INPUT), NodeGene(1, NodeType.OUTPUT)), (LinkGene(2, 0, 1, 9.0, False),)
    )
    assert Network(g).step([1.0])[0] == pytest.approx(sig(1.0))


def test_activations_persist_and_reset() -> None:
    net = Network(hidden_genome([LinkGene(300, 100, 100, 2.0)]))
    first = net.step([0.5]).copy()
    second = net.step([0.5]).copy()
    assert first[0] != second[0]
    net.reset()
    assert all(v == 0.0 for v in net.values.values())
    assert net.step([0.5])[0] == first[0]


def test_bank_grows_without_disturbing_other_rows() -> None:
    bank = NetworkBank(2, 1, 1, 4.9)
    small = compile_genome(one_link(0.7))
    bank.install(0, small)
    bank.install(1, small)
    before = bank.forward(np.array([[0.3], [0.3]]))
    nodes = (NodeGene(0, NodeType.INPUT), NodeGene(1, NodeType.OUTPUT)) + tuple(
        NodeGene(100 + k, NodeType.HIDDEN) for k in range(30)
    )
    links = tuple(LinkGene(1000 + 2 * k, 0, 100 + k, 0.1) for k in range(30)) + tuple(
        LinkGene(1001 + 2 * k, 100 + k, 1, 0.1) for k in range(30)
    )
    big_genome = Genome("t.5", nodes, tuple(sorted(links, key=lambda lk: lk.innovation)))
    assert big_genome.n_hidden == 30
    bank.install(1, compile_genome(big_genome))
    after = bank.forward(np.array([[0.3], [0.3]]))
    assert after[0, 0] == before[0, 0]
    assert after[1, 0] == Network(big_genome).step([0.3])[0]


def test_input_shape_is_checked() -> None:
    with pytest.raises(ValueError, match=r"inputs must have shape \(1,\)"):
        Network(one_link(1.0)).step([0.1, 0.2])


def test_output_mappings() -> None:
    o = np.array([0.0, 0.5, 0.75, 1.0])
    np.testing.assert_allclose(outputs_to_wheel_speeds(o, OdneatConfig()), [-0.2, 0.0, 0.1, 0.2])
    np.testing.assert_allclose(
        outputs_to_wheel_speeds(o, OdneatConfig(reference_output_mapping=True)),
        [-0.2, -0.2, 0.0, 0.2],
        atol=1e-15,
    )
