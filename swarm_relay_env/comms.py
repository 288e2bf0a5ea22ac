"""Communication graph, home/sink routes, longest home route, optimal range, full connectivity
(docs/task.md §3).

Pure functions over numpy arrays (numba-compiled), tested on hand-built layouts. Links are found through a
uniform grid of cells (``_grid.build_cells``) and kept as CSR neighbour lists in robot id order, so the graph,
routes, longest route, optimal range and Home's component cost O(N + E) (plus the routes' length) at constant
density; the dense ``adj``/``dist`` outputs are written from those lists.

Definitions
-----------
* Two robots are neighbours when their centres are within ``comm_range`` (1.0 m). A robot is in range of Home
  (Sink) when its centre is within ``comm_range`` of that corner point.
* A robot's **home route** is a chain ``[Home, r_a, ..., r_k]`` (itself excluded) through which it reaches Home;
  ``[Home]`` when it is in range of Home; empty when it has none. Its hop count is ``len(route)``. Sink routes
  likewise. Routes are stored as ``(route, length)`` arrays: ``length == -1`` means no route, ``0`` means
  ``[Home]``, ``k`` means ``[Home, route[0], ..., route[k-1]]``.
* Routing modes (``RelayConfig.routing``):

  - ``"propagate"`` (default, ours): each robot takes, among its current neighbours that held a route at the
    previous step not containing itself, the one with the fewest hops (ties: lowest id), and extends that
    neighbour's previous-step route by the neighbour. Knowledge travels one hop per step, as in a radio network.
  - ``"sequential"`` (the reference): the same rule applied in place in robot id order, so a robot already sees
    this step's routes of lower-id neighbours.
  - ``"exact"``: shortest-hop routes by BFS on the current graph (ties: lowest id), every step.
* The **longest home route** is the longest of all robots' home routes extended by the robot itself (ties: lowest
  id). The robots on it are flagged ``on_longest_home``. Longest sink route likewise (ours: symmetric; the
  reference omits the +1 for sink routes).
* A robot is **in optimal range** when every robot that is on the longest home route and is its neighbour lies
  more than ``optimal_range`` (0.7 m) away; an empty set counts as true.
* **Full connectivity**: Home and Sink are connected through the communication graph (exact, independent of how
  fast route knowledge propagates).
"""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np
from numba import types as _nbt
from numba.core.extending import intrinsic
from numba.cpython.unsafe.numbers import trailing_zeros
from numpy.typing import NDArray

from . import _grid
from . import obstacles as _obstacles
from ._grid import build_cells
from .numba_cache import compile_on_fresh_stack, depend_on
from .obstacles import block_links

__all__ = [
    "HOME",
    "ROUTING_CODES",
    "SINK",
    "NetworkState",
    "compute_network",
    "connectivity_progress",
    "route_tuple",
]

#: Marker used for the Home station in route tuples.
HOME = -1
#: Marker used for the Sink station in route tuples.
SINK = -2
ROUTING_CODES = {"propagate": 0, "sequential": 1, "exact": 2}


#: up to this many robots, :func:`_adjacency` tests all pairs (cheaper than building cells)
_ALL_PAIRS_MAX = 48


@intrinsic
def _popcount(typingctx, x):  # pragma: no cover - compiled
    """The number of set bits of a uint64 (LLVM's ctpop), as an int64."""
    if x != _nbt.uint64:
        return None

    def codegen(context, builder, signature, args):
        return builder.ctpop(args[0])

    return _nbt.int64(_nbt.uint64), codegen


@nb.njit(cache=True, inline="always")
def _in_station_range(pos, station, r2, in_station):  # pragma: no cover
    """``in_station[s, i]``: robot i within sqrt(``r2``) of station s (0 Home, 1 Sink)."""
    for i in range(pos.shape[0]):
        for s in range(2):
            dx = pos[i, 0] - station[s, 0]
            dy = pos[i, 1] - station[s, 1]
            in_station[s, i] = dx * dx + dy * dy <= r2


@nb.njit(cache=True, inline="always")
def _link_row(i, xs, ys, r2, adj, dist):  # pragma: no cover
    """Row i of the all-pairs radio graph from the centres ``xs``, ``ys`` (contiguous): ``adj[i, j]`` whether j is
    within sqrt(``r2``) (never i itself), ``dist[i, j]`` its distance where linked, else 0. No branch (every square
    root taken, kept where linked; contiguous operands), so the compiler vectorises the loop."""
    xi = xs[i]
    yi = ys[i]
    for j in range(xs.shape[0]):
        dx = xi - xs[j]
        dy = yi - ys[j]
        d2 = dx * dx + dy * dy
        c = (d2 <= r2) & (j != i)
        d = np.sqrt(d2)
        adj[i, j] = c
        dist[i, j] = d if c else 0.0


@nb.njit(cache=True)
def _adjacency_all_pairs(pos, station, r2, adj, dist, in_station):  # pragma: no cover
    """:func:`_adjacency` for a few robots: every ordered pair, every entry of ``adj``/``dist`` written (the
    diagonal False / 0), no branch on whether a pair is linked. The same pairs in the same order, and the same
    operations on each (``dx = x_i - x_j`` for robot i's list), so the result is bit-identical to the grid's."""
    n = pos.shape[0]
    _in_station_range(pos, station, r2, in_station)
    ints = np.empty(n + 1 + n * n, dtype=np.int64)  # ptr, then nbr (one spare slot per row: branch-free writes)
    floats = np.empty(n * n + 2 * n, dtype=np.float64)  # nd, then the centres' x and y (contiguous)
    nd_all = floats[:n * n]
    xs = floats[n * n:n * n + n]
    ys = floats[n * n + n:]
    for j in range(n):
        xs[j] = pos[j, 0]
        ys[j] = pos[j, 1]
    nbr_all = ints[n + 1:]
    q = 0
    ints[0] = 0
    for i in range(n):
        _link_row(i, xs, ys, r2, adj, dist)  # the row's tests and distances, then its list from them
        for j in range(n):
            nbr_all[q] = j
            nd_all[q] = dist[i, j]
            q += np.int64(adj[i, j])
        ints[i + 1] = q
    return ints[:n + 1], nbr_all[:q], nd_all[:q]


