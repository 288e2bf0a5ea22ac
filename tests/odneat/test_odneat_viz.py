"""DOT export and rendering (matplotlib fallback; clear error without any renderer)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from odneat import DependencyNotInstalled, Genome, LinkGene, NodeGene, NodeType, render, to_dot, viz

GENOME = Genome(
    "3.4",
    (
        NodeGene(0, NodeType.INPUT),
        NodeGene(1, NodeType.INPUT),
        NodeGene(2, NodeType.OUTPUT),
        NodeGene(100, NodeType.HIDDEN),
    ),
    (
        LinkGene(3, 0, 100, 1.5),
        LinkGene(4, 1, 2, -0.25, False),
        LinkGene(200, 100, 2, 0.75),
        LinkGene(300, 100, 100, -2.0),
    ),
)


def test_dot_contains_nodes_edges_weights_and_styles() -> None:
    dot = to_dot(GENOME)
    assert dot.startswith('digraph "genome 3.4" {') and dot.rstrip().endswith("}")
    for nid in (0, 1, 2, 100):
        assert f"n{nid} [" in dot
    for a, b in ((0, 100), (1, 2), (100, 2), (100, 100)):
        assert f"n{a} -> n{b} [" in dot
    assert 'label="1.50"' in dot and 'label="-0.25"' in dot
    self_loop = next(line for line in dot.splitlines() if "n100 -> n100" in line)
    assert "style=dashed" in self_loop  # recurrent
    disabled = next(line for line in dot.splitlines() if "n1 -> n2" in line)
    assert "style=dotted" in disabled
    assert "shape=box" in dot and "shape=doublecircle" in dot and "shape=circle" in dot
    assert 'label="' not in to_dot(GENOME, show_weights=False).split("->", 1)[1].split("tooltip")[0]


@pytest.mark.parametrize("suffix", ["png", "svg"])
def test_matplotlib_fallback_renders(tmp_path: Path, suffix: str) -> None:
    pytest.importorskip("matplotlib")
    out = render(GENOME, tmp_path / f"g.{suffix}", engine="matplotlib")
    data = out.read_bytes()
    assert data.startswith(b"\x89PNG") if suffix == "png" else b"<svg" in data[:2000]


def test_clear_error_without_any_renderer(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(viz, "_have_graphviz", lambda: False)
    monkeypatch.setattr(viz, "_have_matplotlib", lambda: False)
    with pytest.raises(DependencyNotInstalled, match=r"pip install graphviz.*apt-get install graphviz"):
        render(GENOME, tmp_path / "g.png")
    with pytest.raises(DependencyNotInstalled, match="pip install graphviz"):
        render(GENOME, tmp_path / "g.png", engine="graphviz")


def test_render_rejects_unknown_formats(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"\.png or \.svg"):
        render(GENOME, tmp_path / "g.jpg")


def test_any_evolved_genome_exports() -> None:
    from odneat import InnovationCounter, OdneatConfig, initial_genome, mutate

    cfg = OdneatConfig(p_add_node=1.0, p_add_link=1.0)
    g = initial_genome(7, 2, np.random.default_rng(0), cfg, "0.1")
    for k in range(5):
        g = mutate(g, np.random.default_rng(k), cfg, InnovationCounter(0, start=10 * k))
    dot = to_dot(g)
    assert dot.count("->") == len(g.links) and g.n_hidden == 5
