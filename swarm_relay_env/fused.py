"""The step of :class:`~swarm_relay_env.relay_env.SwarmRelayEnv` and of the batched env as one compiled call.

:func:`batch_step` steps B arenas (B = 1 for the single env): for each, the actions and the actuation delay, the
motor noise, the physics (the compiled kinematics, or pymunk's C step called from compiled code), the IR sensors
and their noise, the radio network, the observations, the flags, the arrays the infos are built from, the
metrics and the rewards. It runs the same compiled functions as the public, tested building blocks
(:func:`~swarm_relay_env.sensors.ir_readings`, :func:`~swarm_relay_env.comms.compute_network`,
:func:`~swarm_relay_env.observations.fill_comm_features`, :func:`~swarm_relay_env.comms.neighbour_lists`,
``ArenaPhysics.step`` / ``KinematicPhysics.step``) in the same order on the same values, so its results are
bit-identical to calling those one by one (tests/env/test_speed_refactor_equivalence.py runs both). Noise is drawn
by the caller from the env's seeded generators before the call.

All of an arena's state is in a few buffers passed as arrays (one row per arena; see "the batched step" below):
the per-call overhead of a numba call grows with its number of arguments, so a handful of buffers keeps the
single env's step as cheap as the batch's per-arena cost, and every array a kernel indexes is cut from those
buffers with checked sizes.
"""
from __future__ import annotations

import numba as nb
import numpy as np
from numba.core import types as _nbt
from numba.extending import overload

from . import _grid
from . import comms as _comms
from . import faults as _faults
from . import observations as _observations
from . import obstacles as _obstacles
from . import physics as _physics
from . import sensors as _sensors
from .comms import _ALL_PAIRS_MAX, _BITS_MAX, HOME, SINK, _network_degrees, fill_neighbours
from .faults import apply_wheel_faults, has_silent, silenced_poses
from .numba_cache import compile_on_fresh_stack, depend_on
from .observations import fill_comm_features_degrees
from .physics import SMALL_MAX, _kinematic_kernel, _step_kernel
from .sensors import _ir_kernel

__all__ = [
    "MODE_RESET", "MODE_SKIP", "MODE_STEP", "batch_step", "int_buffer_size", "prepare_actions",
    "sense_route_observe",
]


@nb.njit(cache=True)
def prepare_actions(arr, max_speed, wheels):  # pragma: no cover
    """``wheels = clip(float64(arr), -1, 1) * max_speed``; False (and ``wheels`` undefined) if any value is NaN/inf.

    Same operations as ``np.clip(arr.astype(np.float64), -1, 1) * max_speed`` (no value can tie with a bound and
    differ in sign, so the comparison order of the clip does not matter). ``arr`` must be (N, >= 2) and
    ``wheels`` at least (N, 2) (else ValueError, nothing written).
    """
    n = arr.shape[0]
    if arr.shape[1] < 2 or wheels.shape[0] < n or wheels.shape[1] < 2:
        raise ValueError("prepare_actions: arr must be (N, >= 2) and wheels at least (N, 2)")
    for i in range(n):
        for k in range(2):
            v = float(arr[i, k])
            if v - v != 0.0:  # NaN or +-inf
                return False
            if v < -1.0:
                v = -1.0
            elif v > 1.0:
                v = 1.0
            wheels[i, k] = v * max_speed
    return True


def int_buffer_size(n: int) -> int:
    """Length of the int buffer :func:`sense_route_observe` fills for ``n`` robots (its worst case)."""
    return _int_buffer_len(n)


def _int_buffer_len(n):  # plain Python and, through _int_buffer_len_jit, compiled code: the one formula
    # neighbour ids (<= n (n - 1)), routes with their station marker (<= 2 n n), pointers (n + 1 + 2 n + 1)
    return n * max(n - 1, 0) + 2 * n * n + 3 * n + 2


_int_buffer_len_jit = nb.njit(cache=True, inline="always")(_int_buffer_len)


