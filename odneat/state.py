"""The state of a group of odNEAT robots in named arrays: :class:`SwarmArrays`, and :class:`SwarmState`, the arrays
with the genomes their keys name.

There is one odNEAT implementation: the kernels of :mod:`odneat.kernels` on these arrays. A whole group
(:class:`odneat.swarm.OdneatSwarm`) is one ``SwarmArrays`` with a row per robot; a lone robot
(:class:`odneat.learner.OdneatLearner`), a lone population (:class:`odneat.population.Population`) or tabu
list (:class:`odneat.tabu.TabuList`) is a view onto one row, of a group's arrays or of a one-row instance of
its own. What the views hand out (members, species, entries, statistics) is read from the arrays; what they
change, they change through the kernels.
"""

from __future__ import annotations

import dataclasses
import numbers
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from odneat.config import OdneatConfig
from odneat.genome import Genome
from odneat.kernels import N_COUNTERS

__all__ = ["SwarmArrays", "SwarmState"]

I64 = NDArray[np.int64]
F64 = NDArray[np.float64]


@dataclass(eq=False)
class SwarmArrays:
    """Every robot's odNEAT state, row ``r`` of each array for robot ``r`` (``R`` robots).

    Population slots ``s < P`` (``P = pop_max + 2``: room for the insertion before an eviction); a genome is
    named by its *key* (genome ids numbered in the order the state first saw them, :meth:`SwarmState.key`):

    * ``pid[r, s]``: the key of the genome in slot ``s``; free slots are negative: -1 never used, ``-2 - k`` the
      slot last held genome ``k`` (so an evicted genome stays readable until the slot is reused);
    * ``pfit``, ``pcnt``: the genome's running-mean fitness and its sample count;
    * ``pen``: its energy record (the sender's energy for a received genome, ``e_default`` for a new
      controller, the energy at its replacement for a past controller; the active genome's is ``energy[r]``);
    * ``pspid``: its species id; ``ptopo``: an id of its topology (equal for equal gene sets, weights ignored;
      0 without ``topological_equality``);
    * ``plinks[r, s, :pnl[r, s]]``: its enabled links, :meth:`~odneat.genome.Genome.link_matrix` rows
      ``(innovation, from, to, weight)``.

    Species, in creation order ``q < n_sp[r]``: ``sp_id[r, q]`` and the member slots in insertion order
    ``sp_mem[r, q, :sp_n[r, q]]``; ``next_sp[r]`` the next species id; ``n_pop[r]`` the population size.

    The tabu list, in insertion order ``t < n_tb[r]`` (``T = tabu_capacity + 1``): genome key ``tb_key``, links
    ``tb_links[r, t, :tb_nl[r, t]]`` and stamp ``tb_stamp`` (the clock of its insertion or last match).

    The robot: ``act[r]`` the active slot (-1: none), ``energy``, ``age`` (cycles since the controller was
    installed), ``cycle`` (cycles completed), ``flags`` (the last cycle end's
    :data:`~odneat.kernels.FLAG_REPLACE` / :data:`~odneat.kernels.FLAG_BROADCAST` bits) and ``ctr[r]`` the
    counters named by :data:`odneat.kernels.COUNTERS`.

    Parameters (from the :class:`~odneat.config.OdneatConfig`, the same for every row): ``ip`` integers and
    switches, ``fp`` distance coefficients and thresholds, ``e_lim`` ``(e_min, e_max)``.
    """

    pid: I64
    pfit: F64
    pcnt: I64
    pen: F64
    pspid: I64
    ptopo: I64
    plinks: F64
    pnl: I64
    sp_id: I64
    sp_n: I64
    sp_mem: I64
    n_sp: I64
    next_sp: I64
    n_pop: I64
    tb_key: I64
    tb_links: F64
    tb_nl: I64
    tb_stamp: I64
    n_tb: I64
    act: I64
    energy: F64
    age: I64
    cycle: I64
    flags: I64
    ctr: I64
    ip: I64
    fp: F64
    e_lim: F64

    @classmethod
    def empty(cls, n_robots: int, config: OdneatConfig, n_links: int = 8) -> SwarmArrays:
        """Arrays for ``n_robots`` robots without genomes, links room for ``n_links`` enabled links (it grows)."""
        R, P, T, L = n_robots, config.pop_max + 2, config.tabu_capacity + 1, n_links

        def i(*shape: int) -> I64:
            return np.zeros(shape, dtype=np.int64)

        def f(*shape: int) -> F64:
            return np.zeros(shape, dtype=np.float64)

        return cls(
            pid=np.full((R, P), -1, dtype=np.int64), pfit=f(R, P), pcnt=i(R, P), pen=f(R, P), pspid=i(R, P),
            ptopo=i(R, P), plinks=f(R, P, L, 4), pnl=i(R, P),
            sp_id=i(R, P), sp_n=i(R, P), sp_mem=i(R, P, P), n_sp=i(R), next_sp=i(R), n_pop=i(R),
            tb_key=i(R, T), tb_links=f(R, T, L, 4), tb_nl=i(R, T), tb_stamp=i(R, T), n_tb=i(R),
            act=np.full(R, -1, dtype=np.int64), energy=f(R), age=i(R), cycle=i(R), flags=i(R), ctr=i(R, N_COUNTERS),
            ip=np.array([
                config.pop_max, config.tabu_expiry, config.tabu_capacity,
                config.tabu_expiry_policy == "last_k_received", config.reference_nan_distance,
                config.jbot_eviction_order, config.single_species, config.tabu and config.exchange,
                config.reference_mean_normalisation, config.topological_equality,
            ], dtype=np.int64),
            fp=np.array([config.c_excess, config.c_disjoint, config.c_weight, config.compat_threshold,
                         config.tabu_threshold], dtype=np.float64),
            e_lim=np.array([config.e_min, config.e_max], dtype=np.float64),
        )

    @property
    def n_links(self) -> int:
        """Room for enabled links per genome."""
        return int(self.plinks.shape[2])

    def read_only(self) -> SwarmArrays:
        """The same arrays as read-only views (what the kernels index with must not be written from outside)."""
        views = {}
        for fld in dataclasses.fields(self):
            v = getattr(self, fld.name).view()
            v.flags.writeable = False
            views[fld.name] = v
        return SwarmArrays(**views)


