"""All robots of a group in arrays: :class:`CompiledSwarm`, the fast twin of :class:`~odneat.swarm.OdneatSwarm`.

:class:`~odneat.swarm.OdneatSwarm` keeps one :class:`~odneat.learner.OdneatLearner` per robot, with Python objects
for every population member, species and tabu entry; that is the readable reference implementation of
docs/odneat_algorithm.md. ``CompiledSwarm`` runs the same algorithm with every robot's population, species and
tabu list in numpy arrays, and the per-cycle work (energy, ageing, fitness samples, receiving genomes, tabu
checks, speciation, eviction, the broadcast probability) in compiled kernels. Only the rare events stay in
Python: building a child genome (parent selection, crossover, mutation: :mod:`odneat.crossover`,
:mod:`odneat.mutation`) and compiling its network. Each robot's generator is shared by both sides (numba draws
from a ``numpy.random.Generator`` exactly as numpy does), so for the same seed, energies and inboxes the two
classes give bit-identical runs (``tests/odneat/test_odneat_compiled.py`` drives both side by side).

Layout, per robot ``r`` (row ``r`` of every array):

* population slots ``s < P`` (``P = pop_max + 2``): genome key ``pid`` (-1: free; keys number genome ids in the
  order this swarm first saw them), running-mean fitness ``pfit``, sample count ``pcnt``, species id
  ``pspid``, enabled links ``plinks[r, s, :pnl]`` (the genome's :meth:`~odneat.genome.Genome.link_matrix`);
  the :class:`~odneat.genome.Genome` objects themselves are in ``genomes[r][s]`` on the Python side;
* species in creation order ``q < n_sp``: ``sp_id`` and members (slots, in insertion order) ``sp_mem[r, q, :sp_n]``;
* the tabu list in insertion order ``t < n_tb``: links and stamp;
* the active slot ``act``; energy, age and cycle; the counters of :meth:`OdneatLearner.stats`.

Every switch of :class:`~odneat.config.OdneatConfig` is implemented, ``topological_equality`` too (genomes carry an
id of their :attr:`~odneat.genome.Genome.topology_key`, equal exactly for equal gene sets). :func:`make_swarm`
builds either class by name.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from typing import Any

import numba
import numpy as np
from numba.typed import List
from numpy.typing import ArrayLike, NDArray

from odneat import distance as _distance_module
from odneat import learner as _learner_module
from odneat import network as _network_module
from odneat.channel import GenomeMessage
from odneat.config import OdneatConfig
from odneat.crossover import crossover
from odneat.distance import _distance
from odneat.genome import Genome, genome_id_for, initial_genome
from odneat.innovation import InnovationCounter, check_io_sizes
from odneat.learner import FLAG_BROADCAST, FLAG_REPLACE, _apply_energy, _tick
from odneat.mutation import mutate
from odneat.network import _forward, compile_genome
from odneat.numba_cache import depend_on as _depend_on_modules
from odneat.swarm import OdneatSwarm, SwarmState, check_robot_ids, spawn_generators

__all__ = ["BACKENDS", "CompiledSwarm", "make_swarm"]

#: The names :func:`make_swarm` takes ("auto" is "compiled").
BACKENDS = ("auto", "compiled", "python")

# counters, columns of CompiledSwarm._ctr
_RECEIVED, _ACCEPTED, _REJECTED, _KNOWN, _BROADCASTS, _REPLACEMENTS, _K, _DROPPED = range(8)
_N_CTR = 8

# integer parameters, entries of CompiledSwarm._ip
(_IP_POP_MAX, _IP_EXPIRY, _IP_CAPACITY, _IP_BY_RECEIVED, _IP_NAN, _IP_JBOT, _IP_SINGLE, _IP_TABU, _IP_MEAN,
 _IP_TOPO) = range(10)
# float parameters, entries of CompiledSwarm._fp
_FP_CE, _FP_CD, _FP_CW, _FP_COMPAT, _FP_TABU = range(5)


def make_swarm(
    n_robots: int,
    n_inputs: int,
    n_outputs: int,
    config: OdneatConfig,
    seed: int | np.random.SeedSequence,
    *,
    robot_ids: Sequence[int] | None = None,
    backend: str = "auto",
) -> OdneatSwarm | CompiledSwarm:
    """An :class:`~odneat.swarm.OdneatSwarm` (``backend="python"``: the object-based reference implementation) or a
    :class:`CompiledSwarm` (``"compiled"``, and ``"auto"``, the default). Both give the same run for the same
    arguments."""
    if backend not in BACKENDS:
        raise ValueError(f"backend={backend!r} is unknown: allowed are {', '.join(map(repr, BACKENDS))}")
    if backend == "python":
        return OdneatSwarm(n_robots, n_inputs, n_outputs, config, seed, robot_ids=robot_ids)
    return CompiledSwarm(n_robots, n_inputs, n_outputs, config, seed, robot_ids=robot_ids)


# ------------------------------------------------------------------------------------------------ kernels
@numba.njit(cache=True)
def _score(r, q, sp_n, sp_mem, pfit):  # pragma: no cover - compiled
    """Species score: the members' mean adjusted fitness, summed as Species.score sums it."""
    size = sp_n[r, q]
    total = 0.0
    for m in range(size):
        total += pfit[r, sp_mem[r, q, m]] / size
    return total / size