@nb.njit(cache=True)
def sense_route_observe(
    poses, mount_cs, ray_cs, radius, ir_range, top_k, half_w, half_h, detect_robots, do_ir, ir, rays,
    station, comm_range, opt_range, mode, prev_route, prev_len, route, length, adj, dist, in_range, on_longest,
    in_optimal, home_comp, contacts, use_contacts, flags, ibuf, dbuf, obs, radio, shadow, lost, segs, radio_walls,
    cells=True, routes=True,
):  # pragma: no cover
    """IR readings (if ``do_ir``), the network, the observations and the arrays the infos are built from.

    Returns ``(connected, closest_to_sink_m, n_collided, n_neighbour_entries, n_ints)``. ``flags`` (6 or 8, N)
    receives in_home_range, in_sink_range, on_longest_home, on_longest_sink, in_optimal_range, collided
    (``contacts`` wall | robot when ``use_contacts``) and, with 8 rows, whether the robot has a home route and a
    sink route. ``ibuf[:n_ints]`` holds the neighbour ids (CSR, ``dbuf`` the distances), then
    every robot's home route and sink route as tuples would hold them (station marker first; nothing when there is
    no route), then the N + 1 neighbour pointers, then the 2 N + 1 route pointers (robot i: home route
    ``[rp[2i], rp[2i+1])``, sink route ``[rp[2i+1], rp[2i+2])``); all pointers index ``ibuf`` itself. An empty
    ``ibuf`` skips all of that (``n_nb`` and ``n_ints`` 0): ``env.step_arrays`` builds no infos. ``radio``,
    ``shadow``, ``lost``: the radio model and the lost route messages (``comms._network_degrees``; empty or None:
    the disc model, nothing lost). ``segs``: the interior walls (obstacles.obstacle_array) the IR rays can hit;
    ``radio_walls``: those that block radio links (``segs`` with ``radio_blocked_by_walls``, else none). None for
    any of these compiles none of that option's code (:func:`batch_step`). ``cells`` None: at most
    ``physics.SMALL_MAX`` robots, no cell-list code compiled; ``routes`` None: the bit-mask routes of ``mode`` 0
    or 1 only (``comms._network_degrees``).

    Checked before anything is written (else ValueError), with N = ``poses.shape[0]`` and S = ``ir.shape[1]``:
    ``poses`` (N, >= 2) ((N, >= 3) with ``do_ir``; then also ``mount_cs`` (<= S, >= 2), ``ray_cs`` (>= that, K,
    >= 2), ``top_k >= 1`` and ``segs`` (M, >= 5) or empty), ``ir`` and ``obs`` at least N rows, ``obs`` S or S + 10
    columns or more (the radio columns), ``station`` at least (2, 2), ``route``/``prev_route`` at least (2, N, N),
    ``length``/``prev_len``, ``in_range``, ``on_longest`` and (``use_contacts``) ``contacts`` at least (2, N),
    ``adj`` at least (N, N), ``in_optimal``/``home_comp`` at least N, ``flags`` (6 or >= 8, >= N), ``ibuf``
    empty or at least :func:`int_buffer_size` (N), and every previous route length ``prev_len`` in [-1, N]
    (one O(N) pass); ``dist``, ``dbuf`` and the option arrays as the kernels they go to check.
    """
    n = poses.shape[0]
    ns = ir.shape[1]
    if poses.shape[1] < (3 if do_ir else 2) or ir.shape[0] < n or obs.shape[0] < n or obs.shape[1] < ns:
        raise ValueError("sense_route_observe: poses must be (N, >= 2) ((N, >= 3) with do_ir), ir and obs at "
                         "least N rows, obs at least ir.shape[1] columns")
    if obs.shape[1] > ns and obs.shape[1] < ns + 10:
        raise ValueError("sense_route_observe: obs must have ir.shape[1] columns, or 10 (the radio columns) more")
    if do_ir:
        if mount_cs.shape[0] > ns or mount_cs.shape[1] < 2 or ray_cs.shape[0] < mount_cs.shape[0] \
                or ray_cs.shape[2] < 2 or top_k < 1:
            raise ValueError("sense_route_observe: do_ir needs mount_cs (<= S, >= 2), ray_cs (>= S, K, >= 2) and "
                             "top_k >= 1 (S = ir.shape[1])")
        if segs is not None and segs.shape[0] > 0 and segs.shape[1] < 5:
            raise ValueError("sense_route_observe: segs must be (M, >= 5) (x0, y0, x1, y1, half thickness)")
    if station.shape[0] < 2 or station.shape[1] < 2:
        raise ValueError("sense_route_observe: station must be at least (2, 2) (Home, Sink)")
    if route.shape[0] < 2 or route.shape[1] < n or route.shape[2] < n or prev_route.shape[0] < 2 \
            or prev_route.shape[1] < n or prev_route.shape[2] < n:
        raise ValueError("sense_route_observe: route and prev_route must be at least (2, N, N)")
    if length.shape[0] < 2 or length.shape[1] < n or prev_len.shape[0] < 2 or prev_len.shape[1] < n \
            or in_range.shape[0] < 2 or in_range.shape[1] < n or on_longest.shape[0] < 2 \
            or on_longest.shape[1] < n:
        raise ValueError("sense_route_observe: length, prev_len, in_range and on_longest must be at least (2, N)")
    if use_contacts and (contacts.shape[0] < 2 or contacts.shape[1] < n):
        raise ValueError("sense_route_observe: contacts must be at least (2, N) (wall, robot)")
    if adj.shape[0] < n or adj.shape[1] < n or in_optimal.shape[0] < n or home_comp.shape[0] < n:
        raise ValueError("sense_route_observe: adj must be at least (N, N), in_optimal and home_comp at least (N,)")
    if (flags.shape[0] != 6 and flags.shape[0] < 8) or flags.shape[1] < n:
        raise ValueError("sense_route_observe: flags must be (6, >= N) or (>= 8, >= N)")
    if ibuf.shape[0] != 0 and ibuf.shape[0] < _int_buffer_len_jit(n):
        raise ValueError("sense_route_observe: ibuf must be empty or hold int_buffer_size(N) ints")
    for s in range(2):
        for i in range(n):
            if prev_len[s, i] < -1 or prev_len[s, i] > n:
                raise ValueError("sense_route_observe: every prev_len must be in [-1, N] (-1: no route)")
    return _sense_route_observe(
        poses, mount_cs, ray_cs, radius, ir_range, top_k, half_w, half_h, detect_robots, do_ir, ir, rays,
        station, comm_range, opt_range, mode, prev_route, prev_len, route, length, adj, dist, in_range,
        on_longest, in_optimal, home_comp, contacts, use_contacts, flags, ibuf, dbuf, obs, radio, shadow, lost,
        segs, radio_walls, cells, routes)


