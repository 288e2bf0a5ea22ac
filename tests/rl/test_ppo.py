"""baselines.ppo: training runs, is seeded, resumes, and rejects bad checkpoints with clear errors."""

from __future__ import annotations

import csv
import dataclasses
import shutil
import subprocess
import sys

import numpy as np
import pytest

torch = pytest.importorskip("torch", reason="the rl extra (torch) is not installed")

from baselines import ppo
from baselines.evaluate import run_episode
from swarm_relay_env import RelayConfig, paper_preset
from swarm_relay_env.observations import layout_for


def _curve(result):
    return [{k: v for k, v in row.items() if k not in ppo.TIMING_FIELDS} for row in result.curve]


def _rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def _same(a, b):
    """Rows equal, NaN == NaN."""
    assert len(a) == len(b)
    for ra, rb in zip(a, b):
        assert ra.keys() == rb.keys()
        for k in ra:
            va, vb = ra[k], rb[k]
            assert va == vb or (isinstance(va, float) and np.isnan(va) and np.isnan(vb)), (k, va, vb)


# ------------------------------------------------------------------------------------------------ config
@pytest.mark.parametrize(("field", "value", "match"), [
    ("scenarios", ("3x3:5",), "arena:robots"),
    ("scenarios", ("4x4",), "arena:robots"),
    ("num_envs", 0, "num_envs"),
    ("gamma", 1.5, "gamma"),
    ("actor_hidden", (), "actor_hidden"),
    ("total_steps", 0, "total_steps"),
    ("observation_mode", "pixels", "observation_mode"),
])
def test_config_rejects_bad_values(tiny_config, field, value, match):
    with pytest.raises(ValueError, match=match):
        tiny_config(**{field: value})


def test_config_round_trips_through_dict(tiny_config):
    cfg = tiny_config()
    assert ppo.PPOConfig.from_dict(cfg.to_dict()) == cfg
    with pytest.raises(ValueError, match="unknown PPOConfig field"):
        ppo.PPOConfig.from_dict({"learning_rat": 1e-3})


# ------------------------------------------------------------------------------------------------ training
def test_train_writes_logs_and_checkpoints(tiny_config, tmp_path):
    cfg = tiny_config()
    rows, evals = [], []
    result = ppo.train(cfg, on_update=rows.append, on_eval=evals.append)
    assert result.stopped_by == "steps" and result.updates == cfg.num_updates == 4
    assert result.global_step == 4 * 16 * 2
    assert rows == result.curve and len(rows) == 4
    assert result.curve[-1]["robot_steps"] == 4 * 16 * 7
    assert {r["update"] for r in result.evaluations} == {2, 4} and len(evals) == 2
    assert result.evaluations[0]["median_time"] <= 30
    out = tmp_path / "run"
    assert [int(r["update"]) for r in _rows(out / "progress.csv")] == [1, 2, 3, 4]
    assert len(_rows(out / "eval.csv")) == 2
    ck = ppo.load_checkpoint(result.checkpoint, require_training_state=True)
    # 64 steps per copy with 40-step episodes: each copy is in its second episode.
    assert ck["global_step"] == 128 and ck["update"] == 4 and ck["env_episodes"] == [2, 2]
    assert ck["obs_layout"]["names"] == list(layout_for("ir+comm").names)
    assert (out / "checkpoint.pt").is_file()
    # The trained file drives the env through the one evaluation path.
    r = run_episode(ppo.PPOController(result.checkpoint), RelayConfig(arena_width_m=2.0, arena_height_m=5.0,
                                                                       n_robots=4, max_cycles=20), seed=2)
    assert r.controller == "ppo" and r.steps == 20


def test_one_seed_reproduces_the_curve(tiny_config, tmp_path):
    a = ppo.train(tiny_config(out_dir=str(tmp_path / "a")))
    b = ppo.train(tiny_config(out_dir=str(tmp_path / "b")))
    _same(_curve(a), _curve(b))
    wa = ppo.load_checkpoint(a.checkpoint)["actor"]
    wb = ppo.load_checkpoint(b.checkpoint)["actor"]
    assert all(torch.equal(wa[k], wb[k]) for k in wa)
    c = ppo.train(tiny_config(seed=4, out_dir=str(tmp_path / "c")))
    assert _curve(c) != _curve(a)


