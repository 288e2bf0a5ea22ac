"""IR proximity sensors of the Thymio II, as modelled by the reference (docs/task.md §2), vectorised over
robots.

Each of the 7 sensors sits on the rim (radius r) at a mount angle and looks along a direction angle (robot frame,
0 = forward, counter-clockwise positive). A sensor is a cone sampled by ``rays_per_sensor`` rays spaced
``ray_spacing`` apart and centred on its direction. A ray that hits a wall (or, when enabled, another robot) at
distance d < range from the mount point has value (range - d) / range, else 0. The reading is the mean of the
``top_k`` largest ray values, so it lies in [0, 1].

Walls are the four sides of the free area [-W/2, W/2] x [-H/2, H/2] and the interior walls
(``RelayConfig.obstacles``: a ray hits one where it enters its capsule, swarm_relay_env.obstacles). Home and
Sink are not obstacles.
Pure functions over numpy arrays (numba-compiled); no pymunk here.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
from numpy.typing import NDArray

from . import _grid
from . import obstacles as _obstacles
from . import physics as _physics
from ._grid import build_cells
from .config import IR_DIRECTION_DEG, IR_MOUNT_DEG, RelayConfig
from .numba_cache import compile_on_fresh_stack, depend_on
from .obstacles import obstacle_array, point_segment, ray_capsule
from .physics import _ALL_PAIRS_MAX

__all__ = ["SensorGeometry", "ir_readings", "ray_values"]


class SensorGeometry:
    """Precomputed angles (radians) for one sensor model."""

    def __init__(self, cfg: RelayConfig) -> None:
        self.mount_rad = np.deg2rad(np.asarray(IR_MOUNT_DEG, dtype=np.float64))
        self.direction_rad = np.deg2rad(np.asarray(IR_DIRECTION_DEG, dtype=np.float64))
        k = cfg.ir_rays_per_sensor
        offsets = (np.arange(k, dtype=np.float64) - (k - 1) / 2.0) * math.radians(cfg.ir_ray_spacing_deg)
        self.ray_offsets_rad = offsets
        self.radius = float(cfg.robot_radius_m)
        self.range = float(cfg.ir_range_m)
        self.top_k = int(cfg.ir_top_k)
        self.half_w = cfg.arena_width_m / 2.0
        self.half_h = cfg.arena_height_m / 2.0
        self.detect_robots = bool(cfg.ir_detects_robots)
        #: the interior walls (obstacles.obstacle_array, read-only)
        self.segs = obstacle_array(cfg)
        self.mount_cs = np.stack([np.cos(self.mount_rad), np.sin(self.mount_rad)], axis=1)
        ang = self.direction_rad[:, None] + offsets[None, :]
        self.ray_cs = np.ascontiguousarray(np.stack([np.cos(ang), np.sin(ang)], axis=2))

    @property
    def n_sensors(self) -> int:
        return int(self.mount_rad.shape[0])


@nb.njit(cache=True, fastmath=False, inline="always")
def _ray_hit_rel(ox, oy, dx, dy, half_w, half_h, walls, rel, m, radius, max_d):  # pragma: no cover
    """Distance along the unit ray (ox, oy) + t (dx, dy) to the nearest obstacle, or max_d if none nearer: the
    arena's walls (only when ``walls``: else the caller knows them farther than ``max_d`` from (ox, oy), where every
    wall's t exceeds max_d as the direction has length at most 1) and the robots whose centres, relative to (ox,
    oy), are ``rel[0, :m]``, ``rel[1, :m]``, with squared distances ``rel[2, :m]`` (computed once per sensor: the same
    operations on the same values as per ray). Interior walls: :func:`_ray_walls`."""
    best = max_d
    if walls:  # the ray starts inside (or on the boundary of) the free area: exactly one wall per axis faces it
        if dx > 1e-12:
            t = (half_w - ox) / dx
            if t < best:
                best = t
        elif dx < -1e-12:
            t = (-half_w - ox) / dx
            if t < best:
                best = t
        if dy > 1e-12:
            t = (half_h - oy) / dy
            if t < best:
                best = t
        elif dy < -1e-12:
            t = (-half_h - oy) / dy
            if t < best:
                best = t
        if best < 0.0:
            best = 0.0
    r2 = radius * radius
    for q in range(m):  # selects, no branch on the data (which disc a ray meets is a coin toss in a crowd)
        cx = rel[0, q]
        cy = rel[1, q]
        c2 = rel[2, q]
        proj = cx * dx + cy * dy
        perp2 = c2 - proj * proj
        meets = (proj >= -radius) & (perp2 <= r2)  # the ray's line meets the disc, not behind the ray's start
        root = math.sqrt(r2 - perp2) if meets else 0.0
        t = 0.0 if c2 <= r2 else proj - root  # 0: the ray starts inside the disc
        best = t if meets & (0.0 <= t) & (t < best) else best
    return best


@nb.njit(cache=True)
def _ray_walls(ox, oy, dx, dy, segs, best):  # pragma: no cover
    """``min(best, distance to the nearest interior wall of segs along the ray)`` (obstacles.ray_capsule). A
    separate function, called only when there are walls, so the wall-free kernel is compiled as before."""
    for q in range(segs.shape[0]):
        t = ray_capsule(ox, oy, dx, dy, segs[q])
        if t < best:
            best = t
    return best


@nb.njit(cache=True)
def _near_walls(x, y, segs, reach):  # pragma: no cover
    """Whether an interior wall of ``segs`` comes within ``reach`` of the point (x, y)."""
    for q in range(segs.shape[0]):
        dq, _, _ = point_segment(x, y, segs[q])
        if dq - segs[q, 4] <= reach:
            return True
    return False


@nb.njit(cache=True, inline="always")
def _candidates_all_pairs(poses, i, side2, cand):  # pragma: no cover
    """The robots other than ``i`` whose centres lie within ``sqrt(side2)`` of robot i's, in increasing id order,
    into ``cand``; returns how many."""
    x = poses[i, 0]
    y = poses[i, 1]
    m = np.int64(0)
    for j in range(poses.shape[0]):
        dx = poses[j, 0] - x
        dy = poses[j, 1] - y
        if j != i and dx * dx + dy * dy <= side2:
            cand[m] = j
            m += 1
    return m


@nb.njit(cache=True)
def _ir_kernel(poses, mount_cs, ray_cs, radius, rng_m, top_k, half_w, half_h, detect_robots, out, rays, segs,
               cells=True):
    """mount_cs: (S, 2) cos/sin of mount angles; ray_cs: (S, K, 2) cos/sin of every ray's angle (robot frame);
    segs: the (M, 5) interior walls (``obstacles.obstacle_array``; M = 0: none, nothing more is computed; None:
    none, and numba compiles none of the wall tests).

    With ``detect_robots``, a ray can only hit a robot whose centre lies within ``range + 2 r`` of the sensing
    robot's centre (the mount point is on its rim, the hit within ``range`` of it, on the other disc): those are
    found through cell lists of that side (``_grid.build_cells``), so the cost is O(N) at constant density; up to
    ``_ALL_PAIRS_MAX`` robots (and whatever N for ``cells`` None, when numba compiles no cell-list code) by testing
    every other robot's distance (cheaper than building cells). The nearest hit is a minimum, the same whatever
    order the candidates come in, and a candidate out of reach is a miss: both give the same readings bit for bit.
    """
    n = poses.shape[0]
    ns = mount_cs.shape[0]
    nr = ray_cs.shape[1]
    # the ray distances are written only into a (N, S, K) ``rays``; an empty one: not wanted (fused.batch_step)
    keep = rays.shape[0] == n and rays.shape[1] == ns and rays.shape[2] == nr
    # one allocation for the scratch: a sensor's ray values, the top_k largest, then (detect_robots) its robots'
    # centres relative to its mount point and squared distances (3, N), then the robot's candidates (N int64)
    nd = n if detect_robots else 0
    fbuf = np.empty(nr + top_k + 4 * nd)
    vals = fbuf[:nr]
    top = fbuf[nr:nr + top_k]
    rel = fbuf[nr + top_k:nr + top_k + 3 * nd].reshape((3, nd))
    cand = fbuf[nr + top_k + 3 * nd:].view(np.int64)
    reach = radius + rng_m + 1e-9
    far = rng_m + 1e-9
    ncx = 1
    ncy = 1
    g = cand[:0]  # (no cell lists: never read)
    side = (rng_m + 2.0 * radius) * (1.0 + 1e-6)  # a robot farther than this cannot be hit
    all_pairs = True
    if cells is not None:  # (pruned when numba compiles: a test on the argument's type)
        all_pairs = n <= _ALL_PAIRS_MAX
        if detect_robots and not all_pairs:
            _, _, _, ncx, ncy, g = build_cells(poses, side, 2 * n + 16)
    side2 = side * side
    # a ray of sensor s can hit only a robot whose centre lies within range + r of the sensor's mount point (the hit
    # is within range of it, on the other disc); the margin covers the rounding of _ray_hit_rel's t (about 1e-8 where
    # a ray grazes a disc), so every robot left out is one _ray_hit_rel would find at t > range: the same readings
    reach_s2 = (rng_m + radius + 1e-6) ** 2
    for i in range(n):
        x = poses[i, 0]
        y = poses[i, 1]
        near = False
        if segs is not None:
            near = segs.shape[0] > 0 and _near_walls(x, y, segs, reach)  # a wall within reach: no shortcut
        m = np.int64(0)  # not a literal 0: one type for the candidate counts
        if detect_robots:  # the robots this one's rays can hit
            if cells is None or all_pairs:
                m = _candidates_all_pairs(poses, i, side2, cand)
            else:
                a = g[i] % ncx
                for b in range(max(g[i] // ncx - 1, 0), min(g[i] // ncx + 2, ncy)):
                    for q in range(g[2 * n + b * ncx + max(a - 1, 0)], g[2 * n + b * ncx + min(a + 2, ncx)]):
                        if g[n + q] != i:
                            cand[m] = g[n + q]
                            m += 1
        if m == 0 and not near and (half_w - abs(x)) > reach and (half_h - abs(y)) > reach:
            # no robot and no wall within reach of any sensor: every ray misses (the common case, and the cheap one)
            for s in range(ns):
                out[i, s] = 0.0
                if keep:
                    for k in range(nr):
                        rays[i, s, k] = rng_m
            continue
        ch = math.cos(poses[i, 2])
        sh = math.sin(poses[i, 2])
        for s in range(ns):
            mc = mount_cs[s, 0] * ch - mount_cs[s, 1] * sh
            ms = mount_cs[s, 1] * ch + mount_cs[s, 0] * sh
            ox = x + radius * mc
            oy = y + radius * ms
            near_s = False
            if segs is not None:
                near_s = near and _near_walls(ox, oy, segs, far)  # a wall within range of this sensor
            n_s = np.int64(0)  # the robot's candidates within reach of this sensor, in the same (id) order
            for q in range(m):
                j = cand[q]
                cx = poses[j, 0] - ox
                cy = poses[j, 1] - oy
                c2 = cx * cx + cy * cy
                rel[0, n_s] = cx
                rel[1, n_s] = cy
                rel[2, n_s] = c2
                n_s += np.int64(c2 <= reach_s2)
            # every arena wall farther than the range from this mount point: no ray can hit one (a wall's t is its
            # distance over |direction| <= 1, so t > range), as _ray_hit_rel would find
            walls_far = (half_w - abs(ox)) > far and (half_h - abs(oy)) > far
            if n_s == 0 and not near_s and walls_far:
                # no robot within reach and every wall farther than the range from this mount point: every ray
                # misses, exactly as _ray_hit_rel would find
                out[i, s] = 0.0
                if keep:
                    for k in range(nr):
                        rays[i, s, k] = rng_m
                continue
            hits = np.int64(0)  # rays that hit something within range (value > 0)
            if n_s == 0 and not near_s:
                # only the arena's walls to hit: _ray_hit_rel's wall tests with selects, no call and no branch on
                # the data; the same operations on the same values. A wall axis whose walls are both farther than
                # the range from the mount point is not tested (its t exceeds the range: no division for it)
                near_x = (half_w - abs(ox)) <= far
                near_y = (half_h - abs(oy)) <= far
                for k in range(nr):
                    dx = ray_cs[s, k, 0] * ch - ray_cs[s, k, 1] * sh
                    dy = ray_cs[s, k, 1] * ch + ray_cs[s, k, 0] * sh
                    d = rng_m
                    if near_x:  # (the same for every ray: the compiler hoists it out of the loop)
                        use_x = abs(dx) > 1e-12
                        tx = ((half_w if dx > 0.0 else -half_w) - ox) / (dx if use_x else 1.0)
                        d = tx if use_x & (tx < rng_m) else rng_m
                    if near_y:
                        use_y = abs(dy) > 1e-12
                        ty = ((half_h if dy > 0.0 else -half_h) - oy) / (dy if use_y else 1.0)
                        d = ty if use_y & (ty < d) else d
                    d = 0.0 if d < 0.0 else d  # noqa: FURB136 - a select, as _ray_hit_rel
                    vals[k] = (rng_m - d) / rng_m if d < rng_m else 0.0
                    hits += np.int64(d < rng_m)
                    if keep:
                        rays[i, s, k] = d
            else:
                for k in range(nr):
                    dx = ray_cs[s, k, 0] * ch - ray_cs[s, k, 1] * sh
                    dy = ray_cs[s, k, 1] * ch + ray_cs[s, k, 0] * sh
                    d = _ray_hit_rel(ox, oy, dx, dy, half_w, half_h, not walls_far, rel, n_s, radius, rng_m)
                    if segs is not None and near_s:
                        d = _ray_walls(ox, oy, dx, dy, segs, d)
                    vals[k] = (rng_m - d) / rng_m if d < rng_m else 0.0
                    hits += np.int64(d < rng_m)
                    if keep:
                        rays[i, s, k] = d
            if hits <= 1:  # every other value is 0.0, and adding 0.0 to a value in [0, 1] changes none of its bits
                vmax = 0.0
                for k in range(nr):
                    v = vals[k]
                    vmax = v if v > vmax else vmax  # noqa: FURB136 - a select
                out[i, s] = vmax / top_k
                continue
            # mean of the top_k largest values, added largest first: each value goes down a sorted list of the
            # top_k largest so far with min / max only (no branch on the data; the values are in [0, 1], no NaN)
            if top_k == 4:  # the default: the list in four locals (registers), the same selects and additions
                t0 = t1 = t2 = t3 = -1.0
                for k in range(nr):
                    v = vals[k]
                    t0, v = (v, t0) if v > t0 else (t0, v)
                    t1, v = (v, t1) if v > t1 else (t1, v)
                    t2, v = (v, t2) if v > t2 else (t2, v)
                    t3 = v if v > t3 else t3  # noqa: FURB136 - a select
                out[i, s] = (((0.0 + t0) + t1) + t2 + t3) / 4
                continue
            for m2 in range(top_k):
                top[m2] = -1.0
            for k in range(nr):
                v = vals[k]
                for m2 in range(top_k):
                    t = top[m2]
                    top[m2] = v if v > t else t  # noqa: FURB136 - selects (no branch)
                    v = t if v > t else v  # noqa: FURB136 - selects (no branch)
            acc = 0.0
            for m2 in range(top_k):
                acc += top[m2]
            out[i, s] = acc / top_k


def ir_readings(
    poses: NDArray[np.float64], geom: SensorGeometry, out: NDArray[np.float64] | None = None,
    rays_out: NDArray[np.float64] | None = None,
) -> NDArray[np.float64]:
    """IR readings of every robot.

    Args:
        poses: (N, 3) array of x [m], y [m], heading [rad].
        geom: the sensor model.
        out: optional (N, 7) output buffer.
        rays_out: optional (N, 7, rays) buffer that receives each ray's hit distance (capped at the range).
    Returns:
        (N, 7) readings in [0, 1], sensor order as ``IR_MOUNT_DEG``.
    """
    if not isinstance(geom, SensorGeometry):
        raise TypeError(f"geom must be a SensorGeometry, got {type(geom).__name__}")
    pos = np.ascontiguousarray(poses, dtype=np.float64)
    if pos.ndim != 2 or pos.shape[1] != 3:
        raise ValueError(f"poses must have shape (N, 3) (x, y, heading), got {np.shape(poses)}")
    # the kernel indexes the geometry's arrays by their own sizes and out by the mount points: they must agree
    mount, rays, segs = geom.mount_cs, geom.ray_cs, geom.segs
    ok = (isinstance(mount, np.ndarray) and isinstance(rays, np.ndarray) and isinstance(segs, np.ndarray)
          and mount.dtype == rays.dtype == segs.dtype == np.float64 and mount.ndim == 2 and mount.shape[1] == 2
          and rays.ndim == 3 and rays.shape[0] == mount.shape[0] == geom.n_sensors and rays.shape[2] == 2
          and rays.shape[1] == geom.ray_offsets_rad.shape[0] and segs.ndim == 2 and segs.shape[1] == 5
          and isinstance(geom.top_k, int) and 1 <= geom.top_k <= rays.shape[1])
    if not ok:
        raise ValueError("geom's arrays are inconsistent (mount_cs (S, 2), ray_cs (S, K, 2) with S sensors and K "
                         "rays, segs (M, 5), 1 <= top_k <= K, all float64): build a new SensorGeometry(config)")
    n = pos.shape[0]
    shape = (n, geom.n_sensors, geom.ray_offsets_rad.shape[0])
    if out is None:
        out = np.empty(shape[:2], dtype=np.float64)
    if rays_out is None:
        rays_out = np.empty(shape, dtype=np.float64)
    for name, a, want in (("out", out, shape[:2]), ("rays_out", rays_out, shape)):
        if not (isinstance(a, np.ndarray) and a.shape == want and a.dtype == np.float64 and a.flags.c_contiguous
                and a.flags.writeable):
            raise ValueError(f"{name} must be a writeable C-contiguous float64 array of shape {want}")
    _ir_kernel(
        pos, geom.mount_cs, geom.ray_cs,
        geom.radius, geom.range, geom.top_k, geom.half_w, geom.half_h, geom.detect_robots, out, rays_out,
        geom.segs if geom.segs.shape[0] else None,
    )
    return out


def ray_values(distance: float, range_m: float) -> float:
    """Value of one ray that hits at ``distance`` (reference formula, for tests and docs)."""
    return (range_m - distance) / range_m if distance < range_m else 0.0


depend_on((_ir_kernel, _ray_walls, _near_walls), (_grid, _obstacles, _physics))  # physics: _ALL_PAIRS_MAX


compile_on_fresh_stack(globals())
