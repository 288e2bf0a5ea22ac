"""Random walk and pre-programmed controllers: docs/task.md §4 rules, locality, equivalence, behaviour."""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from typing import Any

import numpy as np
import pytest

from baselines import make_controller
from baselines.base import PerRobot
from baselines.evaluate import run_episode
from baselines.home_route import HomeRoute, HomeRouteRobot, holds_position
from baselines.random_walk import DIRECTIONS, PICK_INTERVAL_STEPS, RandomWalk, RandomWalkRobot
from swarm_relay.sweep import FIDELITY_MODES
from swarm_relay_env import SwarmRelayEnv, make_config

#: What a robot may read from its own ``infos`` entry (its radio knowledge); 'metrics' is the evaluator's.
LOCAL_INFO_KEYS = frozenset({
    "neighbours", "neighbour_distances", "home_route", "sink_route", "in_home_range", "in_sink_range",
    "on_longest_home_route", "on_longest_sink_route", "in_optimal_range", "collided", "inbox",
})


class LocalInfo(Mapping[str, Any]):
    """One robot's info entry that raises on any key a robot could not know (the episode metrics)."""

    def __init__(self, info: Mapping[str, Any]) -> None:
        self._info = info

    def __getitem__(self, key: str) -> Any:
        if key not in LOCAL_INFO_KEYS:
            raise AssertionError(f"a controller read infos[agent][{key!r}], which a robot cannot know")
        return self._info[key]

    def __iter__(self) -> Iterator[str]:
        return iter(sorted(LOCAL_INFO_KEYS))

    def __len__(self) -> int:
        return len(LOCAL_INFO_KEYS)


class GuardEnv(SwarmRelayEnv):
    """The env with its global views (poses, network, state, IR arrays) made unreadable during the episode."""

    guard = False

    def _deny(self, what: str):
        raise AssertionError(f"{what} was read during the episode: controllers must not see global state")

    @property
    def poses(self):  # type: ignore[override]
        return self._deny("env.poses") if self.guard else super().poses

    @property
    def network(self):  # type: ignore[override]
        return self._deny("env.network") if self.guard else super().network

    def state(self):  # type: ignore[override]
        return self._deny("env.state()") if self.guard else super().state()


def _infos_all_off(agents: list[str]) -> dict[str, dict]:
    off = {"home_route": (), "sink_route": (), "on_longest_home_route": False, "on_longest_sink_route": False,
           "in_optimal_range": True}
    return {a: dict(off) for a in agents}


# -------------------------------------------------------------------------------------- docs/task.md §4 rules
def test_directions_are_the_four_factor_pairs() -> None:
    assert DIRECTIONS.tolist() == [[1.0, 1.0], [-1.0, -1.0], [0.5, 1.0], [1.0, 0.5]]
    assert PICK_INTERVAL_STEPS == 100


def test_random_walk_picks_every_100_steps_and_holds_the_direction_between() -> None:
    agents = [f"thymio_{i}" for i in range(12)]
    rw = RandomWalk()
    rw.reset(agents, 7, None)
    obs = {a: np.zeros(17, dtype=np.float32) for a in agents}
    infos = _infos_all_off(agents)
    acts = np.array([list(rw.act(obs, infos).values()) for _ in range(350)])  # (steps, robots, 2)
    rows = {tuple(r) for r in DIRECTIONS.tolist()}
    assert {tuple(x) for x in acts.reshape(-1, 2).tolist()} <= rows
    for start in (0, 100, 200, 300):
        block = acts[start:start + 50 if start == 300 else start + 100]
        assert (block == block[0]).all(), f"direction changed inside the period starting at step {start}"
    changed = [(acts[s] != acts[s - 1]).any(axis=1).sum() for s in range(1, 350)]
    assert all(c == 0 for s, c in enumerate(changed, start=1) if s % 100), "a robot changed direction off-schedule"
    assert len({tuple(x) for x in acts.reshape(-1, 2).tolist()}) == 4  # all four occur among 12 x 4 picks


def test_random_walk_stops_on_full_connection_only() -> None:
    agents = ["thymio_0", "thymio_1", "thymio_2"]
    rw = RandomWalk()
    rw.reset(agents, 1, None)
    infos = _infos_all_off(agents)
    infos["thymio_0"].update(home_route=(-1, 2), sink_route=(-2,))   # relays Home to Sink: stops
    infos["thymio_1"].update(home_route=(-1,))                        # only a home route: walks
    obs = {a: np.zeros(17, dtype=np.float32) for a in agents}
    acts = rw.act(obs, infos)
    assert acts["thymio_0"].tolist() == [0.0, 0.0]
    assert acts["thymio_1"].tolist() in DIRECTIONS.tolist()
    assert acts["thymio_2"].tolist() in DIRECTIONS.tolist()


