"""Red-team regressions of the odneat package: each input below once crashed the process (a segfault in a compiled
kernel) or corrupted a swarm's state; now it is refused with a clear error. The crashing ones run in a subprocess,
so that a regression fails the test instead of killing pytest."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from odneat import (
    Genome,
    GenomeFormatError,
    GenomeMessage,
    Individual,
    LinkGene,
    NetworkBank,
    NodeGene,
    NodeType,
    OdneatConfig,
    OdneatLearner,
    OdneatSwarm,
    Population,
    TabuList,
    compile_genome,
    genome_from_json,
    initial_genome,
)
from odneat.serialization import genome_from_dict, genome_to_dict, individual_from_dict


def _run_isolated(code: str, timeout: float = 120.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True,
                          timeout=timeout, check=False)


def _bank() -> NetworkBank:
    g = initial_genome(3, 2, np.random.default_rng(0), OdneatConfig(), "0.1")
    bank = NetworkBank(2, 3, 2, 4.9)
    bank.install(0, compile_genome(g))
    bank.install(1, compile_genome(g))
    return bank


def test_network_bank_forward_checks_what_its_kernel_indexes():
    """``NetworkBank.forward`` ran its kernel on rows ``lo ..`` and on the bank's (public, writable) index arrays
    without bounds checks: ``lo=10**7``, a wrong input width or a written ``src`` / ``order`` / ``ptr`` /
    ``n_eval`` entry read and wrote far out of bounds (segfaults)."""
    out = _run_isolated("""
        import numpy as np
        from odneat import NetworkBank, OdneatConfig, compile_genome, initial_genome

        g = initial_genome(3, 2, np.random.default_rng(0), OdneatConfig(), "0.1")
        n = 0
        for lo, x in ((10**7, np.ones((1, 3))), (-5, np.ones((1, 3))), (1, np.ones((2, 3))), (0, np.ones((3, 3))),
                      (0, np.ones((2, 50))), (0, np.ones(3)), (0, np.ones((2, 2)))):
            bank = NetworkBank(2, 3, 2, 4.9)
            bank.install(0, compile_genome(g))
            try:
                bank.forward(x, lo)
            except ValueError as exc:
                msg = str(exc)
                assert ("lo must be a row index in [0, 2)" in msg or "x must have shape (rows, 3)" in msg
                        or "are not all rows of this bank (2)" in msg), msg
                n += 1
        for name, value in (("src", 10**9), ("src", -10**9), ("order", 10**9), ("ptr", 10**9), ("ptr", -3),
                            ("n_eval", 10**6), ("n_eval", -1)):
            bank = NetworkBank(2, 3, 2, 4.9)
            bank.install(0, compile_genome(g))
            bank.install(1, compile_genome(g))
            getattr(bank, name)[1, ...] = value
            try:
                bank.forward(np.ones((2, 3)))
            except ValueError as exc:
                assert "NetworkBank.forward: " in str(exc), exc
                n += 1
        print("ok", n)
    """)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.split() == ["ok", "14"]


def test_network_bank_forward_still_steps_valid_rows():
    bank = _bank()
    both = bank.forward(np.full((2, 3), 0.25))
    assert both.shape == (2, 2) and np.isfinite(both).all()
    one = _bank().forward(np.full((1, 3), 0.25), 1)
    assert one.tobytes() == both[1:].tobytes()


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf")])
def test_non_finite_network_inputs_are_refused_with_nothing_changed(bad):
    """A NaN input gave NaN outputs silently, and stayed in a recurrent network's activations for good; now the
    bank, the swarm's ``act_all`` and the fused ``quiet_step`` refuse it before anything is written."""
    bank = _bank()
    act_before = bank.act.copy()
    x = np.full((2, 3), 0.25)
    x[1, 2] = bad
    with pytest.raises(ValueError, match="NetworkBank.forward: every input must be finite"):
        bank.forward(x)
    assert bank.act.tobytes() == act_before.tobytes()
    swarm = OdneatSwarm(3, 4, 2, OdneatConfig(), seed=1)
    inputs = np.full((3, 4), 0.5)
    inputs[0, 0] = bad
    with pytest.raises(ValueError, match="every input must be finite"):
        swarm.act_all(inputs)
    energy_before, age_before = swarm.energies, swarm.ages
    with pytest.raises(ValueError, match="quiet_cycle: every input must be finite"):
        swarm.quiet_step(np.zeros(3), np.ones(3, dtype=np.bool_), inputs, np.empty((3, 2)))
    assert swarm.energies.tobytes() == energy_before.tobytes() and swarm.ages.tobytes() == age_before.tobytes()
    inputs[0, 0] = 0.5  # and the same swarm steps on once the inputs are finite
    assert np.isfinite(swarm.act_all(inputs)).all()


