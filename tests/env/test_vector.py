"""The batched env: arena b seeded with s_b runs exactly the episodes B single envs run (both physics, autoreset
included), per-arena channels, the Gymnasium vector API, its errors, copies."""

from __future__ import annotations

import copy
import pickle

import gymnasium
import numpy as np
import pytest

from swarm_relay_env import SwarmRelayVectorEnv, swarm_relay_v0

CASES = [
    # short episodes (connectivity ends some, max_cycles the rest) so that every arena autoresets several times
    ({"physics": "kinematic", "n_robots": 6, "arena": "2x5", "max_cycles": 37, "comm_range_m": 2.2}, 4),
    ({"physics": "kinematic", "n_robots": 9, "max_cycles": 23, "motor_noise_sd": 0.05, "ir_noise_sd": 0.05,
      "broadcast_loss": 0.3, "broadcast_range_m": 1.5, "actuation_delay_steps": 2, "wall_contact": "reference",
      "routing": "sequential"}, 3),
    ({"physics": "pymunk", "n_robots": 7, "max_cycles": 31, "comm_range_m": 2.0}, 3),
    ({"physics": "pymunk", "n_robots": 5, "max_cycles": 19, "motor_noise_sd": 0.1, "actuation_delay_steps": 1,
      "routing": "exact", "observation_mode": "ir", "broadcast_loss": 0.5}, 2),
]


def _actions(rng, b_, n, k):
    acts = rng.uniform(-1.3, 1.3, (b_, n, 2))
    return acts.astype(np.float32) if k % 3 else acts


@pytest.mark.parametrize(("kwargs", "b_"), CASES)
def test_arena_b_runs_the_episodes_of_a_single_env_seeded_alike(kwargs, b_):
    seeds = [11 + 7 * b for b in range(b_)]
    venv = swarm_relay_v0.vector_env(num_envs=b_, **kwargs)
    singles = [swarm_relay_v0.parallel_env(**kwargs) for _ in range(b_)]
    obs, infos = venv.reset(seed=seeds)
    assert obs.shape == (b_, venv.config.n_robots, venv.layout.size) and obs.dtype == np.float32
    starts = [e.reset_arrays(seed=s) for e, s in zip(singles, seeds)]
    for b in range(b_):
        assert obs[b].tobytes() == starts[b].observations.tobytes()
        assert infos["flags"][b].tobytes() == starts[b].flags.tobytes()
    rng = np.random.default_rng(0)
    n = venv.config.n_robots
    pending_reset = [False] * b_
    episodes_done = [0] * b_
    for k in range(90):
        acts = _actions(rng, b_, n, k)
        for b in range(b_):
            if k % 5 == b % 5 and not pending_reset[b]:
                venv.broadcast(b, f"thymio_{k % n}", ("msg", b, k))
                singles[b].broadcast(f"thymio_{k % n}", ("msg", b, k))
        st = venv.step_arrays(acts)
        for b, e in enumerate(singles):
            if pending_reset[b]:  # next-step autoreset: the single env's reset() without a seed
                want = e.reset_arrays()
                assert st.reset[b] and not st.terminated[b] and not st.truncated[b]
                assert not st.rewards[b].any()
                pending_reset[b] = False
                want_inbox = None
            else:
                want = e.step_arrays(acts[b])
                assert not st.reset[b]
                assert st.rewards[b].tobytes() == want.rewards.tobytes()
                assert (bool(st.terminated[b]), bool(st.truncated[b])) == (want.terminated, want.truncated)
                want_inbox = None if want.inboxes is None else list(want.inboxes)
                if want.terminated or want.truncated:
                    pending_reset[b] = True
                    episodes_done[b] += 1
            assert st.observations[b].tobytes() == want.observations.tobytes()
            assert st.flags[b].tobytes() == want.flags.tobytes()
            got_inbox = None if st.inboxes[b] is None else list(st.inboxes[b])
            assert got_inbox == want_inbox
            m = e.metrics
            assert st.metrics["step"][b] == m["step"]
            assert st.metrics["distance_m"][b] == m["distance_m"]
            assert st.metrics["collisions"][b] == m["collisions"]
            assert bool(st.metrics["connected"][b]) == m["connected"]
            first = m["first_connection_step"]
            assert st.metrics["first_connection_step"][b] == (-1 if first is None else first)
            assert venv.poses[b].tobytes() == e.poses.tobytes()
    assert all(d >= 2 for d in episodes_done), episodes_done  # autoreset happened, more than once per arena
    assert venv.metrics["episode"].tolist() == [d - p for d, p in zip(episodes_done, pending_reset)]