def test_curves_equal_those_of_the_subprocess_vector_env(tmp_path):
    """Training on the batched env gives, bit for bit, the curves and weights the earlier sub-process vector env
    (one SwarmRelayEnv per copy, ``VecRelay`` of commit 86c0dae) recorded for the same configs: one with
    action_repeat 1, one with two copies of a scenario in one batched env (arenas 0 and 2), action repeat,
    truncation bootstraps and the per-robot shaping."""
    import hashlib
    import json
    from pathlib import Path

    golden = json.loads((Path(__file__).parent / "data" / "ppo_vecrelay_curves.json").read_text())
    for name, rec in golden.items():
        kw = {k: tuple(v) if isinstance(v, list) else v for k, v in rec["config"].items()}
        # the recorded configs predate the learned arm's recipe: its changed defaults at their old values
        result = ppo.train(ppo.PPOConfig(**{**ppo.LEGACY_RECIPE, **kw}, out_dir=str(tmp_path / name)))
        _same(_curve(result), rec["curve"])
        ck = ppo.load_checkpoint(result.checkpoint, require_training_state=True)
        digest = hashlib.sha256(b"".join(ck["actor"][k].numpy().tobytes() for k in sorted(ck["actor"])))
        assert digest.hexdigest() == rec["actor_sha256"], name
        assert ck["env_episodes"] == rec["env_episodes"]


def test_no_global_rng_is_touched(tiny_config):
    torch_state = torch.random.get_rng_state()
    np_state = np.random.get_state()[1].copy()
    result = ppo.train(tiny_config(total_steps=32, eval_interval=0))
    ctrl = ppo.PPOController(result.checkpoint, deterministic=False)
    run_episode(ctrl, RelayConfig(n_robots=3, max_cycles=10), seed=5)
    assert torch.equal(torch.random.get_rng_state(), torch_state)
    assert np.array_equal(np.random.get_state()[1], np_state)


def test_time_budget_stops_and_checkpoints(tiny_config):
    result = ppo.train(tiny_config(total_steps=10_000, time_budget_s=1e-6, eval_interval=0))
    assert result.stopped_by == "time" and result.updates == 0
    assert ppo.load_checkpoint(result.checkpoint)["update"] == 0


# ------------------------------------------------------------------------------------------------ resume
def test_interrupted_run_resumes_without_losing_progress(tiny_config, tmp_path):
    """Ctrl-C after update 3 writes that update's checkpoint; resuming runs updates 4..6 and keeps the log."""
    cfg = tiny_config(total_steps=192, eval_interval=0, checkpoint_interval=100)

    def interrupt(row):
        if row["update"] == 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        ppo.train(cfg, on_update=interrupt)
    ck_path = tmp_path / "update3.pt"
    shutil.copy(tmp_path / "run" / "checkpoint.pt", ck_path)  # the resumed run overwrites run/checkpoint.pt
    ck = ppo.load_checkpoint(ck_path, require_training_state=True)
    assert ck["update"] == 3 and ck["global_step"] == 96

    resumed = ppo.train(tiny_config(total_steps=192, eval_interval=0, checkpoint_interval=100,
                                    resume=str(ck_path)))
    assert [r["update"] for r in resumed.curve] == [4, 5, 6] and resumed.global_step == 192
    assert [int(r["update"]) for r in _rows(tmp_path / "run" / "progress.csv")] == [1, 2, 3, 4, 5, 6]
    # Resuming is itself reproducible: the same checkpoint continues the same way.
    again = ppo.train(tiny_config(total_steps=192, eval_interval=0, out_dir=str(tmp_path / "again"),
                                  resume=str(ck_path)))
    _same(_curve(resumed), _curve(again))
    # Optimiser state came back: Adam's step count continued from the checkpoint's.
    final = ppo.load_checkpoint(resumed.checkpoint, require_training_state=True)
    steps = [s["step"] for s in final["optimizer"]["state"].values()]
    assert all(float(s) == 6 * cfg.update_epochs * cfg.num_minibatches for s in steps)


