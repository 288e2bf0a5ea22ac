"""Routes, longest home route, optimal range and connectivity on hand-made layouts (docs/task.md §3)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from swarm_relay_env.comms import HOME, SINK, compute_network, connectivity_progress

HOME_XY, SINK_XY = (-2.0, -2.0), (2.0, 2.0)  # the 4 x 4 arena


def diagonal(distances):
    """Robots on the Home-Sink diagonal, at these distances from Home."""
    u = np.array([1.0, 1.0]) / math.sqrt(2.0)
    return np.array([np.array(HOME_XY) + d * u for d in distances])


CHAIN = diagonal([0.9, 1.8, 2.7, 3.6, 4.5, 5.4])  # 6 robots 0.9 m apart; the last is 0.257 m from Sink


def net(pos, routing="exact", previous=None):
    return compute_network(pos, HOME_XY, SINK_XY, 1.0, 0.7, routing, previous=previous)


def test_chain_exact_routes():
    s = net(CHAIN)
    assert s.connected
    assert s.home_route(0) == (HOME,)
    assert s.home_route(3) == (HOME, 0, 1, 2)
    assert s.home_route(5) == (HOME, 0, 1, 2, 3, 4)
    assert s.sink_route(5) == (SINK,)
    assert s.sink_route(0) == (SINK, 5, 4, 3, 2, 1)
    assert s.on_longest[0].all() and s.on_longest[1].all()
    assert s.in_optimal_range.all()  # neighbours on the route are 0.9 m > 0.7 m away
    assert s.adj.sum() == 2 * 5  # only consecutive robots are neighbours


def test_propagate_learns_one_hop_per_step():
    s = None
    for step in range(1, 7):
        s = net(CHAIN, "propagate", previous=s)
        known = [len(s.home_route(i)) for i in range(6)]
        # after `step` steps robots 0 .. step-1 know their home route
        assert known == [i + 1 if i < step else 0 for i in range(6)], (step, known)
    assert s.home_route(5) == (HOME, 0, 1, 2, 3, 4)


def test_sequential_reference_order():
    # in id order along the chain, one in-place pass finds every route; reversed ids need one step per hop
    s = net(CHAIN, "sequential")
    assert s.home_route(5) == (HOME, 0, 1, 2, 3, 4)
    rev = CHAIN[::-1].copy()  # robot 5 is now next to Home
    s = net(rev, "sequential")
    assert s.home_route(5) == (HOME,) and s.home_route(4) == ()
    s = net(rev, "sequential", previous=s)
    assert s.home_route(4) == (HOME, 5)


def test_ties_go_to_lowest_id_and_no_self_loops():
    # robots 1 and 2 both in Home's range; robot 0 hears both: it takes robot 1
    pos = np.array([[-1.2, -1.0], [-1.5, -1.5], [-1.2, -1.8], [1.5, 1.5]])
    s = net(pos)
    assert s.home_route(1) == (HOME,) and s.home_route(2) == (HOME,)
    assert s.home_route(0) == (HOME, 1)
    assert s.home_route(3) == ()
    assert not s.connected
    # propagate mode never builds a route through the robot itself
    s2 = None
    for _ in range(5):
        s2 = net(pos, "propagate", previous=s2)
        for i in range(4):
            assert i not in s2.home_route(i)[1:]


def test_longest_route_and_optimal_range():
    # chain of 3 from Home plus an extra robot 3 close (0.5 m) to robot 1, off the route
    pos = np.vstack([diagonal([0.9, 1.8, 2.7]), diagonal([1.8])[0] + np.array([0.5, 0.0])])
    s = net(pos)
    # robot 3 hears robots 1 (0.5 m) and 2 -> route via robot 1: [Home, 0, 1]; so does robot 2: tie -> lowest id 2
    longest = [i for i in range(4) if s.on_longest[0, i]]
    assert s.home_route(2) == (HOME, 0, 1)
    assert s.home_route(3) == (HOME, 0, 1)
    assert longest == [0, 1, 2]  # robots 2 and 3 tie on length; robot 2 has the lower id
    assert not s.in_optimal_range[3]  # robot 1 (on the longest route) is 0.5 m away
    assert s.in_optimal_range[0] and s.in_optimal_range[2]


def test_no_robot_in_range():
    s = net(np.array([[0.0, 0.0], [0.5, 0.5]]))
    assert s.home_route(0) == () and not s.on_longest.any() and not s.connected
    assert s.in_optimal_range.all()  # empty set counts as true
    assert s.closest_to_sink_m == pytest.approx(math.hypot(4, 4))


def test_connectivity_progress_values():
    d = math.hypot(4.0, 4.0)
    assert connectivity_progress(d, d, 1.0) == 0.0
    assert connectivity_progress(1.0, d, 1.0) == 1.0
    assert connectivity_progress(0.2, d, 1.0) == 1.0
    # robot at (-1.5, -1.5) in Home's range: 4.949747 m from Sink -> 1 - 3.949747 / 4.656854 = 0.151843
    assert connectivity_progress(math.hypot(3.5, 3.5), d, 1.0) == pytest.approx(0.151843, abs=1e-6)


def test_squared_distance_bound_decides_as_the_square_root():
    """``sqrt(x) <= v`` exactly when ``x <= _sqrt_le_bound(v)``: at the bound and its neighbours, around v^2 for
    random v, and at the edge cases (the small step tests the optimal range on squared distances)."""
    from swarm_relay_env.comms import _sqrt_le_bound

    gen = np.random.default_rng(3)
    vs = list(gen.uniform(0.0, 3.0, 300)) + list(10.0 ** gen.uniform(-150, 150, 300)) + [0.0, 0.7, 1.0, 5e-324]
    for v in vs:
        b = _sqrt_le_bound(v)
        assert math.sqrt(b) <= v < math.sqrt(np.nextafter(b, np.inf))
        x = v * v
        for _ in range(6):
            if x < 0.0:
                break
            assert (math.sqrt(x) <= v) == (x <= b)
            x = np.nextafter(x, -np.inf)
        x = v * v
        for _ in range(6):
            assert (math.sqrt(x) <= v) == (x <= b)
            x = np.nextafter(x, np.inf)
    assert _sqrt_le_bound(-1.0) == -1.0 and _sqrt_le_bound(math.nan) == -1.0 and _sqrt_le_bound(math.inf) == math.inf
    assert _sqrt_le_bound(0.0) == 0.0


def test_bit_mask_kernels_refuse_arrays_too_small_for_the_robots():
    """The compiled bit-mask kernels check their arrays' sizes before they write (no out-of-bounds writes from a
    direct call with the wrong arrays)."""
    from swarm_relay_env.comms import _adjacency_bit_rows, _route_step_bits

    n = 5
    pos = np.zeros((n, 3))
    station = np.array([(-1.0, -1.0), (1.0, 1.0)])
    ok = {"adj": np.zeros((n, n), np.bool_), "dist": np.zeros((n, n)), "in_station": np.zeros((2, n), np.bool_),
          "rows": np.zeros(n, np.uint64), "close": np.zeros(n, np.uint64), "xy": np.zeros((2, n))}
    args = ("adj", "dist", "in_station", "rows", "close", "xy")
    _adjacency_bit_rows(pos, station, 1.0, 0.5, *(ok[a] for a in args), np.zeros(n, np.int64))
    assert ok["adj"].sum() == n * (n - 1)  # all at one point: every pair linked
    for bad in ("adj", "in_station", "rows", "close", "xy"):
        arrays = dict(ok)
        arrays[bad] = ok[bad][:, :2] if ok[bad].ndim == 2 else ok[bad][:2]
        with pytest.raises(ValueError, match="does not fit N robots"):
            _adjacency_bit_rows(pos, station, 1.0, 0.5, *(arrays[a] for a in args), np.zeros(n, np.int64))
    route = np.zeros((n, n), np.int16)
    length = np.full(n, -1, np.int64)
    with pytest.raises(ValueError, match=r"work must be \(4, N\)"):
        _route_step_bits(ok["rows"], ok["in_station"][0], route, length, route.copy(), length.copy(),
                         np.zeros(n, np.bool_), np.zeros((3, n), np.uint64))


def test_every_combination_of_options_runs_one_compiled_kernel():
    """compute_network passes absent options as empty arrays and copies its inputs, so radio / shadow / lost /
    walls in any combination, read-only inputs included, run one signature of its kernel (each is ~20 s to
    compile); the options still act: the wall cuts the chain, lost messages drop the routes."""
    from swarm_relay_env import comms

    ro = CHAIN.copy()
    ro.flags.writeable = False
    n = len(CHAIN)
    wall = np.array([[-1.0, -0.5, -0.5, -1.0, 0.02]])  # across the chain's second link (between robots 0 and 1)
    lost = np.ones((n, n), dtype=bool)
    lost.flags.writeable = False
    shadow = np.zeros((n + 2, n + 2))
    radio = np.array([-40.0, 2.0, 1.0, -40.0])  # threshold at d0 = 1 m: the disc model's links
    states = [net(CHAIN), net(ro), compute_network(CHAIN, HOME_XY, SINK_XY, walls=wall),
              compute_network(CHAIN, HOME_XY, SINK_XY, routing="propagate", previous=net(CHAIN), lost=lost),
              compute_network(CHAIN, HOME_XY, SINK_XY, radio=radio, shadow=shadow),
              compute_network(CHAIN, HOME_XY, SINK_XY, radio=np.array([0.5]), lost=lost, walls=wall)]
    assert len(comms._network_kernel.signatures) == 1
    assert states[0].connected and states[1].connected and states[4].connected
    assert not states[2].connected and not states[2].adj[0, 1]
    kept = compute_network(CHAIN, HOME_XY, SINK_XY, routing="propagate", previous=net(CHAIN))
    assert kept.home_route(3) == (HOME, 0, 1, 2) and states[3].home_route(3) == ()  # no route message heard
    # a read-only previous state (an env's network is): copied, the same signature, the same routes
    frozen = net(CHAIN)
    for f in ("route", "length"):
        getattr(frozen, f).flags.writeable = False
    again = compute_network(CHAIN, HOME_XY, SINK_XY, routing="propagate", previous=frozen)
    assert again.home_route(3) == (HOME, 0, 1, 2)
    assert len(comms._network_kernel.signatures) == 1


def test_previous_and_out_states_of_another_size_or_read_only_are_refused():
    """The kernel indexes these arrays by robot without bounds checks: a state for another number of robots
    (it read past a 3-robot previous state's arrays for 6 robots before), a wrong dtype, or a read-only ``out``
    is a ValueError, not memory read or written out of bounds."""
    from swarm_relay_env.comms import NetworkState

    n = len(CHAIN)
    with pytest.raises(ValueError, match=r"previous\.adj must have dtype bool and shape \(6, 6\) for 6 robots, got bool \(3, 3\)"):
        compute_network(CHAIN, HOME_XY, SINK_XY, routing="propagate", previous=NetworkState.empty(3))
    with pytest.raises(ValueError, match=r"out\.adj must have dtype bool and shape \(6, 6\)"):
        compute_network(CHAIN, HOME_XY, SINK_XY, out=NetworkState.empty(n + 1))
    bad = NetworkState.empty(n)
    bad.route = bad.route[:, :, :2]
    with pytest.raises(ValueError, match=r"out\.route must have dtype int64 and shape \(2, 6, 6\) for 6 robots, got int64 \(2, 6, 2\)"):
        compute_network(CHAIN, HOME_XY, SINK_XY, out=bad)
    bad = NetworkState.empty(n)
    bad.length = bad.length.astype(np.int32)
    with pytest.raises(ValueError, match=r"previous\.length must have dtype int64 .* got int32"):
        compute_network(CHAIN, HOME_XY, SINK_XY, previous=bad)
    ro = NetworkState.empty(n)
    ro.dist.flags.writeable = False
    with pytest.raises(ValueError, match=r"out\.dist must be writable"):
        compute_network(CHAIN, HOME_XY, SINK_XY, out=ro)
    ok = NetworkState.empty(n)
    assert compute_network(CHAIN, HOME_XY, SINK_XY, out=ok) is ok and ok.connected
