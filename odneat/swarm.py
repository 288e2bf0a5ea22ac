"""All robots of a group at once: :class:`OdneatSwarm`, the odNEAT implementation.

Every robot's population, species, tabu list, energy, age and counters live in the named arrays of
:class:`~odneat.state.SwarmArrays` (row ``r``: robot ``r``), and the per-cycle work (energy, ageing, fitness
samples, receiving genomes, tabu checks, speciation, eviction, the broadcast probability) runs in the compiled
kernels of :mod:`odneat.kernels`, one call for all robots. Only the rare events stay in Python: building a child
genome (parent selection is a kernel; crossover, mutation: :mod:`odneat.crossover`, :mod:`odneat.mutation`) and
compiling its network. Each robot has its own generator, spawned from ``np.random.SeedSequence(seed)``, so one
seed reproduces a run.

The readable per-robot API is a view onto one row: :meth:`OdneatSwarm.population` (a
:class:`~odneat.population.Population`), :meth:`OdneatSwarm.tabu_list` (a :class:`~odneat.tabu.TabuList`),
``OdneatLearner.view(swarm, r)`` (a :class:`~odneat.learner.OdneatLearner`); a lone
:class:`~odneat.learner.OdneatLearner` is a one-robot swarm. Driving the robots one by one, or all together,
gives the same run bit for bit.
"""

from __future__ import annotations

import itertools
import numbers
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from odneat import kernels as K
from odneat.channel import GenomeMessage
from odneat.config import OdneatConfig
from odneat.crossover import crossover
from odneat.genome import Genome, check_records, genome_id_for, initial_genome
from odneat.innovation import InnovationCounter, check_io_sizes
from odneat.kernels import quiet_cycle
from odneat.mutation import mutate
from odneat.network import NetworkBank, _read_only, as_inputs, compile_genome
from odneat.population import Population
from odneat.state import SwarmArrays, SwarmState
from odneat.tabu import TabuList

__all__ = ["OdneatSwarm", "check_robot_ids", "quiet_cycle", "spawn_generators"]


def spawn_generators(n: int, seed: int | np.random.SeedSequence) -> list[np.random.Generator]:
    """``n`` independent generators spawned from ``SeedSequence(seed)`` (the swarm's robots use these)."""
    if isinstance(seed, np.random.SeedSequence):
        ss = seed
    elif isinstance(seed, numbers.Integral) and not isinstance(seed, bool):
        ss = np.random.SeedSequence(int(seed))
    else:
        raise TypeError(f"seed must be an int or a numpy.random.SeedSequence, got {seed!r}")
    return [np.random.default_rng(child) for child in ss.spawn(n)]


def check_robot_ids(n_robots: int, robot_ids: Sequence[int] | None) -> list[int]:
    """``robot_ids`` (default ``0 .. n_robots - 1``) as a list, after checking ``n_robots`` and that they are distinct."""
    if isinstance(n_robots, bool) or not isinstance(n_robots, numbers.Integral) or n_robots < 1:
        raise ValueError(f"n_robots must be an int >= 1, got {n_robots!r}")
    ids = list(range(n_robots)) if robot_ids is None else list(robot_ids)
    if len(ids) != n_robots or len(set(ids)) != n_robots:
        raise ValueError(f"robot_ids must be {n_robots} distinct ints, got {robot_ids!r}")
    return ids