def test_resume_with_a_different_architecture_is_rejected(tiny_config, tmp_path):
    first = ppo.train(tiny_config(total_steps=32, eval_interval=0))
    with pytest.raises(ppo.CheckpointError, match="different architecture.*actor_hidden"):
        ppo.train(tiny_config(total_steps=64, actor_hidden=(8,), resume=str(first.checkpoint),
                              out_dir=str(tmp_path / "b")))


def test_policy_export_cannot_be_resumed_but_can_act(tiny_config, tmp_path):
    first = ppo.train(tiny_config(total_steps=32, eval_interval=0))
    exported = ppo.export_policy(first.checkpoint, tmp_path / "policy.pt", note="test")
    assert exported.stat().st_size < first.checkpoint.stat().st_size
    with pytest.raises(ppo.CheckpointError, match="cannot be resumed"):
        ppo.train(tiny_config(total_steps=64, resume=str(exported), out_dir=str(tmp_path / "b")))
    ppo.PPOController(exported).reset(["thymio_0"], 0, RelayConfig(n_robots=1))


# ------------------------------------------------------------------------------------------------ bad files
@pytest.fixture(scope="module")
def good_checkpoint(tmp_path_factory):
    cfg = ppo.PPOConfig(**{**ppo.LEGACY_RECIPE, "eval_interval": 0, "total_steps": 32}, seed=0, num_envs=1,
                        scenarios=("2x5:2",), max_cycles=20, num_steps=16, action_repeat=2, actor_hidden=(8,),
                        critic_hidden=(8,), out_dir=str(tmp_path_factory.mktemp("good")))
    return ppo.train(cfg).checkpoint


