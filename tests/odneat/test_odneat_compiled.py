"""CompiledSwarm: the same runs as OdneatSwarm, bit for bit, under every configuration it supports."""

from __future__ import annotations

import copy
import dataclasses
import pickle
from typing import Any

import numpy as np
import pytest

from odneat import REFERENCE, CompiledSwarm, GenomeMessage, OdneatConfig, OdneatSwarm, make_swarm

N, I, O = 8, 7, 2
BASE = OdneatConfig(maturation_cycles=40, pop_max=8, tabu_capacity=4, tabu_expiry=15, p_add_node=0.2,
                    p_add_link=0.3, compat_threshold=1.0)

CONFIGS = {
    "default": OdneatConfig(),
    "small": BASE,
    "crossover+last_k+failed_active": dataclasses.replace(
        BASE, p_crossover=0.5, tabu_expiry_policy="last_k_received", tabu_add_failed_active=True
    ),
    "jbot+mean_norm+nan": dataclasses.replace(
        BASE, jbot_eviction_order=True, reference_mean_normalisation=True, reference_nan_distance=True
    ),
    "single_species+inherit": dataclasses.replace(BASE, single_species=True, inherit_parent_fitness=True),
    "no_tabu+no_maturation": dataclasses.replace(BASE, tabu=False, maturation=False),
    "no_exchange": dataclasses.replace(BASE, exchange=False),
    "neat_add_node+big_links": dataclasses.replace(BASE, add_node_style="neat", p_add_link=0.9, p_add_node=0.5),
    # the reference's quirks: topological equality, no tabu list, inverted weight replacement, fitness inheritance
    "reference": dataclasses.replace(REFERENCE, maturation_cycles=40, pop_max=8, compat_threshold=1.0),
    "topological+tabu": dataclasses.replace(BASE, topological_equality=True, p_weight_mutate=0.2),
}


def observable(m: GenomeMessage | None) -> object:
    return None if m is None else (m.sender_id, m.genome, m.fitness, m.updates_count, m.adjusted_fitness, m.energy,
                                   m.species_id, m.sent_cycle)


def drive(swarm: Any, steps: int, seed: int, start: int = 0, outbox: list | None = None) -> tuple[list, list]:
    """Random inputs and energies (set, add, collision), every message to every other robot with 20 % loss."""
    rng = np.random.default_rng(seed)
    trace = []
    outbox = outbox if outbox is not None else [None] * N
    for _ in range(start):  # the same task stream when resuming
        rng.random((N, 7)), rng.random(N), rng.random(N), rng.random((N, N))
    for _ in range(steps):
        out = swarm.act_all(rng.random((N, I)))
        u = rng.random(N)
        held = rng.random(N) < 0.2
        energy = np.where(held, 1.0, np.where(u < 0.25, 0.0, -0.003))
        is_delta = ~held & (u >= 0.25)
        keep = rng.random((N, N)) >= 0.2
        boxes = [[m for i, m in enumerate(outbox) if m is not None and i != j and keep[i, j]] for j in range(N)]
        outbox = swarm.end_step_all(energy, boxes, is_delta=is_delta)
        trace.append((out.tobytes(), swarm.energies.tobytes(), swarm.fitnesses.tobytes(), swarm.ages.tobytes(),
                      [observable(m) for m in outbox]))
    return trace, outbox


@pytest.mark.parametrize("name", list(CONFIGS))
def test_compiled_swarm_is_bit_identical_to_the_object_swarm(name: str) -> None:
    cfg = CONFIGS[name]
    py, cs = OdneatSwarm(N, I, O, cfg, seed=3), CompiledSwarm(N, I, O, cfg, seed=3)
    a, _ = drive(py, 1500, 11)
    b, _ = drive(cs, 1500, 11)
    first = next((t for t, (x, y) in enumerate(zip(a, b)) if x != y), None)
    assert first is None, f"{name}: runs differ from step {first}"
    assert py.stats() == cs.stats()
    for r in range(N):
        assert cs.population_genomes(r) == py.population_genomes(r)  # species order, member order, genes
        assert cs.active_genome(r) == py.active_genome(r)
    s = cs.stats()
    assert sum(d["replacements"] for d in s) > N  # the runs exercised breeding ...
    if cfg.exchange:  # ... and reception
        assert sum(d["genomes_accepted"] for d in s) > 0 and sum(d["genomes_known"] for d in s) > 0
        if cfg.tabu and cfg.pop_max < 40:  # small populations evict, so the tabu list fills and rejects
            assert sum(d["genomes_rejected_tabu"] for d in s) > 0
        if cfg.topological_equality:  # weight-only variants were dropped
            assert sum(d["genomes_dropped_duplicate"] for d in s) > 0


def test_link_capacity_grows_with_the_genomes() -> None:
    cfg = CONFIGS["neat_add_node+big_links"]
    cs = CompiledSwarm(N, I, O, cfg, seed=1)
    start = cs.plinks.shape[2]
    drive(cs, 1500, 2)
    longest = max(g.link_matrix().shape[0] for r in range(N) for g in cs.population_genomes(r))
    assert longest > start and cs.plinks.shape[2] >= longest and cs.tb_links.shape[2] == cs.plinks.shape[2]