def test_compiled_networks_are_read_only():
    """A genome's compiled network is cached on the genome and shared by every robot that installs it: writing into
    its arrays changed every later install of that genome (and reached the kernel unchecked)."""
    g = initial_genome(3, 2, np.random.default_rng(0), OdneatConfig(), "0.1")
    net = compile_genome(g)
    for name in ("order", "bias", "ptr", "src", "weight"):
        with pytest.raises(ValueError, match="read-only"):
            getattr(net, name)[...] = 10**9
    assert compile_genome(g) is net


def _message(genome, **change):
    fields = dict(sender_id=9, genome=genome, fitness=0.5, updates_count=3, adjusted_fitness=0.5, energy=0.5,  # noqa: C408
                  species_id=0, sent_cycle=0)
    fields.update(change)
    return GenomeMessage(**fields)


@pytest.mark.parametrize(("change", "match"), [
    ({"genome": (3, 2)}, "has 3 inputs / 2 outputs, this swarm's networks have 7 / 2"),
    ({"genome": (7, 5)}, "has 7 inputs / 5 outputs"),
    ({"genome": "not a genome"}, "genome must be an odneat.Genome"),
    ({"fitness": float("nan")}, "fitness must be a finite number"),
    ({"fitness": "0.5"}, "fitness must be a finite number"),
    ({"energy": float("inf")}, "energy must be a finite number"),
    ({"updates_count": -5}, r"updates_count must be an int in \[0, 2\*\*53\]"),
    ({"updates_count": 10**30}, r"updates_count must be an int in \[0, 2\*\*53\]"),
    ({"updates_count": 2.0}, r"updates_count must be an int"),
])
def test_a_received_message_the_kernel_cannot_hold_is_refused_before_the_cycle(change, match):
    """A genome of another network size was accepted and failed only when a robot bred from it (mid-replacement,
    the robot's state half changed); a negative sample count raised ZeroDivisionError inside the reception kernel
    after some robots had received; a NaN fitness or energy entered the population silently."""
    cfg = OdneatConfig()
    if "genome" in change and isinstance(change["genome"], tuple):
        change["genome"] = initial_genome(*change["genome"], np.random.default_rng(1), cfg, "9.1")
    msg = _message(change.pop("genome", initial_genome(7, 2, np.random.default_rng(1), cfg, "9.1")), **change)
    swarm = OdneatSwarm(3, 7, 2, cfg, 0)
    energies, stats = swarm.energies, swarm.stats()
    exc = TypeError if match.startswith("genome must") else ValueError
    with pytest.raises(exc, match=match):
        swarm.end_step_all(np.full(3, -0.5), [[msg], [], [msg]], is_delta=True)
    with pytest.raises(exc, match=match):
        swarm.end_step_packed(np.full(3, -0.5), [msg], np.array([[True, False, True]]), is_delta=True)
    with pytest.raises(exc, match=match):
        OdneatLearner.view(swarm, 1).end_step([msg])
    assert swarm.energies.tolist() == energies.tolist() and swarm.stats() == stats  # nothing applied


def test_valid_received_messages_are_still_accepted():
    cfg = OdneatConfig()
    swarm = OdneatSwarm(3, 7, 2, cfg, 0)
    msg = _message(initial_genome(7, 2, np.random.default_rng(1), cfg, "9.1"), fitness=np.float64(0.25),
                   updates_count=np.int64(0))
    swarm.end_step_all(None, [[msg], [], [msg]])
    assert [s["genomes_accepted"] for s in swarm.stats()] == [1, 0, 1]


