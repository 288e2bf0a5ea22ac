"""The odNEAT controller: the energy rule and override of docs/task.md §4, the output mapping, the channel,
network files, determinism, and behaviour in 2x5 with 20 robots (exchange, complexification, faster than
random walk)."""

from __future__ import annotations

import copy
import dataclasses
import json
import statistics
from pathlib import Path

import numpy as np
import pytest

from baselines import make_controller
from baselines.evaluate import run_episode
from baselines.odneat_controller import N_INPUTS, OdneatController
from odneat import REFERENCE, GenomeMessage, OdneatConfig, load_genome
from swarm_relay_env import make_config

AGENTS = ["thymio_0", "thymio_1", "thymio_2", "thymio_3"]


def _info(*, hold: bool = False, collided: bool = False, inbox: list | None = None) -> dict:
    return {"on_longest_home_route": hold, "in_optimal_range": hold, "collided": collided, "inbox": inbox or []}


def _obs(rng: np.random.Generator, n: int = len(AGENTS), width: int = 17) -> dict[str, np.ndarray]:
    x = rng.random((n, width)).astype(np.float32)
    return {f"thymio_{i}": x[i] for i in range(n)}


def _controller(**kw) -> OdneatController:
    c = OdneatController(**kw)
    c.reset(AGENTS, 7, make_config(arena="2x5", n_robots=len(AGENTS)))
    return c


# ---------------------------------------------------------------------------------------------- construction
def test_registered_and_built_by_name():
    c = make_controller("odneat")
    assert isinstance(c, OdneatController)
    assert c.name == "odneat" and c.uses_channel
    assert c.config == OdneatConfig()


def test_overrides_replace_config_fields_and_typos_raise():
    c = OdneatController(OdneatConfig(pop_max=10), p_crossover=0.25)
    assert c.config.pop_max == 10 and c.config.p_crossover == 0.25
    with pytest.raises(TypeError, match=r"'p_crosover' \(did you mean 'p_crossover'\?\)"):
        OdneatController(p_crosover=0.25)
    with pytest.raises(TypeError, match="config must be an odneat.OdneatConfig, a preset name"):
        OdneatController(config={"pop_max": 10})  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="p_crossover"):
        OdneatController(p_crossover=2.0)
    assert OdneatController("reference", tabu=True).config == dataclasses.replace(REFERENCE, tabu=True)
    with pytest.raises(ValueError, match="config='paper' is unknown"):
        OdneatController("paper")


# ---------------------------------------------------------------------------------------------- energy rule
def test_energy_rule_and_stand_still_override():
    rng = np.random.default_rng(0)
    c = _controller()
    first = c.act(_obs(rng), {a: _info() for a in AGENTS})  # cycle 0: no energy update before the first action
    assert set(first) == set(AGENTS)
    np.testing.assert_array_equal(c.swarm.energies, np.full(4, 0.01))
    infos = {
        "thymio_0": _info(hold=True),                  # on the longest home route, in optimal range
        "thymio_1": _info(collided=True),              # collided in the last step
        "thymio_2": _info(),                           # neither: -0.001
        "thymio_3": _info(hold=True, collided=True),   # the stand-still rule comes first
    }
    acts = c.act(_obs(rng), infos)
    np.testing.assert_allclose(c.swarm.energies, [1.0, 1e-5, 0.009, 1.0])  # 0 is clamped to e_min
    for a in ("thymio_0", "thymio_3"):
        np.testing.assert_array_equal(acts[a], [0.0, 0.0])  # motors forced to stand still
    assert c.summary()["stand_still_robot_steps"] == 2
    # only on the route but not in optimal range: no override, plain decay
    c.act(_obs(rng), {a: {**_info(), "on_longest_home_route": True} for a in AGENTS})
    np.testing.assert_allclose(c.swarm.energies, [0.999, 1e-5, 0.008, 0.999])


def test_actions_are_two_o_minus_one_of_the_network_outputs():
    rng = np.random.default_rng(1)
    c = _controller()
    obs = _obs(rng)
    twin = copy.deepcopy(c.swarm)
    acts = c.act(obs, {a: _info() for a in AGENTS})
    x = np.array([obs[a][:N_INPUTS] for a in AGENTS], dtype=np.float64)
    o = twin.act_all(x)
    for i, a in enumerate(AGENTS):
        assert acts[a].dtype == np.float32 and acts[a].shape == (2,)
        np.testing.assert_allclose(acts[a], 2.0 * o[i] - 1.0, rtol=0, atol=1e-6)