def test_truncated_checkpoint(good_checkpoint, tmp_path):
    data = good_checkpoint.read_bytes()
    bad = tmp_path / "truncated.pt"
    bad.write_bytes(data[: len(data) // 2])
    with pytest.raises(ppo.CheckpointError, match="not a readable PPO checkpoint.*truncated or corrupt"):
        ppo.PPOController(bad)
    garbage = tmp_path / "garbage.pt"
    garbage.write_bytes(b"\x00not a checkpoint" * 10)
    with pytest.raises(ValueError, match="truncated or corrupt"):
        ppo.load_checkpoint(garbage)


def test_missing_checkpoint(tmp_path):
    with pytest.raises(FileNotFoundError, match="does not exist"):
        ppo.PPOController(tmp_path / "nope.pt")


def test_wrong_format_and_version(good_checkpoint, tmp_path):
    other = tmp_path / "other.pt"
    torch.save({"model": torch.zeros(3)}, other)
    with pytest.raises(ppo.CheckpointError, match="not a swarm-relay PPO checkpoint"):
        ppo.load_checkpoint(other)
    ck = torch.load(good_checkpoint, weights_only=True)
    ck["version"] = ppo.FORMAT_VERSION + 1
    newer = tmp_path / "newer.pt"
    torch.save(ck, newer)
    with pytest.raises(ppo.CheckpointError, match="checkpoint version"):
        ppo.load_checkpoint(newer)


def test_wrong_architecture(good_checkpoint, tmp_path):
    ck = torch.load(good_checkpoint, weights_only=True)
    ck["arch"]["actor_hidden"] = [16]  # says 16 hidden units, the weights have 8
    bad = tmp_path / "arch.pt"
    torch.save(ck, bad)
    with pytest.raises(ppo.CheckpointError, match="wrong architecture"):
        ppo.PPOController(bad)
    ck = torch.load(good_checkpoint, weights_only=True)
    del ck["actor"]["mean.0.weight"]
    torch.save(ck, bad)
    with pytest.raises(ppo.CheckpointError, match="do not match the architecture.*missing"):
        ppo.PPOController(bad)


def _crafted(good_checkpoint, tmp_path, edit, name="crafted.pt"):
    ck = torch.load(good_checkpoint, weights_only=True)
    edit(ck)
    path = tmp_path / name
    torch.save(ck, path)
    return path


def test_crafted_architecture_is_refused_before_anything_is_allocated(good_checkpoint, tmp_path):
    """actor_hidden=[200000, 200000] in a small file made the loader try to allocate 160 GB (hardening #6): the
    architecture is bounded and checked against the stored tensors before any network is built."""
    def huge(ck):
        ck["arch"]["actor_hidden"] = [200_000, 200_000]
        ck["actor"] = {"mean.0.weight": torch.zeros(1).expand(200_000, 10), "mean.0.bias": torch.zeros(200_000)}

    bad = _crafted(good_checkpoint, tmp_path, huge)
    assert bad.stat().st_size < 2_000_000
    with pytest.raises(ppo.CheckpointError, match=r"actor_hidden=\[200000, 200000\] must be a list of at most"):
        ppo.load_checkpoint(bad)
    with pytest.raises(ppo.CheckpointError, match="actor_hidden"):
        ppo.PPOController(bad)

    def wide(ck):  # within each bound, too many parameters in all
        ck["arch"]["actor_hidden"] = [4096, 4096, 4096]

    with pytest.raises(ppo.CheckpointError, match="parameters, more than the"):
        ppo.load_checkpoint(_crafted(good_checkpoint, tmp_path, wide))

    def consistent_lie(ck):  # the architecture says 16 units, the stored weights have 8: found before building
        ck["arch"]["actor_hidden"] = [16]

    with pytest.raises(ppo.CheckpointError, match=r"actor weight 'mean.0.weight' has shape \(8, \d+\).*\(16,"):
        ppo.load_checkpoint(_crafted(good_checkpoint, tmp_path, consistent_lie))


@pytest.mark.parametrize(("edit", "match"), [
    (lambda ck: ck.__setitem__("obs_layout", ["a", "b"]), "observation layout must be a dict"),
    (lambda ck: ck["obs_layout"].__setitem__("names", 7), "observation layout must be a dict"),
    (lambda ck: ck["arch"].__setitem__("obs_dim", "17"), r"obs_dim='17' must be an integer"),
    (lambda ck: ck["arch"].__setitem__("actor_hidden", "8"), "actor_hidden='8' must be a list"),
    (lambda ck: ck["arch"].__setitem__("critic_hidden", [0]), r"critic_hidden=\[0\] must be a list"),
    (lambda ck: ck.__setitem__("actor", [1, 2]), "the actor weights are not a state dict"),
    (lambda ck: ck["actor"].__setitem__("log_std", 0.5), "'log_std' must be a floating-point tensor, got float"),
    (lambda ck: ck["actor"].__setitem__("log_std", torch.zeros(2, dtype=torch.int64)), "torch.int64"),
    (lambda ck: ck["actor"].__setitem__(3, torch.zeros(2)), "unexpected \\[3\\]"),
    (lambda ck: ck["actor"]["mean.0.weight"].__setitem__((0, 0), float("nan")), "NaN or infinite"),
    (lambda ck: ck["actor"]["log_std"].fill_(float("inf")), "'log_std' holds NaN or infinite"),
    (lambda ck: ck["critic"]["v.0.bias"].__setitem__(0, float("nan")), "critic weight 'v.0.bias' holds NaN"),
])
def test_malformed_checkpoints_that_load_give_a_checkpoint_error(good_checkpoint, tmp_path, edit, match):
    """Files torch.load accepts (weights_only) but whose contents are wrong used to give AttributeError or
    RuntimeError, or loaded NaN weights that failed mid-episode (hardening #6)."""
    bad = _crafted(good_checkpoint, tmp_path, edit)
    with pytest.raises(ppo.CheckpointError, match=match):
        ppo.load_checkpoint(bad)
    with pytest.raises(ppo.CheckpointError, match=match):
        ppo.PPOController(bad)


@pytest.mark.parametrize(("edit", "match"), [
    (lambda ck: ck.__setitem__("torch_rng", [1, 2, 3]), "torch_rng must be a generator state"),
    (lambda ck: ck.__setitem__("update", -1), "update must be an integer >= 0"),
    (lambda ck: ck.__setitem__("global_step", "many"), "global_step must be an integer"),
    (lambda ck: ck.__setitem__("optimizer", None), "optimizer and config entries must be dicts"),
])
def test_malformed_training_state_is_refused_on_resume(good_checkpoint, tmp_path, edit, match):
    bad = _crafted(good_checkpoint, tmp_path, edit)
    ppo.load_checkpoint(bad)  # fine as a policy
    with pytest.raises(ppo.CheckpointError, match=match):
        ppo.load_checkpoint(bad, require_training_state=True)

def test_wrong_observation_layout(good_checkpoint, tmp_path):
    ctrl = ppo.PPOController(good_checkpoint)
    ir_only = RelayConfig(n_robots=2, observation_mode="ir")
    with pytest.raises(ppo.CheckpointError, match="different observation layout.*observation_mode"):
        run_episode(ctrl, ir_only, seed=0)
    ck = torch.load(good_checkpoint, weights_only=True)
    ck["obs_layout"]["names"][3] = "compass"
    bad = tmp_path / "layout.pt"
    torch.save(ck, bad)
    with pytest.raises(ppo.CheckpointError, match="column 3: trained 'compass'"):
        ppo.PPOController(bad).reset(["thymio_0"], 0, RelayConfig(n_robots=1))
    with pytest.raises(ppo.CheckpointError, match="observation layout"):
        ppo.load_checkpoint(bad, expect_obs_names=layout_for("ir+comm").names)


# ------------------------------------------------------------------------------------------------ controller
def test_shipped_policy_runs_by_name():
    from baselines import make_controller

    assert ppo.DEFAULT_POLICY.is_file(), "baselines/data/ppo_policy.pt must ship with the package"
    assert ppo.DEFAULT_POLICY.stat().st_size < 1_000_000
    ctrl = make_controller("ppo")
    cfg = paper_preset("2x5", 10)
    small = RelayConfig(arena_width_m=cfg.arena_width_m, arena_height_m=cfg.arena_height_m, n_robots=10,
                        max_cycles=60)
    a = run_episode(ctrl, small, seed=2)
    b = run_episode(make_controller("ppo", checkpoint=str(ppo.DEFAULT_POLICY)), small, seed=2)
    assert a.steps == b.steps == 60 and a.distance_m == b.distance_m > 0
    assert a.extra["deterministic"] is True


def test_stochastic_controller_is_seeded_by_the_episode():
    small = RelayConfig(n_robots=5, max_cycles=40)
    runs = [run_episode(ppo.PPOController(deterministic=False), small, seed=s) for s in (7, 7, 8)]
    assert runs[0].distance_m == runs[1].distance_m != runs[2].distance_m


def test_env_and_other_controllers_never_import_torch():
    code = ("import sys; import swarm_relay_env, baselines.base, baselines.evaluate, baselines.controllers; "
            "from baselines import make_controller, controller_names; controller_names(); "
            "make_controller('random-walk'); assert 'torch' not in sys.modules, 'torch imported'")
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)


def test_missing_torch_names_the_extra():
    code = ("import sys; sys.modules['torch'] = None\n"
            "try:\n    import baselines.ppo\nexcept ImportError as e:\n    print(e)\n")
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True, timeout=120)
    assert 'pip install "swarm-relay[rl]"' in out.stdout


