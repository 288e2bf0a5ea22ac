"""OdneatSwarm: bit-identical to driving the learners one by one; determinism; invariants over long runs."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from odneat import GenomeMessage, OdneatConfig, OdneatLearner, OdneatSwarm, spawn_generators
from odneat.innovation import MAX_ROBOT_ID, max_initial_id, robot_of

CFG = OdneatConfig(
    maturation_cycles=25, broadcast_period=3, pop_max=6, p_add_node=0.3, p_add_link=0.3, p_crossover=0.5
)
N, I, O = 6, 3, 2


def task(steps: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    r = np.random.default_rng(seed)
    x = r.random((steps, N, I))
    u = r.random((steps, N))
    values = np.where(u < 0.05, 1.0, np.where(u > 0.97, 0.0, -0.004))
    return x, values, (u >= 0.05) & (u <= 0.97)


def all_to_all(sent: list[GenomeMessage | None]) -> list[list[GenomeMessage]]:
    msgs = [m for m in sent if m is not None]
    return [[m for m in msgs if m.sender_id != i] for i in range(N)]


def observable(m: GenomeMessage | None) -> object:
    return None if m is None else (m.sender_id, m.genome, m.fitness, m.updates_count, m.energy, m.sent_cycle)


def run_swarm(cfg: OdneatConfig, seed: int, steps: int) -> tuple[OdneatSwarm, list[Any]]:
    x, values, is_delta = task(steps, 1)
    swarm = OdneatSwarm(N, I, O, cfg, seed=seed)
    trace: list[Any] = []
    inboxes = None
    for t in range(steps):
        out = swarm.act_all(x[t])
        sent = swarm.end_step_all(values[t], inboxes, is_delta=is_delta[t])
        inboxes = all_to_all(sent)
        trace.append((out, [observable(m) for m in sent]))
    return swarm, trace


def test_swarm_is_bit_identical_to_the_learners_one_by_one() -> None:
    steps = 500
    x, values, is_delta = task(steps, 1)
    swarm, trace = run_swarm(CFG, 7, steps)
    learners = [OdneatLearner(i, I, O, CFG, g) for i, g in enumerate(spawn_generators(N, 7))]
    inboxes: list[list[GenomeMessage]] = [[] for _ in range(N)]
    for t in range(steps):
        out = np.array([le.act(x[t, i]) for i, le in enumerate(learners)])
        sent = []
        for i, le in enumerate(learners):
            if is_delta[t, i]:
                le.update_energy(delta=values[t, i])
            else:
                le.update_energy(energy=values[t, i])
            sent.append(le.end_step(inboxes[i]))
        inboxes = all_to_all(sent)
        assert np.array_equal(out, trace[t][0]), t
        assert [observable(m) for m in sent] == trace[t][1], t
    assert swarm.stats() == [le.stats for le in learners]
    for a, b in zip(swarm.learners, learners):
        assert [(r.genome, r.fitness, r.updates_count, r.energy) for r in a.population] == [
            (r.genome, r.fitness, r.updates_count, r.energy) for r in b.population
        ]
    totals = {
        k: sum(s[k] for s in swarm.stats())
        for k in (
            "replacements",
            "genomes_accepted",
            "genomes_known",
            "genomes_rejected_tabu",
            "hidden_nodes",
        )
    }
    assert all(v > 0 for v in totals.values()), totals  # every event kind happened


def test_same_seed_same_run_different_seed_differs() -> None:
    _, a = run_swarm(CFG, 3, 300)
    _, b = run_swarm(CFG, 3, 300)
    _, c = run_swarm(CFG, 4, 300)
    same = all(np.array_equal(p[0], q[0]) and p[1] == q[1] for p, q in zip(a, b))
    differ = any(not np.array_equal(p[0], q[0]) for p, q in zip(a, c))
    assert same and differ


def test_active_genome_is_never_evicted_and_ids_stay_robot_local() -> None:
    cfg = OdneatConfig(
        maturation_cycles=10,
        broadcast_period=1,
        pop_max=3,
        p_add_node=0.5,
        p_add_link=0.5,
        jbot_eviction_order=True,
    )
    x, values, is_delta = task(400, 2)
    swarm = OdneatSwarm(N, I, O, cfg, seed=11)
    inboxes = None
    for t in range(400):
        swarm.act_all(x[t])
        inboxes = all_to_all(swarm.end_step_all(values[t], inboxes, is_delta=is_delta[t]))
        for le in swarm.learners:
            assert le.active_genome.genome_id in le.population
            assert len(le.population) <= 3
    ids = set()
    for le in swarm.learners:
        for rec in le.population:
            ids |= set(rec.genome.hidden_ids)
            ids |= {lk.innovation for lk in rec.genome.links if lk.innovation > max_initial_id(I, O)}
    assert ids and all(i > MAX_ROBOT_ID and robot_of(i) in range(N) for i in ids)


def test_act_all_and_end_step_all_validate_their_inputs() -> None:
    swarm = OdneatSwarm(N, I, O, OdneatConfig(), seed=0)
    assert swarm.act_all(np.zeros((N, I))).shape == (N, O)
    with pytest.raises(ValueError, match=r"inputs must have shape \(6, 3\)"):
        swarm.act_all(np.zeros((N, I + 1)))
    with pytest.raises(ValueError, match="one entry per robot"):
        swarm.end_step_all(None, [[]])
    with pytest.raises(ValueError, match="NaN"):
        swarm.end_step_all(np.full(N, np.nan))
    with pytest.raises(TypeError, match="seed must be"):
        OdneatSwarm(N, I, O, OdneatConfig(), seed=None)  # type: ignore[arg-type]


def test_energy_set_add_and_mixed() -> None:
    swarm = OdneatSwarm(3, I, O, OdneatConfig(), seed=0)
    swarm.update_energies([1.0, 2.0, 3.0])
    swarm.update_energies([0.5, 0.5, -10.0], is_delta=True)
    np.testing.assert_array_equal(swarm.energies, [1.5, 2.5, 1e-5])
    swarm.update_energies([7.0, 0.5, 0.5], is_delta=[False, True, True])
    np.testing.assert_array_equal(swarm.energies, [7.0, 3.0, 0.50001])
    assert [le.energy for le in swarm.learners] == swarm.energies.tolist()


def test_learner_act_inside_a_swarm_steps_its_own_row() -> None:
    a = OdneatSwarm(2, I, O, OdneatConfig(), seed=5)
    b = OdneatSwarm(2, I, O, OdneatConfig(), seed=5)
    x = np.random.default_rng(0).random((2, I))
    together = a.act_all(x)
    alone = np.array([le.act(x[i]) for i, le in enumerate(b.learners)])
    assert np.array_equal(together, alone)


def test_a_pickled_swarm_carries_on_identically() -> None:
    import pickle

    x, values, is_delta = task(200, 3)
    swarm = OdneatSwarm(N, I, O, CFG, seed=2)
    inboxes = None
    for t in range(100):
        swarm.act_all(x[t])
        inboxes = all_to_all(swarm.end_step_all(values[t], inboxes, is_delta=is_delta[t]))
    twin = pickle.loads(pickle.dumps(swarm))
    twin_inboxes = inboxes
    for t in range(100, 200):
        a = swarm.act_all(x[t])
        b = twin.act_all(x[t])
        assert np.array_equal(a, b)
        sa = swarm.end_step_all(values[t], inboxes, is_delta=is_delta[t])
        sb = twin.end_step_all(values[t], twin_inboxes, is_delta=is_delta[t])
        assert [observable(m) for m in sa] == [observable(m) for m in sb]
        inboxes, twin_inboxes = all_to_all(sa), all_to_all(sb)
    assert swarm.stats() == twin.stats()
    assert [le.energy for le in twin.learners] == twin.energies.tolist()