def test_reference_output_mapping_switch():
    rng = np.random.default_rng(2)
    c = _controller(reference_output_mapping=True)
    obs = _obs(rng)
    twin = copy.deepcopy(c.swarm)
    acts = c.act(obs, {a: _info() for a in AGENTS})
    o = twin.act_all(np.array([obs[a][:N_INPUTS] for a in AGENTS], dtype=np.float64))
    expected = np.clip(0.8 * o - 0.6, -0.2, 0.2) / 0.2  # m/s of the reference, as fractions of 0.2 m/s
    np.testing.assert_allclose(np.array([acts[a] for a in AGENTS]), expected, rtol=0, atol=1e-6)


def test_ir_only_observations_work_too():
    rng = np.random.default_rng(3)
    c = _controller()
    acts = c.act(_obs(rng, width=N_INPUTS), {a: _info() for a in AGENTS})
    assert all(np.all(np.abs(v) <= 1.0) for v in acts.values())


def test_agent_mismatch_raises():
    rng = np.random.default_rng(4)
    c = _controller()
    obs = _obs(rng)
    del obs["thymio_2"]
    with pytest.raises(KeyError, match=r"missing \['thymio_2'\]"):
        c.act(obs, {a: _info() for a in AGENTS})


# ---------------------------------------------------------------------------------------------- channel
def test_messages_go_out_every_ten_steps_and_are_received():
    rng = np.random.default_rng(5)
    c = _controller()
    infos = {a: _info() for a in AGENTS}
    sent_at = []
    for step in range(31):
        c.act(_obs(rng), infos)
        out = c.outgoing()
        assert all(isinstance(m, GenomeMessage) for m in out.values())
        if out:
            sent_at.append(step)
        infos = {a: _info() for a in AGENTS}
        for sender, msg in out.items():  # deliver to everyone else, as the env's unlimited channel does
            for a in AGENTS:
                if a != sender:
                    infos[a]["inbox"].append((AGENTS.index(sender), msg))
        infos["thymio_0"]["inbox"].append((9, "not a genome"))  # a foreign packet is ignored
    assert sent_at and all(s % 10 == 0 for s in sent_at)  # act call k ends the learners' k-th cycle
    s = c.summary()
    assert s["broadcasts"] >= len(sent_at)
    assert s["genomes_received"] >= 1
    assert s["foreign_messages_ignored"] == 30  # the last step's inboxes are never read


# ---------------------------------------------------------------------------------------------- episodes
def test_one_seed_gives_the_same_run_twice():
    cfg = make_config(arena="2x5", n_robots=20, max_cycles=1500, terminate_on_connection=False)
    a = run_episode(make_controller("odneat"), cfg, 11)
    b = run_episode(make_controller("odneat"), cfg, 11)
    assert (a.time_to_connectivity, a.distance_m, a.collisions, a.extra) == (
        b.time_to_connectivity, b.distance_m, b.collisions, b.extra)
    c = run_episode(make_controller("odneat"), cfg, 12)
    assert (c.distance_m, c.extra) != (a.distance_m, a.extra)


def test_summary_reports_the_issue_numbers():
    cfg = make_config(arena="2x5", n_robots=5, max_cycles=60)
    res = run_episode(make_controller("odneat"), cfg, 3)
    for key in ("controllers_generated", "hidden_nodes_end", "links_end", "genomes_received", "genomes_accepted"):
        assert isinstance(res.extra[key], int), key
    assert res.extra["controllers_generated"] >= 5
    assert res.extra["links_end"] == 5 * 7 * 2  # inputs fully connected to outputs, nothing evolved yet
    json.dumps(res.extra)  # goes into a results file


def test_save_networks_writes_start_and_end(tmp_path):
    cfg = make_config(arena="2x5", n_robots=3, max_cycles=30)
    res = run_episode(make_controller("odneat", save_networks=str(tmp_path)), cfg, 4)
    for i in range(3):
        for moment in ("start", "end"):
            stem = tmp_path / f"robot_{i:02d}_{moment}"
            assert stem.with_suffix(".dot").read_text().startswith("digraph")
            g = load_genome(stem.with_suffix(".json"))
            assert g.n_inputs == N_INPUTS and g.n_outputs == 2
            assert stem.with_suffix(".png").read_bytes()[:4] == b"\x89PNG"
    index = json.loads((tmp_path / "networks.json").read_text())
    assert [r["robot"] for r in index["end"]] == [0, 1, 2]
    assert res.extra["networks_dir"] == str(tmp_path)


def test_save_networks_without_pictures(tmp_path):
    cfg = make_config(arena="2x5", n_robots=2, max_cycles=5)
    run_episode(OdneatController(save_networks=tmp_path, render_networks=False), cfg, 4)
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "networks.json", "robot_00_end.dot", "robot_00_end.json", "robot_00_start.dot", "robot_00_start.json",
        "robot_01_end.dot", "robot_01_end.json", "robot_01_start.dot", "robot_01_start.json"]


