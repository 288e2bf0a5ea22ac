"""Static interior walls ("obstacles"): geometry shared by the IR sensors, both physics and the placement.

An obstacle is a straight wall between the points (x0, y0) and (x1, y1), arena coordinates (origin at the arena's
centre, metres), of thickness ``RelayConfig.obstacle_thickness_m``: the set of points within half the thickness of
the segment (a capsule, exactly what a ``pymunk.Segment`` of that radius is). A rectangle is its four sides
(:func:`rectangle`). The kernels get the walls as one read-only (M, 5) float64 array, one row per wall: x0, y0,
x1, y1, half thickness (:func:`obstacle_array`); M = 0 (the default, the paper's empty arena) makes every loop
over walls empty, so the kernels compute exactly what they compute without walls.

* IR: a ray hits a wall where it first enters the capsule (:func:`ray_capsule`), like the arena's walls.
* ``physics='kinematic'``: a robot never overlaps a wall: after its move it is pushed out along the normal of the
  nearest wall point (the 'slide' behaviour of the arena walls; with ``wall_contact='reference'`` /
  ``'reference-overlap'`` the translation of a robot that touches / would overlap a wall is undone first), and
  again after robots are pushed apart (:func:`push_out_of_obstacles`).
* ``physics='pymunk'``: each wall is a static ``pymunk.Segment`` of radius half the thickness (friction and
  elasticity 0, as the arena walls).
* Contacts: a robot within 1 mm of a wall is in wall contact (:func:`obstacle_contacts`).
* Radio (``RelayConfig.radio_blocked_by_walls``): a link whose straight line (centre to centre, or centre to the
  station's corner point) crosses a wall's centre line is removed (:func:`block_links`).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any

import numba as nb
import numpy as np
from numpy.typing import NDArray

from .numba_cache import compile_on_fresh_stack

__all__ = ["NO_OBSTACLES", "block_links", "obstacle_array", "obstacle_contacts", "point_segment", "push_out_of_obstacles",
           "ray_capsule", "rectangle", "segment_blocked"]

#: the (0, 5) wall array of an arena without interior walls (read-only)
NO_OBSTACLES = np.zeros((0, 5), dtype=np.float64)
NO_OBSTACLES.flags.writeable = False


def rectangle(x0: float, y0: float, x1: float, y1: float) -> tuple[tuple[float, float, float, float], ...]:
    """The four sides of the axis-aligned rectangle with corners (x0, y0) and (x1, y1), as obstacle segments."""
    xa, xb = sorted((float(x0), float(x1)))
    ya, yb = sorted((float(y0), float(y1)))
    return ((xa, ya, xb, ya), (xb, ya, xb, yb), (xb, yb, xa, yb), (xa, yb, xa, ya))


def obstacle_array(cfg: Any) -> NDArray[np.float64]:
    """The (M, 5) read-only array of ``cfg.obstacles`` the kernels take (x0, y0, x1, y1, half thickness)."""
    obst = getattr(cfg, "obstacles", ())
    if not obst:
        return NO_OBSTACLES
    a = np.empty((len(obst), 5), dtype=np.float64)
    a[:, :4] = np.asarray(obst, dtype=np.float64)
    a[:, 4] = 0.5 * float(cfg.obstacle_thickness_m)
    a.flags.writeable = False
    return a


def check_obstacles(value: Any, *, half_w: float, half_h: float, name: str = "RelayConfig.obstacles") -> tuple[tuple[float, float, float, float], ...]:
    """``value`` as a tuple of (x0, y0, x1, y1) float tuples, or ``ValueError``/``TypeError`` naming the bad wall:
    each wall finite, of length > 0, inside the arena [-W/2, W/2] x [-H/2, H/2]."""
    if isinstance(value, (str, bytes)) or not isinstance(value, Iterable):
        raise TypeError(f"{name} must be a sequence of walls (x0, y0, x1, y1), got {type(value).__name__}")
    out = []
    for q, seg in enumerate(value):
        try:
            if isinstance(seg, (str, bytes)):  # its characters are not coordinates
                raise TypeError(f"{name}[{q}] is a string")
            vals = tuple(float(v) for v in seg)
        except (TypeError, ValueError) as exc:
            raise TypeError(f"{name}[{q}] must be 4 numbers (x0, y0, x1, y1), got {seg!r}") from exc
        except OverflowError:
            raise ValueError(f"{name}[{q}] is invalid: the coordinates must be finite (an int too large for a "
                             "float)") from None
        if len(vals) != 4 or any(isinstance(v, bool) for v in seg):
            raise TypeError(f"{name}[{q}] must be 4 numbers (x0, y0, x1, y1), got {seg!r}")
        if not all(math.isfinite(v) for v in vals):
            raise ValueError(f"{name}[{q}]={vals} is invalid: the coordinates must be finite")
        x0, y0, x1, y1 = vals
        if math.hypot(x1 - x0, y1 - y0) < 1e-6:
            raise ValueError(f"{name}[{q}]={vals} is invalid: a wall needs two distinct end points")
        tol = 1e-9
        if max(abs(x0), abs(x1)) > half_w + tol or max(abs(y0), abs(y1)) > half_h + tol:
            raise ValueError(f"{name}[{q}]={vals} is invalid: both end points must lie inside the arena "
                             f"(|x| <= {half_w:g}, |y| <= {half_h:g}; the origin is the arena's centre)")
        out.append(vals)
    return tuple(out)


@nb.njit(cache=True)
def point_segment(px, py, seg):  # pragma: no cover
    """(distance, closest x, closest y) from the point (px, py) to the segment ``seg`` (x0, y0, x1, y1, ...):
    at least 4 numbers (else ValueError)."""
    if seg.shape[0] < 4:
        raise ValueError("point_segment: seg must hold at least 4 numbers (x0, y0, x1, y1)")
    ax, ay, bx, by = seg[0], seg[1], seg[2], seg[3]
    ex = bx - ax
    ey = by - ay
    ll = ex * ex + ey * ey
    u = ((px - ax) * ex + (py - ay) * ey) / ll
    u = 0.0 if u < 0.0 else (1.0 if u > 1.0 else u)  # noqa: FURB136
    cx = ax + u * ex
    cy = ay + u * ey
    return math.hypot(px - cx, py - cy), cx, cy


@nb.njit(cache=True)
def _ray_circle(ox, oy, dx, dy, cx, cy, r):  # pragma: no cover
    """Distance along the unit ray to where it enters the disc (cx, cy, r); inf if it misses (0 if inside)."""
    qx = cx - ox
    qy = cy - oy
    proj = qx * dx + qy * dy
    d2 = qx * qx + qy * qy
    r2 = r * r
    if d2 <= r2:
        return 0.0
    if proj < 0.0:
        return math.inf
    perp2 = d2 - proj * proj
    if perp2 > r2:
        return math.inf
    return proj - math.sqrt(r2 - perp2)


@nb.njit(cache=True)
def ray_capsule(ox, oy, dx, dy, seg):  # pragma: no cover
    """Distance along the unit ray (ox, oy) + t (dx, dy) to where it enters the wall ``seg`` (a capsule of radius
    ``seg[4]`` around the segment); inf if it misses, 0 if it starts inside.

    The capsule is a rectangle and two end discs: its entry is the nearest of the rectangle's two long sides (hit
    within the segment's extent) and the discs' entries (the rectangle's short ends lie inside the discs).
    ``seg`` must hold at least 5 numbers (x0, y0, x1, y1, half thickness; else ValueError)."""
    if seg.shape[0] < 5:
        raise ValueError("ray_capsule: seg must hold at least 5 numbers (x0, y0, x1, y1, half thickness)")
    ax, ay, bx, by, t = seg[0], seg[1], seg[2], seg[3], seg[4]
    ex = bx - ax
    ey = by - ay
    ll = math.sqrt(ex * ex + ey * ey)
    ux = ex / ll
    uy = ey / ll
    nx = -uy
    ny = ux
    # signed distance of the origin from the segment's line, and its position along it
    so = (ox - ax) * nx + (oy - ay) * ny
    along = (ox - ax) * ux + (oy - ay) * uy
    if abs(so) <= t and 0.0 <= along <= ll:
        return 0.0
    best = _ray_circle(ox, oy, dx, dy, ax, ay, t)
    tb = _ray_circle(ox, oy, dx, dy, bx, by, t)
    best = min(best, tb)
    dn = dx * nx + dy * ny
    if abs(dn) > 1e-15:
        for side in (t, -t):
            tt = (side - so) / dn
            if 0.0 <= tt < best:
                a2 = along + tt * (dx * ux + dy * uy)
                if 0.0 <= a2 <= ll:
                    best = tt
    return best


@nb.njit(cache=True)
def push_out_of_obstacles(poses, radius, segs, half_w, half_h):  # pragma: no cover
    """Move every robot that overlaps a wall out along the wall's normal at the nearest point (to a gap of
    1e-7 m), a few passes so that a robot in a corner clears both walls; centres stay in the arena. Returns
    whether any robot was moved. With walls, ``poses`` must be (N, >= 2) and ``segs`` (M, >= 5) (else
    ValueError)."""
    m = segs.shape[0]
    if m == 0:
        return False
    if poses.shape[1] < 2 or segs.shape[1] < 5:
        raise ValueError("push_out_of_obstacles: poses must be (N, >= 2) and segs (M, >= 5)")
    n = poses.shape[0]
    lim_x = half_w - radius
    lim_y = half_h - radius
    moved = False
    for _ in range(8):
        again = False
        for i in range(n):
            for q in range(m):
                x = poses[i, 0]
                y = poses[i, 1]
                need = radius + segs[q, 4]
                d, cx, cy = point_segment(x, y, segs[q])
                if d < need:
                    if d > 1e-12:
                        ux = (x - cx) / d
                        uy = (y - cy) / d
                    else:  # centre on the segment: along the wall's normal (deterministic)
                        ex = segs[q, 2] - segs[q, 0]
                        ey = segs[q, 3] - segs[q, 1]
                        el = math.sqrt(ex * ex + ey * ey)
                        ux = -ey / el
                        uy = ex / el
                    nx_ = cx + ux * (need + 1e-7)
                    ny_ = cy + uy * (need + 1e-7)
                    poses[i, 0] = min(max(nx_, -lim_x), lim_x)
                    poses[i, 1] = min(max(ny_, -lim_y), lim_y)
                    moved = True
                    again = True
        if not again:
            break
    return moved


@nb.njit(cache=True)
def undo_obstacle_moves(poses, start, radius, segs, tol, wall_out):  # pragma: no cover
    """``wall_contact='reference'`` (``tol`` 1 mm) / ``'reference-overlap'`` (``tol`` 0) for walls: a robot whose
    new centre lies within ``radius + half thickness + tol`` of a wall gets its translation undone, and is in wall
    contact (``wall_out``), as at the arena's walls. Checked (else ValueError, nothing written): ``poses`` (N, >= 2),
    ``start`` at least (N, 2), ``wall_out`` at least N, ``segs`` (M, >= 5) (any width when M is 0)."""
    n = poses.shape[0]
    if poses.shape[1] < 2 or start.shape[0] < n or start.shape[1] < 2 or wall_out.shape[0] < n:
        raise ValueError("undo_obstacle_moves: poses must be (N, >= 2), start at least (N, 2), wall_out at least (N,)")
    if segs.shape[0] > 0 and segs.shape[1] < 5:
        raise ValueError("undo_obstacle_moves: segs must be (M, >= 5) (x0, y0, x1, y1, half thickness)")
    for i in range(poses.shape[0]):
        for q in range(segs.shape[0]):
            d, _, _ = point_segment(poses[i, 0], poses[i, 1], segs[q])
            if d < radius + segs[q, 4] + tol:
                poses[i, 0] = start[i, 0]
                poses[i, 1] = start[i, 1]
                wall_out[i] = True
                break


@nb.njit(cache=True)
def obstacle_contacts(poses, radius, segs, tol, wall_out):  # pragma: no cover
    """OR into ``wall_out`` whether each robot touches a wall (within ``tol``). Checked (else ValueError): ``poses``
    (N, >= 2), ``wall_out`` at least N, ``segs`` (M, >= 5) (any width when M is 0)."""
    if poses.shape[1] < 2 or wall_out.shape[0] < poses.shape[0]:
        raise ValueError("obstacle_contacts: poses must be (N, >= 2) and wall_out at least (N,)")
    if segs.shape[0] > 0 and segs.shape[1] < 5:
        raise ValueError("obstacle_contacts: segs must be (M, >= 5) (x0, y0, x1, y1, half thickness)")
    for i in range(poses.shape[0]):
        for q in range(segs.shape[0]):
            d, _, _ = point_segment(poses[i, 0], poses[i, 1], segs[q])
            if d <= radius + segs[q, 4] + tol:
                wall_out[i] = True
                break


@nb.njit(cache=True)
def segment_blocked(ax, ay, bx, by, segs):  # pragma: no cover
    """Whether the straight line from (ax, ay) to (bx, by) crosses a wall's centre line (line of sight; the
    wall's thickness is ignored). ``segs`` must be (M, >= 4) (any width when M is 0; else ValueError)."""
    if segs.shape[0] > 0 and segs.shape[1] < 4:
        raise ValueError("segment_blocked: segs must be (M, >= 4) (x0, y0, x1, y1)")
    for q in range(segs.shape[0]):
        cx, cy, dx, dy = segs[q, 0], segs[q, 1], segs[q, 2], segs[q, 3]
        rx = bx - ax
        ry = by - ay
        sx = dx - cx
        sy = dy - cy
        den = rx * sy - ry * sx
        if abs(den) < 1e-15:
            continue  # parallel
        qx = cx - ax
        qy = cy - ay
        t = (qx * sy - qy * sx) / den
        u = (qx * ry - qy * rx) / den
        if 0.0 <= t <= 1.0 and 0.0 <= u <= 1.0:
            return True
    return False