def test_pickled_and_copied_swarms_carry_on_identically() -> None:
    cs = CompiledSwarm(N, I, O, BASE, seed=4)
    _, outbox = drive(cs, 300, 5)
    twins = [pickle.loads(pickle.dumps(cs)), copy.deepcopy(cs)]
    rest, _ = drive(cs, 300, 5, start=300, outbox=outbox)
    for twin in twins:
        assert drive(twin, 300, 5, start=300, outbox=outbox)[0] == rest


def test_choice_of_implementation_and_errors() -> None:
    assert isinstance(make_swarm(N, I, O, OdneatConfig(), 0), CompiledSwarm)
    assert isinstance(make_swarm(N, I, O, REFERENCE, 0, backend="compiled"), CompiledSwarm)
    assert isinstance(make_swarm(N, I, O, OdneatConfig(), 0, backend="python"), OdneatSwarm)
    with pytest.raises(ValueError, match="allowed are 'auto', 'compiled', 'python'"):
        make_swarm(N, I, O, OdneatConfig(), 0, backend="numba")
    with pytest.raises(TypeError, match="config must be an OdneatConfig"):
        CompiledSwarm(N, I, O, {"pop_max": 3}, 0)  # type: ignore[arg-type]
    cs = CompiledSwarm(N, I, O, OdneatConfig(), 0)
    with pytest.raises(ValueError, match=r"inputs must have shape \(8, 7\)"):
        cs.act_all(np.zeros((N, I + 1)))
    with pytest.raises(ValueError, match="one entry per robot"):
        cs.end_step_all(None, [[]])
    with pytest.raises(ValueError, match="NaN"):
        cs.end_step_all(np.full(N, np.nan))
    with pytest.raises(TypeError, match="must be GenomeMessage"):
        cs.end_step_all(None, [["not a genome"]] + [[] for _ in range(N - 1)])
    with pytest.raises(ValueError, match="robot_ids must be"):
        CompiledSwarm(2, I, O, OdneatConfig(), 0, robot_ids=[1, 1])


def drive_packed(swarm: Any, steps: int, seed: int) -> list:
    """A ``drive``-like task stream through ``end_step_packed`` (plus a duplicated row and an unreceived message) and,
    on steps without messages, ``quiet_step`` where the swarm has it."""
    rng = np.random.default_rng(seed)
    trace = []
    outbox: list = [None] * N
    for _ in range(steps):
        x = rng.random((N, I))
        u = rng.random(N)
        held = rng.random(N) < 0.2
        energy = np.where(held, 1.0, np.where(u < 0.25, 0.0, -0.003))
        is_delta = ~held & (u >= 0.25)
        keep = rng.random((N, N)) >= 0.2
        senders = [i for i, m in enumerate(outbox) if m is not None]
        if not senders and hasattr(swarm, "quiet_step"):
            out = np.empty((N, O))
            if swarm.quiet_step(energy, is_delta, x, out):
                outbox = swarm.finish_flagged()
                out = swarm.act_all(x)
            else:
                outbox = [None] * N
            trace.append((out.tobytes(), swarm.energies.tobytes(), [observable(m) for m in outbox]))
            continue
        msgs = [outbox[i] for i in senders]
        rec = np.array([[keep[i, j] and i != j for j in range(N)] for i in senders], dtype=bool).reshape(-1, N)
        if msgs:  # the first message once more, received by nobody new; a last one received by nobody
            msgs += [msgs[0], msgs[-1]]
            rec = np.vstack([rec, np.zeros((2, N), dtype=bool)])
            rec[-2, 0] = True
        outbox = swarm.end_step_packed(energy, msgs, rec, is_delta=is_delta)
        out = swarm.act_all(x)  # as the controller: the cycle's end, then the networks' step
        trace.append((out.tobytes(), swarm.energies.tobytes(), [observable(m) for m in outbox]))
    return trace


@pytest.mark.parametrize("name", ["small", "topological+tabu", "reference"])
def test_packed_inboxes_and_quiet_steps_match_the_lists(name: str) -> None:
    cfg = CONFIGS[name]
    a = drive_packed(make_swarm(N, I, O, cfg, np.random.SeedSequence(11), backend="compiled"), 400, 5)
    # the object swarm: per-robot lists (SwarmState.end_step_packed) and act_all on every step
    b = drive_packed(make_swarm(N, I, O, cfg, np.random.SeedSequence(11), backend="python"), 400, 5)
    assert a == b
    assert sum(m is not None for row in a for m in row[2]) > 20  # genomes really went round


def test_packed_inboxes_are_checked() -> None:
    swarm = make_swarm(N, I, O, BASE, np.random.SeedSequence(1), backend="compiled")
    with pytest.raises(ValueError, match=r"received must be a bool array of shape \(0, 8\)"):
        swarm.end_step_packed(None, [], np.zeros((1, N), dtype=bool))
    with pytest.raises(TypeError, match="messages must be GenomeMessage, got str"):
        swarm.end_step_packed(None, ["x"], np.zeros((1, N), dtype=bool))