def test_cli_run_save_networks(tmp_path, capsys):
    from swarm_relay.cli import main

    out = tmp_path / "nets"
    rc = main(["run", "--controller", "odneat", "--arena", "2x5", "--robots", "2", "--seed", "3",
               "--set", "max_cycles=20", "--save-networks", str(out), "--json"])
    assert rc == 0
    assert (out / "robot_01_end.json").is_file() and (out / "robot_00_start.dot").is_file()
    line = capsys.readouterr().out.strip().splitlines()[-1]
    assert json.loads(line)["extra"]["controllers_generated"] >= 2


# ---------------------------------------------------------------------------------------------- behaviour
def test_genomes_travel_and_networks_complexify_within_10000_steps():
    """2x5, 20 robots, one full 10,000-step episode (no stop on connection): the paper's task length."""
    cfg = make_config(arena="2x5", n_robots=20, terminate_on_connection=False)
    ctrl = make_controller("odneat")
    res = run_episode(ctrl, cfg, 2)
    s = res.extra
    assert s["genomes_received"] > 1000 and s["genomes_accepted"] > 100
    assert s["controllers_generated"] > 2 * 20  # controllers are replaced and bred
    swarm = ctrl.swarm
    pops = [swarm.population_genomes(i) for i in range(20)]
    # genomes bred by other robots live in (and drive) this robot: genome ids name their breeder
    foreign = [sum(g.genome_id.split(".")[0] != str(i) for g in pop) for i, pop in enumerate(pops)]
    assert min(foreign) > 0
    # complexification: hidden nodes in active networks and in the populations
    assert s["hidden_nodes_max_end"] >= 1 and s["robots_with_hidden_nodes_end"] >= 1
    assert sum(g.n_hidden > 0 for pop in pops for g in pop) >= 20


def test_median_time_beats_random_walk_in_2x5_with_20_robots():
    """The first 8 protocol seeds (runs 0-7, seeds 2-9); reference medians: odNEAT 470, random walk 1014."""
    cfg = make_config(arena="2x5", n_robots=20)
    seeds = range(2, 10)
    od = [run_episode(make_controller("odneat"), cfg, s).time_to_connectivity for s in seeds]
    rw = [run_episode(make_controller("random-walk"), cfg, s).time_to_connectivity for s in seeds]
    assert statistics.median(od) < statistics.median(rw), (od, rw)


@pytest.mark.parametrize(
    ("env_kw", "ctrl_kw"),
    [
        ({"arena": "2x5", "n_robots": 20, "max_cycles": 1200, "terminate_on_connection": False}, {}),
        ({"arena": "4x4", "n_robots": 10, "max_cycles": 800, "broadcast_loss": 0.2, "broadcast_range_m": 1.5},
         {"config": "reference"}),
        ({"arena": "2x5", "n_robots": 10, "max_cycles": 600, "motor_noise_sd": 0.05}, {"p_crossover": 0.5}),
    ],
)
def test_array_loop_gives_the_same_episode_as_the_dict_loop(env_kw, ctrl_kw):
    """run_episode drives odNEAT through env.step_arrays + act_arrays; the per-agent dict loop is the same run."""
    cfg = make_config(**env_kw)
    fast = OdneatController(**ctrl_kw)
    assert fast.supports_arrays
    slow = OdneatController(**ctrl_kw)
    slow.supports_arrays = False  # the instance attribute sends run_episode down the dict loop
    a = run_episode(fast, cfg, 3).to_dict()
    b = run_episode(slow, cfg, 3).to_dict()
    a.pop("wall_time_s")
    b.pop("wall_time_s")
    assert a == b
    assert a["extra"]["genomes_received"] > 0
    np.testing.assert_array_equal(fast.swarm.energies, slow.swarm.energies)


def test_act_arrays_checks_its_inputs():
    c = OdneatController()
    with pytest.raises(RuntimeError, match="reset"):
        c.act_arrays(np.zeros((4, 17), np.float32), np.zeros((8, 4), bool), None)
    c = _controller()
    with pytest.raises(ValueError, match=r"flags of shape \(8, 4\)"):
        c.act_arrays(np.zeros((4, 17), np.float32), np.zeros((6, 4), bool), None)
    with pytest.raises(ValueError, match="one entry per robot"):
        c.act_arrays(np.zeros((4, 17), np.float32), np.zeros((8, 4), bool), [[]])
    out = c.act_arrays(np.zeros((4, 17), np.float32), np.zeros((8, 4), bool), None)
    assert out.shape == (4, 2) and out.dtype == np.float32