@numba.njit(cache=True)
def _total_score(r, n_sp, sp_n, sp_mem, pfit, mean_norm):  # pragma: no cover - compiled
    total = 0.0
    for q in range(n_sp[r]):
        total += _score(r, q, sp_n, sp_mem, pfit)
    if mean_norm and n_sp[r] > 0:
        total /= n_sp[r]
    return total


@numba.njit(cache=True)
def _species_of(r, slot, pspid, sp_id, n_sp):  # pragma: no cover - compiled
    sid = pspid[r, slot]
    for q in range(n_sp[r]):
        if sp_id[r, q] == sid:
            return q
    return -1


@numba.njit(cache=True)
def _broadcast_p(r, slot, pspid, sp_id, sp_n, sp_mem, n_sp, pfit, mean_norm):  # pragma: no cover - compiled
    """Population.broadcast_probability of the genome in ``slot``."""
    total = _total_score(r, n_sp, sp_n, sp_mem, pfit, mean_norm)
    q = _species_of(r, slot, pspid, sp_id, n_sp)
    if total <= 0.0 or q < 0:
        return 0.0
    return min(1.0, _score(r, q, sp_n, sp_mem, pfit) / total)


@numba.njit(cache=True)
def _speciate(r, slot, rng, plinks, pnl, sp_id, sp_n, sp_mem, n_sp, next_sp, ip, fp):  # pragma: no cover
    """Population._speciate for the genome in ``slot``: the species index it joins (a new one at the end)."""
    if ip[_IP_SINGLE] and n_sp[r] > 0:
        return 0
    if not ip[_IP_SINGLE]:
        a = plinks[r, slot, : pnl[r, slot]]
        for q in range(n_sp[r]):
            size = sp_n[r, q]
            rep = sp_mem[r, q, 0] if size == 1 else sp_mem[r, q, rng.integers(0, size)]
            d = _distance(a, plinks[r, rep, : pnl[r, rep]], fp[_FP_CE], fp[_FP_CD], fp[_FP_CW], ip[_IP_NAN] != 0)
            if d < fp[_FP_COMPAT]:
                return q
    q = n_sp[r]
    sp_id[r, q] = next_sp[r]
    next_sp[r] += 1
    sp_n[r, q] = 0
    n_sp[r] = q + 1
    return q


@numba.njit(cache=True)
def _worst(r, protect, pfit, sp_n, sp_mem, n_sp):  # pragma: no cover - compiled
    """Population.worst: the lowest adjusted fitness but ``protect`` (species order, then member order)."""
    worst = -1
    worst_adj = 0.0
    for q in range(n_sp[r]):
        size = sp_n[r, q]
        for m in range(size):
            s = sp_mem[r, q, m]
            if s == protect:
                continue
            adj = pfit[r, s] / size
            if worst < 0 or adj < worst_adj:
                worst = s
                worst_adj = adj
    return worst


@numba.njit(cache=True)
def _remove(r, slot, pid, pspid, sp_id, sp_n, sp_mem, n_sp, n_pop):  # pragma: no cover - compiled
    """Population.remove: out of its species (order kept; an emptied species is deleted) and free the slot."""
    q = _species_of(r, slot, pspid, sp_id, n_sp)
    size = sp_n[r, q]
    m = 0
    while sp_mem[r, q, m] != slot:
        m += 1
    for k in range(m, size - 1):
        sp_mem[r, q, k] = sp_mem[r, q, k + 1]
    sp_n[r, q] = size - 1
    if size == 1:
        for k in range(q, n_sp[r] - 1):
            sp_id[r, k] = sp_id[r, k + 1]
            sp_n[r, k] = sp_n[r, k + 1]
            for j in range(sp_n[r, k]):
                sp_mem[r, k, j] = sp_mem[r, k + 1, j]
        n_sp[r] -= 1
    pid[r, slot] = -1
    n_pop[r] -= 1


@numba.njit(cache=True)
def _insert(r, slot, protect, rng, pid, pfit, pspid, plinks, pnl, sp_id, sp_n, sp_mem, n_sp, next_sp, n_pop, ip,
            fp):  # pragma: no cover - compiled
    """Population.insert of the genome already written to ``slot``; returns the evicted slot or -1."""
    cap = ip[_IP_POP_MAX]
    evicted = -1
    if ip[_IP_JBOT] and n_pop[r] >= cap:
        evicted = _worst(r, protect, pfit, sp_n, sp_mem, n_sp)
        if evicted >= 0:
            _remove(r, evicted, pid, pspid, sp_id, sp_n, sp_mem, n_sp, n_pop)
    q = _speciate(r, slot, rng, plinks, pnl, sp_id, sp_n, sp_mem, n_sp, next_sp, ip, fp)
    sp_mem[r, q, sp_n[r, q]] = slot
    sp_n[r, q] += 1
    pspid[r, slot] = sp_id[r, q]
    n_pop[r] += 1
    if n_pop[r] > cap:
        evicted = _worst(r, protect, pfit, sp_n, sp_mem, n_sp)
        if evicted >= 0:
            _remove(r, evicted, pid, pspid, sp_id, sp_n, sp_mem, n_sp, n_pop)
    return evicted


