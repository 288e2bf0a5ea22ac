"""The tabu list: a short memory of poor genomes that filters received genomes (docs/odneat_algorithm.md §8).

Evicted genomes enter the list. A received genome that is not already in the population is rejected when its
compatibility distance to an entry is below ``tabu_threshold``; the first such entry (in insertion order) is
refreshed. Entries expire lazily, by stamps instead of per-cycle timers (the same result, no per-cycle work):

* ``"cycles_since_match"`` (JBotEvolver): each entry's timer is 0 when it is inserted or refreshed and goes up
  by one at the end of every receive step; it is dropped when the timer reaches ``tabu_expiry``. So an entry
  stamped in cycle ``c`` can still match up to cycle ``c + tabu_expiry`` and is gone after it.
* ``"last_k_received"`` (the EC-2015 reading): the clock counts received genomes instead of cycles, so an
  entry is dropped once ``tabu_expiry`` received genomes in a row did not match it.

At most ``tabu_capacity`` entries are kept; inserting beyond that drops the oldest-stamped entries first.
"""

from __future__ import annotations

from dataclasses import dataclass

from odneat.config import OdneatConfig
from odneat.distance import _distance
from odneat.genome import Genome

__all__ = ["TabuEntry", "TabuList"]


@dataclass(slots=True)
class TabuEntry:
    """A tabu genome and the clock value of its last insertion or match."""

    genome: Genome
    stamp: int


class TabuList:
    """One robot's tabu list; ``now`` is the learner's cycle or received-genome clock (see the module doc)."""

    def __init__(self, config: OdneatConfig) -> None:
        self.config = config
        self.entries: list[TabuEntry] = []

    def __len__(self) -> int:
        return len(self.entries)

    def _alive(self, entry: TabuEntry, now: int) -> bool:
        return now - entry.stamp <= self.config.tabu_expiry

    def purge(self, now: int) -> None:
        """Drop the expired entries."""
        self.entries = [e for e in self.entries if self._alive(e, now)]

    def add(self, genome: Genome, now: int) -> None:
        """Insert ``genome`` stamped ``now``, dropping expired and (beyond capacity) the oldest entries."""
        self.purge(now)
        self.entries.append(TabuEntry(genome, now))
        excess = len(self.entries) - self.config.tabu_capacity
        if excess > 0:
            oldest = sorted(range(len(self.entries)), key=lambda k: (self.entries[k].stamp, k))[:excess]
            drop = set(oldest)
            self.entries = [e for k, e in enumerate(self.entries) if k not in drop]

    def find_similar(self, genome: Genome, now: int) -> TabuEntry | None:
        """The first live entry closer than ``tabu_threshold`` to ``genome``, or ``None``."""
        entries = self.entries
        if not entries:
            return None
        cfg = self.config
        a = genome.link_matrix()
        oldest = now - cfg.tabu_expiry  # alive: now - stamp <= tabu_expiry (as _alive)
        ce, cd, cw, nan_mode, threshold = (
            cfg.c_excess, cfg.c_disjoint, cfg.c_weight, cfg.reference_nan_distance, cfg.tabu_threshold
        )
        for entry in entries:
            if entry.stamp < oldest:
                continue
            if _distance(a, entry.genome.link_matrix(), ce, cd, cw, nan_mode) < threshold:
                return entry
        return None

    def check(self, genome: Genome, now: int) -> bool:
        """Whether ``genome`` is rejected; a matching entry is refreshed (stamped ``now``)."""
        entry = self.find_similar(genome, now)
        if entry is None:
            return False
        entry.stamp = now
        return True

    def live_entries(self, now: int) -> list[TabuEntry]:
        """The entries that have not expired at ``now``."""
        return [e for e in self.entries if self._alive(e, now)]
