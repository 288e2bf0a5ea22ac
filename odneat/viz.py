"""Pictures of genomes: Graphviz DOT text for any genome, rendered to PNG/SVG.

:func:`to_dot` needs nothing. :func:`render` uses the ``graphviz`` Python package when it and the ``dot``
binary exist, else a matplotlib drawing; with neither it raises :class:`DependencyNotInstalled` naming the
install commands. Both show inputs (boxes), hidden nodes (circles), outputs (double circles), every link with
its weight (green positive, red negative, width ~ |w|), recurrent links (which carry last cycle's value)
dashed and disabled links dotted grey. Both optional dependencies are imported only inside :func:`render`.
"""

from __future__ import annotations

import importlib.util
import os
import shutil
from pathlib import Path
from typing import Literal

from odneat.genes import NodeType
from odneat.genome import Genome
from odneat.network import compile_genome

__all__ = ["DependencyNotInstalled", "render", "to_dot"]

Engine = Literal["auto", "graphviz", "matplotlib"]

_INSTALL_HINT = (
    "rendering a genome needs Graphviz (`pip install graphviz` and `apt-get install graphviz` for "
    "the `dot` binary) or matplotlib (`pip install matplotlib`); to_dot() works without either"
)


class DependencyNotInstalled(ImportError):
    """Neither Graphviz (package and ``dot`` binary) nor matplotlib is available for rendering."""


