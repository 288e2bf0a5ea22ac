"""The learned arm's recipe: per-robot credit, the actor's extra inputs, the fidelity of training, the kept best
policy and the numpy controller (hand-checked on drawn layouts, tiny trainings)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

torch = pytest.importorskip("torch", reason="the rl extra (torch) is not installed")

from baselines import ppo
from baselines.evaluate import run_episode
from baselines.ppo.envs import (
    ACTOR_EXTRA_INPUTS,
    TRAIN_FIDELITY,
    actor_input_names,
    actor_inputs,
    difference_potentials,
)
from swarm_relay_env import RelayConfig, paper_preset
from swarm_relay_env.comms import compute_network, connectivity_progress
from swarm_relay_env.observations import layout_for


# ------------------------------------------------------------------------------------------ per-robot credit
def _psi(cfg: RelayConfig, xy: list[tuple[float, float]]) -> np.ndarray:
    pos = np.array(xy, dtype=np.float64)
    net = compute_network(pos, cfg.home_xy, cfg.sink_xy, cfg.comm_range_m)
    poses = np.concatenate([pos, np.zeros((len(xy), 1))], axis=1)[None]
    return difference_potentials(net.adj[None], net.in_range[0][None], poses, cfg, [0])[0]


def test_difference_potentials_on_a_drawn_chain():
    """2x5 arena, Home at (-1, -2.5), Sink at (1, 2.5): a chain 0 -> 1 -> 2 out of Home, robot 3 in range of Home
    beside robot 0, robot 4 far away. Robot i's value is phi(G) - phi(G without i), by hand."""
    cfg = paper_preset("2x5", 5)
    xy = [(-0.6, -1.8), (-0.3, -1.0), (0.0, -0.1), (-0.9, -1.7), (0.9, 2.0)]
    psi = _psi(cfg, xy)
    d_sink = [float(np.hypot(x - 1.0, y - 2.5)) for x, y in xy]
    D, R = cfg.home_sink_distance_m, cfg.comm_range_m

    def phi(closest):
        return connectivity_progress(closest, D, R)

    full = phi(d_sink[2])  # robot 2 is the chain's tip
    # without 0, robot 3 still links Home to robot 1 (0.85 m away); 1 and 2 are cut vertices
    assert np.hypot(-0.9 + 0.3, -1.7 + 1.0) < R
    assert psi[0] == pytest.approx(0.0)
    assert psi[1] == pytest.approx(full - phi(min(d_sink[0], d_sink[3])))
    assert psi[2] == pytest.approx(full - phi(d_sink[1]))
    assert psi[3] == pytest.approx(0.0)
    assert psi[4] == pytest.approx(0.0)  # not connected to Home: carries nothing
    assert psi[1] > psi[2] > 0


def test_difference_potentials_of_a_connected_line_and_of_nobody():
    cfg = paper_preset("4x4", 6)
    # a straight line on the diagonal, 0.9 m apart: Home - 0 - ... - 5 - Sink connected
    t = np.linspace(-2 + 0.6, 2 - 0.6, 6)
    xy = [(float(v), float(v)) for v in t]
    psi = _psi(cfg, xy)
    # every robot is a cut vertex: without robot k Home's component ends at robot k - 1 (or at Home)
    d = [float(np.hypot(2 - v, 2 - v)) for v in t]
    D, R = cfg.home_sink_distance_m, cfg.comm_range_m
    want = [1.0 - (connectivity_progress(d[k - 1], D, R) if k else 0.0) for k in range(6)]
    np.testing.assert_allclose(psi, want)
    far = _psi(cfg, [(1.5, -1.5), (-1.5, 1.5)])  # nobody in range of Home
    np.testing.assert_array_equal(far, [0.0, 0.0])


def test_difference_reward_reaches_the_rewards(tiny_config):
    """reward_difference adds w * (gamma * psi' - psi) per robot and env step to the env's reward."""
    from baselines.ppo.envs import _Envs

    cfg = tiny_config(reward_difference=3.0, action_repeat=1, num_envs=1, scenarios=("2x5:4",), max_cycles=400)
    plain = _Envs(dataclasses.replace(cfg, reward_difference=0.0))
    shaped = _Envs(cfg)
    plain.reset(), shaped.reset()
    g = shaped.groups[0]
    act = np.tile(np.array([1.0, 0.9], dtype=np.float32), (4, 1))
    moved = 0
    for _ in range(60):
        before = g.difference([0])[0]
        a, b = plain.step(act), shaped.step(act)
        after = g.difference([0])[0]
        want = a["reward"] + np.float32(3.0) * (cfg.gamma * after - before)
        np.testing.assert_allclose(b["reward"], want, rtol=1e-5, atol=1e-6)
        moved += int(np.abs(after - before).max() > 1e-6)
    assert moved > 5