@nb.njit(cache=True)
def _sense_route_observe(
    poses, mount_cs, ray_cs, radius, ir_range, top_k, half_w, half_h, detect_robots, do_ir, ir, rays,
    station, comm_range, opt_range, mode, prev_route, prev_len, route, length, adj, dist, in_range, on_longest,
    in_optimal, home_comp, contacts, use_contacts, flags, ibuf, dbuf, obs, radio, shadow, lost, segs, radio_walls,
    cells=True, routes=True,
):  # pragma: no cover
    """:func:`sense_route_observe` without its argument checks: :func:`batch_step` calls it on views of buffers
    whose sizes :func:`_arrays_ok` has checked (the same facts; not tested again per arena-step)."""
    n = poses.shape[0]
    ns = ir.shape[1]
    if do_ir:
        _ir_kernel(poses, mount_cs, ray_cs, radius, ir_range, top_k, half_w, half_h, detect_robots, ir, rays, segs,
                   cells)
    degree = np.empty(n if obs.shape[1] > ns else 0, dtype=np.int64)
    net_dist = dist
    # the small variant (its tests on None are pruned when numba compiles) wants the robot distances only for the
    # infos' neighbour lists
    if cells is None and routes is None and radio is None and radio_walls is None and lost is None \
            and ibuf.shape[0] == 0:
        net_dist = dist[:0]
    connected, closest = _network_degrees(
        poses, station, comm_range, opt_range, mode, prev_route, prev_len, route, length, adj, net_dist, in_range,
        on_longest, in_optimal, home_comp, degree, radio, shadow, lost, radio_walls, cells, routes,
    )
    for i in range(n):
        for s in range(ns):
            obs[i, s] = ir[i, s]
    if obs.shape[1] > ns:
        fill_comm_features_degrees(obs, ns, in_range, length, degree, on_longest, in_optimal)
    n_coll = 0
    for i in range(n):
        flags[0, i] = in_range[0, i]
        flags[1, i] = in_range[1, i]
        flags[2, i] = on_longest[0, i]
        flags[3, i] = on_longest[1, i]
        flags[4, i] = in_optimal[i]
        c = use_contacts and (contacts[0, i] or contacts[1, i])
        flags[5, i] = c
        if c:
            n_coll += 1
        if flags.shape[0] > 6:  # has a home route, has a sink route
            flags[6, i] = length[0, i] >= 0
            flags[7, i] = length[1, i] >= 0
    if ibuf.shape[0] == 0:  # env.step_arrays builds no infos: no lists to write
        return connected, closest, n_coll, 0, 0
    # neighbour lists (as comms.neighbour_lists), written at the start of ibuf
    n_nb = q = fill_neighbours(adj, dist, ibuf, dbuf)
    # routes as (station, r_a, ..., r_k), per robot home then sink
    rstart = q
    for i in range(n):
        for s in range(2):
            ls = length[s, i]
            if ls >= 0:
                ibuf[q] = HOME if s == 0 else SINK
                q += 1
                for k in range(ls):
                    ibuf[q] = route[s, i, k]
                    q += 1
    # pointers
    base = q
    c = 0
    ibuf[base] = 0
    for i in range(n):
        for j in range(n):
            if adj[i, j]:
                c += 1
        ibuf[base + 1 + i] = c
    rbase = base + n + 1
    rp = rstart
    ibuf[rbase] = rp
    for i in range(n):
        for s in range(2):
            ls = length[s, i]
            if ls >= 0:
                rp += ls + 1
            ibuf[rbase + 1 + 2 * i + s] = rp
    return connected, closest, n_coll, n_nb, rbase + 2 * n + 1


# ------------------------------------------------------------------------------------------ the batched step
# The state of B arenas lives in three flat buffers, ``F`` (float64), ``I`` (int64) and ``Bo`` (bool), plus ``U``
# (B, 9) uint64 (the C addresses pymunk is called through, physics='pymunk' only, else None: the read-only array of a
# ``physics.PymunkAddressTable``, immutable memory derived from the spaces' own cffi objects and checked against
# the env's arenas before every call; never an array a caller could write). A field holds every arena's
# values one after the other: it is the slice of its buffer at the offset ``CI`` holds for it, reshaped to (B, ...)
# once per call; arena b's part is row b. numba clamps every slice to its buffer and checks the size of every
# reshape, and ``batch_step`` checks every other array it is given against the dimensions in ``CI`` before it
# touches anything, so no value in these buffers can make a kernel read or write outside them (a wrong offset or
# dimension raises, or is reported, instead).

#: ``CI``: the int constants of the env (then the field offsets)
(CI_PHYS, CI_N, CI_S, CI_K, CI_TOPK, CI_DETECT, CI_ROUTING, CI_REFERENCE, CI_PASSES, CI_NREC, CI_STRIDE,
 CI_SSTRIDE, CI_SUBSTEPS, CI_TERMINATE, CI_MAX_CYCLES, CI_DELAY, CI_IBUF, CI_D, CI_MOTOR_NOISE, CI_IR_NOISE,
 CI_B, CI_RADIO, CI_RLOSS, CI_SINK) = range(24)
#: ``F`` fields: poses (N, 3), the poses a step starts from, distance travelled (N,), IR readings (N, S), ray
#: distances (empty: not kept, see ``_ray_and_dist_scratch``), robot distances ((N, N) for more than
#: ``comms._ALL_PAIRS_MAX`` robots, else empty: not kept), wheel speeds (N, 2), motor noise draws (N, 2), IR noise draws
#: (N, S), the infos' neighbour distances, the delayed commands (delay, N, 2), pymunk's read and write records,
#: the float scalars (``FS_*``), the radio's shadowing per pair ((N + 2)(N + 1) / 2, dB; ``CI_RADIO`` only, else
#: empty), the Sink's position and (random waypoint) its waypoint (4,) (used when ``CI_SINK``; swarm_relay_env.sink)
(F_POSES, F_START, F_DISTANCE, F_IR, F_RAYS, F_DIST, F_WHEELS, F_MOTOR_Z, F_IR_Z, F_DBUF, F_QUEUE, F_REC,
 F_SETREC, F_SC, F_SHADOW, F_SINK) = range(16)