@pytest.mark.parametrize(("on_home", "on_sink", "optimal", "holds"), [
    (True, True, False, True),     # rule 1: on both longest routes: stand still
    (True, False, True, True),     # rule 2: on the longest home route and in optimal range: stop
    (True, False, False, False),   # on the route but a route neighbour is within 0.7 m: walk on
    (False, True, True, False),    # not on the longest home route: walk
    (False, False, True, False),
])
def test_home_route_rules(on_home: bool, on_sink: bool, optimal: bool, holds: bool) -> None:
    info = {"home_route": (-1,), "sink_route": (), "on_longest_home_route": on_home,
            "on_longest_sink_route": on_sink, "in_optimal_range": optimal}
    assert holds_position(info) is holds
    hr = HomeRoute()
    hr.reset(["thymio_0"], 5, None)
    act = hr.act({"thymio_0": np.zeros(17, dtype=np.float32)}, {"thymio_0": info})["thymio_0"]
    if holds:
        assert act.tolist() == [0.0, 0.0]
    else:
        assert act.tolist() in DIRECTIONS.tolist()


def test_bad_pick_interval_raises() -> None:
    with pytest.raises(ValueError, match="pick_interval_steps must be >= 1"):
        RandomWalk(pick_interval_steps=0)
    with pytest.raises(TypeError, match="must be an int"):
        HomeRoute(pick_interval_steps=1.5)  # type: ignore[arg-type]


# ------------------------------------------------------------------------------------------------ locality
def _lockstep(name: str, robot_cls: type, seed: int, steps: int, **cfg: Any) -> int:
    """Run the vectorised controller, a per-robot copy called one robot at a time with guarded local infos, and
    the PerRobot version side by side on one guarded env; assert identical actions; return steps run."""
    env = GuardEnv(make_config(**cfg))
    obs, infos = env.reset(seed=seed)
    swarm = make_controller(name)
    alone = make_controller(name)
    per_robot = PerRobot(robot_cls, name)
    for c in (swarm, alone, per_robot):
        c.reset(list(env.agents), seed, env.config)
    env.guard = True
    held = 0
    n = 0
    for n in range(1, steps + 1):
        local = {a: LocalInfo(infos[a]) for a in env.agents}
        a_swarm = swarm(obs, local)
        a_alone: dict[str, Any] = {}
        for a in env.agents:  # robot a sees nothing but its own observation and info entry
            o = obs[a].copy()
            o.flags.writeable = False
            a_alone.update(alone.act({a: o}, {a: local[a]}))
        a_per = per_robot.act(obs, local)
        for a in env.agents:
            assert np.array_equal(a_swarm[a], a_alone[a]), f"step {n}, {a}: depends on other robots' data"
            assert np.array_equal(a_swarm[a], a_per[a]), f"step {n}, {a}: vectorised != per-robot"
            held += int(not a_swarm[a].any())
        obs, _, _, _, infos = env.step(a_swarm)
        if not env.agents:
            break
    env.guard = False
    assert held > 0 or name == "random-walk"
    return n


def test_home_route_is_local_and_matches_per_robot_version() -> None:
    _lockstep("home-route", HomeRouteRobot, seed=4, steps=400, arena="2x5", n_robots=12)


def test_random_walk_is_local_and_matches_per_robot_version() -> None:
    _lockstep("random-walk", RandomWalkRobot, seed=9, steps=250, arena="4x4", n_robots=8)


def test_actions_do_not_depend_on_other_robots_entries() -> None:
    """Scrambling every other robot's observation and info leaves robot 0's action unchanged."""
    env = SwarmRelayEnv(make_config(arena="2x5", n_robots=10))
    obs, infos = env.reset(seed=3)
    for _ in range(30):
        obs, _, _, _, infos = env.step({a: np.array([1.0, 0.5]) for a in env.agents})
    rng = np.random.default_rng(0)
    for name in ("random-walk", "home-route"):
        ref, other = make_controller(name), make_controller(name)
        ref.reset(env.agents, 11, env.config)
        other.reset(env.agents, 11, env.config)
        scrambled_obs = {a: (o if a == "thymio_0" else rng.random(o.shape).astype(np.float32)) for a, o in obs.items()}
        scrambled = {a: (i if a == "thymio_0" else {**i, "on_longest_home_route": not i["on_longest_home_route"],
                                                     "in_optimal_range": not i["in_optimal_range"],
                                                     "home_route": (), "sink_route": (-2,)})
                     for a, i in infos.items()}
        for _ in range(120):
            assert np.array_equal(ref(obs, infos)["thymio_0"], other(scrambled_obs, scrambled)["thymio_0"])


def test_controller_streams_are_independent_of_the_env_streams() -> None:
    """Robot 0's walker must not replay the env's placement draws (both derive from the same seed)."""
    rw = RandomWalk()
    agents = [f"thymio_{i}" for i in range(64)]
    firsts = []
    for seed in range(40):
        rw.reset(agents, seed, None)
        first = rw.act({a: np.zeros(7, np.float32) for a in agents}, _infos_all_off(agents))
        place = np.random.default_rng(np.random.SeedSequence(seed).spawn(4)[0]).integers(4)
        firsts.append(DIRECTIONS.tolist().index(first["thymio_0"].tolist()) == place)
    assert sum(firsts) < 25  # ~10 of 40 by chance; 40 of 40 if the streams were shared