@nb.njit(cache=True)
def block_links(pos, station, segs, ptr, nbr, nd, adj, dist, in_station):  # pragma: no cover
    """``radio_blocked_by_walls``: remove from the radio graph every link whose line of sight crosses a wall of
    ``segs`` (robot-robot links from the CSR lists ``ptr``/``nbr``/``nd``, compacted in place, and from
    ``adj``/``dist``; robot-station links from ``in_station``). A pair is tested once, lower id first, so the
    graph stays symmetric. The lists are compacted in place: entries past ``ptr[n]`` are left over (readers index
    through ``ptr``). Returns the number of links kept.

    Checked before anything is written (else ValueError): ``pos`` (N, >= 2), ``station`` at least (2, 2), ``segs``
    (M, >= 4) (any width when M is 0), ``adj``/``dist`` at least (N, N), ``in_station`` at least (2, N), ``ptr``
    at least N + 1 entries, non-decreasing from ``ptr[0] >= 0`` to ``ptr[n]`` <= the length of ``nbr`` and ``nd``,
    and every listed neighbour ``nbr[ptr[0]:ptr[n]]`` in [0, N) (one pass over the lists)."""
    n = pos.shape[0]
    if pos.shape[1] < 2 or station.shape[0] < 2 or station.shape[1] < 2:
        raise ValueError("block_links: pos must be (N, >= 2) and station at least (2, 2)")
    if segs.shape[0] > 0 and segs.shape[1] < 4:
        raise ValueError("block_links: segs must be (M, >= 4) (x0, y0, x1, y1)")
    if adj.shape[0] < n or adj.shape[1] < n or dist.shape[0] < n or dist.shape[1] < n \
            or in_station.shape[0] < 2 or in_station.shape[1] < n:
        raise ValueError("block_links: adj and dist must be at least (N, N) and in_station at least (2, N)")
    if ptr.shape[0] < n + 1 or ptr[0] < 0:
        raise ValueError("block_links: ptr must hold N + 1 pointers, from ptr[0] >= 0")
    for i in range(n):
        if ptr[i + 1] < ptr[i]:
            raise ValueError("block_links: ptr must be non-decreasing")
    if ptr[n] > nbr.shape[0] or ptr[n] > nd.shape[0]:
        raise ValueError("block_links: ptr[N] must be at most the length of nbr and nd")
    for k in range(ptr[0], ptr[n]):
        if nbr[k] < 0 or nbr[k] >= n:
            raise ValueError("block_links: every neighbour id nbr[ptr[0]:ptr[N]] must be in [0, N)")
    for s in range(2):
        for i in range(n):
            if in_station[s, i] and segment_blocked(station[s, 0], station[s, 1], pos[i, 0], pos[i, 1], segs):
                in_station[s, i] = False
    q = 0
    start = ptr[0]
    for i in range(n):
        end = ptr[i + 1]
        for k in range(start, end):
            j = nbr[k]
            lo = min(j, i)
            hi = max(i, j)
            if segment_blocked(pos[lo, 0], pos[lo, 1], pos[hi, 0], pos[hi, 1], segs):
                adj[i, j] = False
                dist[i, j] = 0.0
            else:
                nbr[q] = j
                nd[q] = nd[k]
                q += 1
        start = end
        ptr[i + 1] = q
    return q