# ------------------------------------------------------------------------------------------ actor inputs
def test_critic_features_of_the_batched_copies_are_critic_features_bit_for_bit():
    """The compiled pass that pools the critic's features of every arena gives what ``critic_features`` gives on
    each arena's ``env.state()``, down to the sign of zero (ties of +0 and -0 in the max, sums of -0 in the mean)."""
    from baselines.ppo.envs import _Scenario
    from swarm_relay_env import SwarmRelayEnv

    cfg = dataclasses.replace(paper_preset("4x4", 6), max_cycles=50)
    sc = _Scenario("4x4:6", cfg, [0, 1, 2], np.arange(18))
    obs = sc.venv.reset_arrays(seed=[5, 6, 7]).observations
    singles = [SwarmRelayEnv(cfg) for _ in range(3)]
    for env, seed in zip(singles, [5, 6, 7]):
        env.reset(seed=seed)
    rng = np.random.default_rng(2)
    for _ in range(12):
        act = rng.uniform(-1, 1, (3, 6, 2))
        obs = sc.venv.step_arrays(act).observations
        for b, env in enumerate(singles):
            env.step({a: act[b, i] for i, a in enumerate(env.agents)})
        crafted = obs.copy()
        crafted[0, :, 0] = -0.0  # every robot -0: max -0, mean +0
        crafted[1, ::2, 1], crafted[1, 1::2, 1] = 0.0, -0.0  # ties of +0 and -0
        for o in (obs, crafted):
            got = sc.cfeat(o)
            for b, env in enumerate(singles):
                state = env.state()
                state[4 * 6:] = o[b].reshape(-1)  # the observation part of the state: these observations
                want = ppo.critic_features(state, 6, o.shape[2], cfg)
                np.testing.assert_array_equal(got[b], want)
                np.testing.assert_array_equal(np.signbit(got[b]), np.signbit(want))


def test_actor_inputs_layout_and_values():
    names = actor_input_names(layout_for("ir+comm").names, ("collided", "prev_action"))
    assert names[-3:] == ("collided", "prev_left", "prev_right") and len(names) == 20
    obs = np.arange(6, dtype=np.float32).reshape(2, 3)
    x = actor_inputs(obs, np.array([True, False]), np.array([[0.5, -1.0], [0.0, 0.25]], np.float32),
                     ("prev_action", "collided"))
    np.testing.assert_array_equal(x, [[0, 1, 2, 0.5, -1.0, 1], [3, 4, 5, 0.0, 0.25, 0]])
    assert actor_inputs(obs, None, None, ()) is obs
    with pytest.raises(ValueError, match="actor input 'compass' is unknown"):
        actor_input_names((), ("compass",))
    with pytest.raises(ValueError, match="actor_inputs"):
        ppo.PPOConfig(actor_inputs=("collided", "collided"))
    assert set(ACTOR_EXTRA_INPUTS) == {"collided", "prev_action"}


def test_training_envs_feed_the_bump_flag_and_the_previous_decision(tiny_config):
    from baselines.ppo.envs import _Envs

    cfg = tiny_config(actor_inputs=("collided", "prev_action"), action_repeat=2, num_envs=2)
    envs = _Envs(cfg)
    obs, _ = envs.reset()
    assert obs.shape == (7, 20) and not obs[:, 18:].any()
    rng = np.random.default_rng(1)
    for _ in range(30):
        act = rng.uniform(-1.5, 1.5, (7, 2)).astype(np.float32)
        res = envs.step(act)
        live = ~res["ended"]
        np.testing.assert_array_equal(res["obs"][live, 18:], np.clip(act, -1, 1)[live])
        assert not res["obs"][res["ended"], 18:].any()  # a new episode starts with no previous decision
        assert set(np.unique(res["obs"][:, 17])) <= {0.0, 1.0}


def test_fidelity_modes_are_the_protocols():
    from swarm_relay.sweep import FIDELITY_MODES

    for name, overrides in TRAIN_FIDELITY.items():
        assert FIDELITY_MODES[name] == overrides, name
    cfg = ppo.PPOConfig(fidelity="paper")
    from baselines.ppo.envs import _env_config

    c = _env_config("4x4:10", cfg)
    assert (c.physics, c.wall_contact, c.routing) == ("kinematic", "reference-overlap", "sequential")
    with pytest.raises(ValueError, match="fidelity 'fast' is unknown"):
        ppo.PPOConfig(fidelity="fast")


# ------------------------------------------------------------------------------------------ training, files
@pytest.fixture(scope="module")
def recipe_run(tmp_path_factory):
    cfg = ppo.PPOConfig(seed=2, total_steps=96, num_envs=2, scenarios=("2x5:4", "4x4:3"), max_cycles=40, num_steps=16,
                        action_repeat=1, actor_hidden=(16,), critic_hidden=(16,), fidelity="paper",
                        actor_inputs=("collided", "prev_action"), reward_difference=5.0, eval_interval=1,
                        eval_scenarios=("2x5:4",), eval_max_cycles=60, eval_first_seed=1000,
                        eval_deterministic=False, bc_teacher="wall-chain", bc_steps=400, bc_epochs=10, bc_coef=0.5,
                        out_dir=str(tmp_path_factory.mktemp("recipe")))
    return cfg, ppo.train(cfg)


