"""What travels between robots: :class:`GenomeMessage`, a copy of the sender's active genome record (§9.1).

Delivery (who is in range, ``broadcast_range_m``) is the caller's business; odNEAT only decides when to send
and what to do with what arrives. Messages are immutable, picklable named tuples; the genome in a message is
immutable and shared, not copied.
"""

from __future__ import annotations

from typing import NamedTuple

from odneat.genome import Genome

__all__ = ["GenomeMessage"]


class GenomeMessage(NamedTuple):
    """A broadcast of the sender's active genome.

    Attributes:
        sender_id: robot id of the sender.
        genome: the active genome (structure and weights; immutable).
        fitness: the sender's running-mean fitness of that genome.
        updates_count: how many energy samples that mean holds.
        adjusted_fitness: the sender's shared fitness (fitness / species size) of the genome.
        energy: the sender's energy level when it sent (a receiver that knows the genome adds it as one
            sample).
        species_id: the sender's local species id (informational; receivers re-speciate).
        sent_cycle: the sender's control-cycle count when it sent.
    """

    sender_id: int
    genome: Genome
    fitness: float
    updates_count: int
    adjusted_fitness: float
    energy: float
    species_id: int
    sent_cycle: int

    @property
    def genome_id(self) -> str:
        """The id of the carried genome."""
        return self.genome.genome_id