@nb.njit(cache=True)
def _linked(d2, p0, exponent, d0, thr, x):  # pragma: no cover
    """Log-distance link test (swarm_relay_env.radio): ``p0 - 10 n log10(d / d0) + x >= thr`` at squared distance
    ``d2`` (False for NaN: a silent radio; True at d = 0)."""
    if not d2 >= 0.0:
        return False
    if d2 == 0.0:
        return True
    return p0 - 5.0 * exponent * np.log10(d2 / (d0 * d0)) + x >= thr


@nb.njit(cache=True)
def _pair(i, j, m):  # pragma: no cover
    """Index of the unordered pair {i, j} of ``m`` radios in a flat shadowing vector (``radio.pair_index``)."""
    if i > j:
        i, j = j, i
    return i * (2 * m - i - 1) // 2 + (j - i - 1)


@nb.njit(cache=True)
def _adjacency_radio(pos, station, radio, shadow, adj, dist, in_station):  # pragma: no cover
    """:func:`_adjacency_all_pairs` for ``radio_model='log-distance'``: a pair is linked when its received power
    (``radio = [p0, exponent, d0, threshold]``, the pair's shadowing in dB ``shadow[_pair(i, j, N + 2)]``; robots
    0..N-1, Home N, Sink N+1) reaches the threshold. Every pair is tested (the link range of a pair is not bounded by one
    cell size), so the cost is O(N^2) for any N."""
    n = pos.shape[0]
    p0, ex, d0, thr = radio[0], radio[1], radio[2], radio[3]
    for i in range(n):
        for s in range(2):
            dx = pos[i, 0] - station[s, 0]
            dy = pos[i, 1] - station[s, 1]
            in_station[s, i] = _linked(dx * dx + dy * dy, p0, ex, d0, thr, shadow[_pair(i, n + s, n + 2)])
    ints = np.empty(n + 1 + n * n, dtype=np.int64)
    nd_all = np.empty(n * n, dtype=np.float64)
    nbr_all = ints[n + 1:]
    q = 0
    ints[0] = 0
    for i in range(n):
        xi = pos[i, 0]
        yi = pos[i, 1]
        for j in range(n):
            dx = xi - pos[j, 0]
            dy = yi - pos[j, 1]
            d2 = dx * dx + dy * dy
            c = (j != i) and _linked(d2, p0, ex, d0, thr, shadow[_pair(i, j, n + 2)])
            d = np.sqrt(d2) if c else 0.0
            adj[i, j] = c
            dist[i, j] = d
            nbr_all[q] = j
            nd_all[q] = d
            q += 1 if c else 0
        ints[i + 1] = q
    return ints[:n + 1], nbr_all[:q], nd_all[:q]


