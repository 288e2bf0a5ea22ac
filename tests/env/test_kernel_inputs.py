"""The public compiled kernels check their arguments: an array too small for the robots, a column offset past the
end or an index past the end raises ValueError (naming the kernel) instead of reading or writing out of bounds.
Each kernel is also called once with good inputs and a known result. (The arrays keep the dtypes and layouts the
package passes, so each kernel compiles once.)"""

from __future__ import annotations

import numpy as np
import pytest

from swarm_relay_env import swarm_relay_v0
from swarm_relay_env._grid import build_cells
from swarm_relay_env.comms import NetworkState, fill_neighbours, neighbour_lists
from swarm_relay_env.faults import apply_wheel_faults, has_silent, silenced_poses
from swarm_relay_env.fused import int_buffer_size, prepare_actions, sense_route_observe
from swarm_relay_env.observations import fill_comm_features, fill_comm_features_degrees
from swarm_relay_env.obstacles import (
    block_links,
    obstacle_contacts,
    point_segment,
    push_out_of_obstacles,
    ray_capsule,
    segment_blocked,
    undo_obstacle_moves,
)
from swarm_relay_env.physics import contact_flags, numpy_block_sum, resolve_overlaps
from swarm_relay_env.sensors import SensorGeometry


def _ro(a):
    """A read-only float64 copy (the walls arrays the package passes are read-only)."""
    a = np.array(a, dtype=np.float64)
    a.flags.writeable = False
    return a


#: one wall along y = 0 from x = -1 to 1, half thickness 0.05
WALL = _ro([[-1.0, 0.0, 1.0, 0.0, 0.05]])


# ------------------------------------------------------------------------------------------------------ _grid
def test_build_cells():
    pos = np.array([[0.0, 0.0, 0.0], [0.5, 0.0, 0.0], [3.0, 0.0, 0.0]])
    _, _, _, ncx, ncy, g = build_cells(pos, 1.0, 22)
    assert (ncx, ncy) == (3, 1) and g[:3].tolist() == [0, 0, 2]
    with pytest.raises(ValueError, match="build_cells: pos must be"):
        build_cells(np.zeros((3, 1)), 1.0, 22)


# ------------------------------------------------------------------------------------------------------ comms
def _adj3():
    adj = np.zeros((3, 3), np.bool_)
    adj[0, 1] = adj[1, 0] = adj[1, 2] = adj[2, 1] = True
    dist = np.where(adj, 0.5, 0.0)
    dist[1, 2] = dist[2, 1] = 0.25
    return adj, dist


def test_fill_neighbours():
    adj, dist = _adj3()
    idx, d = np.full(6, -1, np.int64), np.zeros(6)
    assert fill_neighbours(adj, dist, idx, d) == 4
    assert idx[:4].tolist() == [1, 0, 2, 1] and d[:4].tolist() == [0.5, 0.5, 0.25, 0.25]
    # buffers shorter than N (N - 1) that still hold every link
    idx, d = np.full(4, -1, np.int64), np.zeros(4)
    assert fill_neighbours(adj, dist, idx, d) == 4 and idx.tolist() == [1, 0, 2, 1]
    with pytest.raises(ValueError, match="fill_neighbours: adj must be"):
        fill_neighbours(np.zeros((3, 2), np.bool_), dist, idx, d)
    with pytest.raises(ValueError, match="fill_neighbours: adj must be"):
        fill_neighbours(adj, np.zeros((2, 3)), idx, d)
    with pytest.raises(ValueError, match="fill_neighbours: idx and d"):
        fill_neighbours(adj, dist, np.zeros(3, np.int64), np.zeros(6))
    with pytest.raises(ValueError, match="fill_neighbours: idx and d"):
        fill_neighbours(adj, dist, np.zeros(6, np.int64), np.zeros(3))
    # self-links: 9 links do not fit N (N - 1) = 6 entries
    with pytest.raises(ValueError, match="fill_neighbours: idx and d"):
        fill_neighbours(np.ones((3, 3), np.bool_), dist, np.zeros(6, np.int64), np.zeros(6))


