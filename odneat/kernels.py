"""The odNEAT event logic, once: compiled kernels on the named arrays of :class:`odneat.state.SwarmArrays`.

Every rule of docs/odneat_algorithm.md that changes a robot's evolutionary state is a kernel here: speciation
(§6.2), fitness sharing and species scores (§6.3), insertion and eviction (§6.4), parent selection (§10),
the tabu list (§8), receiving genomes (§9.2), the energy clamp, ageing, the replacement test and the fitness
sample of one cycle (§7, §11), and the broadcast probability and draw (§9.1). The swarm
(:class:`odneat.swarm.OdneatSwarm`) calls them for all robots at once; the per-robot views
(:class:`~odneat.learner.OdneatLearner`, :class:`~odneat.population.Population`,
:class:`~odneat.tabu.TabuList`) call the same kernels on one row. Only building a child genome (crossover,
mutation) and compiling its network stay in Python.

A kernel works on robot ``r``: row ``r`` of every array; the layout is :class:`odneat.state.SwarmArrays`'.
Random draws come from the robot's own ``numpy.random.Generator`` (numba draws exactly as numpy does), in the
order the specification gives, so a run is reproducible from its seed. The kernels trust their arrays (no bounds
checks): only :mod:`odneat.state` and the classes above write them, and what they hand out is read-only.

:func:`quiet_cycle` is the one public kernel: the compiled body of :meth:`OdneatSwarm.quiet_step
<odneat.swarm.OdneatSwarm.quiet_step>`, for a caller that fuses its own per-step work and this cycle into one
compiled call (``baselines/odneat_controller.py`` does); its arguments come from
:meth:`OdneatSwarm.quiet_args <odneat.swarm.OdneatSwarm.quiet_args>`.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numba.typed import List

from odneat import distance as _distance_module
from odneat import network as _network_module
from odneat.distance import _distance
from odneat.network import _check_bank_rows, _forward
from odneat.numba_cache import compile_on_fresh_stack as _compile_on_fresh_stack
from odneat.numba_cache import depend_on as _depend_on_modules

__all__ = ["COUNTERS", "FLAG_BROADCAST", "FLAG_REPLACE", "quiet_cycle"]

#: ``flags`` bits set by the cycle's end: replace the controller; a broadcast cycle
FLAG_REPLACE = 1
FLAG_BROADCAST = 2

#: the columns of ``SwarmArrays.ctr`` (per robot), named as :meth:`OdneatSwarm.stats` names them
COUNTERS = ("genomes_received", "genomes_accepted", "genomes_rejected_tabu", "genomes_known", "broadcasts",
            "replacements", "controllers_generated", "genomes_dropped_duplicate")
_RECEIVED, _ACCEPTED, _REJECTED, _KNOWN, _BROADCASTS, _REPLACEMENTS, _K, _DROPPED = range(8)
N_COUNTERS = len(COUNTERS)

# integer parameters, entries of SwarmArrays.ip
(_IP_POP_MAX, _IP_EXPIRY, _IP_CAPACITY, _IP_BY_RECEIVED, _IP_NAN, _IP_JBOT, _IP_SINGLE, _IP_TABU, _IP_MEAN,
 _IP_TOPO) = range(10)
# float parameters, entries of SwarmArrays.fp
_FP_CE, _FP_CD, _FP_CW, _FP_COMPAT, _FP_TABU = range(5)


# ------------------------------------------------------------------------------ fitness samples
@numba.njit(cache=True)
def _add_sample(fit, n, i, s, value):  # pragma: no cover - compiled
    """One fitness sample of ``value`` for the genome at ``[i, s]``: ``n += 1``, ``fit += (value - fit) / n`` (the
    running mean)."""
    m = n[i, s] + 1
    n[i, s] = m
    fit[i, s] += (value - fit[i, s]) / m


# ------------------------------------------------------------------------------ species and fitness sharing
@numba.njit(cache=True)
def _score(r, q, sp_n, sp_mem, pfit):  # pragma: no cover - compiled
    """Species ``q``'s score: the members' mean adjusted fitness ``(sum_i f_i / |S|) / |S|``, summed in member
    order."""
    size = sp_n[r, q]
    total = 0.0
    for m in range(size):
        total += pfit[r, sp_mem[r, q, m]] / size
    return total / size


@numba.njit(cache=True)
def _total_score(r, n_sp, sp_n, sp_mem, pfit, mean_norm):  # pragma: no cover - compiled
    """``sum_F`` over the species in creation order (divided by their number with ``mean_norm``)."""
    total = 0.0
    for q in range(n_sp[r]):
        total += _score(r, q, sp_n, sp_mem, pfit)
    if mean_norm and n_sp[r] > 0:
        total /= n_sp[r]
    return total


@numba.njit(cache=True)
def _species_of(r, slot, pspid, sp_id, n_sp):  # pragma: no cover - compiled
    """The species index of the genome in ``slot`` (-1 if none)."""
    sid = pspid[r, slot]
    for q in range(n_sp[r]):
        if sp_id[r, q] == sid:
            return q
    return -1


@numba.njit(cache=True)
def _broadcast_p(r, slot, pspid, sp_id, sp_n, sp_mem, n_sp, pfit, mean_norm):  # pragma: no cover - compiled
    """The broadcast probability of the genome in ``slot``: ``min(1, F_S / sum_F)``, 0 when ``sum_F`` is 0."""
    total = _total_score(r, n_sp, sp_n, sp_mem, pfit, mean_norm)
    q = _species_of(r, slot, pspid, sp_id, n_sp)
    if total <= 0.0 or q < 0:
        return 0.0
    return min(1.0, _score(r, q, sp_n, sp_mem, pfit) / total)


# ------------------------------------------------------------------------------ insertion and eviction
@numba.njit(cache=True)
def _speciate(r, slot, rng, plinks, pnl, sp_id, sp_n, sp_mem, n_sp, next_sp, ip, fp):  # pragma: no cover
    """The species index the genome in ``slot`` joins: the first whose representative (a member drawn at
    random, no draw for one member) is closer than ``compat_threshold``, else a new one at the end."""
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
    """The slot with the lowest adjusted fitness but ``protect`` (species order, then member order; the first
    on ties), or -1."""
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
    """Take ``slot`` out of its species (member order kept; an emptied species is deleted) and free it
    (``pid := -2 - key``: free, the last genome's key still readable)."""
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
    pid[r, slot] = -2 - pid[r, slot]
    n_pop[r] -= 1


@numba.njit(cache=True)
def _insert(r, slot, protect, rng, pid, pfit, pspid, plinks, pnl, sp_id, sp_n, sp_mem, n_sp, next_sp, n_pop, ip,
            fp):  # pragma: no cover - compiled
    """Speciate and add the genome already written to ``slot``, keeping at most ``pop_max`` members; returns
    the evicted slot (possibly ``slot`` itself) or -1. ``protect`` (the active slot) is never evicted; by
    default the genome is added first and the worst evicted after, with ``jbot_eviction_order`` before."""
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
    if n_pop[r] > cap:  # the default order, or nothing but the protected genome was evictable
        evicted = _worst(r, protect, pfit, sp_n, sp_mem, n_sp)
        if evicted >= 0:
            _remove(r, evicted, pid, pspid, sp_id, sp_n, sp_mem, n_sp, n_pop)
    return evicted


# ------------------------------------------------------------------------------ parent selection
@numba.njit(cache=True)
def _choose_species(r, rng, pfit, sp_n, sp_mem, n_sp, mean_norm):  # pragma: no cover - compiled
    """Roulette over the species scores: one species, no draw; ``sum_F = 0``, uniform."""
    ns = n_sp[r]
    if ns <= 1:
        return 0
    total = _total_score(r, n_sp, sp_n, sp_mem, pfit, mean_norm)
    if total <= 0.0:
        return rng.integers(0, ns)
    u = rng.random() * total
    acc = 0.0
    for k in range(ns):
        acc += _score(r, k, sp_n, sp_mem, pfit)
        if u < acc:
            return k
    return ns - 1


@numba.njit(cache=True)
def _tournament(r, q, rng, pfit, sp_n, sp_mem):  # pragma: no cover - compiled
    """Binary tournament in species ``q`` on raw fitness: two uniform draws with replacement, ties to the
    second."""
    size = sp_n[r, q]
    a = sp_mem[r, q, rng.integers(0, size)]
    b = sp_mem[r, q, rng.integers(0, size)]
    return a if pfit[r, a] > pfit[r, b] else b


@numba.njit(cache=True)
def _select_parents(r, rng, pfit, sp_n, sp_mem, n_sp, mean_norm, out):  # pragma: no cover - compiled
    """The species by roulette, then its one member or two tournament winners (possibly the same), written to
    ``out``; returns how many (1 or 2)."""
    q = _choose_species(r, rng, pfit, sp_n, sp_mem, n_sp, mean_norm)
    if sp_n[r, q] == 1:
        out[0] = sp_mem[r, q, 0]
        return 1
    for k in range(2):
        out[k] = _tournament(r, q, rng, pfit, sp_n, sp_mem)
    return 2


# ------------------------------------------------------------------------------ the tabu list
@numba.njit(cache=True)
def _tabu_purge(r, now, tb_key, tb_links, tb_nl, tb_stamp, n_tb, ip):  # pragma: no cover - compiled
    """Drop the entries expired at ``now`` (``now - stamp > tabu_expiry``), order kept."""
    expiry = ip[_IP_EXPIRY]
    k = 0
    for t in range(n_tb[r]):
        if now - tb_stamp[r, t] <= expiry:
            if k != t:
                tb_key[r, k] = tb_key[r, t]
                tb_stamp[r, k] = tb_stamp[r, t]
                tb_nl[r, k] = tb_nl[r, t]
                for i in range(tb_nl[r, t]):
                    for c in range(4):
                        tb_links[r, k, i, c] = tb_links[r, t, i, c]
            k += 1
    n_tb[r] = k


@numba.njit(cache=True)
def _tabu_add(r, key, links, n, now, tb_key, tb_links, tb_nl, tb_stamp, n_tb, ip):  # pragma: no cover - compiled
    """Drop expired entries, append the genome ``key`` (links ``links[:n]``) stamped ``now``, then drop the
    oldest-stamped entries (the first of equal stamps) beyond ``tabu_capacity``."""
    _tabu_purge(r, now, tb_key, tb_links, tb_nl, tb_stamp, n_tb, ip)
    k = n_tb[r]
    for i in range(n):
        for c in range(4):
            tb_links[r, k, i, c] = links[i, c]
    tb_key[r, k] = key
    tb_nl[r, k] = n
    tb_stamp[r, k] = now
    k += 1
    while k > ip[_IP_CAPACITY]:
        o = 0
        for t in range(1, k):
            if tb_stamp[r, t] < tb_stamp[r, o]:
                o = t
        for t in range(o, k - 1):
            tb_key[r, t] = tb_key[r, t + 1]
            tb_stamp[r, t] = tb_stamp[r, t + 1]
            tb_nl[r, t] = tb_nl[r, t + 1]
            for i in range(tb_nl[r, t]):
                for c in range(4):
                    tb_links[r, t, i, c] = tb_links[r, t + 1, i, c]
        k -= 1
    n_tb[r] = k


@numba.njit(cache=True)
def _tabu_find(r, a, now, tb_links, tb_nl, tb_stamp, n_tb, ip, fp):  # pragma: no cover - compiled
    """The first live entry (insertion order) closer than ``tabu_threshold`` to the links ``a``, or -1."""
    expiry = ip[_IP_EXPIRY]
    for t in range(n_tb[r]):
        if now - tb_stamp[r, t] > expiry:
            continue
        d = _distance(a, tb_links[r, t, : tb_nl[r, t]], fp[_FP_CE], fp[_FP_CD], fp[_FP_CW], ip[_IP_NAN] != 0)
        if d < fp[_FP_TABU]:
            return t
    return -1


@numba.njit(cache=True)
def _tabu_check(r, a, now, tb_links, tb_nl, tb_stamp, n_tb, ip, fp):  # pragma: no cover - compiled
    """Whether the links ``a`` are rejected: :func:`_tabu_find`'s entry, if any, is refreshed (stamped ``now``)."""
    t = _tabu_find(r, a, now, tb_links, tb_nl, tb_stamp, n_tb, ip, fp)
    if t < 0:
        return False
    tb_stamp[r, t] = now
    return True


# ------------------------------------------------------------------------------ receiving genomes
@numba.njit(cache=True)
def _receive(r, rng, msgs, meta, links, offsets, cycle, act, pid, pfit, pcnt, pen, pspid, ptopo, plinks, pnl, sp_id,
             sp_n, sp_mem, n_sp, next_sp, n_pop, tb_key, tb_links, tb_nl, tb_stamp, n_tb, ctr, ip,
             fp):  # pragma: no cover - compiled
    """Robot ``r`` receives the messages ``msgs`` (rows of ``meta``: genome key, fitness, sample count, energy,
    topology id; links ``links[offsets[m]:offsets[m + 1]]``) in arrival order, deduplicated by genome key
    (first copy wins; with ``topological_equality`` also by topology). A genome it holds gets one fitness
    sample of the sender's energy; with ``topological_equality`` one whose genes equal a member's is dropped;
    otherwise one close to a tabu entry is rejected (refreshing it); otherwise it is inserted with the
    sender's fitness, sample count and energy, the active genome protected, and the evicted genome enters the
    tabu list."""
    cap_slots = pid.shape[1]
    topological = ip[_IP_TOPO] != 0
    seen = np.empty(msgs.shape[0], dtype=np.int64)
    seen_topo = np.empty(msgs.shape[0], dtype=np.int64)
    n_seen = 0
    n_topo = 0
    clock = cycle[r] + 1  # the tabu clock: the cycle being completed (or, last_k_received, genomes received)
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
            _add_sample(pfit, pcnt, r, known, meta[mi, 3])
            ctr[r, _KNOWN] += 1
            continue
        if topological:  # a member with the same genes, weights ignored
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
        pen[r, slot] = meta[mi, 3]
        ptopo[r, slot] = topo
        nl = offsets[mi + 1] - offsets[mi]
        for i in range(nl):
            for c in range(4):
                plinks[r, slot, i, c] = a[i, c]
        pnl[r, slot] = nl
        evicted = _insert(r, slot, protect, rng, pid, pfit, pspid, plinks, pnl, sp_id, sp_n, sp_mem, n_sp, next_sp,
                          n_pop, ip, fp)
        if evicted != slot:
            ctr[r, _ACCEPTED] += 1
        if evicted >= 0 and ip[_IP_TABU]:
            _tabu_add(r, -2 - pid[r, evicted], plinks[r, evicted], pnl[r, evicted], clock, tb_key, tb_links, tb_nl,
                      tb_stamp, n_tb, ip)


@numba.njit(cache=True)
def _receive_all(rngs, ptr, idx, meta, links, offsets, cycle, act, pid, pfit, pcnt, pen, pspid, ptopo, plinks, pnl,
                 sp_id, sp_n, sp_mem, n_sp, next_sp, n_pop, tb_key, tb_links, tb_nl, tb_stamp, n_tb, ctr, ip,
                 fp):  # pragma: no cover - compiled
    """:func:`_receive` for every robot ``r`` with messages ``idx[ptr[r]:ptr[r + 1]]``."""
    for r in range(ptr.shape[0] - 1):
        if ptr[r + 1] > ptr[r]:
            _receive(r, rngs[r], idx[ptr[r]:ptr[r + 1]], meta, links, offsets, cycle, act, pid, pfit, pcnt, pen,
                     pspid, ptopo, plinks, pnl, sp_id, sp_n, sp_mem, n_sp, next_sp, n_pop, tb_key, tb_links, tb_nl,
                     tb_stamp, n_tb, ctr, ip, fp)


@numba.njit(cache=True)
def _pack_received(received, rows, n_rows, flat, ptr, order):  # pragma: no cover - compiled
    """The receptions of a ``(messages, robots)`` bool matrix: robot by robot, message k ascending where
    ``received[k, i]``, each as its row renumbered in order of first reception (``flat``, ``ptr``; ``order``: the
    old row of each new row). Returns (receptions, rows used)."""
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


# ------------------------------------------------------------------------------ the cycle's end
@numba.njit(cache=True)
def _apply_energy(energy, values, is_delta, e_min, e_max):  # pragma: no cover - compiled
    """``energy := clamp(values or energy + values)`` per row (``is_delta``: add); returns the first NaN row (nothing
    changed) or -1."""
    for i in range(energy.shape[0]):
        if math.isnan(values[i]):
            return i
    for i in range(energy.shape[0]):
        e = energy[i] + values[i] if is_delta[i] else values[i]
        energy[i] = min(max(e, e_min), e_max)
    return -1


@numba.njit(cache=True)
def _tick(energy, age, cycle, flags, act, fit, n, e_min, maturation_cycles, sample_every,
          broadcast_period):  # pragma: no cover - compiled
    """Age, cycle count, replacement test, fitness sample and broadcast-cycle test for every row; returns the number
    of flagged rows. Row ``i``'s active genome has its fitness and sample count at ``fit[i, act[i]]`` and
    ``n[i, act[i]]``. A controller is replaced (``FLAG_REPLACE``) when ``energy <= e_min`` and ``age >=
    maturation_cycles``; otherwise every ``sample_every`` cycles its fitness gets one sample of the energy; every
    ``broadcast_period`` cycles (0: never) is a broadcast cycle (``FLAG_BROADCAST``)."""
    count = 0
    for i in range(energy.shape[0]):
        a = age[i] + 1
        age[i] = a
        c = cycle[i] + 1
        cycle[i] = c
        f = 0
        if energy[i] <= e_min and a >= maturation_cycles:
            f = FLAG_REPLACE
        elif c % sample_every == 0:
            _add_sample(fit, n, i, act[i], energy[i])
        if broadcast_period > 0 and c % broadcast_period == 0:
            f |= FLAG_BROADCAST
        flags[i] = f
        if f != 0:
            count += 1
    return count


@numba.njit(cache=True)
def _energy_tick(values, is_delta, e_lim, energy, age, cycle, flags, act, pfit, pcnt, e_min, maturation_cycles,
                 sample_every, broadcast_period):  # pragma: no cover - compiled
    """:func:`_apply_energy` then :func:`_tick` in one call; -1 (nothing changed) if a value is NaN."""
    if _apply_energy(energy, values, is_delta, e_lim[0], e_lim[1]) >= 0:
        return -1
    return _tick(energy, age, cycle, flags, act, pfit, pcnt, e_min, maturation_cycles, sample_every,
                 broadcast_period)


@numba.njit(cache=True)
def quiet_cycle(values, is_delta, e_lim, energy, age, cycle, flags, act, pfit, pcnt, e_min, maturation_cycles,
                sample_every, broadcast_period, x, out, bact, order, bias, ptr, src, weight, n_eval,
                slope):  # pragma: no cover - compiled
    """A cycle without received genomes: the energies (``values``, added where ``is_delta``) and the cycle's end
    for every robot, then, when no robot was flagged (no replacement, no broadcast cycle), every network's step on
    ``x`` into ``out``. Returns the number of flagged robots (0: both done; -1: a NaN energy, nothing changed).

    The public compiled entry point of :meth:`odneat.swarm.OdneatSwarm.quiet_step`: call it as
    ``quiet_cycle(values, is_delta, *a[:12], x, out, *a[12:])`` with ``a = swarm.quiet_args()``, then hand a
    non-zero result to ``swarm.quiet_flagged`` (and call ``swarm.finish_flagged()``).

    Checked before anything is written (else ValueError), with R = ``energy.shape[0]`` robots and X = ``x.shape[0]``
    network rows: ``values``, ``is_delta``, ``age``, ``cycle``, ``flags``, ``act`` at least R long, ``e_lim`` at
    least 2, ``pfit``/``pcnt`` at least R rows and every ``act[i]`` a column of both; ``out`` and the bank's arrays
    at least X rows, ``bact`` at least ``x.shape[1] + out.shape[1]`` columns; for each row k < X: ``n_eval[k]`` in
    [0, columns of ``order``, ``bias``, ``ptr`` - 1], the pointers ``ptr[k, :n_eval[k] + 1]`` in [0, columns of
    ``src`` and ``weight``] and the node indices they reach (``order[k, :n_eval[k]]``, ``src[k, ptr...]``) columns
    of ``bact``, and every input ``x`` finite (one pass over the inputs and the networks' index arrays, about
    the cost of a step)."""
    r_n = energy.shape[0]
    if values.shape[0] < r_n or is_delta.shape[0] < r_n or e_lim.shape[0] < 2 or age.shape[0] < r_n \
            or cycle.shape[0] < r_n or flags.shape[0] < r_n or act.shape[0] < r_n or pfit.shape[0] < r_n \
            or pcnt.shape[0] < r_n:
        raise ValueError("quiet_cycle: values, is_delta, age, cycle, flags, act, pfit, pcnt must have a row per "
                         "robot (energy.shape[0]) and e_lim 2 entries")
    for i in range(r_n):
        if act[i] < 0 or act[i] >= pfit.shape[1] or act[i] >= pcnt.shape[1]:
            raise ValueError("quiet_cycle: every act[i] must be a column of pfit and pcnt")
    _check_bank_rows("quiet_cycle", np.int64(0), x, out, bact, order, bias, ptr, src, weight, n_eval)
    flagged = _energy_tick(values, is_delta, e_lim, energy, age, cycle, flags, act, pfit, pcnt, e_min,
                           maturation_cycles, sample_every, broadcast_period)
    if flagged == 0:
        # lo as an int64, not the literal 0: the argument types of NetworkBank.forward's call (one compiled version)
        _forward(x, out, bact, order, bias, ptr, src, weight, n_eval, np.int64(0), slope)
    return flagged


@numba.njit(cache=True)
def _broadcast_draws(rows, rngs, sent, act, pspid, sp_id, sp_n, sp_mem, n_sp, pfit, mean_norm):  # pragma: no cover
    """Each robot of ``rows`` broadcasts with its active genome's broadcast probability (one draw from its own
    generator); writes the robots that do into ``sent`` and returns how many."""
    c = 0
    for k in range(rows.shape[0]):
        r = rows[k]
        p = _broadcast_p(r, act[r], pspid, sp_id, sp_n, sp_mem, n_sp, pfit, mean_norm)
        if rngs[r].random() < p:
            sent[c] = r
            c += 1
    return c


# ------------------------------------------------------------------------------ generator lists
@numba.njit(cache=True)
def _make_rng_list(first):  # pragma: no cover - compiled
    out = List()
    out.append(first)
    return out


@numba.njit(cache=True)
def _append_rng(rngs, rng):  # pragma: no cover - compiled
    rngs.append(rng)


def rng_list(rngs: list[np.random.Generator]) -> List:
    """The generators as one numba list (passing generators to a kernel one by one costs ~7 us each; the list's
    items share the generators' state, so draws in kernels and in Python interleave)."""
    out = _make_rng_list(rngs[0])
    for rng in rngs[1:]:
        _append_rng(out, rng)
    return out


# the kernels compile in odneat.distance._distance and odneat.network._forward: recompile them when those files
# change
_depend_on_modules(
    (_speciate, _insert, _tabu_find, _tabu_check, _receive, _receive_all, quiet_cycle),
    (_distance_module, _network_module),
)


_compile_on_fresh_stack(globals())