def test_shaping_discount_reaches_the_env_config():
    from baselines.ppo import PPOConfig
    from baselines.ppo.envs import _env_config

    assert _env_config("2x5:4", PPOConfig()).reward_shaping_gamma == PPOConfig().gamma  # invariant shaping
    assert _env_config("2x5:4", PPOConfig(reward_shaping_gamma=1.0)).reward_shaping_gamma == 1.0
    assert _env_config("2x5:4", PPOConfig(reward_shaping_gamma=None, gamma=0.99)).reward_shaping_gamma == 0.99
    assert _env_config("4x4:3", PPOConfig(reward_shaping_gamma=0.5)).reward_shaping_gamma == 0.5
    with pytest.raises(ValueError, match="reward_shaping_gamma"):
        PPOConfig(reward_shaping_gamma=1.5)


def test_individual_reward_adds_each_robots_own_progress(tiny_config):
    """reward_individual: robot i's reward gains w * (phi_i' - phi_i), phi_i = its reach toward Sink while it is
    connected to Home (0 otherwise); checked against a recomputation from poses and the network."""
    from baselines.ppo.envs import _Envs

    cfg = tiny_config(reward_individual=5.0, action_repeat=1, num_envs=1, scenarios=("2x5:4",))
    plain = _Envs(dataclasses.replace(cfg, reward_individual=0.0))
    shaped = _Envs(cfg)
    plain.reset(), shaped.reset()
    venv = shaped.groups[0].venv
    c = venv.config
    sink, span = np.asarray(c.sink_xy), np.hypot(*(np.asarray(c.sink_xy) - c.home_xy)) - c.comm_range_m

    def phi():
        d = np.hypot(*(venv.poses[0, :, :2] - sink).T)
        return venv.network(0).home_component * np.clip(1 - (d - c.comm_range_m) / span, 0, 1)

    act = np.tile(np.array([1.0, 0.8], dtype=np.float32), (4, 1))
    changed = 0
    for _ in range(35):  # within one episode (max_cycles 40: the copy resets itself at the end)
        before = phi()
        a, b = plain.step(act), shaped.step(act)
        after = phi()
        np.testing.assert_allclose(b["reward"], a["reward"] + np.float32(5.0) * (after - before), rtol=1e-5, atol=1e-6)
        changed += int(np.abs(after - before).max() > 1e-6)
    assert changed > 10  # the term really moved