@numba.njit(cache=True)
def _select_parents(r, rngs, pfit, sp_n, sp_mem, n_sp, mean_norm, out):  # pragma: no cover - compiled
    """Population.select_parents: the species by roulette, then one member (a one-member species) or two binary
    tournament winners, written to ``out``; returns how many (1 or 2)."""
    rng = rngs[r]
    ns = n_sp[r]
    q = 0
    if ns > 1:
        total = _total_score(r, n_sp, sp_n, sp_mem, pfit, mean_norm)
        if total <= 0.0:
            q = rng.integers(0, ns)
        else:
            u = rng.random() * total
            acc = 0.0
            q = ns - 1
            for k in range(ns):
                acc += _score(r, k, sp_n, sp_mem, pfit)
                if u < acc:
                    q = k
                    break
    size = sp_n[r, q]
    if size == 1:
        out[0] = sp_mem[r, q, 0]
        return 1
    for k in range(2):
        a = sp_mem[r, q, rng.integers(0, size)]
        b = sp_mem[r, q, rng.integers(0, size)]
        out[k] = a if pfit[r, a] > pfit[r, b] else b
    return 2


@numba.njit(cache=True)
def _tabu_add(r, links, n, now, tb_links, tb_nl, tb_stamp, n_tb, ip):  # pragma: no cover - compiled
    """TabuList.add: drop expired entries, append, then drop the oldest-stamped beyond capacity."""
    expiry = ip[_IP_EXPIRY]
    k = 0
    for t in range(n_tb[r]):
        if now - tb_stamp[r, t] <= expiry:
            if k != t:
                tb_stamp[r, k] = tb_stamp[r, t]
                tb_nl[r, k] = tb_nl[r, t]
                for i in range(tb_nl[r, t]):
                    for c in range(4):
                        tb_links[r, k, i, c] = tb_links[r, t, i, c]
            k += 1
    for i in range(n):
        for c in range(4):
            tb_links[r, k, i, c] = links[i, c]
    tb_nl[r, k] = n
    tb_stamp[r, k] = now
    k += 1
    while k > ip[_IP_CAPACITY]:  # the oldest stamp, the first of equal stamps
        o = 0
        for t in range(1, k):
            if tb_stamp[r, t] < tb_stamp[r, o]:
                o = t
        for t in range(o, k - 1):
            tb_stamp[r, t] = tb_stamp[r, t + 1]
            tb_nl[r, t] = tb_nl[r, t + 1]
            for i in range(tb_nl[r, t]):
                for c in range(4):
                    tb_links[r, t, i, c] = tb_links[r, t + 1, i, c]
        k -= 1
    n_tb[r] = k


@numba.njit(cache=True)
def _tabu_check(r, a, now, tb_links, tb_nl, tb_stamp, n_tb, ip, fp):  # pragma: no cover - compiled
    """TabuList.check: the first live entry closer than the threshold is refreshed; True if there is one."""
    expiry = ip[_IP_EXPIRY]
    for t in range(n_tb[r]):
        if now - tb_stamp[r, t] > expiry:
            continue
        d = _distance(a, tb_links[r, t, : tb_nl[r, t]], fp[_FP_CE], fp[_FP_CD], fp[_FP_CW], ip[_IP_NAN] != 0)
        if d < fp[_FP_TABU]:
            tb_stamp[r, t] = now
            return True
    return False


@numba.njit(cache=True)
def _receive_all(rngs, ptr, idx, meta, links, offsets, cycle, act, pid, pfit, pcnt, pspid, ptopo, plinks, pnl, sp_id,
                 sp_n, sp_mem, n_sp, next_sp, n_pop, tb_links, tb_nl, tb_stamp, n_tb, ctr, filled, ip,
                 fp):  # pragma: no cover - compiled
    """:func:`_receive` for every robot ``r`` with messages ``idx[ptr[r]:ptr[r + 1]]``; returns how many slots
    ``filled`` reports."""
    for r in range(ptr.shape[0] - 1):
        if ptr[r + 1] > ptr[r]:
            _receive(r, rngs[r], idx[ptr[r]:ptr[r + 1]], meta, links, offsets, cycle, act, pid, pfit, pcnt, pspid,
                     ptopo, plinks, pnl, sp_id, sp_n, sp_mem, n_sp, next_sp, n_pop, tb_links, tb_nl, tb_stamp, n_tb,
                     ctr, filled, ip, fp)
    n = 0
    for r in range(filled.shape[0]):
        for s in range(filled.shape[1]):
            if filled[r, s] >= 0:
                n += 1
    return n


@numba.njit(cache=True)
def _make_rng_list(first):  # pragma: no cover - compiled
    out = List()
    out.append(first)
    return out


@numba.njit(cache=True)
def _append_rng(rngs, rng):  # pragma: no cover - compiled
    rngs.append(rng)


@numba.njit(cache=True)
def _insert_r(r, slot, protect, rngs, pid, pfit, pspid, plinks, pnl, sp_id, sp_n, sp_mem, n_sp, next_sp, n_pop, ip,
              fp):  # pragma: no cover - compiled
    return _insert(r, slot, protect, rngs[r], pid, pfit, pspid, plinks, pnl, sp_id, sp_n, sp_mem, n_sp, next_sp,
                   n_pop, ip, fp)