# ------------------------------------------------------------------------------------------------ line of sight
def _sectors(p: tuple[float, float], walls: NDArray[np.float64], tol: float) -> NDArray[np.float64]:
    """The sorted directions (radians in [0, 2 pi)) in which walls leave the point ``p``: the other end of a wall
    that ends at ``p``, both ends of a wall that passes through it. They cut the directions around ``p`` into
    sectors a path through ``p`` cannot leave without crossing a wall."""
    angles: list[float] = []
    for x0, y0, x1, y1 in walls:
        ex, ey = x1 - x0, y1 - y0
        ll = ex * ex + ey * ey
        u = ((p[0] - x0) * ex + (p[1] - y0) * ey) / ll
        u = min(max(u, 0.0), 1.0)
        if math.hypot(x0 + u * ex - p[0], y0 + u * ey - p[1]) > tol:
            continue
        for qx, qy in ((x0, y0), (x1, y1)):
            if math.hypot(qx - p[0], qy - p[1]) > tol:
                angles.append(math.atan2(qy - p[1], qx - p[0]) % (2.0 * math.pi))
    out: list[float] = []
    for a in sorted(angles):
        if not out or a - out[-1] > 1e-9:
            out.append(a)
    if len(out) > 1 and out[0] + 2.0 * math.pi - out[-1] <= 1e-9:
        out.pop()
    return np.asarray(out, dtype=np.float64)