def test_neighbour_lists():
    adj, dist = _adj3()
    ptr, idx, d = neighbour_lists(adj, dist)
    assert ptr.tolist() == [0, 1, 3, 4] and idx.tolist() == [1, 0, 2, 1] and d.tolist() == [0.5, 0.5, 0.25, 0.25]
    with pytest.raises(ValueError, match="neighbour_lists: adj must be"):
        neighbour_lists(np.zeros((3, 2), np.bool_), dist)
    with pytest.raises(ValueError, match="neighbour_lists: adj must be"):
        neighbour_lists(adj, np.zeros((2, 2)))


# ------------------------------------------------------------------------------------------------------ faults
def test_apply_wheel_faults():
    codes = np.array([0, 1, 3, 4], np.int64)
    wheels = np.ones((4, 2))
    apply_wheel_faults(codes, wheels)
    assert wheels.tolist() == [[1, 1], [0, 0], [0, 1], [1, 0]]
    with pytest.raises(ValueError, match="apply_wheel_faults: wheels must be"):
        apply_wheel_faults(codes, np.ones((4, 1)))


def test_has_silent():  # indexes only its own array: nothing to check
    assert has_silent(np.array([0, 3, 4], np.int64)) is False
    assert has_silent(np.array([0, 2], np.int64)) is True
    assert has_silent(np.zeros(0, np.int64)) is False


def test_silenced_poses():
    poses = np.arange(9.0).reshape(3, 3)
    out = silenced_poses(poses, np.array([0, 2, 1], np.int64))
    assert np.isnan(out[1:, :2]).all() and out[0].tolist() == [0.0, 1.0, 2.0] and out[:, 2].tolist() == [2, 5, 8]
    with pytest.raises(ValueError, match="silenced_poses: poses must be"):
        silenced_poses(np.zeros((3, 1)), np.zeros(3, np.int64))


# ------------------------------------------------------------------------------------------------------ fused
def test_prepare_actions():
    wheels = np.zeros((2, 2))
    assert prepare_actions(np.array([[2.0, -0.5], [0.25, -3.0]]), 0.2, wheels)
    assert wheels.tolist() == [[0.2, -0.5 * 0.2], [0.25 * 0.2, -0.2]]
    with pytest.raises(ValueError, match="prepare_actions: arr must be"):
        prepare_actions(np.zeros((2, 1)), 0.2, wheels)
    with pytest.raises(ValueError, match="prepare_actions: arr must be"):
        prepare_actions(np.zeros((3, 2)), 0.2, wheels)  # wheels one robot too small
    with pytest.raises(ValueError, match="prepare_actions: arr must be"):
        prepare_actions(np.zeros((2, 2)), 0.2, np.zeros((2, 1)))


def _sro_args(n=3):
    """Good arguments of sense_route_observe: robots 0 and 1 linked, robot 2 alone, the stations far away."""
    env = swarm_relay_v0.parallel_env(n_robots=n)
    geom = SensorGeometry(env.config)
    poses = np.array([[0.0, 0.0, 0.0], [0.3, 0.0, 1.0], [1.5, 1.5, 2.0]])
    prev, net = NetworkState.empty(n), NetworkState.empty(n)
    return dict(  # noqa: C408 - the keyword form reads as the signature
        poses=poses, mount_cs=geom.mount_cs, ray_cs=geom.ray_cs, radius=geom.radius, ir_range=geom.range,
        top_k=geom.top_k, half_w=geom.half_w, half_h=geom.half_h, detect_robots=geom.detect_robots, do_ir=True,
        ir=np.empty((n, 7)), rays=np.empty((n, 7, env.config.ir_rays_per_sensor)),
        station=np.array([[-10.0, -10.0], [10.0, 10.0]]), comm_range=0.5, opt_range=0.4, mode=0,
        prev_route=prev.route, prev_len=prev.length, route=net.route, length=net.length, adj=net.adj,
        dist=net.dist, in_range=net.in_range, on_longest=net.on_longest, in_optimal=net.in_optimal_range,
        home_comp=net.home_component, contacts=np.zeros((2, n), np.bool_), use_contacts=True,
        flags=np.empty((6, n), np.bool_), ibuf=np.empty(int_buffer_size(n), np.int64), dbuf=np.empty(n * (n - 1)),
        obs=np.empty((n, 17), np.float32), radio=np.empty(0), shadow=np.empty(0), lost=np.empty((0, 0), np.bool_),
        segs=geom.segs, radio_walls=geom.segs,
    )


