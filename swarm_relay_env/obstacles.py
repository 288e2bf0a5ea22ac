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
            vals = tuple(float(v) for v in seg)
        except (TypeError, ValueError) as exc:
            raise TypeError(f"{name}[{q}] must be 4 numbers (x0, y0, x1, y1), got {seg!r}") from exc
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
    """(distance, closest x, closest y) from the point (px, py) to the segment ``seg`` (x0, y0, x1, y1, ...)."""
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
    within the segment's extent) and the discs' entries (the rectangle's short ends lie inside the discs)."""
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
    whether any robot was moved."""
    m = segs.shape[0]
    if m == 0:
        return False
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
    contact (``wall_out``), as at the arena's walls."""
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
    """OR into ``wall_out`` whether each robot touches a wall (within ``tol``)."""
    for i in range(poses.shape[0]):
        for q in range(segs.shape[0]):
            d, _, _ = point_segment(poses[i, 0], poses[i, 1], segs[q])
            if d <= radius + segs[q, 4] + tol:
                wall_out[i] = True
                break


@nb.njit(cache=True)
def segment_blocked(ax, ay, bx, by, segs):  # pragma: no cover
    """Whether the straight line from (ax, ay) to (bx, by) crosses a wall's centre line (line of sight; the
    wall's thickness is ignored)."""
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
    through ``ptr``). Returns the number of links kept."""
    n = pos.shape[0]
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