class _OneCopy:
    """The test oracle: one env copy as the earlier sub-process vector env stepped it (a SwarmRelayEnv and the
    dict API; episode k seeded with SeedSequence([seed, copy, k]); a decision held for `repeat` steps, cut short
    when the episode ends, which resets the copy)."""

    def __init__(self, env_config, seed, index, repeat, gamma):
        from swarm_relay_env import SwarmRelayEnv

        self.env, self.seed, self.index, self.repeat, self.gamma = SwarmRelayEnv(env_config), seed, index, repeat, gamma
        self.agents, self.episodes, self.ret = list(self.env.possible_agents), 0, 0.0

    def _cfeat(self):
        return ppo.critic_features(self.env.state(), len(self.agents), self.env.layout.size, self.env.config)

    def reset(self):
        obs, _ = self.env.reset(seed=int(np.random.SeedSequence([self.seed, self.index, self.episodes])
                                         .generate_state(1)[0]))
        self.episodes += 1
        self.ret = 0.0
        return np.stack([obs[a] for a in self.agents]), self._cfeat()

    def step(self, actions):
        r = np.zeros(len(self.agents))
        for i in range(self.repeat):
            obs, rew, term, trunc, _ = self.env.step(dict(zip(self.agents, actions)))
            ri = np.array([rew[a] for a in self.agents])
            r += self.gamma**i * ri
            self.ret += float(ri.mean())
            if term[self.agents[0]] or trunc[self.agents[0]]:
                break
        out = {"reward": r.astype(np.float32), "term": term[self.agents[0]], "trunc": trunc[self.agents[0]],
               "return": self.ret, "first": self.env.metrics["first_connection_step"]}
        out["final_cfeat"] = self._cfeat()
        if out["term"] or out["trunc"]:
            out["obs"], out["cfeat"] = self.reset()
        else:
            out["obs"], out["cfeat"] = np.stack([obs[a] for a in self.agents]), self._cfeat()
        return out


