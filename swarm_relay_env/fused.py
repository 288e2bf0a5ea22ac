"""The per-step kernels of :class:`~swarm_relay_env.relay_env.SwarmRelayEnv`, fused into few compiled calls.

Each numba call from Python costs about a microsecond of dispatch (plus ~60 ns per array argument), and a step
used to make a dozen of them plus many small numpy operations. These kernels run the same compiled functions as
the public, tested building blocks (:func:`~swarm_relay_env.sensors.ir_readings`,
:func:`~swarm_relay_env.comms.compute_network`, :func:`~swarm_relay_env.observations.fill_comm_features`,
:func:`~swarm_relay_env.comms.neighbour_lists`, ``ArenaPhysics.step``) in the same order on the same values, so
the results are bit-identical to calling those one by one; they only write everything a step needs into
preallocated buffers in one go. ``step_table`` (pymunk) and ``kinematic_step_table`` are a whole noise-free step
(actions, physics, sensing), their fixed arguments in one ``_table.ArgTable``; with motor or IR noise the env
calls the physics' ``step`` and ``sense_route_observe`` separately, drawing the noise in between as before.
"""
from __future__ import annotations

import hashlib
from pathlib import Path

import numba as nb

from . import _grid, _table
from . import comms as _comms
from . import observations as _observations
from . import physics as _physics
from . import sensors as _sensors
from ._table import b_1, b_2, f8_1, f8_2, f8_3, i8_1, i8_2, i8_3, u8_1
from .comms import HOME, SINK, _network_kernel, fill_neighbours
from .observations import fill_comm_features
from .physics import _kinematic_kernel, _step_kernel
from .sensors import _ir_kernel

__all__ = [
    "KINEMATIC_TABLE_KINDS", "PYMUNK_TABLE_KINDS", "int_buffer_size", "kinematic_step_table", "prepare_actions",
    "sense_route_observe", "step_table",
]


@nb.njit(cache=True)
def prepare_actions(arr, max_speed, wheels):  # pragma: no cover
    """``wheels = clip(float64(arr), -1, 1) * max_speed``; False (and ``wheels`` undefined) if any value is NaN/inf.

    Same operations as ``np.clip(arr.astype(np.float64), -1, 1) * max_speed`` (no value can tie with a bound and
    differ in sign, so the comparison order of the clip does not matter).
    """
    n = arr.shape[0]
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
    # neighbour ids (<= n (n - 1)), routes with their station marker (<= 2 n n), pointers (n + 1 + 2 n + 1)
    return n * max(n - 1, 0) + 2 * n * n + 3 * n + 2


@nb.njit(cache=True)
def sense_route_observe(
    poses, mount_cs, ray_cs, radius, ir_range, top_k, half_w, half_h, detect_robots, do_ir, ir, rays,
    station, comm_range, opt_range, mode, prev_route, prev_len, route, length, adj, dist, in_range, on_longest,
    in_optimal, home_comp, contacts, use_contacts, flags, ibuf, dbuf, obs,
):  # pragma: no cover
    """IR readings (if ``do_ir``), the network, the observations and the arrays the infos are built from.

    Returns ``(connected, closest_to_sink_m, n_collided, n_neighbour_entries, n_ints)``. ``flags`` (6 or 8, N)
    receives in_home_range, in_sink_range, on_longest_home, on_longest_sink, in_optimal_range, collided
    (``contacts`` wall | robot when ``use_contacts``) and, with 8 rows, whether the robot has a home route and a
    sink route. ``ibuf[:n_ints]`` holds the neighbour ids (CSR, ``dbuf`` the distances), then
    every robot's home route and sink route as tuples would hold them (station marker first; nothing when there is
    no route), then the N + 1 neighbour pointers, then the 2 N + 1 route pointers (robot i: home route
    ``[rp[2i], rp[2i+1])``, sink route ``[rp[2i+1], rp[2i+2])``); all pointers index ``ibuf`` itself. An empty
    ``ibuf`` skips all of that (``n_nb`` and ``n_ints`` 0): ``env.step_arrays`` builds no infos.
    """
    n = poses.shape[0]
    if do_ir:
        _ir_kernel(poses, mount_cs, ray_cs, radius, ir_range, top_k, half_w, half_h, detect_robots, ir, rays)
    connected, closest = _network_kernel(
        poses, station, comm_range, opt_range, mode, prev_route, prev_len, route, length, adj, dist, in_range,
        on_longest, in_optimal, home_comp,
    )
    ns = ir.shape[1]
    for i in range(n):
        for s in range(ns):
            obs[i, s] = ir[i, s]
    if obs.shape[1] > ns:
        fill_comm_features(obs, ns, in_range, length, adj, on_longest, in_optimal)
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


#: what ``sense_route_observe`` takes before ``obs`` (``_table.KINDS``; f/i/b: float/int/bool scalars)
SENSE_KINDS = ("f8_2", "f8_2", "f8_3", "f", "f", "i", "f", "f", "b", "b", "f8_2", "f8_3", "f8_2", "f", "f", "i",
               "i8_3", "i8_2", "i8_3", "i8_2", "b_2", "f8_2", "b_2", "b_2", "b_1", "b_1", "b_2", "b", "b_2", "i8_1",
               "f8_1")
