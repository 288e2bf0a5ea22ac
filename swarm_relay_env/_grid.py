"""Uniform grid (cell lists) for the neighbour searches of the compiled kernels: radio links, robot contacts, IR.

:func:`build_cells` bins robot centres into square cells of side at least ``reach``; two robots whose centres
are within ``reach`` of each other then lie in the same or adjacent cells, so a search over the 3 x 3 block
around a robot's cell finds every such partner, and costs O(N) at constant density instead of O(N^2). Within
a cell robots are listed in increasing id order.

The grid spans the bounding box of the finite centres; a non-finite centre (never within any range of anything:
every comparison with it is false) is put in a border cell. The number of cells is capped at ``max_cells`` by
doubling the cell side, so memory stays O(N) whatever the spread of the robots.

numba caches a compiled function keyed on its own source file only, and the kernels that call these are compiled
with them inlined: :func:`cache_depends_on_grid` adds this file's content to those kernels' cache stamps so an
edit here recompiles them.
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterable
from pathlib import Path

import numba as nb
import numpy as np

__all__ = ["build_cells", "cache_depends_on_grid"]


@nb.njit(cache=True)
def build_cells(pos, reach, max_cells):  # pragma: no cover
    """Cell lists of the centres ``pos[:, :2]`` for partners within ``reach``.

    Returns ``(x0, y0, side, ncx, ncy, start, items, cx, cy)``: cell (a, b) covers
    ``[x0 + a side, x0 + (a + 1) side) x [y0 + b side, ...)`` and holds robots ``items[start[c]:start[c + 1]]``
    (ascending ids) with ``c = b * ncx + a``; robot i lies in cell ``(cx[i], cy[i])``.
    """
    n = pos.shape[0]
    x0 = np.inf
    y0 = np.inf
    x1 = -np.inf
    y1 = -np.inf
    for i in range(n):
        x = pos[i, 0]
        y = pos[i, 1]
        if x - x == 0.0:  # finite
            x0 = min(x0, x)
            x1 = max(x1, x)
        if y - y == 0.0:
            y0 = min(y0, y)
            y1 = max(y1, y)
    if x0 > x1:
        x0 = x1 = 0.0
    if y0 > y1:
        y0 = y1 = 0.0
    # a margin over reach, so that rounding in the cell index can never put two partners two cells apart
    side = abs(reach) * (1.0 + 1e-9) + 1e-12
    if not side < np.inf:  # NaN or infinite reach: one cell
        side = np.inf
    fx = (x1 - x0) / side
    fy = (y1 - y0) / side
    if not (fx < 1e9 and fy < 1e9):  # spread too wide to count cells in integers: one cell
        side = np.inf
        fx = 0.0
        fy = 0.0
    cap = max(max_cells, 1)
    while (np.floor(fx) + 1.0) * (np.floor(fy) + 1.0) > cap:
        side *= 2.0
        fx = (x1 - x0) / side
        fy = (y1 - y0) / side
    ncx = int(np.floor(fx)) + 1
    ncy = int(np.floor(fy)) + 1
    nc = ncx * ncy
    block = np.zeros(3 * n + 2 * nc + 1, dtype=np.int64)  # one allocation: cx, cy, items, start, fill
    cx = block[:n]
    cy = block[n:2 * n]
    items = block[2 * n:3 * n]
    start = block[3 * n:3 * n + nc + 1]
    fill = block[3 * n + nc + 1:]
    for i in range(n):
        a = (pos[i, 0] - x0) / side if side < np.inf else 0.0
        b = (pos[i, 1] - y0) / side if side < np.inf else 0.0
        if not a >= 0.0:  # NaN or below
            a = 0.0
        if not b >= 0.0:
            b = 0.0
        ia = min(int(min(a, ncx - 1.0)), ncx - 1)
        ib = min(int(min(b, ncy - 1.0)), ncy - 1)
        cx[i] = ia
        cy[i] = ib
        start[ib * ncx + ia + 1] += 1
    for c in range(nc):
        start[c + 1] += start[c]
        fill[c] = start[c]
    for i in range(n):  # in id order, so each cell lists its robots by increasing id
        c = cy[i] * ncx + cx[i]
        items[fill[c]] = i
        fill[c] += 1
    return x0, y0, side, ncx, ncy, start, items, cx, cy


def cache_depends_on_grid(dispatchers: Iterable[object]) -> None:
    """Make numba's on-disk cache of ``dispatchers`` stale whenever this file changes (numba internals; if they
    differ, caching stays as numba does it)."""
    extra = hashlib.sha256(Path(__file__).read_bytes()).hexdigest()
    for fn in dispatchers:
        try:
            cache_file = fn._cache._cache_file  # type: ignore[attr-defined]
            cache_file._source_stamp = (cache_file._source_stamp, extra)
        except AttributeError:  # pragma: no cover - other numba versions
            pass