def _quote(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _node_label(genome: Genome, nid: int, kind: NodeType) -> str:
    if kind == NodeType.INPUT:
        return f"in {genome.input_ids.index(nid)}\\n#{nid}"
    if kind == NodeType.OUTPUT:
        return f"out {genome.output_ids.index(nid)}\\n#{nid}"
    return f"h\\n#{nid}"


def to_dot(genome: Genome, *, show_weights: bool = True, title: str | None = None) -> str:
    """Graphviz DOT source of ``genome``: node ``n<id>`` per node gene, one edge per link gene."""
    recurrent = compile_genome(genome).recurrent
    lines = [
        f"digraph {_quote(title or 'genome ' + genome.genome_id)} {{",
        "  rankdir=LR;",
        f"  label={_quote(title or 'genome ' + genome.genome_id)};",
        "  node [fontsize=10];",
    ]
    shape = {NodeType.INPUT: "box", NodeType.HIDDEN: "circle", NodeType.OUTPUT: "doublecircle"}
    for kind, rank in ((NodeType.INPUT, "source"), (NodeType.OUTPUT, "sink")):
        members = [n for n in genome.nodes if n.type == kind]
        lines.append(f"  {{ rank={rank};")
        for n in members:
            lines.append(f'    n{n.id} [label="{_node_label(genome, n.id, kind)}", shape={shape[kind]}];')
        lines.append("  }")
    for n in genome.nodes:
        if n.type == NodeType.HIDDEN:
            lines.append(f'  n{n.id} [label="{_node_label(genome, n.id, NodeType.HIDDEN)}", shape=circle];')
    for lk in genome.links:
        attrs = [
            f"color={'darkgreen' if lk.weight >= 0 else 'red'}",
            f"penwidth={0.5 + 2.5 * min(abs(lk.weight), 10.0) / 10.0:.2f}",
        ]
        if show_weights:
            attrs.append(f'label="{lk.weight:.2f}"')
        if not lk.enabled:
            attrs += ["style=dotted", "color=gray"]
        elif lk.innovation in recurrent:
            attrs += ["style=dashed", "constraint=false"]
        attrs.append(f'tooltip="innovation {lk.innovation}"')
        lines.append(f"  n{lk.from_id} -> n{lk.to_id} [{', '.join(attrs)}];")
    lines.append("}")
    return "\n".join(lines) + "\n"


def _have_graphviz() -> bool:
    return importlib.util.find_spec("graphviz") is not None and shutil.which("dot") is not None


def _have_matplotlib() -> bool:
    return importlib.util.find_spec("matplotlib") is not None


def render(
    genome: Genome,
    path: str | os.PathLike[str],
    *,
    engine: Engine = "auto",
    show_weights: bool = True,
    title: str | None = None,
) -> Path:
    """Draw ``genome`` into ``path`` (``.png`` or ``.svg``); returns the written path.

    ``engine="auto"`` takes Graphviz when available, else matplotlib; naming an engine that is missing raises
    :class:`DependencyNotInstalled`.
    """
    out = Path(path)
    fmt = out.suffix.lower().lstrip(".")
    if fmt not in ("png", "svg"):
        raise ValueError(f"render writes .png or .svg files, got {os.fspath(path)!r}")
    if engine not in ("auto", "graphviz", "matplotlib"):
        raise ValueError(f"engine must be 'auto', 'graphviz' or 'matplotlib', got {engine!r}")
    use_graphviz = engine == "graphviz" or (engine == "auto" and _have_graphviz())
    if use_graphviz:
        if not _have_graphviz():
            raise DependencyNotInstalled(_INSTALL_HINT)
        import graphviz  # optional dependency

        src = graphviz.Source(to_dot(genome, show_weights=show_weights, title=title))
        data = src.pipe(format=fmt)
        out.write_bytes(data)
        return out
    if not _have_matplotlib():
        raise DependencyNotInstalled(_INSTALL_HINT)
    _render_matplotlib(genome, out, fmt, show_weights=show_weights, title=title)
    return out


def _layout(genome: Genome) -> dict[int, tuple[float, float]]:
    net = compile_genome(genome)
    depth = net.depth
    finite = [d for nid, d in depth.items() if nid in genome.hidden_ids and d <= len(net.node_ids)]
    max_depth = max(finite, default=0.0)
    columns: dict[float, list[int]] = {}
    for n in genome.nodes:
        if n.type == NodeType.INPUT:
            x = 0.0
        elif n.type == NodeType.OUTPUT:
            x = 1.0
        else:
            d = depth[n.id]
            x = 0.5 if d > len(net.node_ids) else 1.0 - d / (max_depth + 1.0)
        columns.setdefault(x, []).append(n.id)
    pos: dict[int, tuple[float, float]] = {}
    for x, ids in columns.items():
        for k, nid in enumerate(ids):
            pos[nid] = (x, 1.0 - (k + 1.0) / (len(ids) + 1.0))
    return pos


def _render_matplotlib(genome: Genome, out: Path, fmt: str, *, show_weights: bool, title: str | None) -> None:
    from matplotlib.figure import Figure  # optional dependency; no pyplot, no global backend state
    from matplotlib.patches import FancyArrowPatch

    recurrent = compile_genome(genome).recurrent
    pos = _layout(genome)
    n_rows = max(len([n for n in genome.nodes if n.type == t]) for t in NodeType) if genome.nodes else 1
    fig = Figure(figsize=(7.0, max(3.0, 0.45 * n_rows + 1.5)))
    ax = fig.add_subplot(1, 1, 1)
    ax.set_axis_off()
    ax.set_xlim(-0.15, 1.15)
    ax.set_ylim(-0.05, 1.05)
    ax.set_title(title or f"genome {genome.genome_id}", fontsize=10)
    target_rank = {nid: k for k, nid in enumerate(sorted({lk.to_id for lk in genome.links}))}
    for lk in genome.links:
        (x0, y0), (x1, y1) = pos[lk.from_id], pos[lk.to_id]
        color = "gray" if not lk.enabled else ("darkgreen" if lk.weight >= 0 else "red")
        style = ":" if not lk.enabled else ("--" if lk.innovation in recurrent else "-")
        width = 0.5 + 2.5 * min(abs(lk.weight), 10.0) / 10.0
        if lk.from_id == lk.to_id:
            arrow = FancyArrowPatch(
                (x0 - 0.01, y0 + 0.02),
                (x0 + 0.01, y0 + 0.02),
                connectionstyle="arc3,rad=-2.5",
                arrowstyle="-|>",
                mutation_scale=8,
                color=color,
                linestyle=style,
                linewidth=width,
            )
        else:
            rad = 0.35 if lk.innovation in recurrent else 0.0
            arrow = FancyArrowPatch(
                (x0, y0),
                (x1, y1),
                connectionstyle=f"arc3,rad={rad}",
                arrowstyle="-|>",
                mutation_scale=8,
                color=color,
                linestyle=style,
                linewidth=width,
                shrinkA=9,
                shrinkB=9,
            )
        ax.add_patch(arrow)
        if show_weights:
            # not at the midpoints, where the links of a fully connected layer cross: a quarter of the way from
            # the source for every other target node, 45 % for the others
            t = 0.5 if lk.from_id == lk.to_id else 0.25 + 0.2 * (target_rank[lk.to_id] % 2)
            ax.text(
                x0 + t * (x1 - x0),
                y0 + t * (y1 - y0) + (0.04 if lk.from_id == lk.to_id else 0.0),
                f"{lk.weight:.2f}",
                fontsize=6,
                color=color,
                ha="center",
                va="center",
                zorder=3,
                bbox={"facecolor": "white", "edgecolor": "none", "pad": 0.3, "alpha": 0.8},
            )
    marker = {NodeType.INPUT: "s", NodeType.HIDDEN: "o", NodeType.OUTPUT: "D"}
    face = {NodeType.INPUT: "#cfe2f3", NodeType.HIDDEN: "#fff2cc", NodeType.OUTPUT: "#d9ead3"}
    for n in genome.nodes:
        x, y = pos[n.id]
        kind = NodeType(n.type)
        ax.plot(
            [x],
            [y],
            marker=marker[kind],
            markersize=14,
            markerfacecolor=face[kind],
            markeredgecolor="black",
            linestyle="none",
            zorder=4,
        )
        label = _node_label(genome, n.id, kind).replace("\\n", "\n")
        ax.text(x, y, label, fontsize=5, ha="center", va="center", zorder=5)
    fig.savefig(out, format=fmt, dpi=120)
