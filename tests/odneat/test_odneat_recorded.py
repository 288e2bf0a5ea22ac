"""The odNEAT swarm and learner against runs recorded before the two implementations were merged into one.

Until the refactor that left one odNEAT implementation (the kernels on named arrays of :mod:`odneat.state`),
the object-based swarm (one learner per robot, Python populations and tabu lists) and the compiled one were
proven bit-identical by driving them side by side. ``data/odneat_recorded.json`` holds what those runs gave
(digests of every step's outputs, energies, fitnesses, ages and broadcasts; the final stats, populations,
species and tabu lists in clear), recorded with the code of that time; this module replays the same task
streams through today's code and asserts the same values, so the merge is proven not to change behaviour.

Re-record (only on purpose, when the algorithm's results are meant to change)::

    python tests/odneat/test_odneat_recorded.py
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import struct
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from odneat import REFERENCE, GenomeMessage, OdneatConfig, OdneatLearner, OdneatSwarm, spawn_generators

DATA = Path(__file__).with_name("data") / "odneat_recorded.json"

N, I, O = 8, 7, 2
BASE = OdneatConfig(maturation_cycles=40, pop_max=8, tabu_capacity=4, tabu_expiry=15, p_add_node=0.2,
                    p_add_link=0.3, compat_threshold=1.0)

#: every switch of OdneatConfig in at least one run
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
    "reference": dataclasses.replace(REFERENCE, maturation_cycles=40, pop_max=8, compat_threshold=1.0),
    "topological+tabu": dataclasses.replace(BASE, topological_equality=True, p_weight_mutate=0.2),
}
PACKED = ("small", "topological+tabu", "reference")
SWARM_STEPS, PACKED_STEPS, LEARNER_STEPS = 1500, 400, 500
CHECK_EVERY = 100


class Digest:
    """A running sha256 of a run's observables, with a checkpoint every CHECK_EVERY steps (to name the first
    diverging stretch)."""

    def __init__(self) -> None:
        self.h = hashlib.sha256()
        self.checkpoints: list[str] = []

    def genome(self, g: Any) -> None:
        self.h.update(repr((g.genome_id, g.nodes, g.links)).encode())

    def floats(self, *xs: float) -> None:
        self.h.update(struct.pack(f"<{len(xs)}d", *xs))

    def message(self, m: GenomeMessage | None) -> None:
        if m is None:
            self.h.update(b"-")
            return
        self.genome(m.genome)
        self.h.update(repr((m.sender_id, m.updates_count, m.species_id, m.sent_cycle)).encode())
        self.floats(m.fitness, m.adjusted_fitness, m.energy)

    def step(self, t: int, *arrays: np.ndarray) -> None:
        for a in arrays:
            self.h.update(np.ascontiguousarray(a).tobytes())
        if (t + 1) % CHECK_EVERY == 0:
            self.checkpoints.append(self.h.hexdigest()[:16])


def swarm_record(swarm: Any, n: int) -> dict[str, Any]:
    return {
        "stats": swarm.stats(),
        "populations": [[g.genome_id for g in swarm.population_genomes(r)] for r in range(n)],
        "active": [swarm.active_genome(r).genome_id for r in range(n)],
        "genomes": hashlib.sha256(repr([[(g.genome_id, g.nodes, g.links) for g in swarm.population_genomes(r)]
                                         for r in range(n)]).encode()).hexdigest()[:16],
    }


def drive(swarm: Any, steps: int, seed: int) -> dict[str, Any]:
    """Random inputs and energies (set, add, collision), every message to every other robot with 20 % loss
    (``end_step_all`` with per-robot lists)."""
    rng = np.random.default_rng(seed)
    d = Digest()
    outbox: list = [None] * N
    for t in range(steps):
        out = swarm.act_all(rng.random((N, I)))
        u = rng.random(N)
        held = rng.random(N) < 0.2
        energy = np.where(held, 1.0, np.where(u < 0.25, 0.0, -0.003))
        is_delta = ~held & (u >= 0.25)
        keep = rng.random((N, N)) >= 0.2
        boxes = [[m for i, m in enumerate(outbox) if m is not None and i != j and keep[i, j]] for j in range(N)]
        outbox = swarm.end_step_all(energy, boxes, is_delta=is_delta)
        for m in outbox:
            d.message(m)
        d.step(t, out, swarm.energies, swarm.fitnesses, swarm.ages)
    return {"checkpoints": d.checkpoints, **swarm_record(swarm, N)}


def drive_packed(swarm: Any, steps: int, seed: int) -> dict[str, Any]:
    """``drive``'s task stream through ``end_step_packed`` (plus a duplicated row and an unreceived message) and,
    on steps without messages, the fused ``quiet_step``."""
    rng = np.random.default_rng(seed)
    d = Digest()
    outbox: list = [None] * N
    for t in range(steps):
        x = rng.random((N, I))
        u = rng.random(N)
        held = rng.random(N) < 0.2
        energy = np.where(held, 1.0, np.where(u < 0.25, 0.0, -0.003))
        is_delta = ~held & (u >= 0.25)
        keep = rng.random((N, N)) >= 0.2
        senders = [i for i, m in enumerate(outbox) if m is not None]
        if not senders:
            out = np.empty((N, O))
            if swarm.quiet_step(energy, is_delta, x, out):
                outbox = swarm.finish_flagged()
                out = swarm.act_all(x)
            else:
                outbox = [None] * N
        else:
            msgs = [outbox[i] for i in senders]
            rec = np.array([[keep[i, j] and i != j for j in range(N)] for i in senders], dtype=bool)
            msgs += [msgs[0], msgs[-1]]
            rec = np.vstack([rec, np.zeros((2, N), dtype=bool)])
            rec[-2, 0] = True
            outbox = swarm.end_step_packed(energy, msgs, rec, is_delta=is_delta)
            out = swarm.act_all(x)
        for m in outbox:
            d.message(m)
        d.step(t, out, swarm.energies)
    return {"checkpoints": d.checkpoints, **swarm_record(swarm, N)}


# the learners, one by one: 6 robots, 3 inputs, every message to every other robot
LN, LI = 6, 3
LCFG = OdneatConfig(maturation_cycles=25, broadcast_period=3, pop_max=6, p_add_node=0.3, p_add_link=0.3,
                    p_crossover=0.5)


def drive_learners(steps: int, seed: int) -> dict[str, Any]:
    r = np.random.default_rng(1)
    x = r.random((steps, LN, LI))
    u = r.random((steps, LN))
    values = np.where(u < 0.05, 1.0, np.where(u > 0.97, 0.0, -0.004))
    is_delta = (u >= 0.05) & (u <= 0.97)
    learners = [OdneatLearner(i, LI, O, LCFG, g) for i, g in enumerate(spawn_generators(LN, seed))]
    d = Digest()
    inboxes: list[list[GenomeMessage]] = [[] for _ in range(LN)]
    for t in range(steps):
        out = np.array([le.act(x[t, i]) for i, le in enumerate(learners)])
        sent = []
        for i, le in enumerate(learners):
            if is_delta[t, i]:
                le.update_energy(delta=values[t, i])
            else:
                le.update_energy(energy=values[t, i])
            sent.append(le.end_step(inboxes[i]))
        for m in sent:
            d.message(m)
        msgs = [m for m in sent if m is not None]
        inboxes = [[m for m in msgs if m.sender_id != i] for i in range(LN)]
        d.step(t, out, np.array([(le.energy, le.fitness, le.age) for le in learners]))
    return {
        "checkpoints": d.checkpoints,
        "stats": [le.stats for le in learners],
        "species": [[(s.species_id, [m.genome_id for m in s.members]) for s in le.population.species]
                    for le in learners],
        "members": [[(m.genome_id, m.fitness, m.updates_count, m.adjusted_fitness) for m in le.population]
                    for le in learners],
        "tabu": [[(e.genome.genome_id, e.stamp) for e in le.tabu.entries] for le in learners],
    }


def runs(swarm_class: Any = OdneatSwarm) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for name, cfg in CONFIGS.items():
        out[f"swarm/{name}"] = drive(swarm_class(N, I, O, cfg, seed=3), SWARM_STEPS, 11)
    for name in PACKED:
        out[f"packed/{name}"] = drive_packed(swarm_class(N, I, O, CONFIGS[name], np.random.SeedSequence(11)),
                                             PACKED_STEPS, 5)
    out["learners"] = drive_learners(LEARNER_STEPS, 7)
    return out


def _json(x: Any) -> Any:
    return json.loads(json.dumps(x))  # tuples -> lists, as stored


RECORDED = json.loads(DATA.read_text()) if DATA.exists() else {}


@pytest.mark.parametrize("name", [f"swarm/{n}" for n in CONFIGS])
def test_swarm_runs_match_the_recorded_runs(name: str) -> None:
    cfg = CONFIGS[name.split("/")[1]]
    got = _json(drive(OdneatSwarm(N, I, O, cfg, seed=3), SWARM_STEPS, 11))
    want = RECORDED[name]
    first = next((k for k, (a, b) in enumerate(zip(got["checkpoints"], want["checkpoints"])) if a != b), None)
    assert first is None, f"{name}: the run leaves the recorded one between steps {first * CHECK_EVERY} and " \
                          f"{(first + 1) * CHECK_EVERY}"
    assert got == want
    s = got["stats"]
    assert sum(d["replacements"] for d in s) > N  # the runs exercised breeding ...
    if cfg.exchange:  # ... and reception
        assert sum(d["genomes_accepted"] for d in s) > 0 and sum(d["genomes_known"] for d in s) > 0
        if cfg.tabu and cfg.pop_max < 40:  # small populations evict, so the tabu list fills and rejects
            assert sum(d["genomes_rejected_tabu"] for d in s) > 0
        if cfg.topological_equality:  # weight-only variants were dropped
            assert sum(d["genomes_dropped_duplicate"] for d in s) > 0


@pytest.mark.parametrize("name", PACKED)
def test_packed_inboxes_and_quiet_steps_match_the_recorded_runs(name: str) -> None:
    got = _json(drive_packed(OdneatSwarm(N, I, O, CONFIGS[name], np.random.SeedSequence(11)), PACKED_STEPS, 5))
    assert got == RECORDED[f"packed/{name}"]


@pytest.mark.parametrize("name", ["swarm/small", "swarm/topological+tabu", "swarm/crossover+last_k+failed_active",
                                  "packed/reference"])
def test_forgetting_unused_genomes_changes_nothing(name: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """The registry compacted at every chance (after every reception and every replacement) gives the recorded
    runs bit for bit, while it holds only the genomes the arrays name."""
    from odneat.state import SwarmState

    dropped = []
    real = SwarmState.compact

    def always(self: SwarmState) -> bool:
        before = len(self.genomes), len(self._topologies)
        real(self)
        dropped.append((before[0] - len(self.genomes), before[1] - len(self._topologies)))
        return True

    monkeypatch.setattr(SwarmState, "maybe_compact", always)
    kind, cfg_name = name.split("/")
    cfg = CONFIGS[cfg_name]
    if kind == "swarm":
        swarm = OdneatSwarm(N, I, O, cfg, seed=3)
        got = _json(drive(swarm, SWARM_STEPS, 11))
    else:
        swarm = OdneatSwarm(N, I, O, cfg, np.random.SeedSequence(11))
        got = _json(drive_packed(swarm, PACKED_STEPS, 5))
    assert got == RECORDED[name]
    assert sum(d for d, _ in dropped) > 0  # it did forget genomes
    if cfg.topological_equality:
        assert sum(t for _, t in dropped) > 0
    st = swarm._state
    a = st.arrays
    named = set(a.pid[a.pid >= 0].tolist()) | set((-2 - a.pid[a.pid <= -2]).tolist())
    named |= {int(a.tb_key[r, t]) for r in range(N) for t in range(int(a.n_tb[r]))}
    assert named == set(range(len(st.genomes)))  # exactly the named ones, numbered 0..k-1
    assert all(st.key_of(g.genome_id) == k for k, g in enumerate(st.genomes))


def test_the_registry_stays_bounded(monkeypatch: pytest.MonkeyPatch) -> None:
    from odneat.state import SwarmState

    monkeypatch.setattr(SwarmState, "COMPACT_MIN", 64)
    swarm = OdneatSwarm(N, I, O, CONFIGS["small"], seed=3)
    seen: set[str] = set()
    rng = np.random.default_rng(0)
    outbox: list = [None] * N
    sizes = []
    for _ in range(3000):
        swarm.act_all(rng.random((N, I)))
        energy = np.where(rng.random(N) < 0.3, 0.0, -0.003)
        boxes = [[m for i, m in enumerate(outbox) if m is not None and i != j] for j in range(N)]
        outbox = swarm.end_step_all(energy, boxes, is_delta=energy != 0.0)
        seen.update(g.genome_id for g in swarm._state.genomes)
        sizes.append(len(swarm._state.genomes))
    cap = N * (CONFIGS["small"].pop_max + 2 + CONFIGS["small"].tabu_capacity + 1)  # slots and tabu entries
    assert len(seen) > 4 * cap  # many more genomes went by than the robots can hold ...
    assert max(sizes) <= max(64, 2 * cap) + N * 8  # ... but the registry never held many more than that


def test_learners_one_by_one_match_the_recorded_run() -> None:
    got = _json(drive_learners(LEARNER_STEPS, 7))
    assert got == RECORDED["learners"]
    totals = {k: sum(s[k] for s in got["stats"]) for k in ("replacements", "genomes_accepted", "genomes_known",
                                                            "genomes_rejected_tabu", "hidden_nodes")}
    assert all(v > 0 for v in totals.values()), totals  # every event kind happened
    assert any(got["tabu"])


if __name__ == "__main__":
    DATA.parent.mkdir(exist_ok=True)
    DATA.write_text(json.dumps(runs(), indent=1) + "\n")
    print(f"recorded {DATA}")
