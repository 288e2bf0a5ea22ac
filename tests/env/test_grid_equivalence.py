# ruff: noqa: PLR1730 - the oracles are the replaced kernels verbatim
"""The grid (cell-list) kernels against the O(N^2) kernels they replaced, kept here as test oracles.

The network, contact, push-apart and IR (robots visible) kernels find neighbours through ``swarm_relay_env._grid``; the dense
versions below are the code they replaced, verbatim but for their names. Every output must agree bit for bit on
random layouts of up to a few hundred robots (clusters, coincident centres, far outliers, non-finite centres).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
import pytest

from swarm_relay_env import swarm_relay_v0
from swarm_relay_env.comms import ROUTING_CODES, NetworkState, compute_network
from swarm_relay_env.physics import contact_flags, resolve_overlaps
from swarm_relay_env.sensors import SensorGeometry, ir_readings

# ---------------------------------------------------------------- oracles: the dense kernels, as they were

@nb.njit
def dense_adjacency(pos, station, comm_range, adj, dist, in_station):
    n = pos.shape[0]
    r2 = comm_range * comm_range
    for i in range(n):
        dist[i, i] = 0.0
        adj[i, i] = False
        for j in range(i + 1, n):
            dx = pos[i, 0] - pos[j, 0]
            dy = pos[i, 1] - pos[j, 1]
            d2 = dx * dx + dy * dy
            d = np.sqrt(d2)
            dist[i, j] = d
            dist[j, i] = d
            a = d2 <= r2
            adj[i, j] = a
            adj[j, i] = a
        for s in range(2):
            dx = pos[i, 0] - station[s, 0]
            dy = pos[i, 1] - station[s, 1]
            in_station[s, i] = dx * dx + dy * dy <= r2


@nb.njit
def dense_contains(route, length, x):
    for k in range(length):
        if route[k] == x:
            return True
    return False


@nb.njit
def dense_route_step(adj, in_station, old_route, old_len, new_route, new_len, in_place):
    """One distance-vector pass. ``in_place``: read routes updated earlier in this pass (reference order)."""
    n = adj.shape[0]
    src_route = new_route if in_place else old_route
    src_len = new_len if in_place else old_len
    if in_place:
        for i in range(n):
            new_len[i] = old_len[i]
            for k in range(old_len[i]):
                new_route[i, k] = old_route[i, k]
    for i in range(n):
        if in_station[i]:
            new_len[i] = 0
            continue
        best = -1
        best_len = 1 << 30
        for j in range(n):
            if not adj[i, j]:
                continue
            lj = src_len[j]
            if lj < 0 or lj >= n - 1 or lj >= best_len:
                continue
            if dense_contains(src_route[j], lj, i):
                continue
            best = j
            best_len = lj
        if best < 0:
            new_len[i] = -1
        else:
            for k in range(best_len):
                new_route[i, k] = src_route[best, k]
            new_route[i, best_len] = best
            new_len[i] = best_len + 1


@nb.njit
def dense_route_bfs(adj, in_station, new_route, new_len):
    n = adj.shape[0]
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
        for v in range(n):
            if adj[u, v] and hop[v] < 0:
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
        for j in range(n):  # lowest id among neighbours one hop closer
            if adj[i, j] and hop[j] == hop[i] - 1:
                parent = j
                break
        lp = new_len[parent]
        for k in range(lp):
            new_route[i, k] = new_route[parent, k]
        new_route[i, lp] = parent
        new_len[i] = lp + 1


@nb.njit
def dense_longest(route, length, on_longest):
    n = length.shape[0]
    best = -1
    best_len = -1
    for i in range(n):
        if length[i] >= 0 and length[i] > best_len:
            best = i
            best_len = length[i]
    for i in range(n):
        on_longest[i] = False
    if best >= 0:
        on_longest[best] = True
        for k in range(best_len):
            on_longest[route[best, k]] = True
    return best


@nb.njit
def dense_optimal(adj, dist, on_longest, opt_range, out):
    n = adj.shape[0]
    for i in range(n):
        ok = True
        for j in range(n):
            if adj[i, j] and on_longest[j] and dist[i, j] <= opt_range:
                ok = False
                break
        out[i] = ok


@nb.njit
def dense_component(adj, in_station, reach):
    """Robots connected (through the graph) to the station whose range flags are ``in_station``."""
    n = adj.shape[0]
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
        for v in range(n):
            if adj[u, v] and not reach[v]:
                reach[v] = True
                stack[top] = v
                top += 1


@nb.njit
def dense_network_kernel(pos, station, comm_range, opt_range, mode, route, length, new_route, new_len,
                    adj, dist, in_station, on_longest, in_optimal, reach):
    dense_adjacency(pos, station, comm_range, adj, dist, in_station)
    for s in range(2):
        if mode == 2:
            dense_route_bfs(adj, in_station[s], new_route[s], new_len[s])
        else:
            dense_route_step(adj, in_station[s], route[s], length[s], new_route[s], new_len[s], mode == 1)
        dense_longest(new_route[s], new_len[s], on_longest[s])
    dense_optimal(adj, dist, on_longest[0], opt_range, in_optimal)
    dense_component(adj, in_station[0], reach)
    connected = False
    for i in range(pos.shape[0]):
        if reach[i] and in_station[1, i]:
            connected = True
            break
    # Progress of Home's component toward Sink: smallest distance to Sink among Home and robots reachable from it.
    dx = station[0, 0] - station[1, 0]
    dy = station[0, 1] - station[1, 1]
    d_hs = np.sqrt(dx * dx + dy * dy)
    best = d_hs
    for i in range(pos.shape[0]):
        if reach[i]:
            ex = pos[i, 0] - station[1, 0]
            ey = pos[i, 1] - station[1, 1]
            d = np.sqrt(ex * ex + ey * ey)
            if d < best:
                best = d
    if d_hs <= comm_range:
        connected = True
    return connected, best




@nb.njit
def dense_contact_flags(pos, radius, half_w, half_h, tol, wall_out, robot_out):
    """OR into ``wall_out``/``robot_out`` whether each robot touches a wall / another robot (within ``tol``)."""
    n = pos.shape[0]
    lim_x = half_w - radius - tol
    lim_y = half_h - radius - tol
    d2min = (2.0 * radius + tol) ** 2
    for i in range(n):
        x = pos[i, 0]
        y = pos[i, 1]
        if x <= -lim_x or x >= lim_x or y <= -lim_y or y >= lim_y:
            wall_out[i] = True
        for j in range(i + 1, n):
            dx = x - pos[j, 0]
            dy = y - pos[j, 1]
            if dx * dx + dy * dy <= d2min:
                robot_out[i] = True
                robot_out[j] = True



@nb.njit
def dense_resolve_overlaps(pos, radius, half_w, half_h, max_iter=1000):
    """Push overlapping discs apart (half the overlap each, in id order) and clamp them into the arena.

    Deterministic; used for the initial placement. Returns the number of passes used.
    """
    n = pos.shape[0]
    lo_x = -half_w + radius
    lo_y = -half_h + radius
    # pairs clearly apart (squared distance above (2r)^2 by a relative margin far above rounding) are skipped
    # without the square root; every other pair is tested exactly as written below
    far2 = 4.0 * radius * radius * (1.0 + 1e-6)
    for it in range(max_iter):
        moved = False
        for i in range(n):
            for j in range(i + 1, n):
                dx = pos[j, 0] - pos[i, 0]
                dy = pos[j, 1] - pos[i, 1]
                d2 = dx * dx + dy * dy
                if d2 > far2:
                    continue
                d = math.sqrt(d2)
                overlap = 2.0 * radius - d
                if overlap > 1e-9:
                    if d < 1e-12:  # coincident centres: separate along x (deterministic)
                        ux, uy = 1.0, 0.0
                    else:
                        ux, uy = dx / d, dy / d
                    push = 0.5 * overlap + 1e-7
                    pos[i, 0] -= ux * push
                    pos[i, 1] -= uy * push
                    pos[j, 0] += ux * push
                    pos[j, 1] += uy * push
                    moved = True
        for i in range(n):
            pos[i, 0] = min(max(pos[i, 0], lo_x), -lo_x)
            pos[i, 1] = min(max(pos[i, 1], lo_y), -lo_y)
        if not moved:
            return it
    return max_iter


@nb.njit(fastmath=False)
def dense_ray_hit(ox, oy, dx, dy, half_w, half_h, poses, self_idx, radius, detect_robots, max_d):
    """Distance along the unit ray (ox, oy) + t (dx, dy) to the nearest obstacle, or max_d if none nearer."""
    best = max_d
    # Walls: the ray starts inside (or on the boundary of) the free area, so exactly one wall per axis faces it.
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
    if detect_robots:
        r2 = radius * radius
        for j in range(poses.shape[0]):
            if j == self_idx:
                continue
            cx = poses[j, 0] - ox
            cy = poses[j, 1] - oy
            proj = cx * dx + cy * dy
            if proj < -radius:
                continue
            perp2 = cx * cx + cy * cy - proj * proj
            if perp2 > r2:
                continue
            inside = cx * cx + cy * cy <= r2
            if inside:
                t = 0.0
            else:
                t = proj - math.sqrt(r2 - perp2)
            if 0.0 <= t < best:
                best = t
    return best


@nb.njit
def dense_ir_kernel(poses, mount_cs, ray_cs, radius, rng_m, top_k, half_w, half_h, detect_robots, out, rays):
    """mount_cs: (S, 2) cos/sin of mount angles; ray_cs: (S, K, 2) cos/sin of every ray's angle (robot frame)."""
    n = poses.shape[0]
    ns = mount_cs.shape[0]
    nr = ray_cs.shape[1]
    vals = np.empty(nr)
    reach = radius + rng_m + 1e-9
    far = rng_m + 1e-9
    for i in range(n):
        x = poses[i, 0]
        y = poses[i, 1]
        if not detect_robots and (half_w - abs(x)) > reach and (half_h - abs(y)) > reach:
            # no wall within reach of any sensor: every ray misses (the common case, and the cheap one)
            for s in range(ns):
                out[i, s] = 0.0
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
            if not detect_robots and (half_w - abs(ox)) > far and (half_h - abs(oy)) > far:
                # every wall is farther than the range from this mount point: every ray misses, exactly as
                # _ray_hit_rel would find (a wall's t is its distance over |direction| <= 1, so t > range)
                out[i, s] = 0.0
                for k in range(nr):
                    rays[i, s, k] = rng_m
                continue
            for k in range(nr):
                dx = ray_cs[s, k, 0] * ch - ray_cs[s, k, 1] * sh
                dy = ray_cs[s, k, 1] * ch + ray_cs[s, k, 0] * sh
                d = dense_ray_hit(ox, oy, dx, dy, half_w, half_h, poses, i, radius, detect_robots, rng_m)
                v = (rng_m - d) / rng_m if d < rng_m else 0.0
                vals[k] = v
                rays[i, s, k] = d
            # mean of the top_k largest values (partial selection sort; nr is tiny)
            acc = 0.0
            for m in range(top_k):
                bi = m
                for q in range(m + 1, nr):
                    if vals[q] > vals[bi]:
                        bi = q
                tmp = vals[m]
                vals[m] = vals[bi]
                vals[bi] = tmp
                acc += vals[m]
            out[i, s] = acc / top_k