#: ``I`` fields: routes (parity, station, N, N) int16, packed four to an int64 (N * N int64 per arena; robot
#: ids are < 1000, ``RelayConfig.n_robots``), route lengths (parity, station, N), the infos' int buffer, the
#: int scalars (``IS_*``), the robots' fault codes (N,) (``faults.FAULT_NAMES``)
I_ROUTE, I_LENGTH, I_IBUF, I_SC, I_FAULT = range(5)
#: ``Bo`` fields: adjacency (N, N), in station range (2, N), on the longest route (2, N), in optimal range,
#: Home's component, contacts (wall, robot) (2, N), the flags (8, N) of :data:`relay_env.FLAG_NAMES`, the route
#: messages lost this step (N, N) (``CI_RLOSS`` only; else empty)
B_ADJ, B_IN_RANGE, B_ON_LONGEST, B_IN_OPTIMAL, B_HOME_COMP, B_CONTACTS, B_FLAGS, B_LOST = range(8)
N_F_FIELDS, N_I_FIELDS, N_B_FIELDS = 16, 5, 8
#: where in ``CI`` the offsets start (each list ends with the row length), and pymunk's record layout
CI_FOFF = 24
CI_IOFF = CI_FOFF + N_F_FIELDS + 1
CI_BOFF = CI_IOFF + N_I_FIELDS + 1
CI_IPARAMS = CI_BOFF + N_B_FIELDS + 1
CI_NOBST = CI_IPARAMS + 7  # interior walls (obstacles): their rows of 5 follow pymunk's clamp limits in ``C``
CI_RADIO_WALLS = CI_NOBST + 1  # whether the walls block radio links (radio_blocked_by_walls)
CI_SIZE = CI_RADIO_WALLS + 1
#: ``C``: the float constants of the env, then mount_cs (S, 2), ray_cs (S, K, 2), the stations (2, 2), pymunk's
#: fparams (5) and clamp limits (4); ``C_P0 .. C_THR``: the log-distance radio (swarm_relay_env.radio);
#: ``C_SINKR``: the Sink's own range (``sink_range_m``); after the clamp limits, ``CI[CI_NOBST]`` interior walls
#: (M, 5) (obstacles.obstacle_array)
(C_RADIUS, C_IR_RANGE, C_HALF_W, C_HALF_H, C_COMM, C_OPT, C_DT, C_AXLE, C_MAX_SPEED, C_MOTOR_SD, C_IR_SD, C_SPAN,
 C_SHAPING, C_GAMMA, C_SUCCESS, C_TIME, C_COLLISION, C_H, C_P0, C_PLE, C_D0, C_THR, C_SINKR) = range(23)
C_ARRAYS = 23
#: float scalars of an arena: wall penetration so far, summed distance, potential, closest to Sink, the two
#: rewards of the last step
FS_MAXPEN, FS_DSUM, FS_PHI, FS_CLOSEST, FS_RFREE, FS_RHIT = range(6)
N_FS = 6
#: int scalars of an arena: step, first connected step (-1: none), collisions, clamps, which route buffer is the
#: current one, the last step's collided robots / neighbour entries / info ints, terminated, truncated, poses
#: changed after the physics (pymunk must be told), connected, next slot of the delay queue, what the next
#: ``batch_step`` does with the arena (``MODE_*``), whether it fills the infos' buffers, pymunk's set-array count,
#: the number of failed robots (0: the fault codes are not looked at)
(IS_STEP, IS_FIRST, IS_COLL, IS_CLAMPED, IS_PARITY, IS_NCOLL, IS_NNB, IS_NINTS, IS_TERM, IS_TRUNC, IS_FIX,
 IS_CONNECTED, IS_QPOS, IS_MODE, IS_INFOS, IS_NSET, IS_NFAULT) = range(17)
N_IS = 17
#: what ``batch_step`` does with an arena: leave it as it is, step it, sense it after a reset
MODE_SKIP, MODE_STEP, MODE_RESET = 0, 1, 2
#: ``batch_step``'s status codes
OK, BAD_ARRAYS, BAD_ACTION = 0, 1, 2


@nb.njit(cache=True, inline="always")  # inlined: no re-specialisation per literal size
def _c2(buf, o, d0, d1):  # pragma: no cover
    """The field at ``o`` of a buffer as a (d0, d1) array (numba checks the size; the slice stays in the buffer)."""
    return buf[o:o + d0 * d1].reshape((d0, d1))


@nb.njit(cache=True, inline="always")  # inlined: no re-specialisation per literal size
def _c3(buf, o, d0, d1, d2):  # pragma: no cover
    return buf[o:o + d0 * d1 * d2].reshape((d0, d1, d2))


@nb.njit(cache=True, inline="always")  # inlined: no re-specialisation per literal size
def _c4(buf, o, d0, d1, d2, d3):  # pragma: no cover
    return buf[o:o + d0 * d1 * d2 * d3].reshape((d0, d1, d2, d3))


@nb.njit(cache=True, inline="always")  # inlined: no re-specialisation per literal size
def _routes(buf, o, nb_, n):  # pragma: no cover
    """The routes field at ``o`` of the int buffer as (B, 2, 2, N, N) int16 (N * N int64 per arena; numba keeps
    the slice in the buffer and checks the size of the reshape)."""
    return buf[o:o + nb_ * n * n].view(np.int16).reshape((nb_, 2, 2, n, n))


@nb.njit(cache=True, inline="always")
def _ray_and_dist_scratch(n, s, k):  # pragma: no cover
    """No ray distances ((0, S, K): ``sensors._ir_kernel`` writes none) and the robot distances (N, N) one
    ``batch_step`` call writes for every arena in turn (nothing reads them after the arena's step; more than
    ``_ALL_PAIRS_MAX`` robots keep their distances: the cell-list network clears only the entries its previous
    links set)."""
    dist = np.empty((n, n) if n <= _ALL_PAIRS_MAX else (0, 0), dtype=np.float64)
    return np.empty((0, s, k), dtype=np.float64), dist


@nb.njit(cache=True)
def _progress(closest, span, comm_range):  # pragma: no cover
    """``comms.connectivity_progress`` (Python's min / max, also for signed zeros)."""
    if span <= 0.0:
        return 1.0
    x = 1.0 - (closest - comm_range) / span
    x = x if x > 0.0 else 0.0  # noqa: FURB136 - Python's min/max, signed zeros included
    return x if x < 1.0 else 1.0  # noqa: FURB136 - Python's min/max, signed zeros included


#: ``X``, the scenario options of :func:`batch_step` (None: none of them); each entry None where that option is off
(X_SEGS, X_RADIO_WALLS, X_RADIO, X_SHADOW, X_LOST, X_FAULT, X_SINK) = range(7)
N_X = 7


def _options(X):  # pragma: no cover - compiled code only (its overload)
    """``X`` as its 7 entries (all None for ``X`` None): which options a specialisation of ``batch_step`` has is
    decided by these entries' types when numba compiles it."""
    raise NotImplementedError("fused._options is used in compiled code only")


@overload(_options, inline="always")
def _options_impl(X):  # pragma: no cover - typing
    if isinstance(X, _nbt.NoneType):
        return lambda X: (None, None, None, None, None, None, None)
    if isinstance(X, _nbt.BaseTuple) and len(X) == N_X:
        return lambda X: X
    return None