class OdneatSwarm:
    """One odNEAT learner per robot, in arrays, stepped together (see the module docstring).

    Args:
        n_robots: number of robots; robot ``i`` has robot id ``robot_ids[i]`` (default ``i``).
        n_inputs, n_outputs: network sizes (the same for every robot).
        config: the parameters (shared).
        seed: an int or a SeedSequence; robot ``i`` uses ``SeedSequence(seed).spawn(n_robots)[i]``.
        robot_ids: optional distinct robot ids.

    One control cycle: :meth:`act_all` (every network steps once), then :meth:`end_step_all` (the energies, the
    genomes received since the last cycle, the cycle's end: :mod:`odneat.learner` gives the exact order); it
    returns per robot the message to deliver to the robots in range, or ``None``.

    A swarm is driven by one thread at a time (it has no lock: calls from two threads at once interleave its
    cycles, so the run no longer follows from its seed). That cannot make a kernel read or write out of bounds:
    every kernel checks the sizes and indices of the arrays it is given, and a caller's cached
    :meth:`quiet_args` keep the arrays they name alive after the bank grows.
    """

    def __init__(
        self,
        n_robots: int,
        n_inputs: int,
        n_outputs: int,
        config: OdneatConfig,
        seed: int | np.random.SeedSequence,
        *,
        robot_ids: Sequence[int] | None = None,
    ) -> None:
        ids = check_robot_ids(n_robots, robot_ids)
        self._setup(ids, spawn_generators(len(ids), seed), n_inputs, n_outputs, config)

    @classmethod
    def from_generators(
        cls,
        generators: Sequence[np.random.Generator],
        n_inputs: int,
        n_outputs: int,
        config: OdneatConfig,
        *,
        robot_ids: Sequence[int] | None = None,
    ) -> OdneatSwarm:
        """A swarm whose robot ``i`` draws from ``generators[i]`` (shared, not copied)."""
        gens = list(generators)
        for g in gens:
            if not isinstance(g, np.random.Generator):
                raise TypeError(f"rng must be a numpy.random.Generator, got {type(g).__name__}")
        ids = check_robot_ids(len(gens), robot_ids)
        swarm = cls.__new__(cls)
        swarm._setup(ids, gens, n_inputs, n_outputs, config)
        return swarm

    def _setup(self, ids: list[int], rngs: list[np.random.Generator], n_inputs: int, n_outputs: int,
               config: OdneatConfig) -> None:
        if not isinstance(config, OdneatConfig):
            raise TypeError(f"config must be an OdneatConfig, got {type(config).__name__}")
        check_io_sizes(n_inputs, n_outputs)
        self._innov = [InnovationCounter(rid) for rid in ids]  # validates the ids
        R = len(ids)
        self.config = config
        self.robot_ids = ids
        self.n_robots = R
        self.n_inputs = n_inputs
        self.n_outputs = n_outputs
        self.rngs = rngs
        self._state = SwarmState(R, config, n_links=n_inputs * n_outputs + 8)
        self._a = self._state.arrays
        self._bank = NetworkBank(R, n_inputs, n_outputs, config.activation_slope)
        self._all_delta = np.ones(R, dtype=np.bool_)
        self._no_delta = np.zeros(R, dtype=np.bool_)
        self._tick_args = (
            float(config.e_min), int(config.effective_maturation_cycles), int(config.fitness_sample_every),
            int(config.broadcast_period) if config.exchange else 0,
        )
        self._flagged = 0  # quiet_step's result, for finish_flagged
        self._quiet_cache: tuple | None = None
        self._rng_list = K.rng_list(rngs)
        a = self._a
        for r, rid in enumerate(ids):
            a.ctr[r, K._K] = 1
            g = initial_genome(n_inputs, n_outputs, rngs[r], config, genome_id_for(rid, 1))
            slot = self._state.new_slot(r, g, 0.0, 0, config.e_default)
            self._insert(r, slot, protect=slot)
            self._install(r, slot)

    # --- the per-cycle API ----------------------------------------------------------------------------------
    def act_all(self, inputs: ArrayLike) -> NDArray[np.float64]:
        """Step every robot's network once; ``inputs`` has shape ``(n_robots, n_inputs)``, the result
        ``(n_robots, n_outputs)`` (float64 in [0, 1])."""
        return self._bank._forward_rows(as_inputs(inputs, self.n_robots, self.n_inputs), 0)  # (the shape checked)

    def update_energies(self, values: ArrayLike, *, is_delta: bool | ArrayLike = False) -> None:
        """Set (or, where ``is_delta``, add) every robot's energy, clamped to [e_min, e_max]."""
        v = np.ascontiguousarray(values, dtype=np.float64)
        if v.shape != (self.n_robots,):
            raise ValueError(f"energy values must have shape ({self.n_robots},), got {np.shape(values)}")
        if isinstance(is_delta, (bool, np.bool_)):
            mask = self._all_delta if is_delta else self._no_delta
        else:
            mask = np.ascontiguousarray(is_delta, dtype=np.bool_)
            if mask.shape != (self.n_robots,):
                raise ValueError(
                    f"is_delta must be a bool or have shape ({self.n_robots},), got {np.shape(is_delta)}"
                )
        bad = K._apply_energy(self._a.energy, v, mask, self.config.e_min, self.config.e_max)
        if bad >= 0:
            raise ValueError(f"energy value of robot {bad} is NaN")

    def end_step_all(
        self,
        energy_or_deltas: ArrayLike | None = None,
        inboxes: Sequence[Sequence[GenomeMessage] | None] | None = None,
        *,
        is_delta: bool | ArrayLike = False,
    ) -> list[GenomeMessage | None]:
        """Apply the energies, then every robot's end of cycle (:mod:`odneat.learner`: received genomes, age,
        replacement, fitness sample, maybe a broadcast).

        Args:
            energy_or_deltas: ``(n_robots,)`` new energies, or additions where ``is_delta`` (a bool for all
                robots or an ``(n_robots,)`` mask); ``None`` leaves the energies unchanged.
            inboxes: per robot, the messages received since the last cycle (``None`` or empty: none).
        Returns:
            per robot, the message it broadcasts this cycle or ``None``.
        """
        packed = None
        if inboxes is not None:
            if len(inboxes) != self.n_robots:
                raise ValueError(f"inboxes must have one entry per robot ({self.n_robots}), got {len(inboxes)}")
            if self.config.exchange and any(inboxes):
                packed = self._pack_lists(inboxes)
        return self._end_step(energy_or_deltas, packed, is_delta)

    def end_step_packed(
        self,
        energy_or_deltas: ArrayLike | None,
        messages: Sequence[GenomeMessage],
        received: ArrayLike,
        *,
        is_delta: bool | ArrayLike = False,
    ) -> list[GenomeMessage | None]:
        """:meth:`end_step_all` with the swarm's inboxes given once: robot i's inbox is every ``messages[k]``
        with ``received[k, i]`` (a ``(len(messages), n_robots)`` bool array), in order of k. The same results
        as passing those lists; a broadcast channel that delivers one message to many robots is cheaper so."""
        rec = np.asarray(received)
        if rec.dtype != np.bool_ or rec.shape != (len(messages), self.n_robots):
            raise ValueError(f"received must be a bool array of shape ({len(messages)}, {self.n_robots}) "
                             f"(messages x robots), got {rec.dtype} {rec.shape}")
        for msg in messages:
            if not isinstance(msg, GenomeMessage):
                raise TypeError(f"messages must be GenomeMessage, got {type(msg).__name__}")
        packed = self._pack_matrix(messages, rec) if self.config.exchange and rec.any() else None
        return self._end_step(energy_or_deltas, packed, is_delta)

    def quiet_step(self, energy_or_deltas: NDArray[np.float64], is_delta: NDArray[np.bool_],
                   inputs: NDArray[np.float64], out: NDArray[np.float64]) -> int:
        """A cycle without received genomes, fused: :meth:`end_step_all` ``(energy_or_deltas, None, is_delta=
        is_delta)`` and, when that flags no robot (no replacement, no broadcast: the common cycle), every
        network's step on ``inputs`` into ``out`` (what :meth:`act_all` returns), in one compiled call.

        Returns 0 when both are done. Otherwise (some robot was flagged) the cycle's end is done but no network
        stepped: :meth:`finish_flagged` returns what :meth:`end_step_all` would have, and then :meth:`act_all`.
        A NaN energy raises, with nothing changed.
        """
        R = self.n_robots
        for name, arr, dtype, shape in (("energy_or_deltas", energy_or_deltas, np.float64, (R,)),
                                        ("is_delta", is_delta, np.bool_, (R,)),
                                        ("inputs", inputs, np.float64, (R, self.n_inputs)),
                                        ("out", out, np.float64, (R, self.n_outputs))):
            if type(arr) is not np.ndarray or arr.dtype != dtype or arr.shape != shape or not arr.flags.c_contiguous \
                    or (name == "out" and not arr.flags.writeable):
                raise ValueError(f"quiet_step: {name} must be a C-contiguous{' writable' if name == 'out' else ''} "
                                 f"{np.dtype(dtype).name} array of shape {shape}, got {type(arr).__name__} "
                                 f"{getattr(arr, 'dtype', '')} {getattr(arr, 'shape', '')}")
        a = self.quiet_args()
        flagged = quiet_cycle(energy_or_deltas, is_delta, *a[:12], inputs, out, *a[12:])
        if flagged < 0:
            self.update_energies(energy_or_deltas, is_delta=is_delta)  # raises the NaN error
        self.quiet_flagged(flagged)
        return flagged

    def quiet_args(self) -> tuple:
        """The arguments of :func:`odneat.kernels.quiet_cycle` but the first two (energies, mask) and the inputs
        and outputs in the middle, as one tuple: ``args[:12]`` come before the inputs, ``args[12:]`` after the
        outputs (cached; rebuilt when the network bank reallocates; the arrays the kernel indexes with are
        read-only views). For a caller that fuses more work into one compiled call: ``flagged = quiet_cycle(values, is_delta, *args[:12], inputs, out, *args[12:])`` on
        C-contiguous float64 ``(n_robots,)``, bool ``(n_robots,)``, float64 ``(n_robots, n_inputs)`` and
        ``(n_robots, n_outputs)`` arrays (the kernel checks their shapes and raises ValueError), then
        :meth:`quiet_flagged`."""
        bank = self._bank
        if self._quiet_cache is None or self._quiet_cache[0] != bank.generation:
            a = self._a
            ro = _read_only  # what the kernel indexes with: it only reads those
            self._quiet_cache = (bank.generation, (
                ro(a.e_lim), a.energy, a.age, a.cycle, a.flags, ro(a.act), a.pfit, a.pcnt, *self._tick_args,
                bank.act, ro(bank.order), ro(bank.bias), ro(bank.ptr), ro(bank.src), ro(bank.weight), ro(bank.n_eval),
                bank.slope))
        return self._quiet_cache[1]

    def quiet_flagged(self, flagged: int) -> None:
        """Record a fused caller's :func:`~odneat.kernels.quiet_cycle` result (as :meth:`quiet_step` does), for
        :meth:`finish_flagged`."""
        self._flagged = int(flagged)

    def finish_flagged(self) -> list[GenomeMessage | None]:
        """After :meth:`quiet_step` returned non-zero: the flagged robots' replacements and broadcasts."""
        flagged, self._flagged = self._flagged, 0
        return self._after_tick(flagged)

    # --- state ----------------------------------------------------------------------------------------------
    @property
    def energies(self) -> NDArray[np.float64]:
        """Every robot's energy (a copy)."""
        return self._a.energy.copy()

    @property
    def ages(self) -> NDArray[np.int64]:
        """Every robot's controller age in cycles (a copy)."""
        return self._a.age.copy()

    @property
    def fitnesses(self) -> NDArray[np.float64]:
        """Every robot's active-genome fitness (a copy)."""
        return self._a.pfit[np.arange(self.n_robots), self._a.act].copy()

    @property
    def arrays(self) -> SwarmArrays:
        """The swarm's arrays (:class:`~odneat.state.SwarmArrays`: every field documented there), as read-only
        views: live, but only the swarm writes them."""
        return self._a.read_only()

    def active_genome(self, robot: int) -> Genome:
        """The genome now driving robot ``robot`` (row index)."""
        robot = self._row(robot)
        return self._state.slot_genome(robot, int(self._a.act[robot]))

    def population(self, robot: int) -> Population:
        """Robot ``robot``'s population (a live view)."""
        return Population.view(self._state, self._row(robot))

    def tabu_list(self, robot: int) -> TabuList:
        """Robot ``robot``'s tabu list (a live view)."""
        return TabuList.view(self._state, self._row(robot))

    def population_genomes(self, robot: int) -> list[Genome]:
        """Robot ``robot``'s population: the genomes of its species (creation order), members in insertion order."""
        robot = self._row(robot)
        a, st = self._a, self._state
        return [
            st.slot_genome(robot, int(s))
            for q in range(int(a.n_sp[robot]))
            for s in a.sp_mem[robot, q, : a.sp_n[robot, q]]
        ]

    def robot_stats(self, robot: int) -> dict[str, Any]:
        """Counters and sizes of robot ``robot``: controllers_generated (the initial one included), replacements,
        hidden_nodes and links (enabled) of the active genome, genomes_received / _accepted / _rejected_tabu /
        _known (a fitness sample added) / _dropped_duplicate (topological equality), broadcasts, species_count,
        population_size, energy, age, fitness, genome_id, cycle."""
        a, r = self._a, self._row(robot)
        c = a.ctr[r]
        g = self.active_genome(r)
        return {
            "controllers_generated": int(c[K._K]),
            "replacements": int(c[K._REPLACEMENTS]),
            "hidden_nodes": g.n_hidden,
            "links": g.n_enabled_links,
            "genomes_received": int(c[K._RECEIVED]),
            "genomes_accepted": int(c[K._ACCEPTED]),
            "genomes_rejected_tabu": int(c[K._REJECTED]),
            "genomes_known": int(c[K._KNOWN]),
            "genomes_dropped_duplicate": int(c[K._DROPPED]),
            "broadcasts": int(c[K._BROADCASTS]),
            "species_count": int(a.n_sp[r]),
            "population_size": int(a.n_pop[r]),
            "energy": float(a.energy[r]),
            "age": int(a.age[r]),
            "fitness": float(a.pfit[r, a.act[r]]),
            "genome_id": g.genome_id,
            "cycle": int(a.cycle[r]),
        }

    def stats(self) -> list[dict[str, Any]]:
        """:meth:`robot_stats` of every robot."""
        return [self.robot_stats(r) for r in range(self.n_robots)]

    def __repr__(self) -> str:
        return f"OdneatSwarm(n_robots={self.n_robots}, n_inputs={self.n_inputs}, n_outputs={self.n_outputs})"

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        del state["_rng_list"]  # compiled views of self.rngs: rebuilt on unpickling
        state["_quiet_cache"] = None
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._rng_list = K.rng_list(self.rngs)

    # --- one robot (OdneatLearner's cycle) ------------------------------------------------------------------
    def _update_energy_row(self, r: int, value: float, is_delta: bool) -> float:
        """Robot ``r``'s energy set (or added to), clamped; returns it."""
        sl = slice(r, r + 1)
        bad = K._apply_energy(self._a.energy[sl], np.array([value], dtype=np.float64), np.array([is_delta]),
                              self.config.e_min, self.config.e_max)
        if bad >= 0:
            raise ValueError("update_energy got NaN")
        return float(self._a.energy[r])

    def _end_step_row(self, r: int, received: Iterable[GenomeMessage] | None) -> GenomeMessage | None:
        """Robot ``r``'s end of cycle alone (the others untouched): its received genomes, then the cycle's end."""
        if received:
            if isinstance(received, GenomeMessage):
                raise TypeError("received must be a list of GenomeMessage, got a single GenomeMessage")
            if self.config.exchange:
                boxes: list[Sequence[GenomeMessage] | None] = [None] * self.n_robots
                boxes[r] = list(received)
                self._receive_packed(*self._pack_lists(boxes))
        a, sl = self._a, slice(r, r + 1)
        if not K._tick(a.energy[sl], a.age[sl], a.cycle[sl], a.flags[sl], _read_only(a.act[sl]), a.pfit[sl],
                       a.pcnt[sl], *self._tick_args):
            return None
        return self._after_rows(np.array([r], dtype=np.int64))[r]

    # --- internals ------------------------------------------------------------------------------------------
    def _row(self, robot: int) -> int:
        if isinstance(robot, bool) or not isinstance(robot, numbers.Integral) or not 0 <= robot < self.n_robots:
            raise IndexError(f"robot must be a row index in [0, {self.n_robots}), got {robot!r}")
        return int(robot)

    def _end_step(self, energy_or_deltas: ArrayLike | None, packed: tuple | None,
                  is_delta: bool | ArrayLike) -> list[GenomeMessage | None]:
        """The body of :meth:`end_step_all`; ``packed``: the received messages (``_pack_lists``) or None."""
        a = self._a
        if energy_or_deltas is not None and packed is None and type(energy_or_deltas) is np.ndarray \
                and energy_or_deltas.shape == (self.n_robots,) and energy_or_deltas.dtype == np.float64 \
                and type(is_delta) is np.ndarray and is_delta.shape == (self.n_robots,) and is_delta.dtype == np.bool_:
            # the common cycle: energies and the cycle's end in one call (-1: a NaN energy, nothing changed)
            flagged = K._energy_tick(energy_or_deltas, is_delta, a.e_lim, a.energy, a.age, a.cycle, a.flags, a.act,
                                     a.pfit, a.pcnt, *self._tick_args)
            if flagged < 0:
                self.update_energies(energy_or_deltas, is_delta=is_delta)  # raises the NaN error
        else:
            if energy_or_deltas is not None:
                self.update_energies(energy_or_deltas, is_delta=is_delta)
            if packed is not None:
                self._receive_packed(*packed)
            # act read-only, as quiet_cycle passes it: one compiled version of _tick serves both
            flagged = K._tick(a.energy, a.age, a.cycle, a.flags, _read_only(a.act), a.pfit, a.pcnt, *self._tick_args)
        return self._after_tick(flagged)

    def _after_tick(self, flagged: int) -> list[GenomeMessage | None]:
        """Replacements and broadcasts of the robots the cycle's end flagged; per robot its message or None."""
        if not flagged:
            return [None] * self.n_robots
        return self._after_rows(np.flatnonzero(self._a.flags))

    def _after_rows(self, rows: NDArray[np.int64]) -> list[GenomeMessage | None]:
        """Replacements, then broadcast draws, of the flagged ``rows``."""
        a = self._a
        flags = a.flags
        out: list[GenomeMessage | None] = [None] * self.n_robots
        for r in rows[(flags[rows] & K.FLAG_REPLACE) != 0].tolist():
            self._replace(r)
        bc = rows[(flags[rows] & K.FLAG_BROADCAST) != 0]
        if bc.shape[0]:
            sent = np.empty(bc.shape[0], dtype=np.int64)
            k = K._broadcast_draws(bc, self._rng_list, sent, a.act, a.pspid, a.sp_id, a.sp_n, a.sp_mem, a.n_sp, a.pfit,
                                   self.config.reference_mean_normalisation)
            for r in sent[:k].tolist():
                out[r] = self._message(r)
        self._state.maybe_compact()  # bred genomes enter the registry here: keep it bounded
        return out

    def _insert(self, r: int, slot: int, protect: int) -> int:
        a = self._a
        # robot r's own generator (the object in the generator list): the argument types of _receive's call
        return int(K._insert(r, slot, protect, self.rngs[r], a.pid, a.pfit, a.pspid, a.plinks, a.pnl, a.sp_id,
                             a.sp_n, a.sp_mem, a.n_sp, a.next_sp, a.n_pop, a.ip, a.fp))

    def _tabu_add_slot(self, r: int, slot: int, now: int) -> None:
        a = self._a
        key = int(a.pid[r, slot])
        K._tabu_add(r, key if key >= 0 else -2 - key, a.plinks[r, slot], a.pnl[r, slot], now, a.tb_key, a.tb_links,
                    a.tb_nl, a.tb_stamp, a.n_tb, a.ip)

    def _install(self, r: int, slot: int) -> None:
        """A new controller for robot ``r``: the network (fresh activations), energy e_default, age 0, and one
        fitness sample of e_default."""
        cfg, a = self.config, self._a
        a.act[r] = slot
        self._bank.install(r, compile_genome(self._state.slot_genome(r, slot)))
        a.energy[r] = cfg.e_default
        a.age[r] = 0
        K._add_sample(a.pfit, a.pcnt, r, slot, cfg.e_default)

    def _pack_lists(self, inboxes: Sequence[Sequence[GenomeMessage] | None]
                    ) -> tuple[list[GenomeMessage], NDArray[np.int64], NDArray[np.int64]]:
        """Every received message once (by identity), the row of each reception in inbox order, and per robot
        the range of its receptions: ``(messages, flat, ptr)``."""
        index: dict[int, int] = {}  # id(message) -> its row (every message is alive in ``inboxes`` meanwhile)
        msgs: list[GenomeMessage] = []
        flat: list[int] = []
        counts: list[int] = []
        for box in inboxes:
            if not box:
                counts.append(0)
                continue
            if isinstance(box, GenomeMessage):
                raise TypeError("received must be a list of GenomeMessage, got a single GenomeMessage")
            for msg in box:
                k = index.get(id(msg))
                if k is None:
                    if not isinstance(msg, GenomeMessage):
                        raise TypeError(f"received items must be GenomeMessage, got {type(msg).__name__}")
                    k = index[id(msg)] = len(msgs)
                    msgs.append(msg)
                flat.append(k)
            counts.append(len(box))
        self._check_received(msgs)
        ptr = np.zeros(self.n_robots + 1, dtype=np.int64)
        ptr[1:] = np.cumsum(counts)
        return msgs, np.array(flat, dtype=np.int64), ptr

    def _pack_matrix(self, messages: Sequence[GenomeMessage], received: NDArray[np.bool_]
                     ) -> tuple[list[GenomeMessage], NDArray[np.int64], NDArray[np.int64]]:
        """:meth:`_pack_lists` for robot i's inbox = the ``messages[k]`` with ``received[k, i]``, k ascending."""
        index: dict[int, int] = {}
        msgs: list[GenomeMessage] = []
        rows = np.empty(len(messages), dtype=np.int64)
        for k, msg in enumerate(messages):
            j = index.get(id(msg))
            if j is None:
                j = index[id(msg)] = len(msgs)
                msgs.append(msg)
            rows[k] = j
        flat = np.empty(received.size, dtype=np.int64)
        ptr = np.empty(self.n_robots + 1, dtype=np.int64)
        order = np.empty(len(msgs), dtype=np.int64)
        q, c = K._pack_received(received, rows, len(msgs), flat, ptr, order)
        # rows in order of first reception, as _pack_lists numbers them (only received messages are packed)
        msgs = [msgs[j] for j in order[:c].tolist()]
        self._check_received(msgs)
        return msgs, flat[:q], ptr

    def _check_received(self, msgs: Sequence[GenomeMessage]) -> None:
        """Refuse (ValueError / TypeError, before anything of the cycle is applied) a received message that the
        reception kernel cannot hold: a genome of another network size (it would fail only when bred from, mid-
        replacement), a fitness or energy that is not a finite number, a sample count that is not an int in
        [0, 2**53] (the kernel's records are float64)."""
        for msg in msgs:
            g = msg.genome
            if not isinstance(g, Genome):
                raise TypeError(f"received message from robot {msg.sender_id!r}: genome must be an odneat.Genome, got "
                                f"{type(g).__name__}")
            if g.n_inputs != self.n_inputs or g.n_outputs != self.n_outputs:
                raise ValueError(f"received genome {g.genome_id} has {g.n_inputs} inputs / {g.n_outputs} outputs, this "
                                 f"swarm's networks have {self.n_inputs} / {self.n_outputs}")
            check_records(f"received genome {g.genome_id}", msg)

    def _receive_packed(self, msgs: list[GenomeMessage], flat: NDArray[np.int64], ptr: NDArray[np.int64]) -> None:
        """Every robot receives its messages (``_pack_lists``' form), in the compiled reception kernel."""
        mats = [msg.genome.link_matrix() for msg in msgs]
        nls = [m.shape[0] for m in mats]
        st = self._state
        st.fit_links(max(nls))
        key, topo = st.key, st.topology
        # per message: key, fitness, sample count, energy, topology id (all exact in float64); then its links
        meta = np.array([(key(m.genome), m.fitness, m.updates_count, m.energy, topo(m.genome)) for m in msgs],
                        dtype=np.float64)
        offsets = np.array([0, *itertools.accumulate(nls)], dtype=np.int64)
        links = np.concatenate(mats) if offsets[-1] else np.zeros((0, 4), dtype=np.float64)
        a = self._a
        K._receive_all(self._rng_list, ptr, flat, meta, links, offsets, a.cycle, a.act, a.pid, a.pfit, a.pcnt, a.pen,
                       a.pspid, a.ptopo, a.plinks, a.pnl, a.sp_id, a.sp_n, a.sp_mem, a.n_sp, a.next_sp, a.n_pop,
                       a.tb_key, a.tb_links, a.tb_nl, a.tb_stamp, a.n_tb, a.ctr, a.ip, a.fp)
        st.maybe_compact()  # and received ones here

    def _tabu_now(self, r: int) -> int:
        """The tabu clock outside reception: the cycle count, or (last_k_received) the genomes received."""
        a = self._a
        return int(a.ctr[r, K._RECEIVED] if a.ip[K._IP_BY_RECEIVED] else a.cycle[r])

    def _replace(self, r: int) -> None:
        """A new controller for robot ``r`` (docs/odneat_algorithm.md §10): parents (kernel), the child (crossover
        with ``p_crossover``, every mutation operator), new id, fitness 0 / 0 samples (unless
        ``inherit_parent_fitness``), inserted protected, installed."""
        cfg, a, st = self.config, self._a, self._state
        rng = self.rngs[r]
        old = int(a.act[r])
        a.pen[r, old] = a.energy[r]  # the failed controller's last energy
        a.ctr[r, K._K] += 1
        child_id = genome_id_for(self.robot_ids[r], int(a.ctr[r, K._K]))
        out = np.empty(2, dtype=np.int64)
        k = K._select_parents(r, rng, a.pfit, a.sp_n, a.sp_mem, a.n_sp, cfg.reference_mean_normalisation, out)
        parents = out[:k].tolist()
        crossed = False
        if len(parents) == 2 and cfg.p_crossover > 0.0 and rng.random() < cfg.p_crossover:
            pa, pb = parents
            child = crossover(st.slot_genome(r, pa), st.slot_genome(r, pb), rng, cfg, fitness_a=float(a.pfit[r, pa]),
                              fitness_b=float(a.pfit[r, pb]), genome_id=child_id)
            crossed = True
        else:
            child = st.slot_genome(r, parents[0]).with_id(child_id)
        child = mutate(child, rng, cfg, self._innov[r])
        if cfg.inherit_parent_fitness and not crossed:
            fitness, count = float(a.pfit[r, parents[0]]), int(a.pcnt[r, parents[0]])
        else:
            fitness, count = 0.0, 0
        now = self._tabu_now(r)
        if cfg.tabu and cfg.tabu_add_failed_active:
            self._tabu_add_slot(r, old, now)
        slot = st.new_slot(r, child, fitness, count, cfg.e_default)
        evicted = self._insert(r, slot, protect=slot)
        if evicted >= 0 and cfg.tabu:
            self._tabu_add_slot(r, evicted, now)
        a.ctr[r, K._REPLACEMENTS] += 1
        self._install(r, slot)

    def _message(self, r: int) -> GenomeMessage:
        """The broadcast of robot ``r``'s active genome (after its draw)."""
        a = self._a
        a.ctr[r, K._BROADCASTS] += 1
        s = int(a.act[r])
        q = int(K._species_of(r, s, a.pspid, a.sp_id, a.n_sp))
        fitness = float(a.pfit[r, s])
        return GenomeMessage(
            sender_id=self.robot_ids[r],
            genome=self._state.slot_genome(r, s),
            fitness=fitness,
            updates_count=int(a.pcnt[r, s]),
            adjusted_fitness=fitness / int(a.sp_n[r, q]),
            energy=float(a.energy[r]),
            species_id=int(a.pspid[r, s]),
            sent_cycle=int(a.cycle[r]),
        )