# ---------------------------------------------------------------- layouts


def _layouts(rng, n, side):
    """Uniform, clustered, a chain from Home, and pairs of coincident centres, in a side x side square."""
    h = side / 2.0
    uni = rng.uniform(-h, h, (n, 2))
    centres = rng.uniform(-h, h, (max(n // 25, 1), 2))
    clu = centres[rng.integers(0, len(centres), n)] + rng.normal(0, 0.15, (n, 2))
    t = np.linspace(0, 1, n)[:, None]
    chain = -h + (2 * h) * t + rng.normal(0, 0.05, (n, 2))
    coinc = uni.copy()
    coinc[1::7] = coinc[0::7][: len(coinc[1::7])]
    return [np.clip(p, -h, h) for p in (uni, clu, chain, coinc)]


def _poses(xy, rng):
    return np.column_stack([xy, rng.uniform(-np.pi, np.pi, len(xy))])


@pytest.mark.parametrize("routing", list(ROUTING_CODES))
@pytest.mark.parametrize("n", [1, 2, 7, 48, 49, 60, 64, 65, 250])  # both sides of the all-pairs and bit-set limits
def test_network_equals_dense_kernel(routing, n):
    rng = np.random.default_rng(n)
    side = 4.0 * math.sqrt(max(n, 20) / 20.0)
    home, sink = (-side / 2, -side / 2), (side / 2, side / 2)
    station = np.array([home, sink])
    code = ROUTING_CODES[routing]
    for xy0 in _layouts(rng, n, side):
        prev_a, prev_b = NetworkState.empty(n), NetworkState.empty(n)
        out = [NetworkState.empty(n), NetworkState.empty(n)]  # reused alternately, as the env does
        xy = xy0.copy()
        for step in range(12):
            xy = np.clip(xy + rng.normal(0, 0.1, xy.shape), -side / 2, side / 2)
            pos = np.ascontiguousarray(xy)
            a = NetworkState.empty(n)
            ca, ba = dense_network_kernel(pos, station, 1.0, 0.7, code, prev_a.route, prev_a.length, a.route,
                                          a.length, a.adj, a.dist, a.in_range, a.on_longest, a.in_optimal_range,
                                          a.home_component)
            b = compute_network(pos, home, sink, 1.0, 0.7, routing, previous=prev_b, out=out[step % 2])
            assert (bool(ca), float(ba)) == (b.connected, b.closest_to_sink_m)
            for f in ("adj", "in_range", "length", "on_longest", "in_optimal_range", "home_component"):
                assert getattr(b, f).tobytes() == getattr(a, f).tobytes(), f
            assert b.dist[a.adj].tobytes() == a.dist[a.adj].tobytes()
            assert not b.dist[~a.adj].any()
            for s in range(2):
                for i in range(n):
                    ln = max(a.length[s, i], 0)
                    assert b.route[s, i, :ln].tolist() == a.route[s, i, :ln].tolist()
            prev_a, prev_b = a, b


@pytest.mark.parametrize("n", [40, 100])  # both sides of comms._ALL_PAIRS_MAX
def test_network_non_finite_and_far_centres(n):
    rng = np.random.default_rng(3)
    pos = rng.uniform(-2, 2, (n, 2))
    pos[3] = (np.nan, 0.0)
    pos[5] = (np.inf, -np.inf)
    pos[8] = (1e300, -1e300)
    pos[9] = (-1e300, 1e300)
    station = np.array([(-2.0, -2.0), (2.0, 2.0)])
    a = NetworkState.empty(n)
    dense_network_kernel(pos, station, 1.0, 0.7, 2, a.route, a.length, a.route, a.length, a.adj, a.dist,
                         a.in_range, a.on_longest, a.in_optimal_range, a.home_component)
    b = compute_network(pos, (-2.0, -2.0), (2.0, 2.0), routing="exact")
    assert b.adj.tobytes() == a.adj.tobytes() and b.length.tobytes() == a.length.tobytes()
    assert not b.adj[[3, 5, 8, 9]].any()


@pytest.mark.parametrize("n", [2, 20, 150, 400])
def test_contacts_and_push_apart_equal_dense_kernels(n):
    rng = np.random.default_rng(100 + n)
    side = 4.0 * math.sqrt(max(n, 20) / 20.0)
    h = side / 2
    r = 0.08
    touched = False
    # the last two: a dense crowd, and robots up to the walls (so that the clamp moves some)
    for xy in _layouts(rng, n, side) + [rng.uniform(-0.5, 0.5, (n, 2)), rng.uniform(-h, h, (n, 2))]:
        pos_a = _poses(xy, rng)  # up to +-h: the clamp moves robots beyond +-(h - r)
        pos_b = pos_a.copy()
        ia = dense_resolve_overlaps(pos_a, r, h, h, 50)
        ib = resolve_overlaps(pos_b, r, h, h, 50)
        assert ia == ib and pos_a.tobytes() == pos_b.tobytes()
        for tol in (1e-3, 0.05):
            wa, ra = np.zeros(n, np.bool_), np.zeros(n, np.bool_)
            wb, rb = np.zeros(n, np.bool_), np.zeros(n, np.bool_)
            xy2 = _poses(xy, rng)
            dense_contact_flags(xy2, r, h, h, tol, wa, ra)
            contact_flags(xy2, r, h, h, tol, wb, rb)
            assert np.array_equal(wa, wb) and np.array_equal(ra, rb)
            touched |= bool(ra.any())
    assert touched  # the layouts do have robot contacts


def test_push_apart_placement_crowd_equals_dense():
    """The env's initial placement: 20 robots drawn in a 0.6364 m square, pushed apart until none overlaps."""
    rng = np.random.default_rng(7)
    for _ in range(5):
        pos_a = np.column_stack([-2 + 0.6 + rng.random((20, 2)) * 0.6364, rng.uniform(-np.pi, np.pi, 20)])
        pos_b = pos_a.copy()
        assert dense_resolve_overlaps(pos_a, 0.08, 2.0, 2.0, 10_000) == resolve_overlaps(pos_b, 0.08, 2.0, 2.0,
                                                                                          10_000)
        assert pos_a.tobytes() == pos_b.tobytes()


def _corner_crowd(rng, n, side, r):
    """Robots packed in rows from a corner, touching each other and the walls (spacing 2r, +-2 %: some overlap, so
    that rays start inside discs), as controllers leave them near Home."""
    h = side / 2.0
    per_row = max(1, int(math.sqrt(n)))
    k = np.arange(n)
    xy = np.column_stack([-h + r + 2 * r * (k % per_row) + r * (k // per_row % 2), -h + r + 1.75 * r * (k // per_row)])
    return xy * (1.0 + rng.uniform(-0.02, 0.02, (n, 2)))


@pytest.mark.parametrize("detect_robots", [False, True])
@pytest.mark.parametrize("n", [20, 120, 400])
def test_ir_equals_dense_kernel(detect_robots, n):
    side = 4.0 * math.sqrt(max(n, 20) / 20.0)
    env = swarm_relay_v0.parallel_env(n_robots=n, arena_width_m=side, arena_height_m=side,
                                      ir_detects_robots=detect_robots)
    geom = SensorGeometry(env.config)
    rng = np.random.default_rng(n)
    h = side / 2 - geom.radius
    for xy in _layouts(rng, n, side) + [rng.uniform(-0.6, 0.6, (n, 2)), _corner_crowd(rng, n, side, geom.radius)]:
        _assert_ir_equals_dense(geom, _poses(np.clip(xy, -h, h), rng))


def _assert_ir_equals_dense(geom, poses):
    """ir_readings (its readings and ray distances) against dense_ir_kernel, bit for bit; returns the readings."""
    n = poses.shape[0]
    rays_a = np.empty((n, geom.n_sensors, geom.ray_cs.shape[1]))
    ir_a = np.empty((n, geom.n_sensors))
    dense_ir_kernel(poses, geom.mount_cs, geom.ray_cs, geom.radius, geom.range, geom.top_k, geom.half_w,
                    geom.half_h, geom.detect_robots, ir_a, rays_a)
    rays_b = np.empty_like(rays_a)
    ir_b = ir_readings(poses, geom, rays_out=rays_b)
    assert ir_b.tobytes() == ir_a.tobytes() and rays_b.tobytes() == rays_a.tobytes()
    return ir_a


@pytest.mark.parametrize("top_k", [1, 3, 4, 7])
def test_ir_equals_dense_kernel_for_every_top_k(top_k):
    """The kernel's top-k mean has a path of its own for the default k = 4 and a general one."""
    n = 20
    env = swarm_relay_v0.parallel_env(n_robots=n, ir_top_k=top_k, ir_detects_robots=True)
    geom = SensorGeometry(env.config)
    rng = np.random.default_rng(top_k)
    h = 2.0 - geom.radius
    for xy in (_corner_crowd(rng, n, 4.0, geom.radius), rng.uniform(-0.6, 0.6, (n, 2))):
        ir = _assert_ir_equals_dense(geom, _poses(np.clip(xy, -h, h), rng))
        assert (ir > 0).sum() > 20  # readings of several rays' values: the top-k mean is exercised


def test_push_apart_counts_clamp_only_passes_as_the_dense_kernel():
    """No overlap, but robots beyond the clamp: one pass (the clamp moves robots, pushes nothing), as before."""
    k = 8
    g = np.linspace(-2.0, 2.0, k)  # the outer rows lie on the walls, beyond +-(2 - r)
    xy = np.array([(x, y) for y in g for x in g])
    pos_a = np.column_stack([xy, np.zeros(k * k)])
    pos_b = pos_a.copy()
    assert dense_resolve_overlaps(pos_a, 0.08, 2.0, 2.0, 10) == resolve_overlaps(pos_b, 0.08, 2.0, 2.0, 10) == 0
    assert pos_a.tobytes() == pos_b.tobytes() and np.abs(pos_b[:, :2]).max() == 2.0 - 0.08


# ---------------------------------------------------------------- the bit-mask route pass against the CSR one


@pytest.mark.parametrize("in_place", [False, True], ids=["propagate", "sequential"])
@pytest.mark.parametrize("n", [1, 2, 3, 9, 20, 63, 64])
def test_bit_mask_route_pass_equals_the_csr_pass(in_place, n):
    """``comms._route_step_bits`` (the only route pass of envs of at most 64 robots with routing 'propagate' or
    'sequential') writes the same routes, the whole buffer (entries past a route's length too), the same lengths
    and the same longest route as ``comms._route_step`` then ``comms._longest``, on random graphs, over passes
    that start from the previous pass's routes (and, every third pass, from routes with stale hops and too-long
    lengths, as after a reset of the graph)."""
    from swarm_relay_env.comms import _bit_rows, _longest, _route_step, _route_step_bits, neighbour_lists

    rng = np.random.default_rng(100 + n + 1000 * in_place)
    route = rng.integers(0, max(n, 1), (n, max(n, 1))).astype(np.int16)
    length = np.full(n, -1, dtype=np.int64)
    for step in range(40):
        density = rng.choice([0.05, 0.15, 0.4])
        upper = np.triu(rng.random((n, n)) < density, 1)
        adj = upper | upper.T
        in_station = rng.random(n) < 0.15
        if step % 3 == 2:  # stale routes: random hops and lengths up to N (some unusable, some not routes at all)
            length = rng.integers(-1, n + 1, n).astype(np.int64)
            route = rng.integers(0, max(n, 1), (n, max(n, 1))).astype(np.int16)
        ptr, nbr, _ = neighbour_lists(adj, np.zeros((n, n)))
        a_route, a_len = route.copy(), np.empty(n, dtype=np.int64)
        a_route[:] = rng.integers(0, max(n, 1), a_route.shape)  # both outputs start from the same garbage
        b_route, b_len = a_route.copy(), a_len.copy()
        a_on, b_on = np.zeros(n, dtype=np.bool_), np.ones(n, dtype=np.bool_)
        _route_step(ptr, nbr, in_station, route, length, a_route, a_len, in_place, None)
        a_best = _longest(a_route, a_len, a_on)
        rows, close = np.empty(n, dtype=np.uint64), np.empty(n, dtype=np.uint64)
        _bit_rows(adj, np.zeros((n, n)), 0.0, rows, close)
        work = np.full((4, n), 12345, dtype=np.uint64)
        b_best = _route_step_bits(rows, in_station, route, length, b_route, b_len, b_on, work, in_place)
        assert a_len.tolist() == b_len.tolist(), step
        assert a_route.tobytes() == b_route.tobytes(), step
        assert a_on.tolist() == b_on.tolist() and a_best == b_best, step
        route, length = a_route, a_len


def test_ir_robot_at_the_edge_of_a_sensors_reach_reads_as_the_dense_kernel():
    """A ray tests only the robots within range + r (+ 1e-6) of its sensor's mount point: a robot just inside or
    just outside that distance, in the sensor's field of view, gives the readings of the kernel that tests every
    robot with every ray."""
    env = swarm_relay_v0.parallel_env(n_robots=2, ir_detects_robots=True)
    geom = SensorGeometry(env.config)
    r, rng_m = geom.radius, geom.range
    gen = np.random.default_rng(7)
    spread = float(np.abs(geom.ray_offsets_rad).max())
    checked = hit = 0
    for s in range(7):
        for eps in (-3e-6, -1e-6, -1e-7, 0.0, 1e-7, 1e-6, 3e-6):
            for q in range(4):  # along one of the sensor's rays (the robot is hit when eps < 0), or between rays
                th = gen.uniform(-math.pi, math.pi)
                mount = th + geom.mount_rad[s]
                ox, oy = r * math.cos(mount), r * math.sin(mount)
                off = gen.choice(geom.ray_offsets_rad) if q % 2 == 0 else gen.uniform(-spread, spread)
                a = th + geom.direction_rad[s] + off
                d = rng_m + r + eps
                poses = np.array([(0.0, 0.0, th), (ox + d * math.cos(a), oy + d * math.sin(a), 0.0)])
                rays_a = np.empty((2, 7, env.config.ir_rays_per_sensor))
                ir_a = np.empty((2, 7))
                dense_ir_kernel(poses, geom.mount_cs, geom.ray_cs, r, rng_m, geom.top_k, geom.half_w, geom.half_h,
                                True, ir_a, rays_a)
                rays_b = np.empty_like(rays_a)
                ir_b = ir_readings(poses, geom, rays_out=rays_b)
                assert ir_b.tobytes() == ir_a.tobytes() and rays_b.tobytes() == rays_a.tobytes()
                checked += 1
                hit += int(ir_a[0, s] > 0.0)
    assert checked == 196 and hit >= 7 * 3  # every sensor sees the robot a ray points at from within range
