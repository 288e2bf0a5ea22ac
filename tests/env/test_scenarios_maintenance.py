"""The scenario registry and the maintenance metrics: hand-computed Fiedler values and cut vertices of drawn
graphs, the tracker's bookkeeping on a hand-made connection history, and an env episode on a drawn chain."""

from __future__ import annotations

import math

import numpy as np
import pytest

from swarm_relay_env import RelayConfig, paper_preset, swarm_relay_v0
from swarm_relay_env.maintenance import (
    MaintenanceTracker,
    chain_sample,
    cut_vertices,
    fiedler_value,
    station_graph,
)
from swarm_relay_env.scenarios import SCENARIOS, scenario_config, scenario_names


def graph(n: int, edges: list[tuple[int, int]]) -> np.ndarray:
    g = np.zeros((n, n), dtype=np.bool_)
    for i, j in edges:
        g[i, j] = g[j, i] = True
    return g


# ---------------------------------------------------------------------------------------------- Fiedler value
@pytest.mark.parametrize(("g", "want"), [
    (graph(4, [(0, 1), (1, 2), (2, 3)]), 2.0 - math.sqrt(2.0)),          # path P4: 2 - 2 cos(pi / 4)
    (graph(4, [(i, j) for i in range(4) for j in range(i + 1, 4)]), 4.0),  # complete K4: n
    (graph(5, [(i, (i + 1) % 5) for i in range(5)]), 2.0 - 2.0 * math.cos(2.0 * math.pi / 5.0)),  # cycle C5
    (graph(4, [(0, 1), (0, 2), (0, 3)]), 1.0),                            # star K1,3
    (graph(4, [(0, 1), (2, 3)]), 0.0),                                    # two components
    (graph(2, [(0, 1)]), 2.0),
    (graph(1, []), 0.0),
])
def test_fiedler_value_of_drawn_graphs(g, want):
    assert fiedler_value(g) == pytest.approx(want, abs=1e-12)


def test_fiedler_value_rejects_a_directed_graph():
    g = np.zeros((3, 3), dtype=np.bool_)
    g[0, 1] = True
    with pytest.raises(ValueError, match="undirected"):
        fiedler_value(g)


# ---------------------------------------------------------------------------------------------- cut vertices
# station graph nodes: 0 Home, 1 Sink, robot r is node r + 2
H, S = 0, 1


def r(i: int) -> int:
    return i + 2


def test_every_robot_of_a_simple_chain_is_a_cut_vertex():
    g = graph(5, [(H, r(0)), (r(0), r(1)), (r(1), r(2)), (r(2), S)])
    assert cut_vertices(g) == [0, 1, 2]
    s = chain_sample(g)
    assert s.connected and s.relays == 3 and s.cut_vertices == [0, 1, 2]
    assert s.fiedler == pytest.approx(2.0 - 2.0 * math.cos(math.pi / 5.0))  # path P5


def test_two_parallel_paths_have_no_cut_vertex():
    g = graph(4, [(H, r(0)), (H, r(1)), (r(0), S), (r(1), S)])  # a diamond: the cycle C4
    assert cut_vertices(g) == []
    assert chain_sample(g).fiedler == pytest.approx(2.0)  # C4: 2 - 2 cos(pi / 2)


def test_a_bottleneck_and_a_dangling_branch():
    # Home - 0 - {1, 2} - Sink, and a branch 0 - 3 - 4: robot 3 is an articulation point of the component but
    # does not separate Home from Sink; only robot 0 does
    g = graph(7, [(H, r(0)), (r(0), r(1)), (r(0), r(2)), (r(1), S), (r(2), S), (r(0), r(3)), (r(3), r(4))])
    assert cut_vertices(g) == [0]
    assert chain_sample(g).relays == 2


def test_disconnected_and_directly_linked_stations():
    g = graph(4, [(H, r(0)), (r(1), S)])
    assert cut_vertices(g) == []
    assert tuple(chain_sample(g)) == (False, 0.0, [], -1)
    direct = graph(3, [(H, S), (H, r(0)), (r(0), S)])
    assert cut_vertices(direct) == [] and chain_sample(direct).relays == 0


def test_station_graph_layout():
    adj = graph(2, [(0, 1)])
    in_range = np.array([[True, False], [False, True]])
    g = station_graph(adj, in_range, False)
    assert g.tolist() == graph(4, [(H, r(0)), (r(0), r(1)), (r(1), S)]).tolist()


# ---------------------------------------------------------------------------------------------- the tracker
def test_tracker_bookkeeping_on_a_hand_made_history():
    chain = graph(2, [(0, 1)])
    ranges = np.array([[True, False], [False, True]])
    none = np.zeros((2, 2), dtype=np.bool_)
    far = np.zeros((2, 2), dtype=np.bool_)
    t = MaintenanceTracker(1, sample_steps=2, min_relays=1, stations_linked=False)
    # steps 1..10: not, not, C, C, not, not, C (a fault broke it at 5), C, not (fault at 9), not
    history = [False, False, True, True, False, False, True, True, False, False]
    faults = {5, 9, 8}
    for step, c in enumerate(history, start=1):
        if step in faults:
            t.note_failure(0)
        t.update(0, step, c, chain if c else none, ranges if c else far)
    m = t.summary(0)
    assert m["first_connection_step"] == 3
    assert m["connected_fraction"] == pytest.approx(4 / 8)
    assert m["disconnections"] == 2 and m["disconnection_steps"] == [2, 2] and m["disconnected_at_end"]
    assert m["failures"] == 3 and m["breaking_failures"] == 2  # the fault at 8 left the chain connected
    assert m["repair_steps"] == [2, None] and m["mean_repair_steps"] == 2.0
    # samples at 4, 6, 8, 10: connected, not, connected, not
    assert [s[:2] for s in m["samples"]] == [(4, True), (6, False), (8, True), (10, False)]
    lam = 2.0 - math.sqrt(2.0)  # P4: Home, two robots, Sink
    assert m["fiedler_mean"] == pytest.approx(lam / 2) and m["fiedler_min"] == 0.0
    assert m["relays_in_use_mean"] == 2.0 and m["cut_vertices_mean"] == 2.0 and m["min_relays"] == 1