#: what ``kinematic_step_table``'s table holds: max_speed, wheels, ``KinematicPhysics.kernel_args``, then
#: SENSE_KINDS
KINEMATIC_TABLE_KINDS = ("f", "f8_2", "f", "f", "f", "f", "f", "b", "i", "f8_2", "f8_2", "b_2", "f8_1") + SENSE_KINDS
#: likewise for ``step_table`` (pymunk: ``ArenaPhysics.kernel_args``)
PYMUNK_TABLE_KINDS = ("f", "f8_2", "u8_1", "i", "f", "i", "f8_2", "f8_1", "i8_1", "f8_2", "f8_2", "f8_2", "b", "f",
                      "f", "f", "f8_1", "b_2", "f8_1") + SENSE_KINDS


@nb.njit(cache=True)
def _sense_from_table(addr, shp, iv, fv, a, i, f, obs):  # pragma: no cover
    """``sense_route_observe`` on the SENSE_KINDS part of a table: its arrays from index ``a``, ints from ``i``,
    floats from ``f``."""
    return sense_route_observe(
        f8_2(addr, shp, a), f8_2(addr, shp, a + 1), f8_3(addr, shp, a + 2), fv[f], fv[f + 1], iv[i], fv[f + 2],
        fv[f + 3], iv[i + 1] != 0, iv[i + 2] != 0, f8_2(addr, shp, a + 3), f8_3(addr, shp, a + 4),
        f8_2(addr, shp, a + 5), fv[f + 4], fv[f + 5], iv[i + 3], i8_3(addr, shp, a + 6), i8_2(addr, shp, a + 7),
        i8_3(addr, shp, a + 8), i8_2(addr, shp, a + 9), b_2(addr, shp, a + 10), f8_2(addr, shp, a + 11),
        b_2(addr, shp, a + 12), b_2(addr, shp, a + 13), b_1(addr, shp, a + 14), b_1(addr, shp, a + 15),
        b_2(addr, shp, a + 16), iv[i + 4] != 0, b_2(addr, shp, a + 17), i8_1(addr, shp, a + 18),
        f8_1(addr, shp, a + 19), obs,
    )


@nb.njit(cache=True)
def kinematic_step_table(arr, obs, addr, shp, iv, fv):  # pragma: no cover
    """A whole step without noise, ``physics='kinematic'``: :func:`prepare_actions`, ``physics._kinematic_kernel``,
    :func:`sense_route_observe`, with every argument but the actions ``arr`` and the new observation array ``obs``
    in an ``_table.ArgTable`` (``KINEMATIC_TABLE_KINDS``: four arguments instead of forty-five).

    Returns ``(ok, penetration, n_clamped, poses_changed, distance_sum, connected, closest_to_sink_m, n_collided,
    n_nb, n_ints)``; ``ok`` False (nothing else done, nothing changed) when an action is NaN or inf.
    """
    wheels = f8_2(addr, shp, 0)
    if not prepare_actions(arr, fv[0], wheels):
        return False, 0.0, 0, False, 0.0, False, 0.0, 0, 0, 0
    pen, n_out, fix, dist_sum = _kinematic_kernel(
        wheels, fv[1], fv[2], fv[3], fv[4], fv[5], iv[0] != 0, iv[1], f8_2(addr, shp, 1), f8_2(addr, shp, 2),
        b_2(addr, shp, 3), f8_1(addr, shp, 4))
    connected, closest, n_coll, n_nb, n_ints = _sense_from_table(addr, shp, iv, fv, 5, 2, 6, obs)
    return True, pen, n_out, fix, dist_sum, connected, closest, n_coll, n_nb, n_ints


@nb.njit(cache=True)
def step_table(arr, obs, addr, shp, iv, fv):  # pragma: no cover
    """:func:`kinematic_step_table` for pymunk: ``physics._step_kernel`` (pymunk's C step called from compiled
    code) in place of the kinematics, the table as ``PYMUNK_TABLE_KINDS``; the same returns."""
    wheels = f8_2(addr, shp, 0)
    if not prepare_actions(arr, fv[0], wheels):
        return False, 0.0, 0, False, 0.0, False, 0.0, 0, 0, 0
    pen, n_out, fix, dist_sum = _step_kernel(
        wheels, u8_1(addr, shp, 1), iv[0], fv[1], iv[1], f8_2(addr, shp, 2), f8_1(addr, shp, 3),
        i8_1(addr, shp, 4), f8_2(addr, shp, 5), f8_2(addr, shp, 6), f8_2(addr, shp, 7), iv[2] != 0, fv[2], fv[3],
        fv[4], f8_1(addr, shp, 8), b_2(addr, shp, 9), f8_1(addr, shp, 10))
    connected, closest, n_coll, n_nb, n_ints = _sense_from_table(addr, shp, iv, fv, 11, 3, 5, obs)
    return True, pen, n_out, fix, dist_sum, connected, closest, n_coll, n_nb, n_ints


def _cache_also_depends_on(dispatchers, modules) -> None:
    """Make numba's on-disk cache of ``dispatchers`` stale whenever one of ``modules`` changes.

    numba keys a cached function on its own source file only, but these kernels compile in the kernels they call
    from comms, observations, sensors and physics: without this, editing one of those files would leave the old
    code running here. The content hash of those files is added to the stamp numba checks (numba internals; if
    they differ, caching stays as numba does it).
    """
    digest = hashlib.sha256()
    for mod in modules:
        digest.update(Path(mod.__file__).read_bytes())
    extra = digest.hexdigest()
    for fn in dispatchers:
        try:
            cache_file = fn._cache._cache_file
            cache_file._source_stamp = (cache_file._source_stamp, extra)
        except AttributeError:  # pragma: no cover - other numba versions
            pass


_cache_also_depends_on(
    (sense_route_observe, _sense_from_table, kinematic_step_table, step_table),
    (_comms, _grid, _observations, _physics, _sensors, _table),
)