@pytest.mark.parametrize(
    ("obs", "flags", "exc", "match"),
    [
        (np.zeros((4, 5), np.float32), np.zeros((8, 4), bool), ValueError, r"at least 7 columns.*got shape \(4, 5\)"),
        (np.zeros((4, 0), np.float32), np.zeros((8, 4), bool), ValueError, "at least 7 columns"),
        (np.zeros(4, np.float32), np.zeros((8, 4), bool), ValueError, r"shape \(4, obs_dim\)"),
        (np.zeros((4, 17, 1), np.float32), np.zeros((8, 4), bool), ValueError, r"shape \(4, obs_dim\)"),
        (np.zeros((4, 17), np.float16), np.zeros((8, 4), bool), TypeError, "observations must be float32"),
        (np.zeros((4, 17), np.int64), np.zeros((8, 4), bool), TypeError, "observations must be float32"),
        (np.zeros((4, 17), np.float32), np.zeros((8, 4), np.int8), TypeError, "flags must be bool"),
        ([[0.0] * 17] * 4, np.zeros((8, 4), bool), TypeError, "numpy arrays"),
    ],
)
def test_act_arrays_refuses_arrays_the_compiled_step_cannot_read(obs, flags, exc, match):
    """Fewer than 7 observation columns used to be read past the array's end without an error (hardening #2)."""
    c = _controller()
    with pytest.raises(exc, match=match):
        c.act_arrays(obs, flags, None)
    for quiet in (True, False):  # both paths: the fused quiet step and the prepare + cycle path
        c = _controller()
        c.act_arrays(np.zeros((4, 17), np.float32), np.zeros((8, 4), bool), None)
        with pytest.raises(exc, match=match):
            c.act_arrays(obs, flags, None if quiet else [[] for _ in range(4)])

#: episodes recorded while odNEAT had two implementations (object-based and compiled), which gave them bit for bit:
#: the result and the network index of a 1,500-step 2x5 episode with 20 robots, seed 4, per preset
RECORDED = Path(__file__).with_name("data") / "odneat_episodes_recorded.json"


@pytest.mark.parametrize("preset", ["default", "reference"])
def test_episodes_match_the_ones_recorded_before_the_implementations_were_merged(tmp_path, preset):
    cfg = make_config(arena="2x5", n_robots=20, max_cycles=1500, terminate_on_connection=False)
    ctrl = OdneatController(preset, save_networks=tmp_path, render_networks=False)
    res = run_episode(ctrl, cfg, 4).to_dict()
    res.pop("wall_time_s")
    res["extra"].pop("networks_dir")
    got = json.loads(json.dumps(res))
    want = json.loads(RECORDED.read_text())[preset]
    # every recorded field, equal (fields added to results since the recording are not part of it)
    assert set(want["result"]) <= set(got), sorted(set(want["result"]) - set(got))
    assert {k: got[k] for k in want["result"]} == want["result"]
    assert json.loads((tmp_path / "networks.json").read_text()) == want["networks"]
    assert got["extra"]["genomes_accepted"] > 0 and got["extra"]["replacements"] > 0


def test_the_removed_backend_option_says_so():
    with pytest.raises(TypeError, match="backend=: the option was removed, odNEAT has one implementation"):
        OdneatController(backend="python")
    assert type(_controller().swarm).__name__ == "OdneatSwarm"


def test_act_arrays_reads_the_envs_inboxes_like_lists_and_skips_foreign_packets():
    """The env's Inboxes (messages once + who received them) and the same inboxes as plain lists: one run."""
    from swarm_relay_env.channel import Inboxes

    a, b = _controller(maturation_cycles=5), _controller(maturation_cycles=5)
    rng = np.random.default_rng(3)
    n = len(AGENTS)
    pending: dict = {}
    received_total = 0
    for _ in range(80):
        obs = rng.random((n, 17)).astype(np.float32)
        flags = rng.random((8, n)) < 0.3
        msgs = [(AGENTS.index(s), m) for s, m in pending.items()] + [(2, "not a genome")]
        rec = rng.random((len(msgs), n)) < 0.8
        for k, (sender, _m) in enumerate(msgs):
            rec[k, sender] = False
        inboxes = Inboxes(msgs, rec)
        lists = [list(box) for box in inboxes]
        received_total += int(rec[:-1].sum())
        np.testing.assert_array_equal(a.act_arrays(obs, flags, inboxes), b.act_arrays(obs, flags, lists))
        pending = a.outgoing()
        assert pending.keys() == b.outgoing().keys()
    sa, sb = a.summary(), b.summary()
    assert sa == sb
    assert sa["foreign_messages_ignored"] > 0 and sa["genomes_received"] > 0 and received_total > 0
