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

:class:`TabuList` is a view onto one row of a :class:`~odneat.state.SwarmState` (a robot's, or a one-row state
of its own for ``TabuList(config)``); the rules above are the kernels of :mod:`odneat.kernels`, the ones the
swarm runs when it receives genomes.
"""

from __future__ import annotations

from dataclasses import dataclass

from odneat import kernels as K
from odneat.config import OdneatConfig
from odneat.genome import Genome, is_int_in
from odneat.state import SwarmState

__all__ = ["TabuEntry", "TabuList"]

#: clock values are int64 in the kernels, and ``now - stamp`` must not overflow
_CLOCK_MAX = 2**62


def _clock(now: object) -> int:
    """``now`` as an int, or a ValueError saying what a clock value may be."""
    if not is_int_in(now, 0, _CLOCK_MAX + 1):
        raise ValueError(f"now must be an int clock value in [0, 2**62] (a cycle or received-genome count), "
                         f"got {now!r}")
    return int(now)  # type: ignore[call-overload]


@dataclass(slots=True)
class TabuEntry:
    """A tabu genome and the clock value of its last insertion or match (a snapshot)."""

    genome: Genome
    stamp: int


class TabuList:
    """One robot's tabu list; ``now`` is the robot's cycle or received-genome clock (see the module doc)."""

    def __init__(self, config: OdneatConfig) -> None:
        if not isinstance(config, OdneatConfig):
            raise TypeError(f"config must be an OdneatConfig, got {type(config).__name__}")
        self._state = SwarmState(1, config)
        self._row = 0
        self.config = config

    @classmethod
    def view(cls, state: SwarmState, row: int) -> TabuList:
        """The tabu list of row ``row`` of ``state``."""
        if not isinstance(state, SwarmState):
            raise TypeError(f"state must be a SwarmState, got {type(state).__name__}")
        tabu = cls.__new__(cls)
        tabu._state, tabu._row, tabu.config = state, state.check_row(row), state.config
        return tabu

    def __len__(self) -> int:
        return int(self._state.arrays.n_tb[self._row])

    def __repr__(self) -> str:
        return f"TabuList(entries={len(self)})"

    @property
    def entries(self) -> list[TabuEntry]:
        """The entries in insertion order (expired ones included until the next purge)."""
        st, r = self._state, self._row
        a = st.arrays
        return [TabuEntry(st.genomes[int(a.tb_key[r, t])], int(a.tb_stamp[r, t])) for t in range(int(a.n_tb[r]))]

    def live_entries(self, now: int) -> list[TabuEntry]:
        """The entries that have not expired at ``now``."""
        now = _clock(now)
        return [e for e in self.entries if now - e.stamp <= self.config.tabu_expiry]

    def purge(self, now: int) -> None:
        """Drop the expired entries."""
        a = self._state.arrays
        K._tabu_purge(self._row, _clock(now), a.tb_key, a.tb_links, a.tb_nl, a.tb_stamp, a.n_tb, a.ip)

    def add(self, genome: Genome, now: int) -> None:
        """Insert ``genome`` stamped ``now``, dropping expired and (beyond capacity) the oldest entries."""
        st = self._state
        links = genome.link_matrix()
        st.fit_links(links.shape[0])
        a = st.arrays
        K._tabu_add(self._row, st.key(genome), links, links.shape[0], _clock(now), a.tb_key, a.tb_links, a.tb_nl,
                    a.tb_stamp, a.n_tb, a.ip)

    def find_similar(self, genome: Genome, now: int) -> TabuEntry | None:
        """The first live entry closer than ``tabu_threshold`` to ``genome``, or ``None``."""
        a, r = self._state.arrays, self._row
        t = int(K._tabu_find(r, genome.link_matrix(), _clock(now), a.tb_links, a.tb_nl, a.tb_stamp, a.n_tb, a.ip,
                             a.fp))
        return None if t < 0 else TabuEntry(self._state.genomes[int(a.tb_key[r, t])], int(a.tb_stamp[r, t]))

    def check(self, genome: Genome, now: int) -> bool:
        """Whether ``genome`` is rejected; a matching entry is refreshed (stamped ``now``)."""
        a, r = self._state.arrays, self._row
        return bool(K._tabu_check(r, genome.link_matrix(), _clock(now), a.tb_links, a.tb_nl, a.tb_stamp, a.n_tb,
                                  a.ip, a.fp))