# ---------------------------------------------------------------------------------------------- the registry
def test_registry_lists_the_paper_arenas_first():
    names = scenario_names()
    assert names[:2] == ["paper-2x5", "paper-4x4"]
    for name, sc in SCENARIOS.items():
        assert sc.name == name and sc.summary and "\n" not in sc.summary
        assert isinstance(sc.config(), RelayConfig)
    assert scenario_config("paper-2x5") == paper_preset("2x5", 20)
    assert scenario_config("paper-4x4") == RelayConfig()


def test_scenario_overrides_go_on_top():
    cfg = scenario_config("maintenance-4x4", n_robots=10, physics="kinematic")
    assert (cfg.n_robots, cfg.physics, cfg.terminate_on_connection, cfg.track_maintenance) == (10, "kinematic",
                                                                                               False, True)
    assert scenario_config("paper-4x4", arena="2x5").arena_name == "2x5"
    env = swarm_relay_v0.parallel_env(scenario="paper-2x5", n_robots=12)
    assert env.config == paper_preset("2x5", 12)
    venv = swarm_relay_v0.vector_env(2, scenario="maintenance-4x4", physics="kinematic")
    assert venv.config == scenario_config("maintenance-4x4", physics="kinematic")


def test_scenario_errors_are_clear():
    with pytest.raises(ValueError, match=r"scenario='paper-4x5' is unknown \(did you mean 'paper-4x4'\?\)"):
        swarm_relay_v0.parallel_env(scenario="paper-4x5")
    with pytest.raises(ValueError, match="either scenario='paper-4x4' or config"):
        swarm_relay_v0.parallel_env(scenario="paper-4x4", config=RelayConfig())
    with pytest.raises(TypeError, match="scenario must be a scenario name"):
        swarm_relay_v0.vector_env(1, scenario=3)
    with pytest.raises(TypeError, match="must be True or False"):
        RelayConfig(track_maintenance=1)
    with pytest.raises(ValueError, match="maintenance_sample_steps"):
        RelayConfig(maintenance_sample_steps=0)


def test_maintenance_needs_the_option():
    env = swarm_relay_v0.parallel_env(n_robots=3, physics="kinematic")
    env.reset(seed=0)
    with pytest.raises(RuntimeError, match="track_maintenance=True"):
        env.maintenance  # noqa: B018


# ---------------------------------------------------------------------------------------------- in the env
def diagonal_chain(n_chain: int, spacing: float, extra: list[tuple[float, float]]) -> np.ndarray:
    u = np.array([1.0, 1.0]) / math.sqrt(2.0)
    home = np.array([-2.0, -2.0])
    p = [(*(home + u * spacing * (k + 1)), 0.0) for k in range(n_chain)]
    p += [(x, y, 0.0) for x, y in extra]
    return np.array(p)


def test_a_drawn_chain_in_the_env():
    """Six robots 0.8 m apart on the 4x4 diagonal (the last 0.86 m from Sink), two far off it: connected from
    step 1, six relays, all six cut vertices, the Fiedler value of the path of 8 nodes."""
    env = swarm_relay_v0.parallel_env(scenario="maintenance-4x4", n_robots=8, physics="kinematic", max_cycles=25,
                                      maintenance_sample_steps=5)
    env.reset(seed=0, options={"poses": diagonal_chain(6, 0.8, [(-1.8, 1.8), (1.8, -1.8)])})
    while env.agents:
        env.step_arrays(np.zeros((8, 2)))
    m = env.maintenance
    assert m["steps"] == 25 and m["first_connection_step"] == 1 and m["connected_fraction"] == 1.0
    assert m["disconnections"] == 0 and m["min_relays"] == 5
    assert [s[0] for s in m["samples"]] == [5, 10, 15, 20, 25]
    assert m["relays_in_use_mean"] == 6.0 and m["cut_vertices_mean"] == 6.0
    assert m["fiedler_mean"] == pytest.approx(2.0 - 2.0 * math.cos(math.pi / 8.0))


def test_tracking_changes_nothing_and_the_batch_agrees():
    kw = {"n_robots": 6, "physics": "kinematic", "terminate_on_connection": False, "max_cycles": 40}
    rng = np.random.default_rng(5)
    acts = rng.uniform(-1, 1, (40, 6, 2))
    runs = []
    for track in (False, True):
        env = swarm_relay_v0.parallel_env(track_maintenance=track, **kw)
        env.reset(seed=4)
        poses = [env.step_arrays(a) and env.poses for a in acts]
        runs.append(np.array(poses))
    np.testing.assert_array_equal(runs[0], runs[1])
    venv = swarm_relay_v0.vector_env(2, track_maintenance=True, autoreset_mode="disabled", **kw)
    venv.reset(seed=[7, 4])
    for a in acts:
        venv.step_arrays(np.stack([a, a]))
    assert venv.maintenance(1) == env.maintenance
    assert venv.maintenance(1)["steps"] == 40