class SwarmState:
    """:class:`SwarmArrays` and the :class:`~odneat.genome.Genome` objects their keys name.

    Genome ids are the genomes' identity (docs/odneat_algorithm.md §9.2): every genome that enters the arrays
    (initial, bred or received) gets a key on its first appearance. Keys are only ever compared for equality
    (with each other and with the arrays), so the state may renumber them: :meth:`compact` forgets the genomes
    that no array names any more (a population slot, the last genome of a freed slot, a tabu entry) and renumbers
    the rest in the same order, and topology ids likewise; a forgotten genome that comes back gets a new key.
    :meth:`maybe_compact` does that whenever the registry has doubled since the last time (at least
    :attr:`COMPACT_MIN` genomes), so a deployment of any length keeps memory bounded by what the robots hold
    (without it, about 400 genomes accumulated per 10,000 steps with 20 robots), and the results are unchanged
    (tests/odneat/test_odneat_recorded.py replays the recorded runs compacting at every chance).
    """

    #: the registry size below which :meth:`maybe_compact` does nothing
    COMPACT_MIN = 1024

    def __init__(self, n_robots: int, config: OdneatConfig, n_links: int = 8) -> None:
        self.config = config
        self.arrays = SwarmArrays.empty(n_robots, config, n_links)
        self.n_rows = n_robots
        self._keys: dict[str, int] = {}
        self.genomes: list[Genome] = []  # by key
        self._topologies: dict[Any, int] = {}
        self._compact_at = self.COMPACT_MIN

    def check_row(self, row: object) -> int:
        """``row`` as an int if it is a row of this state's arrays (the kernels index rows unchecked), else
        IndexError."""
        if isinstance(row, bool) or not isinstance(row, numbers.Integral) or not 0 <= row < self.n_rows:
            raise IndexError(f"row must be a row index in [0, {self.n_rows}), got {row!r}")
        return int(row)

    # --- bounded memory ---------------------------------------------------------------------------------------
    def maybe_compact(self) -> bool:
        """:meth:`compact` if the registry reached twice its size after the last compaction (and at least
        ``COMPACT_MIN``); returns whether it did. Amortised O(1) per genome."""
        if len(self.genomes) < self._compact_at and len(self._topologies) < self._compact_at:
            return False
        self.compact()
        self._compact_at = max(self.COMPACT_MIN, 2 * len(self.genomes), 2 * len(self._topologies))
        return True

    def compact(self) -> None:
        """Forget the genomes (and topology ids) no array names; renumber the kept ones in their order."""
        a = self.arrays
        pid = a.pid
        used = np.zeros(len(self.genomes), dtype=bool)
        live = pid >= 0
        freed = pid <= -2
        used[pid[live]] = True
        used[-2 - pid[freed]] = True
        in_tabu = np.arange(a.tb_key.shape[1])[None, :] < a.n_tb[:, None]
        used[a.tb_key[in_tabu]] = True
        new = np.cumsum(used) - 1  # monotone: the kept keys keep their order
        pid[live] = new[pid[live]]
        pid[freed] = -2 - new[-2 - pid[freed]]
        a.tb_key[in_tabu] = new[a.tb_key[in_tabu]]
        self.genomes = [self.genomes[k] for k in np.flatnonzero(used).tolist()]
        self._keys = {g.genome_id: k for k, g in enumerate(self.genomes)}
        if self._topologies:  # ids of the topologies live slots have (1, 2, ... in their order; 0 elsewhere)
            ptopo = a.ptopo
            alive = np.unique(ptopo[live])
            alive = alive[alive > 0]
            remap = np.zeros(len(self._topologies) + 1, dtype=np.int64)
            remap[alive] = np.arange(1, alive.shape[0] + 1)
            ptopo[...] = remap[ptopo]
            self._topologies = {k: int(remap[t]) for k, t in self._topologies.items() if remap[t] > 0}

    # --- genomes --------------------------------------------------------------------------------------------
    def key(self, genome: Genome) -> int:
        """The key of ``genome``'s id (a new one on its first appearance)."""
        gid = genome.genome_id
        k = self._keys.get(gid)
        if k is None:
            k = self._keys[gid] = len(self.genomes)
            self.genomes.append(genome)
        return k

    def key_of(self, genome_id: str) -> int:
        """The key of ``genome_id``, or -1 if this state never saw it."""
        return self._keys.get(genome_id, -1)

    def topology(self, genome: Genome) -> int:
        """An id of ``genome.topology_key`` (equal exactly for equal keys), 0 without ``topological_equality``."""
        if not self.config.topological_equality:
            return 0
        k = genome.topology_key
        t = self._topologies.get(k)
        if t is None:
            t = self._topologies[k] = len(self._topologies) + 1
        return t

    def slot_genome(self, r: int, slot: int) -> Genome:
        """The genome in (or, for a freed slot, last in) ``slot`` of row ``r``."""
        k = int(self.arrays.pid[r, slot])
        return self.genomes[k if k >= 0 else -2 - k]

    def slot_of(self, r: int, genome_id: str) -> int:
        """The slot of row ``r`` holding ``genome_id``, or -1."""
        k = self._keys.get(genome_id)
        if k is None:
            return -1
        hit = np.flatnonzero(self.arrays.pid[r] == k)
        return int(hit[0]) if hit.shape[0] else -1

    # --- writing --------------------------------------------------------------------------------------------
    def fit_links(self, n: int) -> None:
        """Grow the link room to hold ``n`` enabled links (population slots and tabu entries)."""
        a = self.arrays
        L = a.n_links
        if n <= L:
            return
        L2 = max(n, 2 * L)
        for name in ("plinks", "tb_links"):
            old = getattr(a, name)
            new = np.zeros(old.shape[:2] + (L2, 4), dtype=np.float64)
            new[:, :, :L] = old
            setattr(a, name, new)

    def new_slot(self, r: int, genome: Genome, fitness: float, count: int, energy: float) -> int:
        """Write ``genome`` with its record into row ``r``'s first free slot (not yet in a species)."""
        links = genome.link_matrix()
        self.fit_links(links.shape[0])
        a = self.arrays
        slot = int(np.flatnonzero(a.pid[r] < 0)[0])
        a.pid[r, slot] = self.key(genome)
        a.ptopo[r, slot] = self.topology(genome)
        a.pfit[r, slot] = fitness
        a.pcnt[r, slot] = count
        a.pen[r, slot] = energy
        a.plinks[r, slot, : links.shape[0]] = links
        a.pnl[r, slot] = links.shape[0]
        return slot