def _like(a, shape):
    """Zeros of ``shape`` with ``a``'s dtype and writability (the same compiled version of the kernel)."""
    out = np.zeros(shape, dtype=a.dtype)
    out.flags.writeable = a.flags.writeable
    return out


def _sro(**kw):
    return sense_route_observe(*kw.values())


def test_sense_route_observe():
    n = 3
    kw = _sro_args(n)
    connected, _, n_coll, n_nb, n_ints = _sro(**kw)
    assert not connected and n_coll == 0 and n_nb == 2
    # the neighbour ids, no routes, the N + 1 neighbour pointers, the 2 N + 1 route pointers
    assert n_ints == 2 + (n + 1) + (2 * n + 1)
    assert kw["ibuf"][:n_ints].tolist() == [1, 0] + [0, 1, 2, 2] + [2] * (2 * n + 1)
    assert kw["length"].tolist() == [[-1] * n] * 2 and kw["obs"][:, 7 + 6].tolist() == [0.5, 0.5, 0.0]

    def bad(match, **change):
        args = _sro_args(n)
        args.update({k: _like(args[k], v) if isinstance(v, tuple) else v for k, v in change.items()})
        with pytest.raises(ValueError, match="sense_route_observe: " + match):
            _sro(**args)

    bad("poses must be", poses=(n, 2))  # no heading with do_ir
    bad("poses must be", ir=(n - 1, 7))
    bad("poses must be", obs=(n - 1, 17))
    bad("obs must have", obs=(n, 12))
    bad("do_ir needs", top_k=0)
    bad("do_ir needs", mount_cs=(8, 2))
    bad("station must be", station=(1, 2))
    bad("route and prev_route", route=(2, n, n - 1))
    bad("route and prev_route", prev_route=(2, n - 1, n))
    bad("length, prev_len", length=(2, n - 1))
    bad("length, prev_len", in_range=(1, n))
    bad("contacts must be", contacts=(2, n - 1))
    bad("adj must be", adj=(n, n - 1))
    bad("adj must be", home_comp=(n - 1,))
    bad("flags must be", flags=(7, n))
    bad("flags must be", flags=(8, n - 1))
    bad("ibuf must be", ibuf=(int_buffer_size(n) - 1,))
    for s, i, v in ((0, 1, n + 1), (1, 0, -2)):
        prev_len = np.full((2, n), -1, np.int64)
        prev_len[s, i] = v
        bad("every prev_len", prev_len=prev_len)


# ------------------------------------------------------------------------------------------------ observations
def _comm_args():
    in_range = np.array([[True, False], [False, False]])
    length = np.array([[0, -1], [-1, -1]], np.int64)
    on_longest = np.array([[True, False], [False, False]])
    in_optimal = np.array([True, False])
    return in_range, length, on_longest, in_optimal


WANT_COMM = [[1, 0, 1, 0, 0.5, 1, 1, 1, 1, 0], [0, 0, 0, 0, 1, 1, 1, 0, 0, 0]]


def test_fill_comm_features_degrees():
    in_range, length, on_longest, in_optimal = _comm_args()
    degree = np.array([1, 1], np.int64)
    out = np.zeros((2, 17), np.float32)
    fill_comm_features_degrees(out, 7, in_range, length, degree, on_longest, in_optimal)
    assert out[:, 7:].tolist() == WANT_COMM and not out[:, :7].any()
    for col0 in (8, -1, 100):
        with pytest.raises(ValueError, match="fill_comm_features_degrees: out must"):
            fill_comm_features_degrees(out, col0, in_range, length, degree, on_longest, in_optimal)
    with pytest.raises(ValueError, match="fill_comm_features_degrees: out must"):
        fill_comm_features_degrees(np.zeros((1, 17), np.float32), 7, in_range, length, degree, on_longest,
                                   in_optimal)
    with pytest.raises(ValueError, match="fill_comm_features_degrees: length"):
        fill_comm_features_degrees(out, 7, in_range, length, degree[:1], on_longest, in_optimal)
    with pytest.raises(ValueError, match="fill_comm_features_degrees: length"):
        fill_comm_features_degrees(out, 7, in_range, length[:1], degree, on_longest, in_optimal)
    with pytest.raises(ValueError, match="fill_comm_features_degrees: length"):
        fill_comm_features_degrees(out, 7, np.zeros((2, 1), np.bool_), length, degree, on_longest, in_optimal)
    with pytest.raises(ValueError, match="fill_comm_features_degrees: length"):
        fill_comm_features_degrees(out, 7, in_range, length, degree, on_longest[:1], in_optimal)
    with pytest.raises(ValueError, match="fill_comm_features_degrees: length"):
        fill_comm_features_degrees(out, 7, in_range, length, degree, on_longest, in_optimal[:1])