@numba.njit(cache=True)
def _receive(r, rng, msgs, meta, links, offsets, cycle, act, pid, pfit, pcnt, pspid, ptopo, plinks, pnl, sp_id, sp_n,
             sp_mem, n_sp, next_sp, n_pop, tb_links, tb_nl, tb_stamp, n_tb, ctr, filled, ip, fp):  # pragma: no cover
    """OdneatLearner._receive for robot ``r`` and the messages ``msgs`` (rows of ``meta``: key, fitness, sample
    count, energy, topology id; links ``links[offsets[m]:offsets[m + 1]]``), in arrival order. A message inserted
    into a slot that it still holds at the end is reported in ``filled[r, slot]`` (its row)."""
    cap_slots = pid.shape[1]
    topological = ip[_IP_TOPO] != 0
    seen = np.empty(msgs.shape[0], dtype=np.int64)
    seen_topo = np.empty(msgs.shape[0], dtype=np.int64)
    n_seen = 0
    n_topo = 0
    clock = cycle[r] + 1
    protect = act[r]
    for j in range(msgs.shape[0]):
        mi = msgs[j]
        key = int(meta[mi, 0])
        dup = False
        for k in range(n_seen):
            if seen[k] == key:
                dup = True
                break
        if dup:
            continue
        topo = int(meta[mi, 4])
        if topological:  # a genome with the genes of one received before in this call: skipped
            for k in range(n_topo):
                if seen_topo[k] == topo:
                    dup = True
                    break
            if dup:
                continue
            seen_topo[n_topo] = topo
            n_topo += 1
        seen[n_seen] = key
        n_seen += 1
        ctr[r, _RECEIVED] += 1
        known = -1
        for s in range(cap_slots):
            if pid[r, s] == key:
                known = s
                break
        if known >= 0:
            n = pcnt[r, known] + 1
            pcnt[r, known] = n
            pfit[r, known] += (meta[mi, 3] - pfit[r, known]) / n
            ctr[r, _KNOWN] += 1
            continue
        if topological:  # Population.contains_topology: a member with the same genes, weights ignored
            for s in range(cap_slots):
                if pid[r, s] >= 0 and ptopo[r, s] == topo:
                    dup = True
                    break
            if dup:
                ctr[r, _DROPPED] += 1
                continue
        if ip[_IP_BY_RECEIVED]:
            clock = ctr[r, _RECEIVED]
        a = links[offsets[mi]:offsets[mi + 1]]
        if ip[_IP_TABU] and _tabu_check(r, a, clock, tb_links, tb_nl, tb_stamp, n_tb, ip, fp):
            ctr[r, _REJECTED] += 1
            continue
        slot = 0
        while pid[r, slot] >= 0:
            slot += 1
        pid[r, slot] = key
        pfit[r, slot] = meta[mi, 1]
        pcnt[r, slot] = int(meta[mi, 2])
        ptopo[r, slot] = topo
        nl = offsets[mi + 1] - offsets[mi]
        for i in range(nl):
            for c in range(4):
                plinks[r, slot, i, c] = a[i, c]
        pnl[r, slot] = nl
        filled[r, slot] = mi
        evicted = _insert(r, slot, protect, rng, pid, pfit, pspid, plinks, pnl, sp_id, sp_n, sp_mem, n_sp, next_sp,
                          n_pop, ip, fp)
        if evicted != slot:
            ctr[r, _ACCEPTED] += 1
        if evicted >= 0:
            filled[r, evicted] = -1
            if ip[_IP_TABU]:
                _tabu_add(r, plinks[r, evicted], pnl[r, evicted], clock, tb_links, tb_nl, tb_stamp, n_tb, ip)


@numba.njit(cache=True)
def _energy_tick(values, is_delta, e_lim, energy, age, cycle, flags, act, pfit, pcnt, e_min, maturation_cycles,
                 sample_every, broadcast_period):  # pragma: no cover - compiled
    """``learner._apply_energy`` then ``learner._tick`` in one call; -1 (nothing changed) if a value is NaN."""
    if _apply_energy(energy, values, is_delta, e_lim[0], e_lim[1]) >= 0:
        return -1
    return _tick(energy, age, cycle, flags, act, pfit, pcnt, e_min, maturation_cycles, sample_every,
                     broadcast_period)


@numba.njit(cache=True)
def _quiet_step(values, is_delta, e_lim, energy, age, cycle, flags, act, pfit, pcnt, e_min, maturation_cycles,
                sample_every, broadcast_period, x, out, bact, order, bias, ptr, src, weight, n_eval,
                slope):  # pragma: no cover - compiled
    """``_energy_tick``, then (when it flagged no robot) ``network._forward`` of every row: CompiledSwarm.quiet_step."""
    flagged = _energy_tick(values, is_delta, e_lim, energy, age, cycle, flags, act, pfit, pcnt, e_min,
                           maturation_cycles, sample_every, broadcast_period)
    if flagged == 0:
        _forward(x, out, bact, order, bias, ptr, src, weight, n_eval, 0, slope)
    return flagged


@numba.njit(cache=True)
def _broadcast_draws(rows, rngs, sent, act, pspid, sp_id, sp_n, sp_mem, n_sp, pfit, mean_norm):  # pragma: no cover
    """Each robot of ``rows`` broadcasts with its broadcast probability (one draw from its own generator, as
    OdneatLearner draws it); writes the robots that do into ``sent`` and returns how many."""
    c = 0
    for k in range(rows.shape[0]):
        r = rows[k]
        p = _broadcast_p(r, act[r], pspid, sp_id, sp_n, sp_mem, n_sp, pfit, mean_norm)
        if rngs[r].random() < p:
            sent[c] = r
            c += 1
    return c