def test_an_int_seed_seeds_arena_b_with_seed_plus_b():
    venv = swarm_relay_v0.vector_env(num_envs=3, physics="kinematic", n_robots=4)
    obs, _ = venv.reset(seed=40)
    for b in range(3):
        single = swarm_relay_v0.parallel_env(physics="kinematic", n_robots=4)
        assert obs[b].tobytes() == single.reset_arrays(seed=40 + b).observations.tobytes()


def test_final_observation_and_metrics_are_returned_at_the_last_step():
    venv = swarm_relay_v0.vector_env(num_envs=2, physics="kinematic", n_robots=3, max_cycles=5)
    venv.reset(seed=1)
    for _ in range(4):
        st = venv.step_arrays(np.ones((2, 3, 2)))
        assert not st.truncated.any()
    last = venv.step_arrays(np.ones((2, 3, 2)))
    assert last.truncated.all() and (last.metrics["step"] == 5).all() and (last.metrics["distance_m"] > 0).all()
    final_obs = last.observations.copy()
    nxt = venv.step_arrays(np.full((2, 3, 2), np.nan))  # ignored: the arenas reset
    assert nxt.reset.all() and (nxt.metrics["step"] == 0).all() and (nxt.metrics["episode"] == 1).all()
    np.testing.assert_array_equal(last.observations, final_obs)  # the returned arrays are not overwritten


def test_disabled_autoreset_keeps_a_finished_arena_until_reset_mask():
    venv = swarm_relay_v0.vector_env(num_envs=2, physics="kinematic", n_robots=3, max_cycles=3,
                                     autoreset_mode="disabled")
    assert venv.metadata["autoreset_mode"] == gymnasium.vector.AutoresetMode.DISABLED
    venv.reset(seed=[5, 6])
    for _ in range(3):
        st = venv.step_arrays(np.ones((2, 3, 2)))
    assert st.truncated.all()
    frozen = venv.step_arrays(np.ones((2, 3, 2)))
    assert not frozen.reset.any() and not frozen.rewards.any() and (frozen.metrics["step"] == 3).all()
    np.testing.assert_array_equal(frozen.observations, st.observations)
    obs, infos = venv.reset(seed=[None, 9], options={"reset_mask": np.array([False, True])})
    assert infos["reset"].tolist() == [False, True]
    single = swarm_relay_v0.parallel_env(physics="kinematic", n_robots=3, max_cycles=3)
    assert obs[1].tobytes() == single.reset_arrays(seed=9).observations.tobytes()
    assert venv.step_arrays(np.ones((2, 3, 2))).metrics["step"].tolist() == [3, 1]


def test_gymnasium_vector_api():
    venv = swarm_relay_v0.vector_env(num_envs=4, physics="kinematic", n_robots=5)
    assert isinstance(venv, gymnasium.vector.VectorEnv)
    assert venv.metadata["autoreset_mode"] == gymnasium.vector.AutoresetMode.NEXT_STEP
    assert venv.observation_space.shape == (4, 5, 17) and venv.action_space.shape == (4, 5, 2)
    assert venv.single_observation_space.shape == (5, 17)
    obs, infos = venv.reset(seed=0)
    assert venv.observation_space.contains(obs)
    obs, rew, term, trunc, infos = venv.step(venv.action_space.sample())
    assert rew.shape == (4, 5) and term.shape == trunc.shape == (4,) and infos["flags"].shape == (4, 8, 5)
    assert venv.observation_space.contains(obs)