def _where(angles: NDArray[np.float64], theta: float) -> tuple[bool, int]:
    """Where the direction ``theta`` lies among a point's wall directions ``angles`` (sector k runs counter-clockwise
    from ``angles[k]`` to the next one): ``(False, k)``, inside sector k (0 when no wall meets the point), or
    ``(True, q)``, along the wall that leaves in direction ``angles[q]``."""
    k = len(angles)
    if k == 0:
        return False, 0
    theta %= 2.0 * math.pi
    for q in range(k):
        d = abs(theta - angles[q])
        if min(d, 2.0 * math.pi - d) <= 1e-9:
            return True, q
    return False, (int(np.searchsorted(angles, theta, side="right")) - 1) % k


def line_of_sight_distance(
    start: tuple[float, float], goal: tuple[float, float], walls: Any, half_w: float, half_h: float,
) -> float:
    """Length of the shortest path from ``start`` to ``goal`` that stays in the arena [-W/2, W/2] x [-H/2, H/2] and
    never touches a wall's centre line (the walls as ``segment_blocked`` sees them: thickness ignored, end points
    included), in the limit of paths that pass arbitrarily close to the walls' ends; ``inf`` if there is none.

    A radio chain whose links have line of sight (``RelayConfig.radio_blocked_by_walls``) is such a path from
    Home to Sink through its robots, so with ``r`` the radio range it needs at least ``ceil(D / r) - 1`` relays for
    this D (``RelayConfig.min_relays``). Computed on the visibility graph of the walls' end points (a shortest path
    among segments bends only at their ends): a path may go round the free end of a wall, but not through a point
    where walls meet (a corner of a room, a wall standing on the arena's side), which is what ``segment_blocked``
    refuses to let a link pass. Pure Python and numpy; a few ms for tens of walls.
    """
    tol = 1e-9
    inner = np.asarray([tuple(map(float, w)) for w in walls], dtype=np.float64).reshape(-1, 4)
    box = np.asarray([(-half_w, -half_h, half_w, -half_h), (half_w, -half_h, half_w, half_h),
                      (half_w, half_h, -half_w, half_h), (-half_w, half_h, -half_w, -half_h)], dtype=np.float64)
    allw = np.concatenate([inner, box])
    nodes: list[tuple[float, float]] = [(float(start[0]), float(start[1])), (float(goal[0]), float(goal[1]))]
    for x0, y0, x1, y1 in inner:
        for p in ((x0, y0), (x1, y1)):
            if all(math.hypot(p[0] - q[0], p[1] - q[1]) > tol for q in nodes):
                nodes.append((float(p[0]), float(p[1])))
    pts = np.asarray(nodes)
    n = len(nodes)
    # visible[i, j]: the open segment i-j touches no wall (touching at i or j themselves is left to the sectors)
    ii, jj = np.triu_indices(n, 1)
    a, b = pts[ii], pts[jj]
    r = b - a
    c, s = allw[:, :2], allw[:, 2:] - allw[:, :2]
    den = r[:, None, 0] * s[None, :, 1] - r[:, None, 1] * s[None, :, 0]
    qx = c[None, :, 0] - a[:, None, 0]
    qy = c[None, :, 1] - a[:, None, 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (qx * s[None, :, 1] - qy * s[None, :, 0]) / den
        u = (qx * r[:, None, 1] - qy * r[:, None, 0]) / den
    eps = 1e-9
    hit = (np.abs(den) > 1e-15) & (t > eps) & (t < 1.0 - eps) & (u >= -eps) & (u <= 1.0 + eps)
    visible = np.zeros((n, n), dtype=bool)
    visible[ii, jj] = visible[jj, ii] = ~hit.any(axis=1)
    sectors = [_sectors(p, allw, tol) for p in nodes]
    # Dijkstra over (node, the sector of that node the path arrived in); at the start every sector is open
    import heapq

    best: dict[tuple[int, int], float] = {}
    heap: list[tuple[float, int, int]] = [(0.0, 0, -1)]
    while heap:
        d, i, sec = heapq.heappop(heap)
        if i == 1:
            return d
        if best.get((i, sec), math.inf) < d:
            continue
        for j in range(n):
            if j == i or not visible[i, j]:
                continue
            dx, dy = pts[j, 0] - pts[i, 0], pts[j, 1] - pts[i, 1]
            # which side of the line i -> j the path keeps: it matters when it runs along a wall ("left"/"right"
            # of the direction of travel; both when nothing fixes it)
            along, q = _where(sectors[i], math.atan2(dy, dx))
            k_i = len(sectors[i])
            if not along:
                if sec >= 0 and q != sec:
                    continue  # leaving through a wall that meets at node i
                sides = (True, False)
            elif sec < 0 or k_i == 1:
                sides = (True, False)
            elif sec == q:
                sides = (True,)  # the sector that starts at this wall: its left side
            elif sec == (q - 1) % k_i:
                sides = (False,)
            else:
                continue
            nd = d + math.hypot(dx, dy)
            if j == 1:
                arrive = [-1]
            else:
                along_j, qj = _where(sectors[j], math.atan2(-dy, -dx))
                k_j = len(sectors[j])
                if not along_j or k_j == 1:
                    arrive = [qj if not along_j else 0]
                else:  # left of the travel is right of the way back: the sector that ends at that wall
                    arrive = sorted({(qj - 1) % k_j if left else qj for left in sides})
            for sj in arrive:
                if nd < best.get((j, sj), math.inf):
                    best[(j, sj)] = nd
                    heapq.heappush(heap, (nd, j, sj))
    return math.inf


compile_on_fresh_stack(globals())
