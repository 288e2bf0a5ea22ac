"""OdneatLearner: energy, maturation and replacement, fitness sampling, receiving, broadcasting, tabu."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from odneat import Genome, GenomeMessage, OdneatConfig, OdneatLearner, initial_genome

STAT_KEYS = {
    "controllers_generated",
    "hidden_nodes",
    "links",
    "genomes_received",
    "genomes_accepted",
    "genomes_rejected_tabu",
    "species_count",
    "population_size",
    "energy",
    "age",
}


def learner(robot: int = 0, seed: int = 0, **kw: object) -> OdneatLearner:
    return OdneatLearner(robot, 3, 2, OdneatConfig(**kw), np.random.default_rng(seed))  # type: ignore[arg-type]


def message(
    genome: Genome, *, energy: float = 0.5, fitness: float = 0.4, count: int = 7, sender: int = 9
) -> GenomeMessage:
    return GenomeMessage(
        sender_id=sender,
        genome=genome,
        fitness=fitness,
        updates_count=count,
        adjusted_fitness=fitness,
        energy=energy,
        species_id=0,
        sent_cycle=0,
    )


def foreign_genome(gid: str = "9.1", seed: int = 9, cfg: OdneatConfig | None = None) -> Genome:
    return initial_genome(3, 2, np.random.default_rng(seed), cfg or OdneatConfig(), gid)


def test_initial_state() -> None:
    le = learner(robot=4)
    assert le.active_genome.genome_id == "4.1"
    assert (le.energy, le.age, le.cycle) == (0.01, 0, 0)
    assert le.fitness == 0.01 and le.active_individual.updates_count == 1  # one sample of the default energy
    s = le.stats
    assert STAT_KEYS <= set(s)
    assert (s["controllers_generated"], s["population_size"], s["species_count"], s["links"]) == (1, 1, 1, 6)


def test_update_energy_sets_adds_and_clamps() -> None:
    le = learner()
    assert le.update_energy(energy=3.0) == 3.0
    assert le.update_energy(delta=-0.5) == 2.5
    assert le.update_energy(energy=0.0) == 1e-5
    assert le.update_energy(delta=5000.0) == 1000.0
    with pytest.raises(ValueError, match="exactly one of"):
        le.update_energy()
    with pytest.raises(ValueError, match="exactly one of"):
        le.update_energy(energy=1.0, delta=1.0)
    with pytest.raises(ValueError, match="NaN"):
        le.update_energy(delta=float("nan"))


def test_act_does_not_touch_evolution_state() -> None:
    le = learner()
    before = le.stats
    out = le.act([0.1, 0.5, 0.9])
    assert out.shape == (2,) and out.dtype == np.float64 and ((out >= 0) & (out <= 1)).all()
    assert le.stats == before


def test_fitness_is_the_running_mean_sampled_every_cycle() -> None:
    le = learner()
    for _ in range(3):
        le.update_energy(energy=1.0)
        le.end_step()
    # samples: 0.01 (install), 1, 1, 1
    assert le.active_individual.updates_count == 4
    assert le.fitness == pytest.approx((0.01 + 3.0) / 4)
    le2 = learner(fitness_sample_every=2)
    for _ in range(4):
        le2.update_energy(energy=1.0)
        le2.end_step()
    assert le2.active_individual.updates_count == 3


def test_maturation_floors_energy_and_protects_young_controllers() -> None:
    le = learner()
    for _ in range(499):
        le.update_energy(energy=0.0)
        assert le.energy == 1e-5
        le.end_step()
    assert le.active_genome.genome_id == "0.1" and le.age == 499
    le.update_energy(energy=0.0)
    le.end_step()  # age 500, energy <= e_min: replaced
    assert le.active_genome.genome_id == "0.2"
    assert (le.age, le.energy, le.stats["controllers_generated"]) == (0, 0.01, 2)


def test_a_young_controller_can_recover() -> None:
    le = learner()
    for t in range(700):
        le.update_energy(energy=0.0 if t < 300 else 1.0)
        le.end_step()
    assert le.active_genome.genome_id == "0.1" and le.age == 700  # good controllers are never replaced


def test_no_maturation_ablation_replaces_at_once() -> None:
    le = learner(maturation=False)
    le.update_energy(energy=0.0)
    le.end_step()
    assert le.active_genome.genome_id == "0.2"


def test_child_fitness_and_sample_count_are_reset() -> None:
    le = learner(maturation_cycles=5)
    for _ in range(5):
        le.update_energy(energy=0.0)
        le.end_step()
    child = le.active_individual
    assert child.genome.genome_id == "0.2"
    assert (child.fitness, child.updates_count) == (0.01, 1)  # only the default-energy sample
    parent = le.population.get("0.1")
    assert parent is not None and parent.updates_count == 5  # the failed genome keeps its record


def test_inherit_parent_fitness_switch() -> None:
    le = learner(maturation_cycles=5, inherit_parent_fitness=True)
    for _ in range(5):
        le.update_energy(energy=0.0)
        le.end_step()
    parent = le.population.get("0.1")
    child = le.active_individual
    assert parent is not None
    assert child.updates_count == parent.updates_count + 1
    assert child.fitness == pytest.approx(
        parent.fitness + (0.01 - parent.fitness) / (parent.updates_count + 1)
    )


def test_crossover_child_starts_from_zero_even_with_inherit_switch() -> None:
    le = learner(maturation_cycles=1, inherit_parent_fitness=True, p_crossover=1.0, single_species=True)
    le.end_step([message(foreign_genome(), fitness=0.3)])  # a second member so that two parents exist
    le.update_energy(energy=0.0)
    le.end_step()
    assert le.active_individual.updates_count == 1 and le.fitness == 0.01


def test_new_controller_gets_fresh_activations() -> None:
    le = learner(maturation_cycles=2)
    le.act([1.0, 1.0, 1.0])
    assert any(v != 0.0 for v in le.network_values.values())
    for _ in range(2):
        le.update_energy(energy=0.0)
        le.end_step()
    assert le.active_genome.genome_id == "0.2"
    assert all(v == 0.0 for v in le.network_values.values())


def test_a_known_genome_gets_one_sample_equal_to_the_sender_energy() -> None:
    le = learner()
    own = le.active_genome
    f0, n0 = le.fitness, le.active_individual.updates_count
    le.update_energy(energy=0.2)
    le.end_step([message(own, energy=0.5), message(own, energy=0.9)])  # the same id twice: processed once
    f1 = f0 + (0.5 - f0) / (n0 + 1)
    f2 = f1 + (0.2 - f1) / (n0 + 2)  # then this cycle's own sample
    assert le.active_individual.updates_count == n0 + 2
    assert le.fitness == f2
    assert (le.stats["genomes_received"], le.stats["genomes_known"]) == (1, 1)


def test_a_known_non_active_genome_gets_a_sample() -> None:
    le = learner()
    g = foreign_genome()
    le.end_step([message(g, energy=0.5, fitness=0.4, count=7)])
    rec = le.population.get("9.1")
    assert rec is not None and (rec.fitness, rec.updates_count) == (0.4, 7)  # sender's record kept
    le.end_step([message(g, energy=0.8)])
    assert (rec.updates_count, rec.fitness) == (7, 0.4)  # a record is a snapshot ...
    rec = le.population.get("9.1")  # ... read it again to see the new sample
    assert rec is not None and (rec.updates_count, rec.fitness) == (8, 0.4 + (0.8 - 0.4) / 8)
    assert le.stats["genomes_accepted"] == 1 and le.stats["genomes_known"] == 1


def test_received_genomes_never_evict_the_active_genome() -> None:
    le = learner(pop_max=1)
    le.end_step([message(foreign_genome(), fitness=900.0, energy=900.0)])
    assert le.active_genome.genome_id == "0.1" and "0.1" in le.population
    assert len(le.population) == 1 and le.stats["genomes_accepted"] == 0
    assert len(le.tabu) == 1  # the evicted newcomer is tabu


def test_tabu_rejection_refresh_and_expiry_through_the_learner() -> None:
    le = learner(pop_max=1)
    g = foreign_genome()
    le.end_step([message(g)])  # cycle 1: inserted, evicted, tabu entry stamped 1
    for _ in range(49):
        le.end_step()  # cycles 2..50
    le.end_step([message(g)])  # cycle 51: timer 49 -> still tabu, rejected and refreshed
    assert le.stats["genomes_rejected_tabu"] == 1
    for _ in range(50):
        le.end_step()  # cycles 52..101: timer reaches 50 at the end of cycle 101
    le.end_step([message(g)])  # cycle 102: expired, so it passes the list (and is evicted again)
    assert le.stats["genomes_rejected_tabu"] == 1
    assert le.stats["genomes_received"] == 3


def test_tabu_ablation() -> None:
    le = learner(pop_max=1, tabu=False)
    g = foreign_genome()
    le.end_step([message(g)])
    le.end_step([message(g)])
    assert le.stats["genomes_rejected_tabu"] == 0 and len(le.tabu) == 0


def test_failed_active_enters_tabu_with_switch() -> None:
    le = learner(maturation_cycles=1, tabu_add_failed_active=True)
    le.update_energy(energy=0.0)
    le.end_step()
    assert [e.genome.genome_id for e in le.tabu.entries] == ["0.1"]


def test_topological_equality_drops_weight_only_variants() -> None:
    variant = foreign_genome()  # the initial topology with other weights and another id
    ref = learner(topological_equality=True)
    ref.end_step([message(variant)])
    assert len(ref.population) == 1 and ref.stats["genomes_dropped_duplicate"] == 1
    ours = learner()
    ours.end_step([message(variant)])
    assert len(ours.population) == 2 and ours.stats["genomes_accepted"] == 1


def test_broadcast_every_period_with_species_probability() -> None:
    le = learner(broadcast_period=10)
    sent = []
    for t in range(1, 31):
        le.update_energy(energy=0.3)
        m = le.end_step()
        if m is not None:
            sent.append((t, m))
    assert [t for t, _ in sent] == [10, 20, 30]  # one species: probability 1
    t, m = sent[0]
    assert m.sender_id == 0 and m.genome is le.active_genome and m.energy == 0.3 and m.sent_cycle == 10
    assert m.updates_count == 11 and m.fitness == pytest.approx((0.01 + 10 * 0.3) / 11)


def test_exchange_ablation_neither_sends_nor_receives() -> None:
    le = learner(exchange=False, broadcast_period=1)
    assert all(le.end_step([message(foreign_genome())]) is None for _ in range(20))
    assert len(le.population) == 1 and le.stats["genomes_received"] == 0


def test_rejects_non_messages() -> None:
    with pytest.raises(TypeError, match="GenomeMessage"):
        learner().end_step(["not a message"])  # type: ignore[list-item]


def test_constructor_validation() -> None:
    with pytest.raises(TypeError, match="rng must be a numpy.random.Generator"):
        OdneatLearner(0, 3, 2, OdneatConfig(), 42)  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="config must be an OdneatConfig"):
        OdneatLearner(0, 3, 2, {}, np.random.default_rng(0))  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="n_inputs must be >= 1"):
        OdneatLearner(0, 0, 2, OdneatConfig(), np.random.default_rng(0))


def drive(le: OdneatLearner, steps: int, seed: int) -> list[object]:
    """A small synthetic task; returns a trace of everything observable."""
    r = np.random.default_rng(seed)
    trace: list[object] = []
    for _ in range(steps):
        out = le.act(r.random(3))
        le.update_energy(energy=1.0) if out[0] > 0.95 else le.update_energy(delta=-0.002)
        m = le.end_step()
        trace.append((out.tolist(), le.energy, le.fitness, le.active_genome, m and m.genome_id))
    return trace


def test_same_seed_same_run_different_seed_differs() -> None:
    kw: dict[str, Any] = {"maturation_cycles": 20, "p_add_node": 0.3, "p_add_link": 0.3}
    a = drive(learner(seed=3, **kw), 400, 1)
    b = drive(learner(seed=3, **kw), 400, 1)
    c = drive(learner(seed=4, **kw), 400, 1)
    assert a == b
    assert a != c


def test_a_single_message_instead_of_a_list_is_refused() -> None:
    le = learner()
    with pytest.raises(TypeError, match="a list of GenomeMessage"):
        le.end_step(message(foreign_genome()))  # type: ignore[arg-type]