def test_cloning_brings_the_actor_to_the_teacher(recipe_run, tmp_path):
    """The clone is much closer to the teacher's rule than a fresh actor (one PPO update at a negligible learning
    rate after the cloning, so the weights are the clone's)."""
    from baselines.ppo.envs import _Envs
    from baselines.wall_chain import wall_chain_actions

    cfg, result = recipe_run
    assert result.evaluations[0]["update"] == 0 and result.evaluations[0]["global_step"] == 400
    base = dataclasses.replace(cfg, total_steps=1, eval_interval=0, bc_coef=0.0, learning_rate=1e-12,
                               actor_hidden=(32, 32))
    clone = ppo.train(dataclasses.replace(base, bc_steps=3000, bc_epochs=40, out_dir=str(tmp_path / "clone")))
    fresh = ppo.train(dataclasses.replace(base, bc_steps=0, bc_teacher=None, out_dir=str(tmp_path / "fresh")))
    envs = _Envs(dataclasses.replace(cfg, seed=9))
    x, _ = envs.reset()
    xs = []
    for _ in range(40):
        x = envs.step(np.tile(np.float32([1.0, 0.8]), (7, 1)))["obs"]
        xs.append(x)
    x = np.concatenate(xs)
    want = wall_chain_actions(x[:, :17], x[:, 17] > 0.5)

    def err(path):
        return float(np.mean((ppo.PPOController(path, deterministic=True)._np.mean(x) - want) ** 2))

    assert err(clone.checkpoint) < 0.5 * err(fresh.checkpoint)


def test_best_policy_is_kept_by_the_periodic_evaluation(recipe_run):
    _, result = recipe_run
    assert result.best_checkpoint is not None and result.best_checkpoint.name == "best.pt"
    scores = [ppo.eval_score([r]) for r in result.evaluations]
    best = ppo.load_checkpoint(result.best_checkpoint)
    assert best["eval_score"] == min(scores)
    # the first evaluation with the best score (evaluation 0 is the clone's, before PPO; then one per update)
    assert best["update"] == result.evaluations[scores.index(min(scores))]["update"]
    assert best["arch"]["actor_inputs"] == ["collided", "prev_action"]


def test_recipe_policy_round_trips_and_acts_the_same_in_both_loops(recipe_run, tmp_path):
    _, result = recipe_run
    exported = ppo.export_policy(result.best_checkpoint, tmp_path / "p.pt")
    ctrl = ppo.PPOController(exported)
    assert ctrl.deterministic is False  # what the training evaluated with
    assert ctrl.input_names[-3:] == ("collided", "prev_left", "prev_right")
    env_cfg = dataclasses.replace(paper_preset("2x5", 6), physics="kinematic", max_cycles=120)
    for det in (True, False):
        fast, slow = ppo.PPOController(exported, deterministic=det), ppo.PPOController(exported, deterministic=det)
        slow.supports_arrays = False
        a, b = run_episode(fast, env_cfg, 4).to_dict(), run_episode(slow, env_cfg, 4).to_dict()
        a.pop("wall_time_s"), b.pop("wall_time_s")
        assert a == b and a["distance_m"] > 0
    again = run_episode(ppo.PPOController(exported), env_cfg, 4)
    assert again.distance_m == run_episode(ppo.PPOController(exported), env_cfg, 4).distance_m


def test_numpy_forward_pass_equals_the_torch_actor(recipe_run):
    _, result = recipe_run
    ck = ppo.load_checkpoint(result.best_checkpoint)
    actor = ppo.Actor(20, ck["arch"]["actor_hidden"], 0.0, torch.Generator().manual_seed(0))
    actor.load_state_dict(ck["actor"])
    ctrl = ppo.PPOController(result.best_checkpoint, deterministic=True)
    x = np.random.default_rng(0).uniform(0, 1, (20, 20)).astype(np.float32)
    got = ctrl._policy(x[:, :17], x[:, 17] > 0.5, x[:, 18:])
    x2 = x.copy()
    x2[:, 17] = x[:, 17] > 0.5
    with torch.no_grad():
        want = actor(torch.from_numpy(x2)).clamp(-1, 1).numpy()
    np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-6)


def test_bad_actor_inputs_in_a_file_are_refused(recipe_run, tmp_path):
    _, result = recipe_run
    ck = torch.load(result.best_checkpoint, weights_only=True)
    ck["arch"]["actor_inputs"] = ["gps"]
    bad = tmp_path / "bad.pt"
    torch.save(ck, bad)
    with pytest.raises(ppo.CheckpointError, match="actor_inputs=\\['gps'\\] must be a list of distinct names"):
        ppo.load_checkpoint(bad)
    ck["arch"]["actor_inputs"] = []  # the weights have 20 inputs, the architecture now says 17
    torch.save(ck, bad)
    with pytest.raises(ppo.CheckpointError, match="wrong architecture"):
        ppo.PPOController(bad)