# ------------------------------------------------------------------------------------------------ the swarm
@numba.njit(cache=True)
def _pack_received(received, rows, n_rows, flat, ptr, order):  # pragma: no cover - compiled
    """``CompiledSwarm._pack_matrix``'s receptions: robot by robot, message k ascending where ``received[k, i]``,
    each as its row renumbered in order of first reception (``flat``, ``ptr``; ``order``: old row of each new
    row). Returns (receptions, rows used)."""
    m, n = received.shape
    remap = np.full(n_rows, -1, dtype=np.int64)
    q = 0
    c = 0
    ptr[0] = 0
    for i in range(n):
        for k in range(m):
            if received[k, i]:
                j = rows[k]
                if remap[j] < 0:
                    remap[j] = c
                    order[c] = j
                    c += 1
                flat[q] = remap[j]
                q += 1
        ptr[i + 1] = q
    return q, c


class CompiledSwarm(SwarmState):
    """One odNEAT learner per robot in arrays, stepped together; the same API and results as
    :class:`~odneat.swarm.OdneatSwarm` (see the module docstring)."""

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
        if not isinstance(config, OdneatConfig):
            raise TypeError(f"config must be an OdneatConfig, got {type(config).__name__}")
        check_io_sizes(n_inputs, n_outputs)
        n_robots = int(n_robots)
        self._init_state(n_robots, n_inputs, n_outputs, config, ids)
        self.rngs = spawn_generators(n_robots, seed)
        self._innov = [InnovationCounter(rid) for rid in ids]  # validates the ids
        R, P = n_robots, config.pop_max + 2
        T = config.tabu_capacity + 1
        L = n_inputs * n_outputs + 8
        self._P, self._T, self._L = P, T, L
        self.pid = np.full((R, P), -1, dtype=np.int64)
        self.pfit = np.zeros((R, P), dtype=np.float64)
        self.pcnt = np.zeros((R, P), dtype=np.int64)
        self.pspid = np.zeros((R, P), dtype=np.int64)
        self.ptopo = np.zeros((R, P), dtype=np.int64)
        self.plinks = np.zeros((R, P, L, 4), dtype=np.float64)
        self.pnl = np.zeros((R, P), dtype=np.int64)
        self.sp_id = np.zeros((R, P), dtype=np.int64)
        self.sp_n = np.zeros((R, P), dtype=np.int64)
        self.sp_mem = np.zeros((R, P, P), dtype=np.int64)
        self.n_sp = np.zeros(R, dtype=np.int64)
        self.next_sp = np.zeros(R, dtype=np.int64)
        self.n_pop = np.zeros(R, dtype=np.int64)
        self.tb_links = np.zeros((R, T, L, 4), dtype=np.float64)
        self.tb_nl = np.zeros((R, T), dtype=np.int64)
        self.tb_stamp = np.zeros((R, T), dtype=np.int64)
        self.n_tb = np.zeros(R, dtype=np.int64)
        self.act = np.zeros(R, dtype=np.int64)
        self._ctr = np.zeros((R, _N_CTR), dtype=np.int64)
        self._filled = np.full((R, P), -1, dtype=np.int64)
        self._ip = np.array([
            config.pop_max, config.tabu_expiry, config.tabu_capacity,
            config.tabu_expiry_policy == "last_k_received", config.reference_nan_distance,
            config.jbot_eviction_order, config.single_species, config.tabu and config.exchange,
            config.reference_mean_normalisation, config.topological_equality,
        ], dtype=np.int64)
        self._e_lim = np.array([config.e_min, config.e_max], dtype=np.float64)
        self._fp = np.array([config.c_excess, config.c_disjoint, config.c_weight, config.compat_threshold,
                             config.tabu_threshold], dtype=np.float64)
        self._tick_args = (
            float(config.e_min), int(config.effective_maturation_cycles), int(config.fitness_sample_every),
            int(config.broadcast_period) if config.exchange else 0,
        )
        self._flagged = 0  # quiet_step's result, for finish_flagged
        self._quiet_cache: tuple | None = None
        self._keys: dict[str, int] = {}
        self._topologies: dict[Any, int] = {}
        self.genomes: list[list[Genome | None]] = [[None] * P for _ in range(R)]
        self._rng_list = self._rng_typed_list()
        for r, rid in enumerate(ids):
            self._ctr[r, _K] = 1
            g = initial_genome(n_inputs, n_outputs, self.rngs[r], config, genome_id_for(rid, 1))
            slot = self._new_slot(r, g, 0.0, 0)
            self._insert(r, slot, protect=slot)
            self._install(r, slot)

    # --- the OdneatSwarm API --------------------------------------------------------------------------------
    def end_step_all(
        self,
        energy_or_deltas: ArrayLike | None = None,
        inboxes: Sequence[Sequence[GenomeMessage] | None] | None = None,
        *,
        is_delta: bool | ArrayLike = False,
    ) -> list[GenomeMessage | None]:
        """As :meth:`OdneatSwarm.end_step_all`: energies, received genomes, the cycle's end; returns per robot
        the message it broadcasts or ``None``."""
        packed = None
        if inboxes is not None:
            self._check_inboxes(inboxes)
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
        """:meth:`SwarmState.end_step_packed`, without building the per-robot lists."""
        rec = self._check_received(messages, received)
        packed = self._pack_matrix(messages, rec) if self.config.exchange and rec.any() else None
        return self._end_step(energy_or_deltas, packed, is_delta)

    def _end_step(self, energy_or_deltas: ArrayLike | None, packed: tuple | None,
                  is_delta: bool | ArrayLike) -> list[GenomeMessage | None]:
        """The body of :meth:`end_step_all`; ``packed``: the received messages (``_pack_lists``) or None."""
        receive = packed is not None
        flags = self._flags
        if energy_or_deltas is not None and not receive and type(energy_or_deltas) is np.ndarray \
                and energy_or_deltas.shape == (self.n_robots,) and energy_or_deltas.dtype == np.float64 \
                and type(is_delta) is np.ndarray and is_delta.shape == (self.n_robots,) and is_delta.dtype == np.bool_:
            # the common cycle: energies and the cycle's end in one call (-1: a NaN energy, nothing changed)
            flagged = _energy_tick(energy_or_deltas, is_delta, self._e_lim, self._energy, self._age, self._cycle,
                                   flags, self.act, self.pfit, self.pcnt, *self._tick_args)
            if flagged < 0:
                self.update_energies(energy_or_deltas, is_delta=is_delta)  # raises the NaN error
        else:
            if energy_or_deltas is not None:
                self.update_energies(energy_or_deltas, is_delta=is_delta)
            if packed is not None:
                self._receive_packed(*packed)
            flagged = _tick(self._energy, self._age, self._cycle, flags, self.act, self.pfit, self.pcnt,
                            *self._tick_args)
        return self._after_tick(flagged)

    def quiet_step(self, energy_or_deltas: NDArray[np.float64], is_delta: NDArray[np.bool_],
                   inputs: NDArray[np.float64], out: NDArray[np.float64]) -> int:
        """A cycle without received genomes, fused: :meth:`end_step_all` ``(energy_or_deltas, None, is_delta=
        is_delta)`` and, when that flags no robot (no replacement, no broadcast: the common cycle), every
        network's step on ``inputs`` into ``out`` (what :meth:`act_all` returns), in one compiled call.

        Returns 0 when both are done. Otherwise (some robot was flagged) the cycle's end is done but no network
        stepped: :meth:`finish_flagged` returns what :meth:`end_step_all` would have, and then :meth:`act_all`.
        The arrays must be C-contiguous float64 ``(n_robots,)``, bool ``(n_robots,)``, float64
        ``(n_robots, n_inputs)`` and ``(n_robots, n_outputs)``; a NaN energy raises, with nothing changed.
        """
        a = self.quiet_args()
        flagged = _quiet_step(energy_or_deltas, is_delta, *a[:12], inputs, out, *a[12:])
        if flagged < 0:
            self.update_energies(energy_or_deltas, is_delta=is_delta)  # raises the NaN error
        self.quiet_flagged(flagged)
        return flagged

    def quiet_args(self) -> tuple:
        """The arguments of the compiled ``_quiet_step`` but the first two (energies, mask) and the inputs and
        outputs in the middle, as one tuple: ``args[:12]`` come before the inputs, ``args[12:]`` after the
        outputs (cached; rebuilt when the network bank reallocates). For callers that fuse more into one call."""
        bank = self._bank
        if self._quiet_cache is None or self._quiet_cache[0] != bank.generation:
            self._quiet_cache = (bank.generation, (
                self._e_lim, self._energy, self._age, self._cycle, self._flags, self.act, self.pfit, self.pcnt,
                *self._tick_args, bank.act, bank.order, bank.bias, bank.ptr, bank.src, bank.weight, bank.n_eval,
                bank.slope))
        return self._quiet_cache[1]

    def quiet_flagged(self, flagged: int) -> None:
        """Record a fused caller's ``_quiet_step`` result (as :meth:`quiet_step` does), for :meth:`finish_flagged`."""
        self._flagged = flagged

    def finish_flagged(self) -> list[GenomeMessage | None]:
        """After :meth:`quiet_step` returned non-zero: the flagged robots' replacements and broadcasts."""
        flagged, self._flagged = self._flagged, 0
        return self._after_tick(flagged)

    def _after_tick(self, flagged: int) -> list[GenomeMessage | None]:
        """Replacements and broadcasts of the robots the cycle's end flagged; per robot its message or None."""
        flags = self._flags
        out: list[GenomeMessage | None] = [None] * self.n_robots
        if flagged:
            rows = np.flatnonzero(flags)
            for r in rows[(flags[rows] & FLAG_REPLACE) != 0].tolist():
                self._replace(r)
            bc = rows[(flags[rows] & FLAG_BROADCAST) != 0]
            if bc.shape[0]:
                sent = np.empty(bc.shape[0], dtype=np.int64)
                k = _broadcast_draws(bc, self._rng_list, sent, self.act, self.pspid, self.sp_id, self.sp_n,
                                     self.sp_mem, self.n_sp, self.pfit, bool(self._ip[_IP_MEAN]))
                for r in sent[:k].tolist():
                    out[r] = self._message(r)
        return out

    @property
    def fitnesses(self) -> NDArray[np.float64]:
        """Every robot's active-genome fitness (a copy)."""
        return self.pfit[np.arange(self.n_robots), self.act].copy()

    def active_genome(self, robot: int) -> Genome:
        """The genome now driving robot ``robot`` (row index)."""
        return self._genome(robot, int(self.act[robot]))

    def population_genomes(self, robot: int) -> list[Genome]:
        """Robot ``robot``'s population: the genomes of its species (creation order), members in insertion order."""
        return [
            self._genome(robot, int(s))
            for q in range(int(self.n_sp[robot]))
            for s in self.sp_mem[robot, q, : self.sp_n[robot, q]]
        ]

    def stats(self) -> list[dict[str, Any]]:
        """Per robot, the counters and sizes of :attr:`OdneatLearner.stats` (the same keys)."""
        out = []
        for r in range(self.n_robots):
            c = self._ctr[r]
            g = self.active_genome(r)
            out.append({
                "controllers_generated": int(c[_K]),
                "replacements": int(c[_REPLACEMENTS]),
                "hidden_nodes": g.n_hidden,
                "links": g.n_enabled_links,
                "genomes_received": int(c[_RECEIVED]),
                "genomes_accepted": int(c[_ACCEPTED]),
                "genomes_rejected_tabu": int(c[_REJECTED]),
                "genomes_known": int(c[_KNOWN]),
                "genomes_dropped_duplicate": int(c[_DROPPED]),
                "broadcasts": int(c[_BROADCASTS]),
                "species_count": int(self.n_sp[r]),
                "population_size": int(self.n_pop[r]),
                "energy": float(self._energy[r]),
                "age": int(self._age[r]),
                "fitness": float(self.pfit[r, self.act[r]]),
                "genome_id": g.genome_id,
                "cycle": int(self._cycle[r]),
            })
        return out

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        del state["_rng_list"]  # compiled views of self.rngs: rebuilt on unpickling
        state["_quiet_cache"] = None
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._rng_list = self._rng_typed_list()

    # --- internals ------------------------------------------------------------------------------------------
    def _rng_typed_list(self) -> Any:
        """The robots' generators as one numba list (passing generators to a kernel one by one costs ~7 us each;
        the list's items share the generators' state, so draws in kernels and in Python interleave)."""
        out = _make_rng_list(self.rngs[0])
        for rng in self.rngs[1:]:
            _append_rng(out, rng)
        return out

    def _genome(self, r: int, slot: int) -> Genome:
        g = self.genomes[r][slot]
        assert g is not None
        return g

    def _key(self, genome_id: str) -> int:
        key = self._keys.get(genome_id)
        if key is None:
            key = self._keys[genome_id] = len(self._keys)
        return key

    def _topology(self, genome: Genome) -> int:
        """An id for ``genome.topology_key`` (equal ids exactly for equal keys); 0 without topological_equality."""
        if not self._ip[_IP_TOPO]:
            return 0
        k = genome.topology_key
        t = self._topologies.get(k)
        if t is None:
            t = self._topologies[k] = len(self._topologies) + 1
        return t

    def _fit_links(self, n: int) -> None:
        """Grow the link capacity to hold ``n`` enabled links."""
        if n <= self._L:
            return
        L = max(n, 2 * self._L)
        for name in ("plinks", "tb_links"):
            old = getattr(self, name)
            new = np.zeros(old.shape[:2] + (L, 4), dtype=np.float64)
            new[:, :, : self._L] = old
            setattr(self, name, new)
        self._L = L

    def _new_slot(self, r: int, genome: Genome, fitness: float, count: int) -> int:
        """Write ``genome`` into robot ``r``'s first free slot (not yet in a species)."""
        links = genome.link_matrix()
        self._fit_links(links.shape[0])
        slot = int(np.flatnonzero(self.pid[r] < 0)[0])
        self.pid[r, slot] = self._key(genome.genome_id)
        self.ptopo[r, slot] = self._topology(genome)
        self.pfit[r, slot] = fitness
        self.pcnt[r, slot] = count
        self.plinks[r, slot, : links.shape[0]] = links
        self.pnl[r, slot] = links.shape[0]
        self.genomes[r][slot] = genome
        return slot

    def _insert(self, r: int, slot: int, protect: int) -> int:
        return int(_insert_r(r, slot, protect, self._rng_list, self.pid, self.pfit, self.pspid, self.plinks, self.pnl,
                           self.sp_id, self.sp_n, self.sp_mem, self.n_sp, self.next_sp, self.n_pop, self._ip,
                           self._fp))

    def _tabu_add_slot(self, r: int, slot: int, now: int) -> None:
        _tabu_add(r, self.plinks[r, slot], self.pnl[r, slot], now, self.tb_links, self.tb_nl, self.tb_stamp,
                  self.n_tb, self._ip)

    def _install(self, r: int, slot: int) -> None:
        """OdneatLearner._install: the network, energy e_default, age 0, one fitness sample of e_default."""
        cfg = self.config
        self.act[r] = slot
        self._bank.install(r, compile_genome(self._genome(r, slot)))
        self._energy[r] = cfg.e_default
        self._age[r] = 0
        n = self.pcnt[r, slot] + 1
        self.pcnt[r, slot] = n
        self.pfit[r, slot] += (cfg.e_default - self.pfit[r, slot]) / n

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
        q, c = _pack_received(received, rows, len(msgs), flat, ptr, order)
        # rows in order of first reception, as _pack_lists numbers them (only received messages are packed)
        msgs = [msgs[j] for j in order[:c].tolist()]
        flat = flat[:q]
        return msgs, flat, ptr

    def _receive_packed(self, msgs: list[GenomeMessage], flat: NDArray[np.int64], ptr: NDArray[np.int64]) -> None:
        """Every robot receives its messages (``_pack_lists``' form), in the compiled reception kernel."""
        mats = [msg.genome.link_matrix() for msg in msgs]
        nls = [a.shape[0] for a in mats]
        self._fit_links(max(nls))
        key, topo = self._key, self._topology
        # per message: key, fitness, sample count, energy, topology id (all exact in float64); then its links
        meta = np.array([(key(m.genome.genome_id), m.fitness, m.updates_count, m.energy, topo(m.genome))
                         for m in msgs], dtype=np.float64)
        offsets = np.array([0, *itertools.accumulate(nls)], dtype=np.int64)
        links = np.concatenate(mats) if offsets[-1] else np.zeros((0, 4), dtype=np.float64)
        filled = self._filled
        n_filled = _receive_all(
            self._rng_list, ptr, flat, meta, links, offsets, self._cycle, self.act,
            self.pid, self.pfit, self.pcnt, self.pspid, self.ptopo, self.plinks, self.pnl, self.sp_id, self.sp_n, self.sp_mem,
            self.n_sp, self.next_sp, self.n_pop, self.tb_links, self.tb_nl, self.tb_stamp, self.n_tb, self._ctr,
            filled, self._ip, self._fp,
        )
        if n_filled:
            genomes = self.genomes
            for r, slot in zip(*np.nonzero(filled >= 0)):
                genomes[r][slot] = msgs[int(filled[r, slot])].genome
            filled[:] = -1

    def _tabu_now(self, r: int) -> int:
        """OdneatLearner._tabu_clock(in_receive=False)."""
        return int(self._ctr[r, _RECEIVED] if self._ip[_IP_BY_RECEIVED] else self._cycle[r])

    def _select_parents(self, r: int) -> list[int]:
        """Population.select_parents on robot ``r``'s arrays: one or two slots."""
        if self.n_sp[r] == 0:
            raise ValueError("the population is empty")
        out = np.empty(2, dtype=np.int64)
        k = _select_parents(r, self._rng_list, self.pfit, self.sp_n, self.sp_mem, self.n_sp, bool(self._ip[_IP_MEAN]),
                            out)
        return out[:k].tolist()

    def _replace(self, r: int) -> None:
        """OdneatLearner._replace on robot ``r``."""
        cfg = self.config
        rng = self.rngs[r]
        old = int(self.act[r])
        self._ctr[r, _K] += 1
        child_id = genome_id_for(self.robot_ids[r], int(self._ctr[r, _K]))
        parents = self._select_parents(r)
        crossed = False
        if len(parents) == 2 and cfg.p_crossover > 0.0 and rng.random() < cfg.p_crossover:
            a, b = parents
            child = crossover(self._genome(r, a), self._genome(r, b), rng, cfg, fitness_a=float(self.pfit[r, a]),
                              fitness_b=float(self.pfit[r, b]), genome_id=child_id)
            crossed = True
        else:
            child = self._genome(r, parents[0]).with_id(child_id)
        child = mutate(child, rng, cfg, self._innov[r])
        if cfg.inherit_parent_fitness and not crossed:
            fitness, count = float(self.pfit[r, parents[0]]), int(self.pcnt[r, parents[0]])
        else:
            fitness, count = 0.0, 0
        now = self._tabu_now(r)
        use_tabu = cfg.tabu
        if use_tabu and cfg.tabu_add_failed_active:
            self._tabu_add_slot(r, old, now)
        slot = self._new_slot(r, child, fitness, count)
        evicted = self._insert(r, slot, protect=slot)
        if evicted >= 0 and use_tabu:
            self._tabu_add_slot(r, evicted, now)
        self._ctr[r, _REPLACEMENTS] += 1
        self._install(r, slot)

    def _message(self, r: int) -> GenomeMessage:
        """The broadcast of robot ``r``'s active genome (OdneatLearner._maybe_broadcast after its draw)."""
        self._ctr[r, _BROADCASTS] += 1
        s = int(self.act[r])
        q = int(_species_of(r, s, self.pspid, self.sp_id, self.n_sp))
        fitness = float(self.pfit[r, s])
        return GenomeMessage(
            sender_id=self.robot_ids[r],
            genome=self._genome(r, s),
            fitness=fitness,
            updates_count=int(self.pcnt[r, s]),
            adjusted_fitness=fitness / int(self.sp_n[r, q]),
            energy=float(self._energy[r]),
            species_id=int(self.pspid[r, s]),
            sent_cycle=int(self._cycle[r]),
        )



# the kernels compile in odneat.distance._distance and odneat.learner's _tick / _apply_energy: recompile them
# when those files change
_depend_on_modules(
    (_speciate, _insert, _insert_r, _tabu_check, _receive, _receive_all, _energy_tick, _quiet_step),
    (_distance_module, _learner_module, _network_module),
)
