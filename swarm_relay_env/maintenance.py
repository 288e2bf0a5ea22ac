"""The maintenance task's metrics: how well a swarm keeps the Home-Sink chain once it has it.

With ``RelayConfig(track_maintenance=True)`` (the ``maintenance-*`` scenarios; usually with
``terminate_on_connection=False`` so that the episode runs ``max_cycles`` steps) the env keeps, per episode,
``env.maintenance`` (single env) / ``venv.maintenance(b)`` (batched env), a dict:

==============================  =====================================================================================
key                             meaning
==============================  =====================================================================================
``steps``                       steps so far (1-based, as ``metrics["step"]``)
``first_connection_step``       the first connected step (None: never), as ``metrics``
``connected_fraction``          steps connected among the steps from the first connection on, that one included
                                (None: never connected)
``disconnections``              times the chain broke after the first connection (a connected step followed by
                                a disconnected one)
``disconnection_steps``         the length of each break in steps (the last one is still open when
                                ``disconnected_at_end``: its length so far)
``mean_disconnection_steps``    their mean (None: no break)
``disconnected_at_end``         the last step is disconnected (after a first connection)
``failures``                    fault events (steps at which at least one robot or radio failed; faults feature)
``breaking_failures``           those that broke a connected chain (connected before the step, not after)
``repair_steps``                for each breaking failure: steps from it until the chain is connected again (None:
                                not repaired by the end of the episode)
``mean_repair_steps``           mean over the repaired ones (None: none)
``min_relays``                  k* = ceil(D / r) - 1, the fewest relays that can connect Home and Sink
                                (``RelayConfig.min_relays``; for a moving Sink, at its starting corner)
``relays_in_use_mean``          mean, over the connected samples, of the robots on a shortest Home-Sink path
``relays_over_min_mean``        mean, over the connected samples, of the relays in use less k* at that sample
                                (k* of the Sink's position then; the same k* throughout for a fixed Sink)
``fiedler_mean`` / ``_min``     algebraic connectivity of the chain over the samples (0 when disconnected)
``cut_vertices_mean``           mean, over the connected samples, of the robots whose loss disconnects Home and Sink
``samples``                     the samples, ``(step, connected, fiedler, cut_vertices, relays_in_use)`` each
==============================  =====================================================================================

**Sampling**: the connection bookkeeping runs every step; the graph measures (Fiedler value, cut vertices, relays
in use) are computed at the steps ``t >= first_connection_step`` with ``t % maintenance_sample_steps == 0`` (every
10th step by default), from the radio graph after that step's physics, the graph the env's ``connected`` is
computed on. A moving Sink (``swarm_relay_env.sink``) is taken where it is at each step: for the Home-Sink
link and for k*.

**The chain's graph**: the nodes are Home, Sink and the robots; edges are the radio links (robot-robot and
robot-station within ``comm_range_m``, and Home-Sink if the stations are within range of each other). Its
*chain* is the connected component that holds Home. The **Fiedler value** (algebraic connectivity) is the second
smallest eigenvalue of the Laplacian L = D - A of that component when it also holds Sink, 0 when it does not
(a disconnected graph has lambda_2 = 0): the larger, the more links must fail before the chain splits. A **cut
vertex** here is a robot whose removal disconnects Home from Sink (a robot that is the only way through; robots
on dangling branches of the chain are not counted, even when they are articulation points of the component).
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

__all__ = ["ChainSample", "MaintenanceTracker", "chain_sample", "cut_vertices", "fiedler_value", "station_graph"]


def station_graph(adj: NDArray[np.bool_], in_range: NDArray[np.bool_], stations_linked: bool) -> NDArray[np.bool_]:
    """The graph of Home (node 0), Sink (node 1) and robot i (node i + 2) as an (N + 2, N + 2) bool matrix, from
    the robots' adjacency ``adj`` (N, N), their station ranges ``in_range`` (2, N) and whether Home and Sink are
    within range of each other."""
    n = adj.shape[0]
    g = np.zeros((n + 2, n + 2), dtype=np.bool_)
    g[2:, 2:] = adj
    g[0, 2:] = g[2:, 0] = in_range[0]
    g[1, 2:] = g[2:, 1] = in_range[1]
    g[0, 1] = g[1, 0] = bool(stations_linked)
    np.fill_diagonal(g, False)
    return g


def _lists(g: NDArray[np.bool_]) -> list[list[int]]:
    """Adjacency lists of ``g`` (neighbours in increasing order)."""
    rows, cols = np.nonzero(g)
    out: list[list[int]] = [[] for _ in range(g.shape[0])]
    for i, j in zip(rows.tolist(), cols.tolist()):
        out[i].append(j)
    return out


def _bfs(nbrs: list[list[int]], src: int) -> list[int]:
    """BFS parents from ``src`` (-1: unreached; ``src`` its own parent); ties to the lowest node number."""
    parent = [-1] * len(nbrs)
    parent[src] = src
    frontier = [src]
    while frontier:
        nxt = []
        for u in frontier:
            for v in nbrs[u]:
                if parent[v] < 0:
                    parent[v] = u
                    nxt.append(v)
        frontier = nxt
    return parent


def fiedler_value(g: NDArray[np.bool_]) -> float:
    """Algebraic connectivity of the undirected graph ``g`` (a symmetric bool matrix, diagonal ignored): the second
    smallest eigenvalue of its Laplacian D - A; 0 for a disconnected graph, 0 for fewer than two nodes."""
    b = np.asarray(g, dtype=np.bool_)
    if b.ndim != 2 or b.shape[0] != b.shape[1]:
        raise ValueError(f"the graph must be a square adjacency matrix, got shape {b.shape}")
    if not np.array_equal(b, b.T):
        raise ValueError("the graph must be undirected (a symmetric adjacency matrix)")
    n = b.shape[0]
    if n < 2:
        return 0.0
    lap = -b.astype(np.float64)
    idx = np.arange(n)
    lap[idx, idx] = 0.0
    lap[idx, idx] = -lap.sum(axis=1)
    ev = np.linalg.eigvalsh(lap)
    return max(0.0, float(ev[1]))  # eigenvalues come sorted; clip rounding below 0 of a disconnected graph


def _path(parent: list[int], dst: int) -> list[int] | None:
    if parent[dst] < 0:
        return None
    path = [dst]
    while parent[path[-1]] != path[-1]:
        path.append(parent[path[-1]])
    return path[::-1]


def _shortest_path(g: NDArray[np.bool_], src: int, dst: int) -> list[int] | None:
    """A shortest path src -> dst by BFS (ties to the lowest node number), or None."""
    return _path(_bfs(_lists(g), src), dst)


def _separators(nbrs: list[list[int]]) -> list[int]:
    """Nodes whose removal disconnects node 0 (Home) from node 1 (Sink), ascending; [] when they are not
    connected or are neighbours. One depth-first search from Home (Tarjan's low points): a node v separates them
    iff Sink lies in the DFS subtree of a child c of v with low[c] >= disc[v]."""
    n = len(nbrs)
    disc = [-1] * n
    low = [0] * n
    parent = [-1] * n
    disc[0] = low[0] = 0
    t = 1
    stack = [(0, 0)]  # (node, index of the next neighbour to look at)
    while stack:
        u, k = stack[-1]
        if k < len(nbrs[u]):
            stack[-1] = (u, k + 1)
            v = nbrs[u][k]
            if disc[v] < 0:
                parent[v] = u
                disc[v] = low[v] = t
                t += 1
                stack.append((v, 0))
            elif v != parent[u]:
                low[u] = min(low[u], disc[v])
        else:
            stack.pop()
            if stack:
                p = stack[-1][0]
                low[p] = min(low[p], low[u])
    if disc[1] < 0:
        return []
    out = []
    c = 1
    v = parent[1]
    while v > 0:  # the tree path Sink -> ... -> Home, Home itself excluded
        if low[c] >= disc[v]:
            out.append(v)
        c, v = v, parent[v]
    return sorted(out)


def cut_vertices(g: NDArray[np.bool_]) -> list[int]:
    """Robots (node numbers - 2, ascending) whose removal disconnects Home (node 0) from Sink (node 1) in the
    station graph ``g``; empty when they are not connected (or are linked directly)."""
    return [v - 2 for v in _separators(_lists(g))]


class ChainSample(NamedTuple):
    """The measures of one station graph."""

    connected: bool
    fiedler: float
    cut_vertices: list[int]
    relays: int
    """Robots on a shortest Home-Sink path (-1 when not connected)."""


def chain_sample(g: NDArray[np.bool_]) -> ChainSample:
    """The measures of the station graph ``g`` (see the module docstring)."""
    nbrs = _lists(g)
    parent = _bfs(nbrs, 0)
    path = _path(parent, 1)
    if path is None:
        return ChainSample(False, 0.0, [], -1)
    comp = np.flatnonzero(np.array(parent) >= 0)
    lam = fiedler_value(g[np.ix_(comp, comp)])
    return ChainSample(True, lam, [v - 2 for v in _separators(nbrs)], len(path) - 2)


class _Arena:
    """One arena's episode bookkeeping."""

    __slots__ = (
        "breaking",
        "excess",
        "failures",
        "first",
        "n_after",
        "n_conn_after",
        "open_since",
        "pending",
        "prev",
        "repairs",
        "samples",
        "spells",
        "steps",
    )

    def __init__(self) -> None:
        self.steps = 0
        self.first = -1
        self.prev = False
        self.n_after = 0
        self.n_conn_after = 0
        self.spells: list[int] = []
        self.open_since = -1
        self.failures = 0
        self.breaking = 0
        self.repairs: list[int | None] = []
        self.pending: list[tuple[int, int]] = []  # (index in repairs, failure step)
        self.samples: list[tuple[int, bool, float, int, int]] = []
        self.excess: list[int] = []


class MaintenanceTracker:
    """The maintenance metrics of B arenas (the env's ``Core`` feeds it after every compiled step)."""

    def __init__(self, num_envs: int, *, sample_steps: int, min_relays: int, stations_linked: bool) -> None:
        self.sample_steps = int(sample_steps)
        self.min_relays = int(min_relays)
        self.stations_linked = bool(stations_linked)
        self.arenas = [_Arena() for _ in range(num_envs)]
        self._fault_pending = [False] * num_envs

    def reset(self, b: int) -> None:
        self.arenas[b] = _Arena()
        self._fault_pending[b] = False

    def note_failure(self, b: int) -> None:
        """A fault happens in arena b's next step (robots or radios fail before its physics)."""
        self._fault_pending[b] = True

    def update(self, b: int, step: int, connected: bool, adj: NDArray[np.bool_], in_range: NDArray[np.bool_],
               *, stations_linked: bool | None = None, min_relays: int | None = None) -> None:
        """Arena b's step ``step`` (1-based) ended ``connected``; ``adj`` / ``in_range`` its radio graph;
        ``stations_linked`` / ``min_relays``: this step's values where the Sink moves (default: the tracker's)."""
        a = self.arenas[b]
        a.steps = step
        if self._fault_pending[b]:
            self._fault_pending[b] = False
            a.failures += 1
            if a.prev and not connected:
                a.breaking += 1
                a.pending.append((len(a.repairs), step))
                a.repairs.append(None)
        if connected and a.first < 0:
            a.first = step
        if a.first >= 0:
            a.n_after += 1
            if connected:
                a.n_conn_after += 1
                if a.open_since >= 0:
                    a.spells.append(step - a.open_since)
                    a.open_since = -1
                for idx, t in a.pending:
                    a.repairs[idx] = step - t
                a.pending.clear()
            elif a.prev:
                a.open_since = step
            if step % self.sample_steps == 0:
                linked = self.stations_linked if stations_linked is None else stations_linked
                s = chain_sample(station_graph(adj, in_range, linked))
                a.samples.append((step, s.connected, s.fiedler, len(s.cut_vertices), s.relays))
                if s.connected:
                    a.excess.append(s.relays - (self.min_relays if min_relays is None else min_relays))
        a.prev = connected

    def summary(self, b: int) -> dict[str, Any]:
        """Arena b's metrics so far (a new dict; see the module docstring)."""
        a = self.arenas[b]
        spells = list(a.spells)
        open_end = a.open_since >= 0
        if open_end:
            spells.append(a.steps + 1 - a.open_since)
        repaired = [r for r in a.repairs if r is not None]
        conn = [s for s in a.samples if s[1]]
        return {
            "steps": a.steps,
            "first_connection_step": a.first if a.first >= 0 else None,
            "connected_fraction": a.n_conn_after / a.n_after if a.n_after else None,
            "disconnections": len(spells),
            "disconnection_steps": spells,
            "mean_disconnection_steps": _mean(spells),
            "disconnected_at_end": open_end,
            "failures": a.failures,
            "breaking_failures": a.breaking,
            "repair_steps": list(a.repairs),
            "mean_repair_steps": _mean(repaired),
            "min_relays": self.min_relays,
            "relays_in_use_mean": _mean([s[4] for s in conn]),
            "relays_over_min_mean": _mean(a.excess),
            "fiedler_mean": _mean([s[2] for s in a.samples]),
            "fiedler_min": min((s[2] for s in a.samples), default=None),
            "cut_vertices_mean": _mean([s[3] for s in conn]),
            "samples": list(a.samples),
        }


def _mean(xs: list[Any]) -> float | None:
    return float(math.fsum(xs) / len(xs)) if xs else None