# ------------------------------------------------------------------------------------------------ as a policy
def test_controllers_run_as_fixed_policies_over_the_parallel_env() -> None:
    env = SwarmRelayEnv(make_config(arena="4x4", n_robots=6, max_cycles=60))
    for policy in (RandomWalk(), HomeRoute()):
        obs, infos = env.reset(seed=1)
        # no reset(): a bare policy starts its own episode on the first call
        while env.agents:
            actions = policy(obs, infos)
            assert set(actions) == set(env.agents)
            assert all(env.action_space(a).contains(x) for a, x in actions.items())
            obs, _, _, _, infos = env.step(actions)


def test_same_seed_same_episode_different_seed_different_episode() -> None:
    cfg = make_config(arena="2x5", n_robots=10, max_cycles=400, terminate_on_connection=False)
    a = run_episode(make_controller("home-route"), cfg, 5)
    b = run_episode(make_controller("home-route"), cfg, 5)
    c = run_episode(make_controller("home-route"), cfg, 6)
    assert (a.distance_m, a.collisions) == (b.distance_m, b.collisions)
    assert a.distance_m != c.distance_m


# ------------------------------------------------------------------------------------------------ behaviour
def test_home_route_connects_the_2x5_arena_with_20_robots_in_most_seeds() -> None:
    cfg = make_config(arena="2x5", n_robots=20)
    results = [run_episode(make_controller("home-route"), cfg, seed) for seed in range(2, 8)]
    connected = [r.connected for r in results]
    assert sum(connected) >= 5, [r.time_to_connectivity for r in results]
    assert all(r.time_to_connectivity >= cfg.kinematic_floor_steps for r in results)


def test_random_walk_with_10_robots_almost_never_connects_4x4() -> None:
    cfg = make_config(arena="4x4", n_robots=10)
    results = [run_episode(make_controller("random-walk"), cfg, seed) for seed in (2, 3, 4)]
    assert sum(r.connected for r in results) <= 1, [r.time_to_connectivity for r in results]


@pytest.mark.parametrize("name", ["random-walk", "home-route"])
@pytest.mark.parametrize(
    "env_kw",
    [
        {"arena": "2x5", "n_robots": 20, "max_cycles": 2500, "terminate_on_connection": False},
        {"arena": "4x4", "n_robots": 10, "max_cycles": 800, "motor_noise_sd": 0.05, "fidelity": "reference"},
    ],
)
def test_heuristics_array_loop_equals_dict_loop(name, env_kw):
    """run_episode drives the heuristics through env.step_arrays + act_arrays; the dict loop gives the same run."""
    kw = dict(env_kw)
    fidelity = kw.pop("fidelity", None)
    cfg = make_config(**kw, **(FIDELITY_MODES[fidelity] if fidelity else {}))
    fast = make_controller(name)
    slow = make_controller(name)
    slow.supports_arrays = False
    a = run_episode(fast, cfg, 5).to_dict()
    b = run_episode(slow, cfg, 5).to_dict()
    a.pop("wall_time_s")
    b.pop("wall_time_s")
    assert a == b
    if not kw.get("terminate_on_connection", True):  # past the connection: robots held (stop rule, rules 1-2)
        assert a["connected"] and sum(v for k, v in a["extra"].items() if k.endswith("_steps")) > 0


def test_heuristic_act_arrays_checks_inputs():
    c = make_controller("home-route")
    with pytest.raises(RuntimeError, match="reset"):
        c.act_arrays(np.zeros((3, 17), np.float32), np.zeros((8, 3), bool), None)
    c.reset(["thymio_0", "thymio_1", "thymio_2"], 0, make_config(n_robots=3))
    with pytest.raises(ValueError, match=r"flags must have shape \(8, 3\)"):
        c.act_arrays(np.zeros((3, 17), np.float32), np.zeros((6, 3), bool), None)
    flags = np.zeros((8, 3), bool)
    flags[2, 0] = flags[4, 0] = True  # robot 0: on the longest home route, in optimal range -> holds
    out = c.act_arrays(np.zeros((3, 17), np.float32), flags, None)
    assert out.shape == (3, 2) and out[0].tolist() == [0.0, 0.0] and c.summary()["holding_robot_steps"] == 1


@pytest.mark.parametrize("name", ["random-walk", "home-route", "odneat", "ppo"])
def test_every_builtin_controller_runs_on_the_batch(name: str) -> None:
    """Each built-in controller acts on its arena's rows of a batched env (``run_episodes_batched``): the same
    episodes as one env at a time."""
    if name == "ppo":
        pytest.importorskip("torch")
    from baselines import make_controller
    from baselines.evaluate import run_episode, run_episodes_batched
    from swarm_relay_env import make_config

    cfg = make_config(arena="2x5", n_robots=5, physics="kinematic", max_cycles=60, comm_range_m=1.8)
    seeds = [2, 3, 4, 5, 6]
    one = [run_episode(make_controller(name), cfg, s).to_dict() for s in seeds]
    batched = [r.to_dict() for r in run_episodes_batched(lambda: make_controller(name), cfg, seeds, num_envs=3)]
    for r in one + batched:
        r.pop("wall_time_s")
    assert one == batched