def test_errors_say_what_is_allowed():
    with pytest.raises(ValueError, match="num_envs"):
        swarm_relay_v0.vector_env(num_envs=0)
    venv = swarm_relay_v0.vector_env(num_envs=2, physics="kinematic", n_robots=3)
    with pytest.raises(RuntimeError, match="reset"):
        venv.step_arrays(np.zeros((2, 3, 2)))
    with pytest.raises(ValueError, match="one seed per arena"):
        venv.reset(seed=[1, 2, 3])
    venv.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(2, 3, 2\)"):
        venv.step_arrays(np.zeros((3, 2)))
    with pytest.raises(TypeError, match="got None"):
        venv.step_arrays(None)
    bad = np.zeros((2, 3, 2))
    bad[1, 2, 0] = np.inf
    with pytest.raises(ValueError, match=r"arena 1: \['thymio_2'\]"):
        venv.step_arrays(bad)
    assert (venv.metrics["step"] == 0).all()  # nothing moved, in any arena
    venv.step_arrays(np.zeros((2, 3, 2), dtype=np.float16))  # converted
    venv.step_arrays(np.zeros((2, 3, 2), dtype=">f8"))
    with pytest.raises(AttributeError, match="fixed"):
        venv.config = venv.config
    with pytest.raises(IndexError, match="arena"):
        venv.broadcast(2, "thymio_0", "x")
    with pytest.raises(KeyError, match="unknown agent"):
        venv.broadcast(0, "thymio_3", "x")


def test_network_views_are_read_only_copies():
    venv = swarm_relay_v0.vector_env(num_envs=2, physics="kinematic", n_robots=4)
    venv.reset(seed=0)
    net = venv.network(1)
    with pytest.raises(ValueError, match="read-only"):
        net.route[:] = 10**9
    venv.step_arrays(np.zeros((2, 4, 2)))


@pytest.mark.parametrize("how", ["copy", "deepcopy", "pickle"])
def test_kinematic_copies_are_independent_and_continue_identically(how):
    venv = swarm_relay_v0.vector_env(num_envs=3, physics="kinematic", n_robots=6, max_cycles=15,
                                     actuation_delay_steps=1, motor_noise_sd=0.05)
    venv.reset(seed=2)
    rng = np.random.default_rng(1)
    for _ in range(20):
        venv.step_arrays(rng.uniform(-1, 1, (3, 6, 2)))
    twin = {"copy": copy.copy, "deepcopy": copy.deepcopy}.get(how, lambda v: pickle.loads(pickle.dumps(v)))(venv)
    assert isinstance(twin, SwarmRelayVectorEnv)
    for _ in range(25):
        a = rng.uniform(-1, 1, (3, 6, 2))
        s1, s2 = venv.step_arrays(a), twin.step_arrays(a)
        assert s1.observations.tobytes() == s2.observations.tobytes()
        assert s1.rewards.tobytes() == s2.rewards.tobytes() and (s1.reset == s2.reset).all()
    assert not np.shares_memory(venv._core.F, twin._core.F)


def test_pymunk_copies_are_refused_clearly():
    venv = swarm_relay_v0.vector_env(num_envs=2, n_robots=3)
    copy.deepcopy(venv)  # before reset: nothing to copy yet
    venv.reset(seed=0)
    with pytest.raises(TypeError, match="pymunk"):
        copy.deepcopy(venv)
    with pytest.raises(TypeError, match="pymunk"):
        pickle.dumps(venv)


@pytest.mark.parametrize("physics", ["kinematic", "pymunk"])
def test_start_poses_per_arena(physics):
    # options["poses"]: (N, 3) for every arena or (B, N, 3) one per arena; arena b then runs what a single env
    # reset with the same poses and seed runs
    n = 4
    grid = [np.array([[x, y, h] for x, y, h in zip(xs, [-1.0, -0.5, 0.0, 0.5], [0.0, 1.0, 2.0, 3.0])])
            for xs in ([-1.0] * 4, [1.0] * 4)]
    venv = swarm_relay_v0.vector_env(2, n_robots=n, physics=physics)
    venv.reset(seed=3, options={"poses": np.stack(grid)})
    singles = [swarm_relay_v0.parallel_env(n_robots=n, physics=physics) for _ in range(2)]
    for b, env in enumerate(singles):
        env.reset(seed=3 + b, options={"poses": grid[b]})
        assert np.array_equal(venv.snapshot(b).poses, env.poses)
    rng = np.random.default_rng(0)
    for _ in range(20):
        a = rng.uniform(-1, 1, (2, n, 2)).astype(np.float32)
        obs = venv.step(a)[0]
        for b, env in enumerate(singles):
            o = env.step_arrays(a[b])[0]
            assert np.array_equal(obs[b], o)
    venv.reset(seed=0, options={"poses": grid[0]})  # one (N, 3) array for both
    assert np.array_equal(venv.snapshot(0).poses, venv.snapshot(1).poses)
    with pytest.raises(ValueError, match=r"shape \(4, 3\) or \(2, 4, 3\)"):
        venv.reset(seed=0, options={"poses": np.zeros((3, 4, 3))})
    before = venv.snapshot(0).poses.copy()
    bad = np.stack(grid)
    bad[1, 1] = bad[1, 0]  # arena 1: two robots on one spot
    with pytest.raises(ValueError, match="overlap"):
        venv.reset(seed=0, options={"poses": bad})
    assert np.array_equal(venv.snapshot(0).poses, before)  # nothing was reset