def test_fill_comm_features():
    in_range, length, on_longest, in_optimal = _comm_args()
    adj = np.array([[False, True], [True, False]])
    out = np.zeros((2, 17), np.float32)
    fill_comm_features(out, 7, in_range, length, adj, on_longest, in_optimal)
    assert out[:, 7:].tolist() == WANT_COMM
    with pytest.raises(ValueError, match="fill_comm_features: adj must"):
        fill_comm_features(out, 7, in_range, length, np.zeros((2, 1), np.bool_), on_longest, in_optimal)
    with pytest.raises(ValueError, match="fill_comm_features_degrees: out must"):
        fill_comm_features(out, 8, in_range, length, adj, on_longest, in_optimal)


# ------------------------------------------------------------------------------------------------------ obstacles
def test_point_segment_and_ray_capsule():
    d, cx, cy = point_segment(0.5, 1.0, WALL[0])
    assert (d, cx, cy) == (1.0, 0.5, 0.0)
    assert ray_capsule(0.0, 1.0, 0.0, -1.0, WALL[0]) == pytest.approx(0.95, abs=1e-15)
    assert ray_capsule(0.0, 1.0, 0.0, 1.0, WALL[0]) == np.inf
    short = _ro([[-1.0, 0.0, 1.0, 0.0]])
    with pytest.raises(ValueError, match="point_segment: seg must"):
        point_segment(0.5, 1.0, short[0, :3])
    with pytest.raises(ValueError, match="ray_capsule: seg must"):
        ray_capsule(0.0, 1.0, 0.0, -1.0, short[0])


def test_push_out_of_obstacles():
    poses = np.array([[0.0, 0.1, 0.0]])
    assert push_out_of_obstacles(poses, 0.1, WALL, 2.0, 2.0)
    assert poses[0, :2].tolist() == [0.0, 0.0 + 1.0 * (0.1 + 0.05 + 1e-7)]
    with pytest.raises(ValueError, match="push_out_of_obstacles: poses must"):
        push_out_of_obstacles(np.zeros((1, 1)), 0.1, WALL, 2.0, 2.0)
    with pytest.raises(ValueError, match="push_out_of_obstacles: poses must"):
        push_out_of_obstacles(poses, 0.1, _ro(np.zeros((1, 4))), 2.0, 2.0)


def test_undo_obstacle_moves_and_obstacle_contacts():
    poses = np.array([[0.0, 0.1, 0.0], [0.0, 1.0, 0.0]])
    start = np.array([[0.0, 0.5, 0.0], [0.0, 0.9, 0.0]])
    wall_out = np.zeros(2, np.bool_)
    obstacle_contacts(poses, 0.1, WALL, 0.001, wall_out)
    assert wall_out.tolist() == [True, False]
    wall_out[:] = False
    undo_obstacle_moves(poses, start, 0.1, WALL, 0.001, wall_out)
    assert poses.tolist() == [[0.0, 0.5, 0.0], [0.0, 1.0, 0.0]] and wall_out.tolist() == [True, False]
    for bad in ((np.zeros((2, 1)), start, WALL, wall_out), (poses, start[:1], WALL, wall_out),
                (poses, np.zeros((2, 1)), WALL, wall_out), (poses, start, WALL, wall_out[:1]),
                (poses, start, _ro(np.zeros((1, 4))), wall_out)):
        p, s, w, o = bad
        with pytest.raises(ValueError, match="undo_obstacle_moves: "):
            undo_obstacle_moves(p, s, 0.1, w, 0.001, o)
        if s is start:
            with pytest.raises(ValueError, match="obstacle_contacts: "):
                obstacle_contacts(p, 0.1, w, 0.001, o)


def test_segment_blocked():
    assert segment_blocked(0.0, -1.0, 0.0, 1.0, WALL)
    assert not segment_blocked(0.0, 1.0, 0.0, 2.0, WALL)
    with pytest.raises(ValueError, match="segment_blocked: segs must"):
        segment_blocked(0.0, -1.0, 0.0, 1.0, _ro(np.zeros((1, 3))))