def test_batched_copies_step_as_single_envs(tiny_config, monkeypatch):
    """_Envs (the copies of a scenario as arenas of one batched env) against single envs stepped one by one:
    observations, critic features, decision rewards, episode ends inside a held decision (terminations: a radio
    range that connects within a few steps), truncations, episode records and resets, bit for bit."""
    from baselines.ppo import envs as ppo_envs

    orig = ppo_envs._env_config

    def env_config(spec, cfg):  # a long radio range: Home and Sink connect after some steps
        return dataclasses.replace(orig(spec, cfg), comm_range_m=3.85 if spec.startswith("2x5") else 4.2)

    monkeypatch.setattr(ppo_envs, "_env_config", env_config)
    cfg = tiny_config(num_envs=5, scenarios=("2x5:6", "4x4:3"), action_repeat=3, max_cycles=30, seed=11)
    envs = ppo_envs._Envs(cfg)
    specs = [cfg.scenarios[i % 2] for i in range(5)]
    ref = [_OneCopy(env_config(s, cfg), cfg.seed, i, 3, cfg.gamma) for i, s in enumerate(specs)]
    o = envs.offsets
    obs, cfeat = envs.reset()
    first = [r.reset() for r in ref]
    np.testing.assert_array_equal(obs, np.concatenate([f[0] for f in first]))
    np.testing.assert_array_equal(cfeat, np.concatenate([f[1] for f in first]))
    rng = np.random.default_rng(0)
    ends = {"term": 0, "trunc": 0, "mid_decision": 0}
    for _ in range(60):
        act = rng.uniform(-0.3, 1.2, (envs.num_robots, 2)).astype(np.float32)  # mostly forward, some clipped
        res = envs.step(act)
        outs = [r.step(act[o[i]:o[i + 1]]) for i, r in enumerate(ref)]
        np.testing.assert_array_equal(res["obs"], np.concatenate([x["obs"] for x in outs]))
        np.testing.assert_array_equal(res["cfeat"], np.concatenate([x["cfeat"] for x in outs]))
        np.testing.assert_array_equal(res["reward"], np.concatenate([x["reward"] for x in outs]))
        done = [i for i, x in enumerate(outs) if x["term"] or x["trunc"]]
        assert res["ended"].tolist() == np.repeat([i in done for i in range(5)], envs.robots).tolist()
        assert [e["scenario"] for e in res["episodes"]] == [specs[i] for i in done]
        for e, i in zip(res["episodes"], done):
            x = outs[i]
            assert e["connected"] == (x["first"] is not None) and e["return"] == x["return"]
            assert e["time"] == (x["first"] if x["first"] is not None else 30)
            ends["term"] += bool(x["term"])
            ends["trunc"] += bool(x["trunc"] and not x["term"])
            ends["mid_decision"] += bool(x["term"] and x["first"] % 3)
        trunc = [i for i in done if outs[i]["trunc"] and not outs[i]["term"]]
        assert [sl.start for sl, _ in res["truncated"]] == [int(o[i]) for i in trunc]
        for (_, fc), i in zip(res["truncated"], trunc):
            np.testing.assert_array_equal(fc, outs[i]["final_cfeat"])
    assert envs.episodes == [r.episodes for r in ref]
    assert ends["term"] > 3 and ends["trunc"] > 3 and ends["mid_decision"] > 0, ends


@pytest.mark.parametrize("n", [1, 7, 8, 9, 20, 127, 128, 129, 300])
def test_decision_rewards_are_numpys_sums_bit_for_bit(n):
    """envs.decision_rewards (compiled up to 128 robots, numpy above) against numpy's operations: the discounted
    sum of the held steps' rewards and the return advanced by each step's mean, for fewer steps than the buffer
    holds (an episode ended mid-decision), with zeros of both signs."""
    from baselines.ppo.envs import decision_rewards

    rng = np.random.default_rng(n)
    b_, repeat = 3, 4
    disc = np.array([0.995**i for i in range(repeat)])
    for steps in (1, 3, 4):
        rs = rng.normal(0.0, 1.0, (repeat, b_, n)) * rng.choice([1e-3, 1.0, 1e3], (repeat, b_, n))
        rs[:, 0, : n // 2] = 0.0
        rs[:, 1, ::3] = -0.0
        rs[steps:] = np.nan  # (not read)
        start = rng.normal(0.0, 10.0, b_)
        want_r = np.zeros((b_, n))
        want_ret = start.copy()
        for s in range(steps):
            want_r += disc[s] * rs[s]
            want_ret += rs[s].mean(axis=1)
        got_ret = start.copy()
        got_r = decision_rewards(rs, steps, disc, got_ret)
        assert got_r.tobytes() == want_r.tobytes() and got_ret.tobytes() == want_ret.tobytes(), steps


@pytest.mark.parametrize("deterministic", [True, False])
def test_array_loop_equals_dict_loop(deterministic):
    """run_episode drives PPO through env.step_arrays + act_arrays; the dict loop gives the same episode."""
    cfg = dataclasses.replace(paper_preset("2x5", 15), max_cycles=400)
    fast = ppo.PPOController(deterministic=deterministic)
    slow = ppo.PPOController(deterministic=deterministic)
    slow.supports_arrays = False
    a = run_episode(fast, cfg, 3).to_dict()
    b = run_episode(slow, cfg, 3).to_dict()
    a.pop("wall_time_s")
    b.pop("wall_time_s")
    assert a == b and a["distance_m"] > 0