def _row(x, b):  # pragma: no cover - compiled code only (its overload)
    """``x[b]``, or None for ``x`` None (an option that is off)."""
    raise NotImplementedError("fused._row is used in compiled code only")


@overload(_row, inline="always")
def _row_impl(x, b):  # pragma: no cover - typing
    if isinstance(x, _nbt.NoneType):
        return lambda x, b: None
    return lambda x, b: x[b]


def _stations(sink, st):  # pragma: no cover - compiled code only (its overload)
    """The stations (2, 2): ``st`` itself (read-only) for a fixed Sink, a copy a moving Sink's row is set in."""
    raise NotImplementedError("fused._stations is used in compiled code only")


@overload(_stations, inline="always")
def _stations_impl(sink, st):  # pragma: no cover - typing
    if isinstance(sink, _nbt.NoneType):
        return lambda sink, st: st
    return lambda sink, st: st.copy()


def _silenced(fault, b, poses):  # pragma: no cover - compiled code only (its overload)
    """The poses the network sees: silent robots' as NaN (``faults.silenced_poses``); ``poses`` without faults."""
    raise NotImplementedError("fused._silenced is used in compiled code only")


@overload(_silenced, inline="always")
def _silenced_impl(fault, b, poses):  # pragma: no cover - typing
    if isinstance(fault, _nbt.NoneType):
        return lambda fault, b, poses: poses
    return lambda fault, b, poses: silenced_poses(poses, fault[b])


def _arena_physics(U, b, wheels, nset, rec, set_rec, poses, start, contacts, distance, C, CI, segs,
                   cells):  # pragma: no cover
    """Arena b's physics step: ``physics._kinematic_kernel`` for ``U`` None, else ``physics._step_kernel``
    through pymunk's addresses ``U[b]`` (chosen by ``U``'s type when numba compiles: an env compiles one)."""
    raise NotImplementedError("fused._arena_physics is used in compiled code only")


@overload(_arena_physics, inline="always")
def _arena_physics_impl(U, b, wheels, nset, rec, set_rec, poses, start, contacts, distance, C, CI, segs,
                        cells):  # pragma: no cover
    if isinstance(U, _nbt.NoneType):
        def kinematic(U, b, wheels, nset, rec, set_rec, poses, start, contacts, distance, C, CI, segs, cells):
            return _kinematic_kernel(
                wheels, C[C_DT], C[C_AXLE], C[C_RADIUS], C[C_HALF_W], C[C_HALF_H], CI[CI_REFERENCE], CI[CI_PASSES],
                poses, start, contacts, distance, segs, cells)
        return kinematic

    def pymunk(U, b, wheels, nset, rec, set_rec, poses, start, contacts, distance, C, CI, segs, cells):
        ca = C_ARRAYS + 2 * CI[CI_S] + 2 * CI[CI_S] * CI[CI_K] + 4  # pymunk's fparams, then its clamp limits
        return _step_kernel(
            wheels, U[b], nset, C[C_H], CI[CI_SUBSTEPS], rec, C[ca:ca + 5], CI[CI_IPARAMS:CI_IPARAMS + 7], set_rec,
            poses, start, CI[CI_REFERENCE] == 1, C[C_RADIUS], C[C_HALF_W], C[C_HALF_H], C[ca + 5:ca + 9], contacts,
            distance, segs, cells)
    return pymunk


@nb.njit(cache=True)
def _arena_options(fault, sink, b, wheels, station, stepping, n_failed, moving):  # pragma: no cover
    """Arena b's faults and moving Sink (nothing where those are None): with ``n_failed`` robots failed, their
    wheels (when ``stepping``); with ``moving``, the Sink's position into ``station[1]``. Returns whether a radio
    is silent."""
    silent = False
    if fault is not None and n_failed > 0:
        if stepping:
            apply_wheel_faults(fault[b], wheels)
        silent = has_silent(fault[b])
    if sink is not None and moving:  # where the caller moved arena b's Sink before this step
        station[1, 0] = sink[b, 0]
        station[1, 1] = sink[b, 1]
    return silent


@nb.njit(cache=True)
def _arrays_ok(actions, obs, rewards, F, I, Bo, U, C, CI):  # pragma: no cover
    """Every array ``batch_step`` gets agrees with the dimensions in ``CI`` (the buffers' fields are checked
    where they are cut out)."""
    if CI.shape[0] != CI_SIZE:
        return False
    nb_ = CI[CI_B]
    n, s, k, d = CI[CI_N], CI[CI_S], CI[CI_K], CI[CI_D]
    if n < 1 or s < 1 or k < 1 or not (d == s or d == s + 10) or not 1 <= CI[CI_TOPK] <= k:
        return False
    if not 0 <= CI[CI_ROUTING] <= 2 or CI[CI_DELAY] < 0 or CI[CI_IBUF] < 0:
        return False
    if CI[CI_IBUF] != 0 and CI[CI_IBUF] < _int_buffer_len_jit(CI[CI_N]):  # (the infos' lists need it)
        return False
    if nb_ < 1 or actions.shape[0] != nb_ or obs.shape[0] != nb_:
        return False
    if actions.shape[1] != n or actions.shape[2] != 2 or obs.shape[1] != n or obs.shape[2] != d:
        return False
    if rewards.shape[0] != nb_ or rewards.shape[1] != n:
        return False
    if CI[CI_NOBST] < 0 or C.shape[0] < C_ARRAYS + 2 * s + 2 * s * k + 4 + 5 + 4 + 5 * CI[CI_NOBST]:
        return False
    if U is None:  # the kinematic physics
        return CI[CI_PHYS] == 0
    # pymunk: its records hold n bodies, at the offsets iparams names
    ip = CI[CI_IPARAMS:CI_IPARAMS + 7]
    stride, sstride, nrec = CI[CI_STRIDE], CI[CI_SSTRIDE], CI[CI_NREC]
    if CI[CI_PHYS] != 1 or U.shape[0] != nb_ or U.shape[1] != 9 or ip[0] != n or nrec < n:
        return False
    if not (0 <= ip[1] < stride and 0 <= ip[2] < stride - 1 and 0 <= ip[5] < sstride - 1
            and 0 <= ip[6] < sstride):
        return False
    for b in range(nb_):  # every arena has its space (a reset wrote its addresses)
        for q in range(9):
            if U[b, q] == 0:
                return False
    return True