def _genome_dict():
    return genome_to_dict(initial_genome(2, 1, np.random.default_rng(0), OdneatConfig(), "0.1"))


def test_gene_ids_beyond_float64_precision_are_refused():
    """Innovations 2**60 + 1 and 2**60 + 2 are one number in the float64 link matrices the kernels compare: two
    different genes counted as matching (a wrong compatibility distance, a wrong tabu match, silently)."""
    d = _genome_dict()
    d["links"][0]["innovation"], d["links"][1]["innovation"] = 2**60 + 1, 2**60 + 2
    with pytest.raises(GenomeFormatError, match=r"link innovation must be an int in \[0, 2\*\*53\)"):
        genome_from_dict(d)
    nodes = (NodeGene(0, NodeType.INPUT), NodeGene(2**53, NodeType.OUTPUT))
    with pytest.raises(ValueError, match=r"node id must be an int in \[0, 2\*\*53\)"):
        Genome("x", nodes, ())
    with pytest.raises(ValueError, match="node id must be an int"):
        Genome("x", (NodeGene(0, NodeType.INPUT), NodeGene(1.5, NodeType.OUTPUT)), ())
    ok = Genome("x", (NodeGene(0, NodeType.INPUT), NodeGene(2**53 - 1, NodeType.OUTPUT)),
                (LinkGene(1, 0, 2**53 - 1, 0.5),))
    assert ok.link_matrix()[0, 2] == 2**53 - 1


@pytest.mark.parametrize("what", ["bias", "weight"])
def test_non_finite_biases_and_weights_are_refused(what):
    nodes = [NodeGene(0, NodeType.INPUT), NodeGene(1, NodeType.OUTPUT)]
    links = [LinkGene(2, 0, 1, 0.5)]
    if what == "bias":
        nodes[1] = NodeGene(1, NodeType.OUTPUT, float("nan"))
    else:
        links[0] = LinkGene(2, 0, 1, float("inf"))
    with pytest.raises(ValueError, match=f"{what} must be a finite number"):
        Genome("x", tuple(nodes), tuple(links))


def test_a_genome_file_with_a_huge_int_is_a_format_error_not_an_overflow():
    """``"weight": 10**400`` (valid JSON) raised OverflowError, which ``load_genome`` did not word as a format
    error naming the file."""
    for where, key in (("links", "weight"), ("nodes", "bias")):
        d = _genome_dict()
        d[where][0][key] = 10**400
        with pytest.raises(GenomeFormatError, match=f"{where}\\[0\\].{key} must be finite"):
            genome_from_json(json.dumps(d))
    d = _genome_dict()
    d["fitness"] = 10**400
    with pytest.raises(GenomeFormatError, match="genome.fitness must be finite"):
        individual_from_dict(d)
    for count in (-3, 10**30):
        d = _genome_dict()
        d["updates_count"] = count
        with pytest.raises(GenomeFormatError, match=r"updates_count must be in \[0, 2\*\*53\]"):
            individual_from_dict(d)


@pytest.mark.parametrize(("change", "match"), [
    ({"updates_count": -3}, "updates_count must be an int"), ({"updates_count": 10**30}, "updates_count must be an int"),
    ({"fitness": float("nan")}, "fitness must be a finite number"), ({"energy": "1"}, "energy must be a finite"),
])
def test_population_insert_refuses_records_the_arrays_cannot_hold(change, match):
    """A negative sample count made the next fitness sample divide by zero inside a kernel; 10**30 raised numpy's
    OverflowError after the genome had taken a slot (a slot in no species)."""
    cfg = OdneatConfig()
    pop = Population(cfg)
    fields = dict(fitness=0.0, updates_count=0, energy=0.0)  # noqa: C408
    fields.update(change)
    ind = Individual(initial_genome(2, 1, np.random.default_rng(0), cfg, "0.1"), **fields)
    with pytest.raises(ValueError, match=match):
        pop.insert(ind, np.random.default_rng(0), None)
    assert len(pop) == 0
    pop.insert(Individual(ind.genome), np.random.default_rng(0), None)
    assert len(pop) == 1