@nb.njit(cache=True)
def _adjacency(pos, station, comm_range, adj, dist, in_station):  # pragma: no cover
    """The radio graph: CSR neighbour lists ``(ptr, nbr, nd)`` (robot i's neighbours ``nbr[ptr[i]:ptr[i+1]]`` in
    increasing id order, ``nd`` their distances), also written into the dense ``adj``/``dist`` (distances of
    neighbours; every other entry False / 0), and the station range flags. Up to ``_ALL_PAIRS_MAX`` robots
    :func:`_adjacency_all_pairs` computes the same without cells (at 20 robots about a fifth of the cost).

    Pairs are found through a uniform grid of cells of side ``comm_range`` (``_grid.build_cells``), so the cost
    is O(N + E) at constant density, but for clearing what this buffer held (``adj`` scanned 64 entries at a
    time, ``dist`` zeroed where it was set): about 0.1 ns per entry of ``adj``, far less than the O(N^2)
    distance tests it replaces. A distance is computed as ``sqrt(dx^2 + dy^2)`` with ``dx = x_i - x_j`` for
    either order of the pair, so ``dist`` is symmetric bit for bit, as when each pair was visited once.
    """
    n = pos.shape[0]
    r2 = comm_range * comm_range
    if n <= _ALL_PAIRS_MAX:
        return _adjacency_all_pairs(pos, station, r2, adj, dist, in_station)
    for i in range(n):  # clear what this buffer held, 64 entries at a time
        for j0 in range(0, n, 64):
            j1 = min(j0 + 64, n)
            held = False
            for j in range(j0, j1):
                held |= adj[i, j]
            if held:
                for j in range(j0, j1):
                    if adj[i, j]:
                        adj[i, j] = False
                        dist[i, j] = 0.0
    _in_station_range(pos, station, r2, in_station)
    _, _, _, ncx, ncy, g = build_cells(pos, comm_range, 2 * n + 16)
    s0 = 2 * n
    cap = 0  # candidate pairs: an upper bound on the directed links
    for j in range(n):
        a = g[j] % ncx
        for b in range(max(g[j] // ncx - 1, 0), min(g[j] // ncx + 2, ncy)):
            cap += g[s0 + b * ncx + min(a + 2, ncx)] - g[s0 + b * ncx + max(a - 1, 0)]
    ints = np.zeros(2 * n + 1 + 3 * cap, dtype=np.int64)  # ptr, fill, then the pairs' i and j, then nbr
    floats = np.empty(2 * cap, dtype=np.float64)  # the pairs' distances, then nd
    p0 = 2 * n + 1
    m = 0
    for j in range(n):  # j in increasing order: each robot's list receives its neighbours sorted by id
        xj = pos[j, 0]
        yj = pos[j, 1]
        a = g[j] % ncx
        for b in range(max(g[j] // ncx - 1, 0), min(g[j] // ncx + 2, ncy)):
            for q in range(g[s0 + b * ncx + max(a - 1, 0)], g[s0 + b * ncx + min(a + 2, ncx)]):
                i = g[n + q]
                if i == j:
                    continue
                dx = pos[i, 0] - xj
                dy = pos[i, 1] - yj
                d2 = dx * dx + dy * dy
                if d2 <= r2:
                    ints[p0 + m] = i
                    ints[p0 + cap + m] = j
                    floats[m] = np.sqrt(d2)
                    ints[i + 1] += 1
                    m += 1
    for i in range(n):
        ints[i + 1] += ints[i]
        ints[n + 1 + i] = ints[i]
    ptr = ints[:n + 1]
    nbr = ints[p0 + 2 * cap:p0 + 2 * cap + m]
    nd = floats[cap:cap + m]
    for k in range(m):
        i = ints[p0 + k]
        j = ints[p0 + cap + k]
        q = ints[n + 1 + i]
        nbr[q] = j
        nd[q] = floats[k]
        ints[n + 1 + i] = q + 1
        adj[i, j] = True
        dist[i, j] = floats[k]
    return ptr, nbr, nd


@nb.njit(cache=True)
def _contains(route, length, x):  # pragma: no cover
    for k in range(length):
        if route[k] == x:
            return True
    return False


@nb.njit(cache=True)
def _route_step(ptr, nbr, in_station, old_route, old_len, new_route, new_len, in_place, lost):  # pragma: no cover
    """One distance-vector pass over the CSR graph (neighbours by increasing id, so a strict ``<`` keeps the
    lowest id among the fewest hops). ``in_place``: read routes updated earlier in this pass (reference order).
    ``lost`` (N, N), empty or None (no route loss: numba compiles none of its tests): ``lost[i, j]``, robot i did
    not receive neighbour j's route message this step (``RelayConfig.route_loss``), so j is not a candidate for i.
    Cost O(N + E + total route length)."""
    n = in_station.shape[0]
    lossy = False
    if lost is not None:
        lossy = lost.shape[0] == n and lost.shape[1] == n and n > 0
    src_route = new_route if in_place else old_route
    src_len = new_len if in_place else old_len
    if in_place:
        for i in range(n):
            new_len[i] = old_len[i]
            for k in range(old_len[i]):
                new_route[i, k] = old_route[i, k]
    # up to 64 robots, "is i on j's route" is one bit of j's route as a set (ids outside [0, n) left out: no i
    # equals them), kept up to date as routes are written in place: the same answer as _contains, in O(1)
    small = n <= 64
    mask = np.zeros(n if small else 0, dtype=np.uint64)
    if small:
        for j in range(n):
            m = np.uint64(0)
            lj = src_len[j]
            for k in range(lj if lj < n - 1 else 0):  # a longer route is never looked into
                r = src_route[j, k]
                if 0 <= r < n:
                    m |= np.uint64(1) << np.uint64(r)
            mask[j] = m
    for i in range(n):
        if in_station[i]:
            new_len[i] = 0
            if small and in_place:
                mask[i] = 0
            continue
        best = -1
        best_len = 1 << 30
        bit = np.uint64(1) << np.uint64(i if small else 0)
        for q in range(ptr[i], ptr[i + 1]):
            j = nbr[q]
            lj = src_len[j]
            if lj < 0 or lj >= n - 1 or lj >= best_len:
                continue
            if lost is not None and lossy and lost[i, j]:
                continue
            if small:
                if mask[j] & bit:
                    continue
            elif _contains(src_route[j], lj, i):
                continue
            best = j
            best_len = lj
        if best < 0:
            new_len[i] = -1
            if small and in_place:
                mask[i] = 0
        else:
            for k in range(best_len):
                new_route[i, k] = src_route[best, k]
            new_route[i, best_len] = best
            new_len[i] = best_len + 1
            if small and in_place:
                mask[i] = mask[best] | (np.uint64(1) << np.uint64(best))


@nb.njit(cache=True)
def _route_bfs(ptr, nbr, in_station, new_route, new_len):  # pragma: no cover
    n = in_station.shape[0]
    hop = np.full(n, -1, dtype=np.int64)
    order = np.empty(n, dtype=np.int64)
    head = 0
    tail = 0
    for i in range(n):
        if in_station[i]:
            hop[i] = 0
            order[tail] = i
            tail += 1
    while head < tail:
        u = order[head]
        head += 1
        for q in range(ptr[u], ptr[u + 1]):  # by increasing id
            v = nbr[q]
            if hop[v] < 0:
                hop[v] = hop[u] + 1
                order[tail] = v
                tail += 1
    for i in range(n):
        new_len[i] = -1
    # Process in BFS order, so a parent's route is final before its children read it.
    for q in range(tail):
        i = order[q]
        if hop[i] == 0:
            new_len[i] = 0
            continue
        parent = -1
        for p in range(ptr[i], ptr[i + 1]):  # lowest id among neighbours one hop closer
            if hop[nbr[p]] == hop[i] - 1:
                parent = nbr[p]
                break
        lp = new_len[parent]
        for k in range(lp):
            new_route[i, k] = new_route[parent, k]
        new_route[i, lp] = parent
        new_len[i] = lp + 1


@nb.njit(cache=True)
def _longest(route, length, on_longest):  # pragma: no cover
    n = length.shape[0]
    best = -1
    best_len = -1
    for i in range(n):
        take = length[i] > best_len  # (implies length[i] >= 0: best_len >= -1)
        best = i if take else best
        best_len = length[i] if take else best_len
    for i in range(n):
        on_longest[i] = False
    if best >= 0:
        on_longest[best] = True
        for k in range(best_len):
            on_longest[route[best, k]] = True
    return best


@nb.njit(cache=True)
def _optimal(ptr, nbr, nd, on_longest, opt_range, out):  # pragma: no cover
    n = on_longest.shape[0]
    for i in range(n):
        ok = True
        for q in range(ptr[i], ptr[i + 1]):
            if on_longest[nbr[q]] and nd[q] <= opt_range:
                ok = False
                break
        out[i] = ok


@nb.njit(cache=True)
def _component(ptr, nbr, in_station, reach):  # pragma: no cover
    """Robots connected (through the graph) to the station whose range flags are ``in_station``."""
    n = in_station.shape[0]
    stack = np.empty(n, dtype=np.int64)
    top = 0
    for i in range(n):
        reach[i] = in_station[i]
        if reach[i]:
            stack[top] = i
            top += 1
    while top > 0:
        top -= 1
        u = stack[top]
        for q in range(ptr[u], ptr[u + 1]):
            v = nbr[q]
            if not reach[v]:
                reach[v] = True
                stack[top] = v
                top += 1


# ------------------------------------------------------------------------ up to 64 robots: sets as bit masks
# The step of a batch visits arena after arena, each unlike the last, so a branch predictor cannot learn the
# data-dependent branches of the loops above (which neighbour has a shorter route, who is reached, ...): at 64
# arenas half the network's time went to mispredicted branches. Up to 64 robots a set of robots is one uint64
# (bit j: robot j), and the routes, the longest route's robots, the optimal range and Home's component are
# computed from bit masks with loops of fixed length; the results are the same as those of the loops above.
_BITS_MAX = 64


@nb.njit(cache=True, inline="always")
def _bit_rows(adj, dist, opt_range, rows, close):  # pragma: no cover
    """``rows[i]``: robot i's neighbours (``adj[i]``); ``close[i]``: those at most ``opt_range`` away (as
    :func:`_optimal` tests them: ``dist`` is the neighbours' distance)."""
    n = adj.shape[0]
    for i in range(n):
        r = np.uint64(0)
        c = np.uint64(0)
        for j in range(n):
            a = adj[i, j]
            bit = np.uint64(1) << np.uint64(j)
            r |= bit * np.uint64(a)
            c |= bit * np.uint64(a & (dist[i, j] <= opt_range))
        rows[i] = r
        close[i] = c


@nb.njit(cache=True, inline="always")
def _sqrt_le_bound(v):  # pragma: no cover
    """The largest float64 x with ``np.sqrt(x) <= v``: np.sqrt is correctly rounded, so monotonic, and for every
    x >= 0, ``np.sqrt(x) <= v`` exactly when ``x <= _sqrt_le_bound(v)`` (-1.0 when no x qualifies: v < 0 or NaN;
    inf for v = inf)."""
    if not v >= 0.0:
        return -1.0
    if v == np.inf:
        return np.inf
    x = v * v  # within an ulp or so of the bound
    while np.sqrt(x) > v:
        x = np.nextafter(x, -np.inf)
    while True:
        y = np.nextafter(x, np.inf)
        if y == np.inf or np.sqrt(y) > v:
            return x
        x = y


@nb.njit(cache=True, inline="always")
def _adjacency_bit_rows(pos, station, r2, opt_range, adj, dist, in_station, rows, close, xy, degree
                        ):  # pragma: no cover
    """:func:`_adjacency_all_pairs` then :func:`_bit_rows` in one pass, for up to ``_BITS_MAX`` robots, without
    the CSR lists (the small variant of the step reads only the bit masks): ``adj``, ``in_station``, ``rows`` and
    ``close`` receive the same values bit for bit, and ``dist`` too when it is (N, N) (an empty one: the distances
    are not wanted, and no square root is taken: a neighbour is within ``opt_range`` exactly when its squared
    distance is at most :func:`_sqrt_le_bound` of it). ``degree`` (when it has N entries) receives each robot's
    number of neighbours. ``xy``: (2, N) float64 scratch (the centres, contiguous, so the compiler vectorises
    each row). Arrays too small for N robots (or more than 64 robots) raise ValueError."""
    n = pos.shape[0]
    if (n > _BITS_MAX or pos.shape[1] < 2 or station.shape[0] < 2 or station.shape[1] < 2 or adj.shape[0] != n
            or adj.shape[1] != n or in_station.shape[0] < 2 or in_station.shape[1] < n or rows.shape[0] < n
            or close.shape[0] < n or xy.shape[0] < 2 or xy.shape[1] < n):
        raise ValueError("_adjacency_bit_rows: an array does not fit N robots (at most 64)")
    _in_station_range(pos, station, r2, in_station)
    xs = xy[0]
    ys = xy[1]
    for j in range(n):
        xs[j] = pos[j, 0]
        ys[j] = pos[j, 1]
    opt2 = _sqrt_le_bound(opt_range)
    write = dist.shape[0] == n and dist.shape[1] == n
    for i in range(n):
        xi = xs[i]
        yi = ys[i]
        r = np.uint64(0)
        c = np.uint64(0)
        if write:  # the row with its distances, then its masks from them (as _bit_rows)
            _link_row(i, xs, ys, r2, adj, dist)
            for j in range(n):
                a = adj[i, j]
                bit = np.uint64(1) << np.uint64(j)
                r |= bit * np.uint64(a)
                c |= bit * np.uint64(a & (dist[i, j] <= opt_range))
        else:  # no distances: no square root (sqrt(d2) <= opt_range exactly when d2 <= opt2)
            for j in range(n):
                dx = xi - xs[j]
                dy = yi - ys[j]
                d2 = dx * dx + dy * dy
                a = (d2 <= r2) & (j != i)
                adj[i, j] = a
                bit = np.uint64(1) << np.uint64(j)
                r |= bit * np.uint64(a)
                c |= bit * np.uint64(a & (d2 <= opt2))
        rows[i] = r
        close[i] = c
    if degree.shape[0] == n:  # a robot's neighbours: the bits of its row
        for i in range(n):
            degree[i] = _popcount(rows[i])


@nb.njit(cache=True, inline="always")
def _station_bits(flags):  # pragma: no cover
    """The robots whose ``flags`` entry is set, as a bit mask."""
    m = np.uint64(0)
    for i in range(flags.shape[0]):
        m |= np.uint64(flags[i]) << np.uint64(i)
    return m


@nb.njit(cache=True, inline="always")
def _route_step_bits(rows, in_station, old_route, old_len, new_route, new_len, on_longest, work,
                     in_place=False):  # pragma: no cover
    """:func:`_route_step` (nothing lost) then :func:`_longest`, for up to 64 robots: robot i takes, among its
    neighbours with a route of 0 <= hops < N - 1 that does not contain i, one with the fewest hops (``level[j]``:
    robot j's hops when its route is usable, else N), the lowest id among those (its candidates are visited in id
    order: a bit mask, lowest bit first). ``in_place`` (the 'sequential' routing): as :func:`_route_step` with
    ``in_place``, the robots are visited in id order and each reads the routes written before it in this pass: its
    old route leaves the sets (``level``, ``holds``) when its turn comes and its new one enters them, so the sets
    always describe the routes the reference loop reads. ``work``: (4, N) uint64 scratch (at least; else
    ValueError). Returns the longest route's robot (-1: none)."""
    n = in_station.shape[0]
    if work.shape[0] < 4 or work.shape[1] < n:
        raise ValueError("_route_step_bits: work must be (4, N) or larger")
    # rows of ``work`` (indexed directly: no views, so no reference counting per call): LEVEL: ``level``; HOLDS:
    # ``holds[r]``, the robots whose usable route contains r; MASK[j]: the robots on j's route (old; in place: the
    # one the pass reads); NEW[j]: j's new mask (in place: MASK itself, each new mask replacing the old one)
    LEVEL, HOLDS, MASK = 0, 1, 2
    NEW = 2 if in_place else 3
    unusable = np.uint64(n)
    for j in range(n):
        work[HOLDS, j] = 0
        work[NEW, j] = 0  # (in place: mask, written in full below)
    for j in range(n):
        lj = old_len[j]
        ok = (lj >= 0) & (lj < n - 1)
        bit = np.uint64(1) << np.uint64(j)
        work[LEVEL, j] = np.uint64(lj) if ok else unusable
        m = np.uint64(0)
        for k in range(lj if ok else 0):
            r = old_route[j, k]
            if 0 <= r < n:
                work[HOLDS, r] |= bit
                m |= np.uint64(1) << np.uint64(r)
        work[MASK, j] = m
    if in_place:  # the pass reads new_route: the routes not yet rewritten are the old ones (as _route_step)
        for i in range(n):
            new_len[i] = old_len[i]
            for k in range(old_len[i]):
                new_route[i, k] = old_route[i, k]
    src_route = new_route if in_place else old_route
    for i in range(n):
        bit_i = np.uint64(1) << np.uint64(i)
        if in_place:  # i's route (the old one) leaves the sets before i chooses
            li = old_len[i]
            if (li >= 0) & (li < n - 1):
                work[LEVEL, i] = unusable
                m = work[MASK, i]
                while m != 0:
                    work[HOLDS, np.int64(trailing_zeros(m))] &= ~bit_i
                    m &= m - np.uint64(1)
        if in_station[i]:
            new_len[i] = 0
            if in_place:
                work[MASK, i] = 0
                if n > 1:  # 0 hops is usable (0 < N - 1): a route through nobody
                    work[LEVEL, i] = 0
            continue
        cand = rows[i] & ~work[HOLDS, i]
        best = -1
        best_level = unusable
        while cand != 0:  # the fewest hops, the lowest id among those (strictly fewer replaces)
            j = np.int64(trailing_zeros(cand))
            cand &= cand - np.uint64(1)
            lj = work[LEVEL, j]
            if lj < best_level:
                best_level = lj
                best = j
        if best < 0:
            new_len[i] = -1
            if in_place:
                work[MASK, i] = 0
        else:
            best_len = np.int64(best_level)
            for k in range(best_len):
                new_route[i, k] = src_route[best, k]
            new_route[i, best_len] = best
            ln = best_len + 1
            new_len[i] = ln
            m = work[MASK, best] | (np.uint64(1) << np.uint64(best))
            work[NEW, i] = m
            if in_place and ln < n - 1:  # the new route is usable: it enters the sets
                work[LEVEL, i] = np.uint64(ln)
                while m != 0:
                    work[HOLDS, np.int64(trailing_zeros(m))] |= bit_i
                    m &= m - np.uint64(1)
    # the longest route (ties: lowest id) and its robots
    best = -1
    best_len = -1
    for i in range(n):
        take = new_len[i] > best_len  # (so new_len[i] >= 0: best_len >= -1)
        best = i if take else best
        best_len = new_len[i] if take else best_len
    on = np.uint64(0) if best < 0 else work[NEW, best] | (np.uint64(1) << np.uint64(best))
    for i in range(n):
        on_longest[i] = (on >> np.uint64(i)) & np.uint64(1) != 0
    return best


@nb.njit(cache=True, inline="always")
def _optimal_component_bits(rows, close, on_longest, in_station, in_optimal, reach):  # pragma: no cover
    """:func:`_optimal` and :func:`_component` for up to 64 robots, from the bit masks of :func:`_bit_rows`."""
    n = on_longest.shape[0]
    lm = _station_bits(on_longest)
    for i in range(n):
        in_optimal[i] = (close[i] & lm) == 0
    got = _station_bits(in_station)
    todo = got
    while todo != 0:
        i = np.int64(trailing_zeros(todo))
        todo &= todo - np.uint64(1)
        new = rows[i] & ~got
        got |= new
        todo |= new
    for i in range(n):
        reach[i] = (got >> np.uint64(i)) & np.uint64(1) != 0


@nb.njit(cache=True)
def _network_kernel(pos, station, comm_range, opt_range, mode, route, length, new_route, new_len,
                    adj, dist, in_station, on_longest, in_optimal, reach, radio, shadow, lost,
                    walls):  # pragma: no cover
    """:func:`compute_network`'s kernel: :func:`_network_degrees` with every option's array, empty where the
    option is off (``radio`` (0,), ``shadow`` (0,), ``lost`` (0, 0), ``walls`` (0, 5)), so one compiled
    signature serves every combination of options (the step compiles its own variants, in ``fused``)."""
    return _network_degrees(pos, station, comm_range, opt_range, mode, route, length, new_route, new_len,
                            adj, dist, in_station, on_longest, in_optimal, reach, np.empty(0, dtype=np.int64),
                            radio, shadow, lost, walls)


@nb.njit(cache=True)
def _network_degrees(pos, station, comm_range, opt_range, mode, route, length, new_route, new_len,
                     adj, dist, in_station, on_longest, in_optimal, reach, degree, radio, shadow,
                     lost, walls, cells=True, routes=True):  # pragma: no cover
    """:func:`_network_kernel`, also writing each robot's number of neighbours into ``degree`` when it has N
    entries (from the neighbour lists: O(N), where counting the dense ``adj`` costs O(N^2)). ``radio`` empty:
    the disc model of ``comm_range``; ``[sink_range]``: the disc model, the Sink's range ``sink_range`` (robots
    within it are in Sink range; Home and Sink linked within the smaller range); else
    ``[p0, exponent, d0, threshold]`` of the log-distance model with the
    per-pair shadowing ``shadow`` ((N + 2)(N + 1) / 2 unordered pairs, swarm_relay_env.radio). ``lost`` (N, N) or empty: the route
    messages lost this step (:func:`_route_step`). ``walls``: the interior walls that block links
    (``radio_blocked_by_walls``; (0, 5): none, nothing is tested). ``radio``, ``shadow``, ``lost``, ``walls`` may
    each be None (the option is off): numba then compiles none of that option's code. ``cells`` None: at most
    ``physics.SMALL_MAX`` robots (the caller checks; more than 64 raise), all-pairs links and the bit-mask optimal
    range and component, and numba compiles neither the cell lists nor the general optimal-range and component
    kernels. ``routes`` None: ``mode`` 0 or 1
    ('propagate' or 'sequential') with no loss, at most ``_BITS_MAX`` robots (the caller checks; more raise, as
    does mode 2), the bit-mask routes only, and numba compiles none of the other route kernels. With ``routes``
    True, modes 0 and 1 also take the bit-mask routes up to ``_BITS_MAX`` robots when no message is lost. ``dist``
    is (N, N); only when ``cells``, ``routes``, ``radio``, ``walls`` and ``lost`` are all None (the small variant:
    one pass of :func:`_adjacency_bit_rows`, no CSR lists) may it be empty: the distances are then not computed
    (``fused.sense_route_observe`` passes an empty one when it builds no infos)."""
    n = pos.shape[0]
    use_radio = False
    sink_r = -1.0
    if radio is not None:
        if shadow is not None:
            use_radio = radio.shape[0] >= 4 and shadow.shape[0] == (n + 2) * (n + 1) // 2
        if radio.shape[0] == 1:
            sink_r = radio[0]
    bits = n <= _BITS_MAX
    work = np.empty((6, n) if bits else (6, 0), dtype=np.uint64)  # rows, close, _route_step_bits' scratch
    rows = work[0]
    close = work[1]
    # (both before anything is written)
    if (routes is None or cells is None) and not bits:
        raise ValueError("_network_degrees: cells or routes None needs at most 64 robots (_BITS_MAX)")
    if routes is None and mode == 2:
        raise ValueError("_network_degrees: routes None needs routing 'propagate' or 'sequential' (mode 0 or 1)")
    if cells is None and routes is None and radio is None and walls is None and lost is None:
        # (pruned when numba compiles: the small variant of the step) the bit masks only, no CSR lists
        xy = np.empty((2, n), dtype=np.float64)  # (apart from work: two small blocks, each in malloc's fast bins)
        _adjacency_bit_rows(pos, station, comm_range * comm_range, opt_range, adj, dist, in_station, rows, close,
                            xy, degree)
        for s in range(2):
            _route_step_bits(rows, in_station[s], route[s], length[s], new_route[s], new_len[s], on_longest[s],
                             work[2:], mode == 1)
        _optimal_component_bits(rows, close, on_longest[0], in_station[0], in_optimal, reach)
    else:
        if dist.shape[0] != n or dist.shape[1] != n:
            raise ValueError("_network_degrees: dist must be (N, N) (an empty one only in the small variant)")
        if radio is not None and shadow is not None and use_radio:
            ptr, nbr, nd = _adjacency_radio(pos, station, radio, shadow, adj, dist, in_station)
        elif cells is None:  # (pruned when numba compiles) all pairs, with no dispatcher between: one compile less
            ptr, nbr, nd = _adjacency_all_pairs(pos, station, comm_range * comm_range, adj, dist, in_station)
        else:
            ptr, nbr, nd = _adjacency(pos, station, comm_range, adj, dist, in_station)
        if sink_r >= 0.0:  # the Sink's own range
            rs2 = sink_r * sink_r
            for i in range(n):
                dx = pos[i, 0] - station[1, 0]
                dy = pos[i, 1] - station[1, 1]
                in_station[1, i] = dx * dx + dy * dy <= rs2
        if walls is not None and walls.shape[0] > 0:
            block_links(pos, station, walls, ptr, nbr, nd, adj, dist, in_station)  # in place: same array types
        if degree.shape[0] == pos.shape[0]:
            for i in range(pos.shape[0]):
                degree[i] = ptr[i + 1] - ptr[i]
        if bits:
            _bit_rows(adj, dist, opt_range, rows, close)
        lossy = False
        if lost is not None:
            lossy = lost.shape[0] == n and lost.shape[1] == n and n > 0
        for s in range(2):
            if routes is None:  # (pruned when numba compiles: a test on the argument's type)
                _route_step_bits(rows, in_station[s], route[s], length[s], new_route[s], new_len[s], on_longest[s],
                                 work[2:], mode == 1)
                continue
            if mode == 2:
                _route_bfs(ptr, nbr, in_station[s], new_route[s], new_len[s])
            elif bits and not lossy:  # 'propagate' or 'sequential'
                _route_step_bits(rows, in_station[s], route[s], length[s], new_route[s], new_len[s], on_longest[s],
                                 work[2:], mode == 1)
                continue
            else:
                _route_step(ptr, nbr, in_station[s], route[s], length[s], new_route[s], new_len[s], mode == 1, lost)
            _longest(new_route[s], new_len[s], on_longest[s])
        if cells is None or bits:  # (pruned when numba compiles: at most SMALL_MAX robots, so bits)
            _optimal_component_bits(rows, close, on_longest[0], in_station[0], in_optimal, reach)
        else:
            _optimal(ptr, nbr, nd, on_longest[0], opt_range, in_optimal)
            _component(ptr, nbr, in_station[0], reach)
    connected = False
    for i in range(pos.shape[0]):
        connected |= reach[i] & in_station[1, i]
    # Progress of Home's component toward Sink: smallest distance to Sink among Home and robots reachable from it.
    dx = station[0, 0] - station[1, 0]
    dy = station[0, 1] - station[1, 1]
    d_hs = np.sqrt(dx * dx + dy * dy)
    best = d_hs
    for i in range(pos.shape[0]):  # every distance computed, the smallest reached one kept (no branch on reach)
        ex = pos[i, 0] - station[1, 0]
        ey = pos[i, 1] - station[1, 1]
        d = np.sqrt(ex * ex + ey * ey)
        best = d if reach[i] & (d < best) else best
    if radio is not None and shadow is not None and use_radio:
        if _linked(d_hs * d_hs, radio[0], radio[1], radio[2], radio[3], shadow[_pair(n, n + 1, n + 2)]):
            connected = True
    elif d_hs <= comm_range and (sink_r < 0.0 or d_hs <= sink_r):
        connected = True
    return connected, best


@dataclass
class NetworkState:
    """Everything the radio network knows after one step (arrays indexed by robot id).

    ``route``/``length`` have a leading axis of 2: index 0 = home routes, 1 = sink routes.
    """

    adj: NDArray[np.bool_]  # (N, N)
    dist: NDArray[np.float64]  # (N, N): distance between neighbours (where ``adj``), 0 elsewhere
    in_range: NDArray[np.bool_]  # (2, N): in range of Home, of Sink
    route: NDArray[np.int64]  # (2, N, N)
    length: NDArray[np.int64]  # (2, N); -1 = no route
    on_longest: NDArray[np.bool_]  # (2, N)
    in_optimal_range: NDArray[np.bool_]  # (N,)
    home_component: NDArray[np.bool_]  # (N,) robots connected to Home through the graph
    connected: bool
    closest_to_sink_m: float  # smallest distance to Sink among Home and Home's component

    @classmethod
    def empty(cls, n: int) -> NetworkState:
        return cls(
            adj=np.zeros((n, n), dtype=np.bool_), dist=np.zeros((n, n)), in_range=np.zeros((2, n), dtype=np.bool_),
            route=np.zeros((2, n, max(n, 1)), dtype=np.int64), length=np.full((2, n), -1, dtype=np.int64),
            on_longest=np.zeros((2, n), dtype=np.bool_), in_optimal_range=np.ones(n, dtype=np.bool_),
            home_component=np.zeros(n, dtype=np.bool_), connected=False, closest_to_sink_m=float("inf"),
        )

    def home_route(self, i: int) -> tuple[int, ...]:
        return route_tuple(self.route[0, i], int(self.length[0, i]), HOME)

    def sink_route(self, i: int) -> tuple[int, ...]:
        return route_tuple(self.route[1, i], int(self.length[1, i]), SINK)


def route_tuple(route: NDArray[np.int64], length: int, station: int) -> tuple[int, ...]:
    """A stored route as ``(station, r_a, ..., r_k)``; ``()`` for no route."""
    if length < 0:
        return ()
    return (station, *route[:length].tolist())


def _check_state(state: NetworkState, n: int, name: str, *, writable: bool) -> None:
    """``ValueError`` unless every array of ``state`` has the shape and dtype of ``NetworkState.empty(n)`` (and,
    with ``writable``, can be written): the kernel indexes them by robot without bounds checks."""
    ref = NetworkState.empty(n)
    for f in ("adj", "dist", "in_range", "route", "length", "on_longest", "in_optimal_range", "home_component"):
        a, r = getattr(state, f, None), getattr(ref, f)
        if not isinstance(a, np.ndarray) or a.shape != r.shape or a.dtype != r.dtype:
            got = f"{a.dtype} {a.shape}" if isinstance(a, np.ndarray) else type(a).__name__
            raise ValueError(f"{name}.{f} must have dtype {r.dtype} and shape {r.shape} for {n} robots, got {got}")
        if writable and (not a.flags.writeable or not a.flags.c_contiguous):
            raise ValueError(f"{name}.{f} must be writable and C-contiguous (the result is written into it; an "
                             "env's network is read-only: pass out=None for new arrays)")


def _checked_walls(walls: object) -> NDArray[np.float64]:
    """``walls`` as a read-only (M, 5) float64 array (the kernel indexes its rows), or ``ValueError``."""
    a = np.array(walls, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != 5 or not np.isfinite(a).all():
        raise ValueError(f"walls must be a finite (M, 5) array (x0, y0, x1, y1, half thickness), got shape {a.shape}")
    a.flags.writeable = False
    return a


def compute_network(
    positions: NDArray[np.float64],
    home_xy: tuple[float, float],
    sink_xy: tuple[float, float],
    comm_range: float = 1.0,
    optimal_range: float = 0.7,
    routing: str = "exact",
    previous: NetworkState | None = None,
    out: NetworkState | None = None,
    radio: NDArray[np.float64] | None = None,
    shadow: NDArray[np.float64] | None = None,
    lost: NDArray[np.bool_] | None = None,
    walls: NDArray[np.float64] | None = None,
) -> NetworkState:
    """The network state for robot centres ``positions`` (N, 2); ``previous`` feeds the propagating modes.

    ``radio`` ``[p0_dbm, exponent, d0_m, threshold_dbm]`` with ``shadow`` (N + 2, N + 2) symmetric (or its upper
    triangle, flat, ``triu_indices(N + 2, 1)`` order) dB: the log-distance
    model (swarm_relay_env.radio; ``comm_range`` then only scales the progress potential); ``radio``
    ``[sink_range_m]``: the disc model with the Sink's own range; ``lost`` (N, N) bool:
    route messages lost this step (``lost[i, j]``: i did not hear j's routes); ``walls`` (M, 5)
    (``obstacles.obstacle_array``) block the links they cross (``radio_blocked_by_walls``). ``shadow`` is read
    only with ``radio``. Every combination of these runs one compiled kernel (each absent option is passed as an
    empty array), so the first call compiles it once for all."""
    if routing not in ROUTING_CODES:
        raise ValueError(f"routing={routing!r} is unknown: allowed values are {', '.join(map(repr, ROUTING_CODES))}")
    pos = np.asarray(positions, dtype=np.float64)
    if pos.ndim != 2 or pos.shape[1] < 2:
        raise ValueError(f"positions must have shape (N, 2) (x, y; more columns are ignored), got {pos.shape}")
    pos = np.array(pos[:, :2])  # a copy (writable, C order): one kernel signature
    n = pos.shape[0]
    if previous is None:
        none_yet = NetworkState.empty(n)
        prev_route, prev_length = none_yet.route, none_yet.length
    else:  # copies (an env's network is read-only): one kernel signature, and the kernel never writes them
        _check_state(previous, n, "previous", writable=False)
        prev_route, prev_length = np.array(previous.route), np.array(previous.length)
        if prev_length.size and (prev_length.min() < -1 or prev_length.max() > n):  # the kernel copies that many
            raise ValueError(f"previous.length must be in [-1, {n}] (-1: no route; hops of a route of {n} robots)")
    res = out if out is not None else NetworkState.empty(n)
    if out is not None:
        _check_state(out, n, "out", writable=True)
    try:
        station = np.array([home_xy, sink_xy], dtype=np.float64)
    except (TypeError, ValueError):
        station = np.empty(0)
    if station.shape != (2, 2):
        raise ValueError(f"home_xy and sink_xy must be (x, y) points, got {home_xy!r} and {sink_xy!r}")
    # every option as an array, empty where it is off: one compiled signature of _network_kernel for all
    wl = _checked_walls(np.zeros((0, 5)) if walls is None else walls)  # read-only, as the kernel is compiled for
    rad = np.empty(0) if radio is None else np.array(radio, dtype=np.float64).reshape(-1)
    if radio is None:
        sh = np.empty(0)  # the disc model of comm_range: no shadowing is read
    else:
        sh = np.zeros((n + 2, n + 2)) if shadow is None else np.asarray(shadow, dtype=np.float64)
        if sh.shape == (n + 2, n + 2):
            sh = sh[np.triu_indices(n + 2, 1)]
        sh = np.array(sh)
        if rad.shape[0] not in (0, 1, 4) or sh.shape != ((n + 2) * (n + 1) // 2,):
            raise ValueError(f"radio must hold 1 (the Sink's range) or 4 numbers and shadow have shape {(n + 2, n + 2)}")
    ls = np.zeros((0, 0), dtype=np.bool_) if lost is None else np.array(lost, dtype=np.bool_)
    if ls.shape not in ((0, 0), (n, n)):
        raise ValueError(f"lost must have shape {(n, n)}, got {ls.shape}")
    connected, closest = _network_kernel(
        pos, station, float(comm_range), float(optimal_range), ROUTING_CODES[routing], prev_route, prev_length,
        res.route, res.length, res.adj, res.dist, res.in_range, res.on_longest, res.in_optimal_range,
        res.home_component, rad, sh, ls, wl,
    )
    res.connected = bool(connected)
    res.closest_to_sink_m = float(closest)
    return res


def connectivity_progress(closest_to_sink_m: float, home_sink_m: float, comm_range: float) -> float:
    """Potential in [0, 1]: 0 while Home's component reaches no closer to Sink than Home itself, 1 when connected.

    phi = 1 - (closest - range) / (D - range), clipped, where ``closest`` is the smallest distance to Sink among
    Home and the robots connected to Home.
    """
    span = home_sink_m - comm_range
    if span <= 0.0:
        return 1.0
    return float(min(1.0, max(0.0, 1.0 - (closest_to_sink_m - comm_range) / span)))


@nb.njit(cache=True)
def fill_neighbours(adj, dist, idx, d):  # pragma: no cover
    """Write robot 0's neighbour ids and distances, then robot 1's, ... into ``idx`` and ``d``; return how many.

    ``adj`` must be square, ``dist`` at least its shape, and ``idx``/``d`` long enough for every link of ``adj``
    (else ValueError, nothing written): N (N - 1) entries hold any ``adj`` with a False diagonal (O(N) to check);
    shorter buffers or self-links are checked against the links counted."""
    n = adj.shape[0]
    if adj.shape[1] != n or dist.shape[0] < n or dist.shape[1] < n:
        raise ValueError("fill_neighbours: adj must be (N, N) and dist at least (N, N)")
    cnt = n * (n - 1)
    for i in range(n):
        if adj[i, i]:
            cnt = n * n
            break
    if idx.shape[0] < cnt or d.shape[0] < cnt:
        cnt = 0
        for i in range(n):
            for j in range(n):
                if adj[i, j]:
                    cnt += 1
    if idx.shape[0] < cnt or d.shape[0] < cnt:
        raise ValueError("fill_neighbours: idx and d must hold every link of adj (its number of True entries)")
    q = 0
    for i in range(n):
        for j in range(n):
            if adj[i, j]:
                idx[q] = j
                d[q] = dist[i, j]
                q += 1
    return q


def neighbour_distances(pos: NDArray[np.float64], adj: NDArray[np.bool_]) -> NDArray[np.float64]:
    """The dense ``dist`` of a network from its robots' centres ``pos`` (N, >= 2) and links ``adj`` (N, N): the
    distance of every linked pair, 0 elsewhere, computed as :func:`_adjacency` does (bit for bit)."""
    p = np.asarray(pos, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] < 2:  # the kernel reads columns 0 and 1
        raise ValueError(f"pos must have shape (N, >= 2) (x, y, ...), got {p.shape}")
    p = np.ascontiguousarray(p[:, :2])
    a = np.ascontiguousarray(adj, dtype=np.bool_)
    if a.shape != (p.shape[0], p.shape[0]):
        raise ValueError(f"adj must have shape {(p.shape[0], p.shape[0])}, got {a.shape}")
    out = np.zeros(a.shape, dtype=np.float64)
    _neighbour_distances(p, a, out)
    return out


@nb.njit(cache=True)
def _neighbour_distances(pos, adj, out):  # pragma: no cover
    n = pos.shape[0]
    for i in range(n):
        xi = pos[i, 0]
        yi = pos[i, 1]
        for j in range(n):
            if adj[i, j]:
                dx = xi - pos[j, 0]
                dy = yi - pos[j, 1]
                out[i, j] = np.sqrt(dx * dx + dy * dy)


@nb.njit(cache=True)
def neighbour_lists(adj, dist):  # pragma: no cover
    """Neighbour lists in CSR form: ``idx[ptr[i]:ptr[i+1]]`` are robot i's neighbours, ``d`` their distances.
    ``adj`` must be (N, N) and ``dist`` at least that (else ValueError)."""
    n = adj.shape[0]
    if adj.shape[1] != n or dist.shape[0] < n or dist.shape[1] < n:
        raise ValueError("neighbour_lists: adj must be (N, N) and dist at least (N, N)")
    ptr = np.zeros(n + 1, dtype=np.int64)
    cnt = 0
    for i in range(n):
        for j in range(n):
            if adj[i, j]:
                cnt += 1
        ptr[i + 1] = cnt
    idx = np.empty(cnt, dtype=np.int64)
    d = np.empty(cnt, dtype=np.float64)
    fill_neighbours(adj, dist, idx, d)
    return ptr, idx, d


depend_on((_adjacency, _adjacency_radio, _network_kernel, _network_degrees), (_grid, _obstacles))


compile_on_fresh_stack(globals())
