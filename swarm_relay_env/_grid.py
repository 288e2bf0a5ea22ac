"""Uniform grid (cell lists) for the neighbour searches of the compiled kernels: radio links, robot contacts, IR.

:func:`build_cells` bins robot centres into square cells of side at least ``reach``; two robots whose centres
are within ``reach`` of each other then lie in the same or adjacent cells, so a search over the 3 x 3 block
around a robot's cell finds every such partner, and costs O(N) at constant density instead of O(N^2). Within
a cell robots are listed in increasing id order. A 3 x 3 block's robots, row by row: cells
``b * ncx + max(a - 1, 0) .. b * ncx + min(a + 1, ncx - 1)`` of each row b are consecutive, so each row is one
range of the sorted robots.

The grid spans the bounding box of the finite centres; a non-finite centre (never within any range of anything:
every comparison with it is false) is put in a border cell. The number of cells is capped at ``max_cells`` by
doubling the cell side, so memory stays O(N) whatever the spread of the robots.

numba caches a compiled function keyed on its own source file only, and the kernels that call these are compiled
with them inlined: :func:`swarm_relay_env.numba_cache.depend_on` adds this file's content to those kernels' cache stamps (in
the modules that use it) so an edit here recompiles them.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from .numba_cache import compile_on_fresh_stack

__all__ = ["build_cells"]


@nb.njit(cache=True)
def build_cells(pos, reach, max_cells):  # pragma: no cover
    """Cell lists of the centres ``pos[:, :2]`` for partners within ``reach``.

    Returns ``(x0, y0, side, ncx, ncy, g)``; cell (a, b), number ``c = b * ncx + a``, covers
    ``[x0 + a side, x0 + (a + 1) side) x [y0 + b side, y0 + (b + 1) side)``. One int64 array ``g`` holds it all
    (one allocation, and light to compile): ``g[i]`` is robot i's cell, ``g[n + k]`` (k < n) the robots sorted by
    cell and within a cell by id, and cell c's robots are ``g[n + g[2n + c]] .. g[n + g[2n + c + 1] - 1]``.
    ``pos`` needs at least 2 columns (else ValueError).
    """
    n = pos.shape[0]
    if pos.shape[1] < 2:
        raise ValueError("build_cells: pos must be (N, >= 2) (x, y in columns 0 and 1)")
    x0 = math.inf
    y0 = math.inf
    x1 = -math.inf
    y1 = -math.inf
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
    fx = (x1 - x0) / side
    fy = (y1 - y0) / side
    if not (fx < 1e9 and fy < 1e9):  # NaN or infinite reach, or too wide a spread to count cells: one cell
        side = math.inf
        fx = 0.0
        fy = 0.0
    while (int(fx) + 1.0) * (int(fy) + 1.0) > max(max_cells, 1):
        side *= 2.0
        fx = (x1 - x0) / side
        fy = (y1 - y0) / side
    ncx = int(fx) + 1
    ncy = int(fy) + 1
    nc = ncx * ncy
    g = np.zeros(2 * n + 2 * nc + 1, dtype=np.int64)  # cells, sorted robots, cell starts, fill pointers
    for i in range(n):
        a = (pos[i, 0] - x0) / side
        b = (pos[i, 1] - y0) / side
        ia = ncx - 1  # at or past the last cell, infinite or NaN
        if a < ncx:
            ia = int(a) if a >= 0.0 else 0
        ib = ncy - 1
        if b < ncy:
            ib = int(b) if b >= 0.0 else 0
        g[i] = ib * ncx + ia
    s0 = 2 * n
    for i in range(n):
        g[s0 + 1 + g[i]] += 1
    f0 = s0 + nc + 1
    for c in range(nc):
        g[s0 + c + 1] += g[s0 + c]
        g[f0 + c] = g[s0 + c]
    for i in range(n):  # in id order, so each cell lists its robots by increasing id
        c = g[i]
        g[n + g[f0 + c]] = i
        g[f0 + c] += 1
    return x0, y0, side, ncx, ncy, g


compile_on_fresh_stack(globals())