@pytest.mark.parametrize("autoreset", ["next_step", "disabled"])
@pytest.mark.parametrize("physics", ["kinematic", "pymunk"])
def test_step_lean_is_step_arrays_without_the_extras(physics, autoreset):
    """Two envs seeded alike, one stepped with step_arrays, the other with step_lean: the same observations,
    rewards, terminations and truncations (dtype, shape, bits, contiguous new arrays), the same flags and metrics
    through the properties, through episode ends (connectivity and max_cycles) and resets."""
    kw = {"num_envs": 3, "physics": physics, "n_robots": 6, "arena": "2x5", "max_cycles": 13, "comm_range_m": 2.2,
          "autoreset_mode": autoreset}
    full, lean = swarm_relay_v0.vector_env(**kw), swarm_relay_v0.vector_env(**kw)
    full.reset(seed=[3, 4, 5])
    lean.reset(seed=[3, 4, 5])
    rng = np.random.default_rng(0)
    ends = 0
    for k in range(40):
        act = _actions(rng, 3, 6, k)
        st = full.step_arrays(act)
        out = lean.step_lean(act)
        assert len(out) == 4
        for a, b in zip((st.observations, st.rewards, st.terminated, st.truncated), out):
            assert a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()
            assert b.flags.c_contiguous and (b.flags.owndata or b.base.flags.owndata)  # a new array (or a row)
        np.testing.assert_array_equal(lean.flags, st.flags)
        for key, v in st.metrics.items():
            np.testing.assert_array_equal(lean.metrics[key], v)
        ends += int(st.terminated.sum() + st.truncated.sum())
        if autoreset == "disabled" and (st.terminated | st.truncated).any():
            mask = st.terminated | st.truncated
            full.reset(seed=[None] * 3, options={"reset_mask": mask})
            lean.reset(seed=[None] * 3, options={"reset_mask": mask})
    assert ends >= 3  # episodes ended (and restarted) along the way
    # what step_lean returns is the caller's: writing it changes neither env's next step
    obs, rew, term, trunc = lean.step_lean(np.zeros((3, 6, 2)))
    st = full.step_arrays(np.zeros((3, 6, 2)))
    obs[:], rew[:], term[:], trunc[:] = 7.0, 7.0, True, True
    f = lean.flags
    f[:] = True
    nxt = lean.step_lean(np.ones((3, 6, 2)))[0]
    assert nxt.tobytes() == full.step_arrays(np.ones((3, 6, 2))).observations.tobytes()
    assert not lean.flags.all()


def test_step_lean_refuses_while_a_broadcast_waits():
    venv = swarm_relay_v0.vector_env(num_envs=2, physics="kinematic", n_robots=3)
    with pytest.raises(RuntimeError, match="reset"):
        venv.step_lean(np.zeros((2, 3, 2)))
    venv.reset(seed=0)
    venv.broadcast(1, 0, "hello")
    before = venv.metrics["step"].copy()
    with pytest.raises(ValueError, match="step_arrays"):
        venv.step_lean(np.zeros((2, 3, 2)))
    np.testing.assert_array_equal(venv.metrics["step"], before)  # nothing stepped
    st = venv.step_arrays(np.zeros((2, 3, 2)))
    assert st.inboxes[1] is not None and st.inboxes[0] is None
    with pytest.raises(ValueError, match="shape"):
        venv.step_lean(np.zeros((2, 4, 2)))
    assert venv.step_lean(np.zeros((2, 3, 2)))[1].shape == (2, 3)