def _links():
    """Robots 0 (0, -0.5) and 1 (0, 0.5) linked across WALL; both in Home's range (Home at (-3, 0.5), in sight)."""
    pos = np.array([[0.0, -0.5, 0.0], [0.0, 0.5, 0.0]])
    station = np.array([[-3.0, 0.5], [3.0, 0.5]])
    ptr, nbr, nd = np.array([0, 1, 2], np.int64), np.array([1, 0], np.int64), np.array([1.0, 1.0])
    adj = np.array([[False, True], [True, False]])
    dist = np.where(adj, 1.0, 0.0)
    in_station = np.array([[True, True], [False, False]])
    return [pos, station, WALL, ptr, nbr, nd, adj, dist, in_station]


def test_block_links():
    a = _links()
    assert block_links(*a) == 0
    _, _, _, ptr, _, _, adj, dist, in_station = a
    assert ptr.tolist() == [0, 0, 0] and not adj.any() and not dist.any()
    assert in_station.tolist() == [[True, True], [False, False]]
    a = _links()
    a[2] = _ro([[-1.0, 2.0, 1.0, 2.0, 0.05]])  # a wall out of the way: everything kept
    assert block_links(*a) == 2 and a[3].tolist() == [0, 1, 2] and a[4].tolist() == [1, 0]
    cases = [
        (0, np.zeros((2, 1)), "pos must be"), (1, np.zeros((1, 2)), "pos must be"),
        (2, _ro(np.zeros((1, 3))), "segs must be"),
        (6, np.zeros((2, 1), np.bool_), "adj and dist"), (7, np.zeros((1, 2)), "adj and dist"),
        (8, np.zeros((1, 2), np.bool_), "adj and dist"),
        (3, np.array([0, 1], np.int64), "ptr must hold"), (3, np.array([-1, 1, 2], np.int64), "ptr must hold"),
        (3, np.array([0, 2, 1], np.int64), "ptr must be non-decreasing"), (3, np.array([0, 1, 3], np.int64), r"ptr\[N\]"),
        (5, np.array([1.0]), r"ptr\[N\]"), (4, np.array([1, 2], np.int64), "every neighbour id"),
        (4, np.array([-1, 0], np.int64), "every neighbour id"),
    ]
    for k, value, match in cases:
        a = _links()
        a[k] = value
        with pytest.raises(ValueError, match="block_links: " + match):
            block_links(*a)
        if k not in (6, 8):  # nothing written before the checks
            assert a[6].tolist() == [[False, True], [True, False]]
            assert a[8].tolist() == [[True, True], [False, False]]


# ------------------------------------------------------------------------------------------------------ physics
def test_contact_flags():
    pos = np.array([[0.0, 0.0, 0.0], [0.15, 0.0, 0.0], [1.95, 0.0, 0.0]])
    wall_out, robot_out = np.zeros(3, np.bool_), np.zeros(3, np.bool_)
    contact_flags(pos, 0.08, 2.0, 2.0, 0.001, wall_out, robot_out)
    assert wall_out.tolist() == [False, False, True] and robot_out.tolist() == [True, True, False]
    for p, w, r in ((np.zeros((3, 1)), wall_out, robot_out), (pos, wall_out[:2], robot_out),
                    (pos, wall_out, robot_out[:2])):
        with pytest.raises(ValueError, match="contact_flags: pos must"):
            contact_flags(p, 0.08, 2.0, 2.0, 0.001, w, r)


def test_numpy_block_sum():
    a = np.arange(10.0)
    assert numpy_block_sum(a, 10) == 45.0 and numpy_block_sum(a, 3) == 3.0 and numpy_block_sum(a, 0) == 0.0
    for n in (11, -1):
        with pytest.raises(ValueError, match=r"numpy_block_sum: n must be in \[0, len\(a\)\]"):
            numpy_block_sum(a, n)


def test_resolve_overlaps():
    pos = np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0]])
    assert resolve_overlaps(pos, 0.08, 2.0, 2.0, 10_000) >= 1
    assert pos[1, 0] - pos[0, 0] >= 0.16 and pos[:, 1].tolist() == [0.0, 0.0]
    with pytest.raises(ValueError, match="resolve_overlaps: pos must"):
        resolve_overlaps(np.zeros((2, 1)), 0.08, 2.0, 2.0, 10_000)