@nb.njit(cache=True)
def _options_ok(segs, radio_walls, radio, shadow, lost, fault, sink, CI):  # pragma: no cover
    """The options' arrays agree with ``CI``, with the shapes the kernels index: an option that is on has its
    array; one that is off has None or an empty array (shape 0 where the option's size would be)."""
    nb_, n, m = CI[CI_B], CI[CI_N], CI[CI_NOBST]
    if segs is None:
        if m != 0:
            return False
    elif segs.shape[0] != m or segs.shape[1] != 5:
        return False
    m_radio = m if CI[CI_RADIO_WALLS] != 0 else 0
    if radio_walls is None:
        if m_radio != 0:
            return False
    elif radio_walls.shape[0] != m_radio or radio_walls.shape[1] != 5:
        return False
    # CI_RADIO: 0 the disc model, 1 log-distance (4 parameters), 2 the disc model with the Sink's own range
    m_params = 0 if CI[CI_RADIO] == 0 else (4 if CI[CI_RADIO] == 1 else (1 if CI[CI_RADIO] == 2 else -1))
    if radio is None:
        if m_params != 0:
            return False
    elif radio.shape[0] != m_params:
        return False
    m_sh = (n + 2) * (n + 1) // 2 if CI[CI_RADIO] == 1 else 0
    if shadow is None:
        if m_sh != 0:
            return False
    elif shadow.shape[0] != nb_ or shadow.shape[1] != m_sh:
        return False
    m_lo = n if CI[CI_RLOSS] != 0 else 0
    if lost is None:
        if m_lo != 0:
            return False
    elif lost.shape[0] != nb_ or lost.shape[1] != m_lo or lost.shape[2] != m_lo:
        return False
    if fault is not None and (fault.shape[0] != nb_ or fault.shape[1] != n):
        return False
    if sink is None:
        if CI[CI_SINK] != 0:
            return False
    elif sink.shape[0] != nb_ or sink.shape[1] < 2:
        return False
    return True


