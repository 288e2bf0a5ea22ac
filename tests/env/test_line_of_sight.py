"""The bounds of walled arenas: ``obstacles.line_of_sight_distance`` (the shortest Home-Sink path that crosses no
wall's centre line) on drawn layouts computed by hand, against a brute-force grid of line-of-sight hops, and the
``RelayConfig`` bounds built on it (``chain_length_m``, ``min_relays``, ``kinematic_floor_steps``)."""

from __future__ import annotations

import heapq
import math

import numpy as np
import pytest

from swarm_relay_env import RelayConfig, scenario_config
from swarm_relay_env.obstacles import line_of_sight_distance, segment_blocked

H = 2.0  # a 4 x 4 m arena: Home (-2, -2), Sink (2, 2)
HOME, SINK = (-H, -H), (H, H)


def test_empty_arena_is_the_straight_line():
    assert line_of_sight_distance(HOME, SINK, (), H, H) == pytest.approx(4.0 * math.sqrt(2.0))


def test_free_wall_across_the_diagonal():
    # a wall from (-1, 1) to (1, -1) across the diagonal: round either free end, (-2,-2) -> (-1,1) -> (2,2)
    d = line_of_sight_distance(HOME, SINK, [(-1.0, 1.0, 1.0, -1.0)], H, H)
    assert d == pytest.approx(2.0 * math.hypot(1.0, 3.0))


def test_l_corridor():
    # the inner wall of the L: from the left side at y = -1 to (1, -1), then up to the top side
    d = line_of_sight_distance(HOME, SINK, [(-2.0, -1.0, 1.0, -1.0), (1.0, -1.0, 1.0, 2.0)], H, H)
    assert d == pytest.approx(math.hypot(3.0, 1.0) + math.hypot(1.0, 3.0))


def test_serpentine_maze():
    # three walls standing on the sides, gaps at alternate ends: round (-1, 1), (0, -1), (1, 1)
    walls = [(-1.0, -2.0, -1.0, 1.0), (0.0, -1.0, 0.0, 2.0), (1.0, -2.0, 1.0, 1.0)]
    d = line_of_sight_distance(HOME, SINK, walls, H, H)
    assert d == pytest.approx(math.hypot(1.0, 3.0) + 2.0 * math.hypot(1.0, 2.0) + math.hypot(1.0, 1.0))


def test_no_way_past_a_wall_standing_on_the_side():
    # a wall from the bottom side up to the top side: the only way round its ends is outside the arena
    assert line_of_sight_distance(HOME, SINK, [(0.0, -2.0, 0.0, 2.0)], H, H) == math.inf
    # a corner of two walls sealing Sink's corner off: touching or running along them does not get in
    sealed = [(1.0, 1.0, 2.0, 1.0), (1.0, 1.0, 1.0, 2.0)]
    assert line_of_sight_distance(HOME, (1.5, 1.5), sealed, H, H) == math.inf
    # ...but with a gap of 1 cm between the walls, the path goes through it
    gap = [(1.01, 1.0, 2.0, 1.0), (1.0, 1.01, 1.0, 2.0)]
    assert line_of_sight_distance(HOME, (1.5, 1.5), gap, H, H) == pytest.approx(
        math.hypot(3.005, 3.005) + math.hypot(0.495, 0.495), abs=0.02)


def _grid_path(walls: list[tuple[float, float, float, float]], cells: int) -> float:
    """The shortest path over a (cells + 1)^2 grid of points from Home to Sink whose hops (16 directions) cross
    no wall: a real line-of-sight path, so never shorter than the true shortest one."""
    segs = np.zeros((len(walls), 5))
    segs[:, :4] = walls
    step = 2.0 * H / cells
    moves = [(a, b) for a in range(-2, 3) for b in range(-2, 3) if math.gcd(abs(a), abs(b)) == 1]
    dist = {(0, 0): 0.0}
    heap = [(0.0, 0, 0)]
    while heap:
        d, i, j = heapq.heappop(heap)
        if (i, j) == (cells, cells):
            return d
        if d > dist[(i, j)]:
            continue
        for a, b in moves:
            p, q = i + a, j + b
            if not (0 <= p <= cells and 0 <= q <= cells):
                continue
            if segment_blocked(-H + i * step, -H + j * step, -H + p * step, -H + q * step, segs):
                continue
            nd = d + step * math.hypot(a, b)
            if nd < dist.get((p, q), math.inf):
                dist[(p, q)] = nd
                heapq.heappush(heap, (nd, p, q))
    return math.inf


@pytest.mark.parametrize("seed", range(4))
def test_random_walls_against_a_grid_of_hops(seed):
    """No path made of line-of-sight hops is shorter than ``line_of_sight_distance``, and a fine grid of hops
    comes close to it (within its discretisation: 16 directions, 0.1 m)."""
    rng = np.random.default_rng(seed)
    walls = []
    while len(walls) < 3:  # walls across the diagonal, each centred on it: the path must go round
        c = rng.uniform(-1.2, 1.2)
        ang = rng.uniform(0.0, math.pi)
        h = rng.uniform(0.4, 1.2)
        dx, dy = h * math.cos(ang), h * math.sin(ang)
        if max(abs(c) + abs(dx), abs(c) + abs(dy)) < 1.9:
            walls.append((c - dx, c - dy, c + dx, c + dy))
    exact = line_of_sight_distance(HOME, SINK, walls, H, H)
    grid = _grid_path(walls, 40)
    assert 4.0 * math.sqrt(2.0) - 1e-9 <= exact <= grid + 1e-9
    assert grid <= 1.03 * exact


def test_config_bounds_use_the_line_of_sight_path():
    paper = RelayConfig()
    assert paper.chain_length_m == paper.home_sink_distance_m and paper.min_relays == 5
    lc = scenario_config("l-corridor")
    d = math.hypot(3.0, 1.0) + math.hypot(1.0, 3.0)  # 6.32 m
    assert lc.chain_length_m == pytest.approx(d)
    assert lc.min_relays == 6  # ceil(6.32 / 1) - 1
    assert lc.kinematic_floor_steps == math.ceil((d - 1.0) / 0.2 / 0.1)
    maze = scenario_config("maze")
    assert maze.min_relays == 9  # 9.05 m
    # the same walls with the radio passing through them: the straight-line bound
    assert scenario_config("maze", radio_blocked_by_walls=False).min_relays == 5
    # the door of room-door is on the diagonal: the straight line passes
    assert scenario_config("room-door").chain_length_m == pytest.approx(paper.home_sink_distance_m)


def test_walls_that_cut_sink_off_are_refused():
    with pytest.raises(ValueError, match="cut Sink off"):
        RelayConfig(obstacles=((1.0, 1.0, 2.0, 1.0), (1.0, 1.0, 1.0, 2.0)), radio_blocked_by_walls=True)
    RelayConfig(obstacles=((1.0, 1.0, 2.0, 1.0), (1.0, 1.0, 1.0, 2.0)))  # the radio passes through: allowed
