"""Red-team regressions of the odneat package: each input below once crashed the process (a segfault in a compiled
kernel) or corrupted a swarm's state; now it is refused with a clear error. The crashing ones run in a subprocess,
so that a regression fails the test instead of killing pytest."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import numpy as np
import pytest

from odneat import (
    GenomeMessage,
    NetworkBank,
    OdneatConfig,
    OdneatLearner,
    OdneatSwarm,
    compile_genome,
    initial_genome,
)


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