@nb.njit(cache=True)
def batch_step(actions, obs, rewards, F, I, Bo, U, C, CI, X, cells, routes):  # pragma: no cover
    """One step of every arena, each as its ``IS_MODE`` says: ``MODE_STEP`` (the actions ``actions[b]``, the
    delay queue, motor noise, the physics, the IR sensors and their noise, the network, observations, flags,
    the infos' buffers if ``IS_INFOS``, metrics, rewards), ``MODE_RESET`` (the sensing of a freshly placed arena:
    no contacts count, no metrics change but the potential) or ``MODE_SKIP`` (nothing; its rows of ``obs`` and
    ``rewards`` are left as they are). ``obs`` (B, N, D) and ``rewards`` (B, N) receive the new observations and
    rewards.

    ``U``: pymunk's addresses (B, 9), None for the kinematic physics. ``X``: the scenario options, None when none
    is on, else a tuple (:data:`X_SEGS` ...) holding for each option its array: the interior walls (M, 5)
    (``CI_NOBST``), the walls that block radio links (the same), the radio model's parameters
    (``radio.radio_kernel_params`` (4,), or the Sink's range (1,)), the shadowing (B, (N + 2) (N + 1) / 2)
    (log-distance), the lost route messages (B, N, N) (``route_loss``), the fault codes (B, N) (``fault_kind``), a
    moving Sink's position (B, 4) (``CI_SINK``); an option that is off has None or an empty array there
    (:func:`_options_ok`). numba compiles ``batch_step`` and the kernels it calls once per combination of these
    types and prunes the code of every None: the defaults (``U`` None or not, ``X`` None) compile none of the
    options' code and test none of them per step. ``vector.Core`` passes either None or every option's array
    (empty ones for the options that are off): one compiled variant per physics for every combination of
    options (tests and sweeps over many combinations compile one). ``cells``: None for an env of at most
    ``physics.SMALL_MAX`` robots (refused otherwise; ``vector.Core`` passes it only with ``X`` None): every
    kernel's all-pairs path, and numba compiles no cell-list code; True: each kernel chooses by N. Together,
    at most four variants per physics. ``routes``: None when ``X`` is None, the routing is 'propagate' or
    'sequential' (``CI_ROUTING`` 0 or 1) and N is at most ``comms._BITS_MAX`` (refused otherwise): the bit-mask
    routes only, and numba compiles no other route kernel; True: the routing ``CI`` names. Each is a cold start a few
    seconds shorter for the envs most runs use (docs/performance.md).

    Noise is drawn by the caller into ``F_MOTOR_Z`` / ``F_IR_Z`` (standard normal) before the call, as are the
    radio's shadowing, the lost route messages and a moving Sink's position. Returns
    ``(status, arena)``: ``(OK, E)``, E the number of stepped arenas whose episode ended at this step (terminated or
    truncated); ``(BAD_ARRAYS, -1)`` when an argument disagrees with the dimensions in
    ``CI`` (nothing done); ``(BAD_ACTION, b)`` when arena b's actions hold NaN or inf (nothing done, in any arena).

    The same functions as a single env's stages, in the same order, on the same values: every arena's results
    are bit-identical to those of one env stepped alone.
    """
    if not _arrays_ok(actions, obs, rewards, F, I, Bo, U, C, CI):
        return BAD_ARRAYS, -1
    if cells is None and CI[CI_N] > SMALL_MAX:  # the all-pairs paths only: a handful of robots
        return BAD_ARRAYS, -1
    if routes is None and (X is not None or CI[CI_ROUTING] > 1 or CI[CI_N] > _BITS_MAX):  # modes 0, 1: bits only
        return BAD_ARRAYS, -1
    segs, radio_walls, radio, shadow_all, lost_all, fault_all, sink_all = _options(X)
    if not _options_ok(segs, radio_walls, radio, shadow_all, lost_all, fault_all, sink_all, CI):
        return BAD_ARRAYS, -1
    nb_ = CI[CI_B]
    n, s, k = CI[CI_N], CI[CI_S], CI[CI_K]
    fo = CI[CI_FOFF:CI_FOFF + N_F_FIELDS + 1]
    io = CI[CI_IOFF:CI_IOFF + N_I_FIELDS + 1]
    bo = CI[CI_BOFF:CI_BOFF + N_B_FIELDS + 1]
    # every field within its buffer (a wrong offset is refused here; the reshapes below check the sizes)
    for q in range(N_F_FIELDS):
        if not 0 <= fo[q] <= fo[q + 1] <= F.shape[0]:
            return BAD_ARRAYS, -1
    for q in range(N_I_FIELDS):
        if not 0 <= io[q] <= io[q + 1] <= I.shape[0]:
            return BAD_ARRAYS, -1
    for q in range(N_B_FIELDS):
        if not 0 <= bo[q] <= bo[q + 1] <= Bo.shape[0]:
            return BAD_ARRAYS, -1
    delay = CI[CI_DELAY]
    nrec, stride, sstride = CI[CI_NREC], CI[CI_STRIDE], CI[CI_SSTRIDE]
    # the fields, (B, ...) each
    isc_all = _c2(I, io[I_SC], nb_, N_IS)
    fsc_all = _c2(F, fo[F_SC], nb_, N_FS)
    poses_all = _c3(F, fo[F_POSES], nb_, n, 3)
    start_all = _c3(F, fo[F_START], nb_, n, 3)
    distance_all = _c2(F, fo[F_DISTANCE], nb_, n)
    ir_all = _c3(F, fo[F_IR], nb_, n, s)
    # no ray distances (read by no step: Core.ray_distances computes them from the poses, bit for bit) and, up to
    # _ALL_PAIRS_MAX robots, one scratch for the dense robot distances of every arena (Core.network recomputes
    # them): neither is kept in the per-arena state
    rays, dist_scratch = _ray_and_dist_scratch(n, s, k)
    n_dist = n if n > _ALL_PAIRS_MAX else 0
    dist_all = _c3(F, fo[F_DIST], nb_, n_dist, n_dist)
    wheels_all = _c3(F, fo[F_WHEELS], nb_, n, 2)
    mz_all = _c3(F, fo[F_MOTOR_Z], nb_, n, 2)
    iz_all = _c3(F, fo[F_IR_Z], nb_, n, s)
    dbuf_all = _c2(F, fo[F_DBUF], nb_, max(n * (n - 1), 1))
    queue_all = _c4(F, fo[F_QUEUE], nb_, delay, n, 2)
    rec_all = _c3(F, fo[F_REC], nb_, nrec + 1 if nrec > 0 else 0, stride)
    set_rec_all = _c3(F, fo[F_SETREC], nb_, nrec, sstride)
    route_all = _routes(I, io[I_ROUTE], nb_, n)
    length_all = _c4(I, io[I_LENGTH], nb_, 2, 2, n)
    ibuf_all = _c2(I, io[I_IBUF], nb_, CI[CI_IBUF])
    adj_all = _c3(Bo, bo[B_ADJ], nb_, n, n)
    in_range_all = _c3(Bo, bo[B_IN_RANGE], nb_, 2, n)
    on_longest_all = _c3(Bo, bo[B_ON_LONGEST], nb_, 2, n)
    in_optimal_all = _c2(Bo, bo[B_IN_OPTIMAL], nb_, n)
    home_comp_all = _c2(Bo, bo[B_HOME_COMP], nb_, n)
    contacts_all = _c3(Bo, bo[B_CONTACTS], nb_, 2, n)
    flags_all = _c3(Bo, bo[B_FLAGS], nb_, 8, n)
    no_ints = ibuf_all[0, 0:0]  # an arena's infos not wanted: nothing to write (no allocation)
    no_floats = dbuf_all[0, 0:0]
    # every stepped arena's actions must be finite before any arena moves
    for b in range(nb_):
        if U is not None and isc_all[b, IS_NSET] != nrec * sstride:  # pymunk's set array: all its records
            return BAD_ARRAYS, -1
        if isc_all[b, IS_MODE] == MODE_STEP:
            for i in range(n):
                for c in range(2):
                    v = float(actions[b, i, c])
                    if v - v != 0.0:
                        return BAD_ACTION, b
    ca = C_ARRAYS
    mount_cs = C[ca:ca + 2 * s].reshape((s, 2))
    ca += 2 * s
    ray_cs = C[ca:ca + 2 * s * k].reshape((s, k, 2))
    ca += 2 * s * k
    station = _stations(sink_all, C[ca:ca + 4].reshape((2, 2)))  # a moving Sink's row is set per arena
    ca += 4
    radius, ir_range, half_w, half_h = C[C_RADIUS], C[C_IR_RANGE], C[C_HALF_W], C[C_HALF_H]
    max_speed, motor_sd, ir_sd = C[C_MAX_SPEED], C[C_MOTOR_SD], C[C_IR_SD]
    detect = CI[CI_DETECT] != 0
    n_ended = 0  # stepped arenas whose episode ended at this step
    for b in range(nb_):
        isc = isc_all[b]
        mode = isc[IS_MODE]
        if mode != MODE_STEP and mode != MODE_RESET:
            continue
        fsc = fsc_all[b]
        poses = poses_all[b]
        contacts = contacts_all[b]
        distance = distance_all[b]
        wheels = wheels_all[b]
        if mode == MODE_STEP:
            if delay > 0:
                # the command issued ``delay`` steps ago drives the wheels; this one waits in its slot
                queue = queue_all[b]
                slot = isc[IS_QPOS]
                if not 0 <= slot < delay:
                    return BAD_ARRAYS, -1
                for i in range(n):
                    for c in range(2):
                        v = float(actions[b, i, c])
                        v = -1.0 if v < -1.0 else (1.0 if v > 1.0 else v)  # noqa: FURB136 - np.clip's values
                        wheels[i, c] = queue[slot, i, c]
                        queue[slot, i, c] = v
                isc[IS_QPOS] = (slot + 1) % delay
                prepare_actions(wheels, max_speed, wheels)
            else:
                prepare_actions(actions[b], max_speed, wheels)
            if CI[CI_MOTOR_NOISE] != 0:
                mz = mz_all[b]
                for i in range(n):
                    for c in range(2):
                        w = wheels[i, c] * (1.0 + motor_sd * mz[i, c])
                        wheels[i, c] = -max_speed if w < -max_speed else (max_speed if w > max_speed else w)  # noqa: FURB136
        # failed robots' wheels, silent radios, a moving Sink (swarm_relay_env.faults, .sink); nothing without
        silent = False
        if X is not None:
            silent = _arena_options(fault_all, sink_all, b, wheels, station, mode == MODE_STEP, isc[IS_NFAULT],
                                    CI[CI_SINK] != 0)
        if mode == MODE_STEP:
            pen, n_out, fix, dist_sum = _arena_physics(U, b, wheels, isc[IS_NSET], rec_all[b], set_rec_all[b], poses,
                                                 start_all[b], contacts, distance, C, CI, segs, cells)
            # the physics' book-keeping (physics._ArenaState.finish_step; Python's max)
            fsc[FS_DSUM] = dist_sum
            if pen > fsc[FS_MAXPEN]:  # noqa: PLR1730 - exactly Python's max
                fsc[FS_MAXPEN] = pen
            isc[IS_CLAMPED] += n_out
            isc[IS_FIX] = 1 if fix else 0
        ir = ir_all[b]
        do_ir = CI[CI_IR_NOISE] == 0
        if not do_ir:  # the readings, then their noise, before the network (as the staged step)
            _ir_kernel(poses, mount_cs, ray_cs, radius, ir_range, CI[CI_TOPK], half_w, half_h, detect, ir, rays,
                       segs, cells)
            iz = iz_all[b]
            for i in range(n):
                for c in range(s):
                    v = ir[i, c] * (1.0 + ir_sd * iz[i, c])
                    ir[i, c] = 0.0 if v < 0.0 else (1.0 if v > 1.0 else v)  # noqa: FURB136 - np.clip's values
        p = isc[IS_PARITY]
        if p != 0 and p != 1:
            return BAD_ARRAYS, -1
        if mode == MODE_STEP:
            p = 1 - p  # the new network goes into the other route buffer; the current one is its 'previous'
        route = route_all[b]
        length = length_all[b]
        flags = flags_all[b]
        if isc[IS_INFOS] != 0:
            ibuf, dbuf = ibuf_all[b], dbuf_all[b]
        else:  # no infos: nothing to write (the single env's step_arrays, the batched env)
            ibuf, dbuf = no_ints, no_floats
        adj, in_range, on_longest = adj_all[b], in_range_all[b], on_longest_all[b]
        dist = dist_all[b] if n_dist > 0 else dist_scratch
        in_optimal, home_comp = in_optimal_all[b], home_comp_all[b]
        net_poses = poses
        if silent:  # silent radios: IR on the true poses, the network on poses where silent robots are NaN
            if do_ir:
                _ir_kernel(poses, mount_cs, ray_cs, radius, ir_range, CI[CI_TOPK], half_w, half_h, detect, ir,
                           rays, segs, cells)
                do_ir = False
            net_poses = _silenced(fault_all, b, poses)
        connected, closest, n_coll, n_nb, n_ints = _sense_route_observe(
            net_poses, mount_cs, ray_cs, radius, ir_range, CI[CI_TOPK], half_w, half_h, detect, do_ir, ir, rays,
            station, C[C_COMM], C[C_OPT], CI[CI_ROUTING], route[1 - p], length[1 - p], route[p], length[p],
            adj, dist, in_range, on_longest, in_optimal, home_comp, contacts, mode == MODE_STEP, flags, ibuf, dbuf,
            obs[b], radio, _row(shadow_all, b), _row(lost_all, b), segs, radio_walls, cells, routes)
        isc[IS_PARITY] = p
        isc[IS_NCOLL], isc[IS_NNB], isc[IS_NINTS] = n_coll, n_nb, n_ints
        isc[IS_CONNECTED] = 1 if connected else 0
        fsc[FS_CLOSEST] = closest
        phi = _progress(closest, C[C_SPAN], C[C_COMM])
        if mode == MODE_RESET:
            fsc[FS_PHI] = phi
            for i in range(n):
                rewards[b, i] = 0.0
            isc[IS_TERM] = 0
            isc[IS_TRUNC] = 0
            continue
        # metrics, rewards and the episode's end (the single env's _advance did these in Python)
        step = isc[IS_STEP] + 1
        isc[IS_STEP] = step
        first = connected and isc[IS_FIRST] < 0
        if first:
            isc[IS_FIRST] = step
        isc[IS_COLL] += n_coll
        team = C[C_SHAPING] * (C[C_GAMMA] * phi - fsc[FS_PHI])
        if first:
            team += C[C_SUCCESS]
        r_free = team - C[C_TIME]
        r_hit = r_free - C[C_COLLISION]
        fsc[FS_PHI] = phi
        fsc[FS_RFREE] = r_free
        fsc[FS_RHIT] = r_hit
        for i in range(n):
            rewards[b, i] = r_hit if flags[5, i] else r_free
        term = CI[CI_TERMINATE] != 0 and connected
        trunc = not term and step >= CI[CI_MAX_CYCLES]
        isc[IS_TERM] = 1 if term else 0
        isc[IS_TRUNC] = 1 if trunc else 0
        if term or trunc:
            n_ended += 1
    return OK, n_ended


depend_on(
    (sense_route_observe, _sense_route_observe, batch_step, _arrays_ok, _options_ok, _arena_options),
    (_comms, _faults, _grid, _obstacles, _observations, _physics, _sensors),
)


compile_on_fresh_stack(globals())