def test_population_and_tabu_views_check_their_row():
    """``TabuList.view(state, 2)`` on a two-row state (or any row outside it) let the tabu kernel write row 2 of
    every tabu array: a segfault. (``Population.view``'s insert happened to hit numpy's bounds check first.)"""
    out = _run_isolated("""
        import numpy as np
        from odneat import OdneatConfig, Population, TabuList, initial_genome
        from odneat.state import SwarmState

        cfg = OdneatConfig()
        st = SwarmState(2, cfg)
        g = initial_genome(2, 1, np.random.default_rng(0), cfg, "0.1")
        n = 0
        for row in (2, 10**6, -1, -10**6, 1.0, True, None):
            for view in (TabuList.view, Population.view):
                try:
                    view(st, row)
                except IndexError as exc:
                    assert "row must be a row index in [0, 2)" in str(exc), exc
                    n += 1
        for view in (TabuList.view, Population.view):
            try:
                view(object(), 0)
            except TypeError as exc:
                assert "state must be a SwarmState" in str(exc)
                n += 1
        TabuList.view(st, 1).add(g, 0)
        Population.view(st, 1).insert(__import__("odneat").Individual(g), np.random.default_rng(0), None)
        print("ok", n, len(TabuList.view(st, 1)), len(Population.view(st, 1)), len(TabuList.view(st, 0)))
    """)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.split() == ["ok", "16", "1", "1", "0"]


def test_odneat_config_bounds_what_the_arrays_and_loops_are_sized_by():
    """``OdneatConfig(pop_max=10**6)`` was accepted and the swarm then asked for 14.6 TiB (the species arrays grow
    as pop_max**2 per robot; a few thousand made a machine swap or the kernel kill the process); an int too large
    for a float in a float field raised OverflowError, not the config's error."""
    import dataclasses
    import math

    with pytest.raises(ValueError, match=r"OdneatConfig.pop_max must be an int in \[1, 1000\]"):
        OdneatConfig(pop_max=10**6)
    with pytest.raises(ValueError, match=r"OdneatConfig.tabu_capacity must be an int in \[1, 10000\]"):
        OdneatConfig(tabu_capacity=10**5)
    with pytest.raises(ValueError, match=r"OdneatConfig.add_link_tries must be an int in \[1, 1000000\]"):
        OdneatConfig(add_link_tries=10**12)
    with pytest.raises(ValueError, match=r"OdneatConfig.maturation_cycles must be an int in \[0, "):
        OdneatConfig(maturation_cycles=2**63)
    for f in dataclasses.fields(OdneatConfig):
        if f.type == "float":
            with pytest.raises(ValueError, match=f"OdneatConfig.{f.name} must"):
                OdneatConfig(**{f.name: 10**400})
    assert OdneatConfig(pop_max=1000, broadcast_range_m=math.inf).pop_max == 1000


def test_swarm_row_queries_refuse_rows_outside_the_swarm():
    swarm = OdneatSwarm(3, 7, 2, OdneatConfig(), 0)
    for query in (swarm.active_genome, swarm.robot_stats, swarm.population_genomes):
        for row in (-1, 3, 1.0):  # -1 was robot 2's (numpy's wrap-around), silently
            with pytest.raises(IndexError, match=r"robot must be a row index in \[0, 3\)"):
                query(row)
    assert swarm.active_genome(2).genome_id == "2.1"


@pytest.mark.parametrize("now", [2**63, 2**62 + 1, -1, 1.5, True, "3", None])
def test_tabu_clock_values_outside_int64_headroom_are_refused(now):
    """A clock value >= 2**63 gave numba's TypingError from the kernel; a float was truncated silently."""
    tabu = TabuList(OdneatConfig())
    g = initial_genome(3, 2, np.random.default_rng(0), OdneatConfig(), "0.1")
    for call in (lambda: tabu.add(g, now), lambda: tabu.check(g, now), lambda: tabu.find_similar(g, now),
                 lambda: tabu.purge(now), lambda: tabu.live_entries(now)):
        with pytest.raises(ValueError, match=r"now must be an int clock value in \[0, 2\*\*62\]"):
            call()
    assert len(tabu) == 0
    tabu.add(g, 2**62)  # the largest clock value still works
    assert tabu.check(g, np.int64(2**62)) and len(tabu.live_entries(2**62)) == 1
