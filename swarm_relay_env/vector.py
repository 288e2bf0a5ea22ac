"""B independent arenas of one scenario stepped by one compiled call: the batched env, and the state both it and
the single :class:`~swarm_relay_env.relay_env.SwarmRelayEnv` (B = 1) run on.

:class:`SwarmRelayVectorEnv` (``swarm_relay_v0.vector_env(num_envs=B, ...)``) is a ``gymnasium.vector.VectorEnv``
of B arenas. Every array has a leading batch axis:

========================  ===================  ===============================================================
what                      shape, dtype         meaning
========================  ===================  ===============================================================
observations              (B, N, D) float32    row [b, i]: robot i of arena b, as the single env's
actions                   (B, N, 2) float      wheel fractions in [-1, 1] (float32, float64 or int)
rewards                   (B, N) float64       as the single env's
terminated / truncated    (B,) bool            the episode of arena b ended by connectivity / hit max_cycles
infos["flags"]            (B, 8, N) bool       the single env's ``ArrayStep.flags`` per arena (rows FLAG_NAMES)
infos["metrics"]          dict of (B,) arrays  step, connected, first_connection_step (-1: none), distance_m,
                                               collisions, episode (index of arena b's episode)
infos["inboxes"]          list of B            arena b's deliveries (``channel.Inboxes``) or None
========================  ===================  ===============================================================

Flags are ``(B, 8, N)`` so that ``flags[b]`` is exactly what the single env's ``step_arrays`` returns.

**Autoreset**: Gymnasium 1.x's ``AutoresetMode.NEXT_STEP`` (its default). The step at which arena b's episode ends
returns that episode's final observation, rewards, flags and metrics (nothing is lost); the next ``step`` ignores
arena b's actions, resets it (its next episode, drawn from its own seed sequence, as the single env's
``reset()`` without a seed) and returns its first observation with zero rewards and both flags False.
``autoreset_mode="disabled"`` leaves a finished arena as it is (its rows repeat its final observation, zero
rewards) until ``reset(seed=..., options={"reset_mask": mask})`` resets it.

**Seeding**: ``reset(seed=s)`` seeds arena b with ``s + b``; ``reset(seed=[s_0, ..., s_{B-1}])`` with ``s_b``.
Arena b seeded with ``s_b`` runs exactly the episodes a single env reset with ``seed=s_b`` runs (and, after an
autoreset, those of its later ``reset()`` calls without a seed), bit for bit, both physics; tested.

**Scenarios** (``scenario=NAME``, :mod:`swarm_relay_env.scenarios`): ``maintenance(b)`` is arena b's maintenance
metrics (``track_maintenance=True``), ``faults`` every robot's fault code (``fault_kind``), both global views.

**Channel**: ``broadcast(b, agent, payload)`` queues a message in arena b, delivered at the next step into arena b's
inboxes only (each arena has its own channel generator), so B swarms of channel-using controllers run side by side.

Copies and pickles (``physics='kinematic'``) carry everything (buffers, generators, queued messages and delayed
commands); a pymunk arena's space is C state and cannot be copied: those raise a clear error.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Sequence
from typing import Any, ClassVar, NamedTuple

import gymnasium.vector as gym_vector
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from . import fused as _f
from .channel import Inboxes
from .comms import _ALL_PAIRS_MAX, ROUTING_CODES, NetworkState, neighbour_distances
from .config import RelayConfig, make_config
from .faults import FAULT_RADIO, FAULT_ROBOT, FaultInjector
from .maintenance import MaintenanceTracker
from .observations import fill_comm_features, layout_for
from .physics import (
    KINEMATIC_PASSES,
    SMALL_MAX,
    WALL_CODES,
    ArenaPhysics,
    ArenaViews,
    KinematicPhysics,
    PymunkAddressTable,
    make_physics,
    pymunk_record_layout,
    resolve_overlaps,
)
from .radio import RadioChannel
from .radio import kernel_params as radio_kernel_params
from .sensors import SensorGeometry, ir_readings
from .sink import SinkMover
from .snapshot import Snapshot

__all__ = ["Core", "InUseError", "SwarmRelayVectorEnv", "VectorStep"]

_F32 = np.dtype(np.float32)
_F64 = np.dtype(np.float64)
#: the columns of terminated and truncated in an arena's int scalars (one slice when adjacent)
_TERM_TRUNC: Any = (slice(_f.IS_TERM, _f.IS_TERM + 2) if _f.IS_TRUNC == _f.IS_TERM + 1
               else [_f.IS_TERM, _f.IS_TRUNC])
#: the longest array numba's and numpy's sums agree on without numpy (physics._SUM_BLOCK)
_SUM_BLOCK = 128


class InUseError(RuntimeError):
    """An env was used by two threads at once (it is not thread-safe; it refuses instead of crashing)."""


class _Guard:
    """A non-blocking lock: a second thread entering while the first is inside raises :class:`InUseError`."""

    __slots__ = ("_lock",)

    def __init__(self) -> None:
        self._lock = threading.Lock()

    @staticmethod
    def in_use() -> InUseError:
        return InUseError("env is in use by another thread: one env must not be reset or stepped from two "
                          "threads at once (give each thread its own env)")

    def __enter__(self) -> None:
        if not self._lock.acquire(blocking=False):
            raise self.in_use()

    def __exit__(self, *exc: object) -> None:
        self._lock.release()


def _view(buf: NDArray[Any], start: int, stop: int, shape: tuple[int, ...]) -> NDArray[Any]:
    """``buf[start:stop]`` as an array of shape ``shape`` (a view, never a copy)."""
    v = buf[start:stop].view()
    v.shape = shape  # raises instead of copying
    return v


class Core:
    """The state of B arenas of one config in the buffers of :func:`fused.batch_step`, and the Python around it:
    resets (seeds, placement, a physics per arena), noise draws, message delivery, copies.

    Not a public API: :class:`SwarmRelayVectorEnv` and :class:`~swarm_relay_env.relay_env.SwarmRelayEnv` wrap it.
    """

    def __init__(self, cfg: RelayConfig, num_envs: int) -> None:
        self.cfg = cfg
        self.num_envs = b_ = int(num_envs)
        n = self.n = cfg.n_robots
        geom = self._geom = SensorGeometry(cfg)
        #: the interior walls (obstacles.obstacle_array, read-only)
        self.segs = geom.segs
        s = self.n_sensors = geom.n_sensors
        k = cfg.ir_rays_per_sensor
        self.layout = layout_for(cfg.observation_mode)
        d = self.obs_dim = self.layout.size
        pym = self.pymunk = cfg.physics == "pymunk"
        nrec, stride, sstride = pymunk_record_layout(n) if pym else (0, 0, 0)
        delay = self.delay = cfg.actuation_delay_steps
        self.shadowing = cfg.radio_model == "log-distance"
        #: the radio model's and the route loss's draws (swarm_relay_env.radio), from each arena's radio generator
        self.radio: RadioChannel | None = (RadioChannel(cfg, n) if self.shadowing or cfg.route_loss > 0.0
                                           else None)
        self.rng_radio: list[np.random.Generator | None] = [None] * b_
        #: a moving Sink (swarm_relay_env.sink); random waypoints from each arena's Sink generator
        self.sink_mover: SinkMover | None = SinkMover(cfg) if cfg.sink_motion != "fixed" else None
        self.rng_sink: list[np.random.Generator | None] = [None] * b_
        ibuf = _f.int_buffer_size(n)
        # not kept (fused.batch_step): the ray distances, the dense distances of up to _ALL_PAIRS_MAX robots
        f_sizes = [n * 3, n * 3, n, n * s, 0, n * n if n > _ALL_PAIRS_MAX else 0, n * 2, n * 2, n * s,
                   max(n * (n - 1), 1), delay * n * 2, (nrec + 1) * stride, nrec * sstride, _f.N_FS,
                   (n + 2) * (n + 1) // 2 if self.shadowing else 0, 4]
        i_sizes = [n * n, 2 * 2 * n, ibuf, _f.N_IS, n]
        b_sizes = [n * n, 2 * n, 2 * n, n, n, 2 * n, 8 * n, n * n if cfg.route_loss > 0.0 else 0]
        # field-major: a field holds every arena's values one after the other (fused.batch_step)
        fo, io, bo = (np.concatenate([[0], np.cumsum(np.array(x, dtype=np.int64) * b_)]).astype(np.int64)
                      for x in (f_sizes, i_sizes, b_sizes))
        self.F = np.zeros(int(fo[-1]), dtype=np.float64)
        self.I = np.zeros(int(io[-1]), dtype=np.int64)
        self.Bo = np.zeros(int(bo[-1]), dtype=np.bool_)
        #: pymunk's C addresses per arena (physics.PymunkAddressTable: immutable, checked against ``physics``
        #: before every call); place_arena replaces it with a new table
        self._table = PymunkAddressTable([None] * b_) if pym else None
        ci = np.zeros(_f.CI_SIZE, dtype=np.int64)
        ci[_f.CI_PHYS] = 1 if pym else 0
        ci[_f.CI_N], ci[_f.CI_S], ci[_f.CI_K], ci[_f.CI_TOPK] = n, s, k, geom.top_k
        ci[_f.CI_DETECT] = geom.detect_robots
        ci[_f.CI_ROUTING] = ROUTING_CODES[cfg.routing]
        ci[_f.CI_REFERENCE] = WALL_CODES[cfg.wall_contact]
        ci[_f.CI_PASSES] = KINEMATIC_PASSES
        ci[_f.CI_NREC], ci[_f.CI_STRIDE], ci[_f.CI_SSTRIDE] = nrec, stride, sstride
        ci[_f.CI_SUBSTEPS] = cfg.physics_substeps
        ci[_f.CI_TERMINATE] = cfg.terminate_on_connection
        ci[_f.CI_MAX_CYCLES] = cfg.max_cycles
        ci[_f.CI_DELAY] = delay
        ci[_f.CI_IBUF] = ibuf
        ci[_f.CI_D] = d
        ci[_f.CI_MOTOR_NOISE] = cfg.motor_noise_sd > 0.0
        ci[_f.CI_IR_NOISE] = cfg.ir_noise_sd > 0.0
        ci[_f.CI_B] = b_
        ci[_f.CI_NOBST] = geom.segs.shape[0]
        ci[_f.CI_RADIO_WALLS] = cfg.radio_blocked_by_walls
        ci[_f.CI_RADIO] = 1 if self.shadowing else (2 if cfg.sink_range_m is not None else 0)
        ci[_f.CI_RLOSS] = cfg.route_loss > 0.0
        ci[_f.CI_SINK] = self.sink_mover is not None
        ci[_f.CI_FOFF:_f.CI_FOFF + len(fo)] = fo
        ci[_f.CI_IOFF:_f.CI_IOFF + len(io)] = io
        ci[_f.CI_BOFF:_f.CI_BOFF + len(bo)] = bo
        h = cfg.dt_s / cfg.physics_substeps
        consts = [0.0] * _f.C_ARRAYS
        consts[_f.C_RADIUS], consts[_f.C_IR_RANGE] = geom.radius, geom.range
        consts[_f.C_HALF_W], consts[_f.C_HALF_H] = geom.half_w, geom.half_h
        consts[_f.C_COMM], consts[_f.C_OPT] = float(cfg.comm_range_m), float(cfg.optimal_range_m)
        consts[_f.C_DT], consts[_f.C_AXLE] = float(cfg.dt_s), float(cfg.wheel_axle_m)
        consts[_f.C_MAX_SPEED] = float(cfg.max_wheel_speed_mps)
        consts[_f.C_MOTOR_SD], consts[_f.C_IR_SD] = float(cfg.motor_noise_sd), float(cfg.ir_noise_sd)
        consts[_f.C_SPAN] = cfg.home_sink_distance_m - cfg.comm_range_m
        consts[_f.C_SHAPING], consts[_f.C_GAMMA] = float(cfg.reward_shaping), float(cfg.reward_shaping_gamma)
        consts[_f.C_SUCCESS], consts[_f.C_TIME] = float(cfg.reward_success), float(cfg.reward_time)
        consts[_f.C_COLLISION] = float(cfg.reward_collision)
        consts[_f.C_H] = h
        if self.shadowing:
            consts[_f.C_P0:_f.C_THR + 1] = radio_kernel_params(cfg).tolist()
        if cfg.sink_range_m is not None:
            consts[_f.C_SINKR] = float(cfg.sink_range_m)
        lim_x, lim_y = geom.half_w - geom.radius, geom.half_h - geom.radius
        fparams = lims = np.zeros(0)
        if pym:
            # the values ArenaPhysics computes (a physics built at reset is checked against them)
            from .physics import _CLAMP_TOL, _GET, _SET_FORCE, pb, pymunk

            mass = 0.27
            moment = pymunk.moment_for_circle(mass, 0.0, geom.radius)
            fparams = np.array([cfg.wheel_axle_m, mass, moment, h, cfg.dt_s], dtype=np.float64)
            lims = np.array([lim_x, lim_y, lim_x + _CLAMP_TOL, lim_y + _CLAMP_TOL], dtype=np.float64)
            lay, slay = pb.get_body_layout(_GET), pb.get_body_layout(_SET_FORCE)
            ci[_f.CI_IPARAMS:_f.CI_IPARAMS + 7] = [
                n, lay[pb.BodyFields.ANGLE][0], lay[pb.BodyFields.POSITION][0], lay[pb.BodyFields.VELOCITY][0],
                lay[pb.BodyFields.ANGULAR_VELOCITY][0], slay[pb.BodyFields.FORCE][0], slay[pb.BodyFields.TORQUE][0]]
        self.C = np.concatenate([np.array(consts), geom.mount_cs.reshape(-1), geom.ray_cs.reshape(-1),
                                 np.array([cfg.home_xy, cfg.sink_xy], dtype=np.float64).reshape(-1),
                                 fparams, lims, np.zeros(9 - len(fparams) - len(lims)), geom.segs.reshape(-1)])
        self.CI = ci
        self.C.flags.writeable = False
        self.CI.flags.writeable = False
        self._offsets = (fo, io, bo)
        self._bind_views()
        #: the scenario options' arrays (``fused.X_*``), None when no option is on: ``batch_step`` is compiled for
        #: their types, so the defaults' step compiles and runs none of the options' code. With any option on,
        #: every option has its array (empty where it is off): one compiled variant for all their combinations
        m_obst = geom.segs.shape[0]
        segs = self.C[self.C.shape[0] - 5 * m_obst:].reshape(m_obst, 5)  # C's walls (read-only)
        radio = (self.C[_f.C_P0:_f.C_THR + 1] if self.shadowing
                 else (self.C[_f.C_SINKR:_f.C_SINKR + 1] if cfg.sink_range_m is not None else self.C[0:0]))
        any_option = (m_obst > 0 or self.radio is not None or cfg.sink_range_m is not None
                      or cfg.fault_kind != "none" or self.sink_mover is not None)
        self._options = (segs, segs if cfg.radio_blocked_by_walls else segs[0:0], radio, self.shadow, self.lost,
                         self.fault, self.sink) if any_option else None
        #: ``batch_step``'s compile-time variants (docs/performance.md, cold start): the envs most runs use (at most
        #: ``SMALL_MAX`` robots, no scenario option) compile only the all-pairs paths, and with the 'propagate'
        #: or 'sequential' routing only the bit-mask routes; every other env one general variant (with or
        #: without the options' code), so a process compiles at most four variants per physics
        small = n <= SMALL_MAX and self._options is None
        self._cells = None if small else True
        self._routes = None if small and cfg.routing in ("propagate", "sequential") else True
        self._zero_actions = np.zeros((b_, n, 2), dtype=np.float64)
        self._obs_shape = (b_, n, d)
        self._rew_shape = (b_, n)
        self._noisy = cfg.motor_noise_sd > 0.0 or cfg.ir_noise_sd > 0.0
        self.ended = 0  # (run() sets it: the stepped arenas whose episode ended at the call)
        #: run() has Python work after the kernel: pymunk's pose write-back, numpy's sum of long distance arrays
        self._python_after = pym or n > _SUM_BLOCK
        # per arena: seed sequence, generators, physics, outbox, episodes finished
        self.seed_seqs: list[np.random.SeedSequence | None] = [None] * b_
        self.rng_place: list[np.random.Generator | None] = [None] * b_
        self.rng_motor: list[np.random.Generator | None] = [None] * b_
        self.rng_ir: list[np.random.Generator | None] = [None] * b_
        self.rng_chan: list[np.random.Generator | None] = [None] * b_
        #: faults (``fault_kind``): who fails when, drawn from each arena's own fault generator
        self.faults: FaultInjector | None = FaultInjector(cfg, b_) if cfg.fault_kind != "none" else None
        self.rng_fault: list[np.random.Generator | None] = [None] * b_
        self._stations_linked = cfg.home_sink_distance_m <= cfg.comm_range_m
        self.physics: list[ArenaPhysics | KinematicPhysics | None] = [None] * b_
        self.outbox: list[list[tuple[int, Any]]] = [[] for _ in range(b_)]
        self.episodes = np.zeros(b_, dtype=np.int64)
        #: the maintenance metrics (``track_maintenance``), fed after every compiled step
        self.maint: MaintenanceTracker | None = None
        if cfg.track_maintenance:
            self.maint = MaintenanceTracker(b_, sample_steps=cfg.maintenance_sample_steps, min_relays=cfg.min_relays,
                                            stations_linked=cfg.home_sink_distance_m <= cfg.comm_range_m)

    def _bind_views(self) -> None:
        """numpy views of the buffers' fields, shape (B, ...), for the Python side."""
        fo, io, bo = self._offsets
        n, s, b_ = self.n, self.n_sensors, self.num_envs

        def fv(q: int, *shape: int) -> NDArray[Any]:
            return _view(self.F, int(fo[q]), int(fo[q + 1]), (b_, *shape))

        def iv(q: int, *shape: int) -> NDArray[Any]:
            return _view(self.I, int(io[q]), int(io[q + 1]), (b_, *shape))

        def bv(q: int, *shape: int) -> NDArray[Any]:
            return _view(self.Bo, int(bo[q]), int(bo[q + 1]), (b_, *shape))

        self.poses = fv(_f.F_POSES, n, 3)
        self.start = fv(_f.F_START, n, 3)
        self.distance = fv(_f.F_DISTANCE, n)
        self.ir = fv(_f.F_IR, n, s)
        self.dist = fv(_f.F_DIST, *((n, n) if n > _ALL_PAIRS_MAX else (0, 0)))
        self.motor_z = fv(_f.F_MOTOR_Z, n, 2)
        self.ir_z = fv(_f.F_IR_Z, n, s)
        self.dbuf = fv(_f.F_DBUF, max(n * (n - 1), 1))
        self.queue = fv(_f.F_QUEUE, self.delay, n, 2)
        self.fsc = fv(_f.F_SC, _f.N_FS)
        self.shadow = fv(_f.F_SHADOW, (n + 2) * (n + 1) // 2 if self.shadowing else 0)
        self.sink = fv(_f.F_SINK, 4)
        self.route = iv(_f.I_ROUTE, n * n).view(np.int16).reshape(b_, 2, 2, n, n)  # a view (fused._routes)
        self.length = iv(_f.I_LENGTH, 2, 2, n)
        self.ibuf = iv(_f.I_IBUF, int(self.CI[_f.CI_IBUF]))
        self.isc = iv(_f.I_SC, _f.N_IS)
        self.fault = iv(_f.I_FAULT, n)
        self.adj = bv(_f.B_ADJ, n, n)
        self.in_range = bv(_f.B_IN_RANGE, 2, n)
        self.on_longest = bv(_f.B_ON_LONGEST, 2, n)
        self.in_optimal = bv(_f.B_IN_OPTIMAL, n)
        self.home_comp = bv(_f.B_HOME_COMP, n)
        self.contacts = bv(_f.B_CONTACTS, 2, n)
        self.flags = bv(_f.B_FLAGS, 8, n)
        m = n if self.cfg.route_loss > 0.0 else 0
        self.lost = bv(_f.B_LOST, m, m)
        stride = int(self.CI[_f.CI_STRIDE])
        nrec, sstride = int(self.CI[_f.CI_NREC]), int(self.CI[_f.CI_SSTRIDE])
        self._rec = fv(_f.F_REC, *((nrec + 1, stride) if self.pymunk else (0,)))
        self._set_rec = fv(_f.F_SETREC, *((nrec, sstride) if self.pymunk else (0,)))

    def arena_views(self, b: int) -> ArenaViews:
        """The physics state of arena b as :class:`~swarm_relay_env.physics.ArenaViews` into the buffers."""
        v = ArenaViews.__new__(ArenaViews)
        v.poses, v.start, v.contacts, v.distance = self.poses[b], self.start[b], self.contacts[b], self.distance[b]
        v.fs = self.fsc[b, _f.FS_MAXPEN:_f.FS_MAXPEN + 2]  # FS_DSUM follows
        v.clamped = self.isc[b, _f.IS_CLAMPED:_f.IS_CLAMPED + 1]
        if self.pymunk:
            v.rec, v.set_rec = self._rec[b], self._set_rec[b]
        return v

    # ------------------------------------------------------------------ reset
    def seed_arena(self, b: int, seed: int | None) -> None:
        """New generators for arena b's next episode: from ``SeedSequence(seed)``, or (``seed`` None) the next
        spawn of its sequence (fresh OS entropy the first time), as the single env's ``reset``."""
        if seed is not None:
            if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)) or seed < 0:
                raise ValueError(f"seed must be a non-negative int or None, got {seed!r}")
            self.seed_seqs[b] = np.random.SeedSequence(int(seed))
        elif self.seed_seqs[b] is None:
            self.seed_seqs[b] = np.random.SeedSequence()  # fresh OS entropy; never global numpy state
        # a fifth stream for faults, then one for the radio, only when used (the spawn count of envs without them
        # is as before)
        rwp = self.cfg.sink_motion == "random-waypoint"
        seqs = self.seed_seqs[b].spawn(4 + (self.faults is not None) + (self.radio is not None) + rwp)
        place, motor, irn, chan = seqs[:4]
        if self.faults is not None:
            self.rng_fault[b] = np.random.default_rng(seqs[4])
        if self.radio is not None:
            self.rng_radio[b] = np.random.default_rng(seqs[4 + (self.faults is not None)])
        if rwp:
            self.rng_sink[b] = np.random.default_rng(seqs[-1])
        self.rng_place[b] = np.random.default_rng(place)
        self.rng_motor[b] = np.random.default_rng(motor)
        self.rng_ir[b] = np.random.default_rng(irn)
        self.rng_chan[b] = np.random.default_rng(chan)

    def initial_poses(self, b: int, poses: Any = None) -> NDArray[np.float64]:
        """Arena b's starting poses: ``poses`` (checked) or the placement draw (docs/task.md §1)."""
        cfg = self.cfg
        n = self.n
        hw, hh, r = cfg.arena_width_m / 2, cfg.arena_height_m / 2, cfg.robot_radius_m
        if poses is not None:
            try:
                p = np.array(poses, dtype=np.float64)
            except (TypeError, ValueError) as exc:
                raise ValueError(f"options['poses'] must be an array of shape ({n}, 3) (x, y, heading)") from exc
            if p.shape != (n, 3):
                raise ValueError(f"options['poses'] must have shape ({n}, 3) (x, y, heading), got {p.shape}")
            if not np.isfinite(p).all():
                raise ValueError("options['poses'] must be finite")
            out = (np.abs(p[:, 0]) > hw - r + 1e-9) | (np.abs(p[:, 1]) > hh - r + 1e-9)
            if out.any():
                raise ValueError(
                    f"options['poses']: robots {np.flatnonzero(out).tolist()} are not inside the arena "
                    f"(|x| <= {hw - r:g}, |y| <= {hh - r:g})"
                )
            d = np.hypot(p[:, None, 0] - p[None, :, 0], p[:, None, 1] - p[None, :, 1])
            d[np.diag_indices(n)] = np.inf
            if (d < 2 * r - 1e-9).any():
                i, j = np.argwhere(d < 2 * r - 1e-9)[0]
                raise ValueError(f"options['poses']: robots {i} and {j} overlap (centres {d[i, j]:.4f} m apart)")
            bad = _on_obstacles(p, r, self.segs)
            if bad:
                raise ValueError(f"options['poses']: robots {bad} overlap an interior wall (RelayConfig.obstacles)")
            return p
        rng = self.rng_place[b]
        assert rng is not None
        p = np.empty((n, 3))
        # docs/task.md §1: x = -W/2 + 0.6 + U * 0.6364 (same for y), heading uniform; drawn robot by robot as
        # (x, y, h).
        u = rng.random((n, 3))
        p[:, 0] = -hw + cfg.placement_offset_m + u[:, 0] * cfg.placement_span_m
        p[:, 1] = -hh + cfg.placement_offset_m + u[:, 1] * cfg.placement_span_m
        p[:, 2] = (u[:, 2] * 2.0 - 1.0) * math.pi
        resolve_overlaps(p, r, hw, hh, 10_000, self._cells)  # ours: deterministic pushing apart, no overlap
        if self.segs.shape[0]:
            self._place_off_obstacles(p, rng)
        return p

    def _place_off_obstacles(self, p: NDArray[np.float64], rng: np.random.Generator) -> None:
        """Interior walls (ours): robots placed on a wall are drawn again in the placement square (their x, y
        only, from the same generator), and the group pushed apart again, until none overlaps a wall or another
        robot; ``ValueError`` if 200 rounds do not manage (the walls leave too little room in the square)."""
        cfg = self.cfg
        hw, hh, r = cfg.arena_width_m / 2, cfg.arena_height_m / 2, cfg.robot_radius_m
        for _ in range(200):
            bad = _on_obstacles(p, r, self.segs, margin=1e-6)
            if not bad:
                d = np.hypot(p[:, None, 0] - p[None, :, 0], p[:, None, 1] - p[None, :, 1])
                d[np.diag_indices(self.n)] = np.inf
                if not (d < 2 * r - 1e-9).any():
                    return
                bad = sorted(set(np.argwhere(d < 2 * r - 1e-9).ravel().tolist()))
            u = rng.random((len(bad), 2))
            p[bad, 0] = -hw + cfg.placement_offset_m + u[:, 0] * cfg.placement_span_m
            p[bad, 1] = -hh + cfg.placement_offset_m + u[:, 1] * cfg.placement_span_m
            resolve_overlaps(p, r, hw, hh, 10_000, self._cells)
        raise ValueError(
            f"cannot place {self.n} robots of radius {r:g} m in the placement square (x, y from "
            f"{-hw + cfg.placement_offset_m:g}, {-hh + cfg.placement_offset_m:g}, side {cfg.placement_span_m:g} m) "
            f"without overlapping an interior wall: robots {bad} are still on a wall after 200 draws. Move the "
            "walls (RelayConfig.obstacles), the square (placement_offset_m, placement_span_m) or use fewer robots")

    def place_arena(self, b: int, poses: NDArray[np.float64], infos: bool) -> None:
        """A new episode in arena b from ``poses``: a new physics and zeroed state; the next :meth:`run` senses
        it (``MODE_RESET``). ``infos``: whether its steps fill the infos' buffers."""
        self.physics[b] = None
        phys = make_physics(self.cfg, poses, self.arena_views(b))
        if self.pymunk:
            if phys._table is None:  # pragma: no cover - another pymunk version
                raise RuntimeError("this pymunk version's internals differ from what the compiled step calls: "
                                   "use physics='kinematic' or the pymunk version in pyproject.toml")
            self.physics[b] = phys
            self._table = PymunkAddressTable(self.physics, self._table)  # a new table: never half written
            self.isc[b, _f.IS_NSET] = phys._n_set
        self.physics[b] = phys
        self.route[b] = 0
        self.length[b] = -1
        isc = self.isc[b]
        nset = int(isc[_f.IS_NSET])
        isc[:] = 0  # step, collisions, clamps (the new physics' counters), flags
        isc[_f.IS_NSET] = nset
        isc[_f.IS_FIRST] = -1
        isc[_f.IS_MODE] = _f.MODE_RESET
        self.fault[b] = 0
        if self.faults is not None:
            self.faults.reset(b)
        isc[_f.IS_INFOS] = infos
        self.fsc[b] = 0.0
        if self.delay:
            self.queue[b] = 0.0
        self.outbox[b] = []
        if self.cfg.ir_noise_sd > 0.0:
            self.ir_z[b] = self.rng_ir[b].standard_normal((self.n, self.n_sensors))
        if self.radio is not None:
            self.radio.reset(b, self.rng_radio[b], self.shadow, self.lost)
        self.sink[b] = 0.0
        if self.sink_mover is not None:
            self.sink_mover.reset(b, self.rng_sink[b], self.sink)

    # ------------------------------------------------------------------ step
    def run(self, actions: NDArray[np.floating] | None, stepping: Sequence[int] | None = None
            ) -> tuple[NDArray[np.float32], NDArray[np.float64]]:
        """One :func:`fused.batch_step` call on the modes in ``isc[:, IS_MODE]``; returns (observations,
        rewards), new arrays ((B, N, D) float32, (B, N) float64; rows of skipped arenas uninitialised).

        ``actions``: (B, N, 2) float32 / float64 C-contiguous, already checked for shape (None: no arena steps).
        ``stepping``: the arenas in ``MODE_STEP`` when the caller knows them (noise is drawn for those).
        Raises ``ValueError`` (nothing changed) when a stepping arena's actions are not finite.
        """
        cfg = self.cfg
        if actions is None:
            actions = self._zero_actions
        elif actions.dtype != _F64:
            # float32 -> float64 is exact and the kernel reads every action as float64 anyway: one argument type,
            # so batch_step is compiled once, not once per action dtype (half its cold-start compile time)
            actions = actions.astype(np.float64)
        isc = self.isc
        if self._noisy:
            if stepping is None:
                stepping = np.flatnonzero(isc[:, _f.IS_MODE] == _f.MODE_STEP).tolist()
            for b in stepping:  # noise is drawn only for steps that will happen
                if not np.isfinite(actions[b]).all():
                    self._raise_bad_action(actions, b)
            for b in stepping:
                if cfg.motor_noise_sd > 0.0:
                    self.motor_z[b] = self.rng_motor[b].standard_normal((self.n, 2))
                if cfg.ir_noise_sd > 0.0:
                    self.ir_z[b] = self.rng_ir[b].standard_normal((self.n, self.n_sensors))
        if self.faults is not None:
            self._inject_faults(actions, stepping)
        if self.radio is not None or self.sink_mover is not None:
            self._draw_radio(actions, stepping)
        obs = np.empty(self._obs_shape, dtype=np.float32)
        rewards = np.empty(self._rew_shape, dtype=np.float64)
        u = PymunkAddressTable.check(self._table, self.physics) if self.pymunk else None
        status, bad = _f.batch_step(actions, obs, rewards, self.F, self.I, self.Bo, u, self.C, self.CI,
                                    self._options, self._cells, self._routes)
        if status != _f.OK:
            if status == _f.BAD_ACTION:
                self._raise_bad_action(actions, bad)
            raise RuntimeError("the batched step's buffers are inconsistent (an internal error; nothing was done)")
        #: stepped arenas whose episode ended at the last call (terminated or truncated)
        self.ended = bad
        if self._python_after:
            if self.num_envs == 1 and self.n <= _SUM_BLOCK:  # the single env: one flag to look at
                if self.isc[0, _f.IS_FIX]:
                    self._after_physics(stepping)
            else:
                self._after_physics(stepping)
        if self.maint is not None:
            self._track(stepping)
        return obs, rewards

    def _inject_faults(self, actions: NDArray[np.float64], stepping: Sequence[int] | None) -> None:
        """Draw the failures of the coming step of every stepping arena (after its actions are found finite:
        a refused step changes nothing) into the fault codes the compiled step applies."""
        faults = self.faults
        assert faults is not None
        isc = self.isc
        if stepping is None:
            stepping = np.flatnonzero(isc[:, _f.IS_MODE] == _f.MODE_STEP).tolist()
        due = [b for b in stepping if faults.draws(b, int(isc[b, _f.IS_STEP]) + 1, int(isc[b, _f.IS_FIRST]))]
        for b in due:
            if not np.isfinite(actions[b]).all():
                self._raise_bad_action(actions, b)
        for b in due:
            failed = faults.before_step(b, int(isc[b, _f.IS_STEP]) + 1, int(isc[b, _f.IS_FIRST]), self.fault[b],
                                        self.rng_fault[b], self.adj[b], self.in_range[b], self.home_comp[b],
                                        self.stations_linked(b))
            if failed:
                isc[b, _f.IS_NFAULT] = int(np.count_nonzero(self.fault[b]))
                if self.maint is not None:
                    self.maint.note_failure(b)

    def _draw_radio(self, actions: NDArray[np.float64], stepping: Sequence[int] | None) -> None:
        """The radio's draws and the Sink's move for the coming step of every stepping arena (after its actions
        are found finite)."""
        radio, mover = self.radio, self.sink_mover
        if stepping is None:
            stepping = np.flatnonzero(self.isc[:, _f.IS_MODE] == _f.MODE_STEP).tolist()
        for b in stepping:
            if not np.isfinite(actions[b]).all():
                self._raise_bad_action(actions, b)
        for b in stepping:
            if radio is not None:
                radio.step(b, self.rng_radio[b], self.shadow, self.lost)
            if mover is not None:
                mover.step(b, int(self.isc[b, _f.IS_STEP]) + 1, self.rng_sink[b], self.sink)

    def _track(self, stepping: Sequence[int] | None) -> None:
        """Feed the maintenance tracker the call's arenas: reset ones start over, stepped ones add a step."""
        maint = self.maint
        assert maint is not None
        isc = self.isc
        modes = isc[:, _f.IS_MODE]
        for b in range(self.num_envs):
            if modes[b] == _f.MODE_RESET:
                maint.reset(b)
            elif modes[b] == _f.MODE_STEP:
                step = int(isc[b, _f.IS_STEP])
                if self.sink_mover is None:
                    maint.update(b, step, bool(isc[b, _f.IS_CONNECTED]), self.adj[b], self.in_range[b])
                else:  # the Sink where it is now: its link to Home and k*, at the steps the tracker samples
                    sampled = step % maint.sample_steps == 0
                    maint.update(b, step, bool(isc[b, _f.IS_CONNECTED]), self.adj[b], self.in_range[b],
                                 stations_linked=self.stations_linked(b),
                                 min_relays=self.cfg.min_relays_to(self.sink_xy(b)) if sampled else None)

    def _after_physics(self, stepping: Sequence[int] | None) -> None:
        """What the compiled step leaves to Python: corrected poses pushed back into pymunk
        (``ArenaPhysics.finish_step``), numpy's sum of the distances for more than 128 robots."""
        isc = self.isc
        if stepping is None:
            stepping = range(self.num_envs)
        if self.n > _SUM_BLOCK:
            for b in stepping:
                self.fsc[b, _f.FS_DSUM] = float(self.distance[b].sum())
        if self.pymunk:
            fix = isc[:, _f.IS_FIX] != 0
            for b in np.flatnonzero(fix).tolist():  # only arenas the kernel flagged (stepped ones)
                isc[b, _f.IS_FIX] = 0
                self.physics[b]._write_poses(self.poses[b])  # type: ignore[union-attr]

    def _raise_bad_action(self, actions: NDArray[Any], b: int) -> None:
        bad = np.flatnonzero(~np.isfinite(np.asarray(actions[b], dtype=np.float64)).all(axis=1)).tolist()
        where = f"arena {b}: " if self.num_envs > 1 else ""
        raise ValueError(f"actions must be finite: NaN or inf for {where}"
                         f"{[f'thymio_{i}' for i in bad[:5]]}")

    # ------------------------------------------------------------------ per-arena facts
    def metrics(self, b: int) -> dict[str, Any]:
        """Arena b's episode metrics as the single env's ``metrics`` dict (a new dict)."""
        isc, fsc = self.isc[b], self.fsc[b]
        first = int(isc[_f.IS_FIRST])
        return {"step": int(isc[_f.IS_STEP]), "connected": bool(isc[_f.IS_CONNECTED]),
                "first_connection_step": first if first >= 0 else None, "distance_m": float(fsc[_f.FS_DSUM]),
                "collisions": int(isc[_f.IS_COLL])}

    def metrics_arrays(self, isc: NDArray[np.int64] | None = None, fsc: NDArray[np.float64] | None = None
                       ) -> dict[str, NDArray[Any]]:
        """Every arena's metrics as (B,) arrays (views of copies of the scalars, or of ``isc`` / ``fsc`` when
        given: copies the caller made); ``first_connection_step`` -1 when none."""
        if isc is None:
            isc = self.isc.copy()
        if fsc is None:
            fsc = self.fsc.copy()
        return {"step": isc[:, _f.IS_STEP], "connected": isc[:, _f.IS_CONNECTED] != 0,
                "first_connection_step": isc[:, _f.IS_FIRST], "distance_m": fsc[:, _f.FS_DSUM],
                "collisions": isc[:, _f.IS_COLL], "episode": self.episodes.copy()}

    def snapshot(self, b: int, *, rays: bool = False) -> Snapshot:
        """Arena b now, as plain read-only data (what the renderer draws)."""
        m = self.metrics(b)
        return Snapshot(config=self.cfg, step=int(m["step"]), poses=self.poses[b], network=self.network(b),
                        first_connection_step=m["first_connection_step"], distance_m=float(m["distance_m"]),
                        ray_distances=self.ray_distances(b) if rays else None,
                        faults=self.fault[b] if self.faults is not None else None,
                        sink_xy=self.sink_xy(b) if self.sink_mover is not None else None)

    def stations_linked(self, b: int) -> bool:
        """Whether arena b's Home and Sink are within radio range of each other now (the disc model's test)."""
        if self.sink_mover is None:
            return self._stations_linked
        cfg = self.cfg
        d = math.hypot(self.sink[b, 0] - cfg.home_xy[0], self.sink[b, 1] - cfg.home_xy[1])
        return bool(d <= cfg.comm_range_m and (cfg.sink_range_m is None or d <= cfg.sink_range_m))

    def sink_xy(self, b: int) -> tuple[float, float]:
        """Where arena b's Sink is now (``cfg.sink_xy`` unless it moves)."""
        if self.sink_mover is None:
            return self.cfg.sink_xy
        return float(self.sink[b, 0]), float(self.sink[b, 1])

    def ray_distances(self, b: int) -> NDArray[np.float64]:
        """(N, S, K) hit distance of every IR ray of arena b after its last step (a new array): the step keeps
        no ray distances; they are those of its poses, computed again by the same kernel (bit for bit)."""
        g = self._geom
        rays = np.empty((self.n, g.n_sensors, g.ray_offsets_rad.shape[0]), dtype=np.float64)
        ir_readings(self.poses[b], g, rays_out=rays)
        return rays

    def observations(self, b: int) -> NDArray[np.float32]:
        """Arena b's observations after its last step or reset, (N, D) float32, a new array built again from the
        state the step wrote them from (the IR readings and the network: ``observations.fill_comm_features``, the
        writer the step's ``fill_comm_features_degrees`` runs), bit for bit what the step returned, whatever a
        caller has since written into the arrays it was given."""
        s = self.n_sensors
        out = np.empty(self._obs_shape[1:], dtype=np.float32)
        out[:, :s] = self.ir[b]
        if out.shape[1] > s:
            p = int(self.isc[b, _f.IS_PARITY])
            fill_comm_features(out, s, self.in_range[b], self.length[b, p], self.adj[b], self.on_longest[b],
                               self.in_optimal[b])
        return out

    def network(self, b: int) -> NetworkState:
        """Arena b's radio network after its last step: read-only copies (kernels index with these arrays)."""
        p = int(self.isc[b, _f.IS_PARITY])

        def ro(a: NDArray[Any], dtype: Any = None) -> NDArray[Any]:
            c = a.copy() if dtype is None else a.astype(dtype)
            c.flags.writeable = False
            return c

        if self.dist.shape[1] == self.n:
            dist = ro(self.dist[b])
        else:  # the step keeps no dense distances: those of the links, from the poses (bit for bit)
            dist = neighbour_distances(self.poses[b], self.adj[b])
            dist.flags.writeable = False
        return NetworkState(
            adj=ro(self.adj[b]), dist=dist, in_range=ro(self.in_range[b]), route=ro(self.route[b, p], np.int64),
            length=ro(self.length[b, p]), on_longest=ro(self.on_longest[b]),
            in_optimal_range=ro(self.in_optimal[b]), home_component=ro(self.home_comp[b]),
            connected=bool(self.isc[b, _f.IS_CONNECTED]), closest_to_sink_m=float(self.fsc[b, _f.FS_CLOSEST]),
        )

    def deliver(self, b: int) -> Inboxes | None:
        """Arena b's queued broadcasts delivered (``channel.Inboxes``), or None when nothing was broadcast (no
        channel draws either)."""
        outbox = self.outbox[b]
        if not outbox:
            return None
        cfg = self.cfg
        n = self.n
        self.outbox[b] = []
        m = len(outbox)
        senders = np.fromiter((s for s, _ in outbox), dtype=np.int64, count=m)
        rng_range = cfg.broadcast_range_m
        if rng_range is None:
            received = np.ones((m, n), dtype=np.bool_)
        else:
            pos = self.poses[b]
            d = np.hypot(pos[None, :, 0] - pos[senders, 0][:, None], pos[None, :, 1] - pos[senders, 1][:, None])
            received = d <= rng_range
        received[np.arange(m), senders] = False
        if self.faults is not None and self.isc[b, _f.IS_NFAULT] > 0:  # silent radios neither send nor receive
            silent = np.isin(self.fault[b], (FAULT_ROBOT, FAULT_RADIO))
            received[:, silent] = False
            received[silent[senders]] = False
        if cfg.broadcast_loss > 0.0:
            # one draw per (message, robot), message by message, as the channel has always drawn them
            received &= self.rng_chan[b].random((m, n)) >= cfg.broadcast_loss
        return Inboxes(outbox, received)

    # ------------------------------------------------------------------ copies
    def __getstate__(self) -> dict[str, Any]:
        if self.pymunk and any(p is not None for p in self.physics):
            raise TypeError("an env with physics='pymunk' cannot be copied or pickled once reset (a pymunk space is "
                            "C state that cannot be copied exactly); physics='kinematic' envs can, or build a new "
                            "env and reset it with the same seed")
        state = {k: v for k, v in self.__dict__.items()
                 if k in ("cfg", "num_envs", "seed_seqs", "rng_place", "rng_motor", "rng_ir", "rng_chan", "outbox",
                          "episodes", "maint", "faults", "rng_fault", "radio", "rng_radio",
                          "sink_mover", "rng_sink")}
        state["buffers"] = (self.F.copy(), self.I.copy(), self.Bo.copy())
        state["has_physics"] = [p is not None for p in self.physics]
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__init__(state["cfg"], state["num_envs"])  # type: ignore[misc]
        for k in ("seed_seqs", "rng_place", "rng_motor", "rng_ir", "rng_chan", "outbox", "episodes", "maint", "faults",
                  "rng_fault", "radio", "rng_radio", "sink_mover", "rng_sink"):
            if k in state:
                setattr(self, k, state[k])
        for b, has in enumerate(state["has_physics"]):
            if has:
                self.physics[b] = make_physics(self.cfg, self.poses[b], self.arena_views(b))
        f, i, bo = state["buffers"]
        self.F[...] = f
        self.I[...] = i
        self.Bo[...] = bo


class VectorStep(NamedTuple):
    """What :meth:`SwarmRelayVectorEnv.step_arrays` returns (row b: arena b)."""

    observations: NDArray[np.float32]
    """``(B, N, D)``."""
    rewards: NDArray[np.float64]
    """``(B, N)``."""
    terminated: NDArray[np.bool_]
    """``(B,)``: arena b's episode ended by full connectivity at this step."""
    truncated: NDArray[np.bool_]
    """``(B,)``: arena b's episode hit ``max_cycles`` at this step."""
    flags: NDArray[np.bool_]
    """``(B, 8, N)``: rows :data:`~swarm_relay_env.relay_env.FLAG_NAMES` per arena (a copy)."""
    inboxes: list[Inboxes | None]
    """Arena b's deliveries of this step (None: nothing was broadcast there)."""
    metrics: dict[str, NDArray[Any]]
    """Every arena's episode metrics as ``(B,)`` arrays (copies): ``step``, ``connected``,
    ``first_connection_step`` (-1: none), ``distance_m``, ``collisions``, ``episode`` (the index of the episode
    these rows belong to: 0 for arena b's first, counting every reset)."""
    reset: NDArray[np.bool_]
    """``(B,)``: arena b was reset by this call (autoreset, or ``reset``): its rows start a new episode."""


def _on_obstacles(p: NDArray[np.float64], r: float, segs: NDArray[np.float64], margin: float = 0.0) -> list[int]:
    """The robots (centres ``p[:, :2]``, radius ``r``) that overlap an interior wall of ``segs`` (M, 5)."""
    if segs.shape[0] == 0:
        return []
    a, b = segs[None, :, 0:2], segs[None, :, 2:4]
    e = b - a
    u = np.clip(np.sum((p[:, None, :2] - a) * e, axis=2) / np.sum(e * e, axis=2), 0.0, 1.0)
    c = a + u[:, :, None] * e
    d = np.hypot(p[:, None, 0] - c[:, :, 0], p[:, None, 1] - c[:, :, 1])
    return np.flatnonzero((d < r + segs[None, :, 4] + margin).any(axis=1)).tolist()


def _arena_seeds(seed: Any, num_envs: int) -> list[int | None]:
    """``reset``'s ``seed`` as one seed (or None) per arena: None, an int s (arena b: s + b) or one per arena."""
    if seed is None:
        return [None] * num_envs
    if isinstance(seed, (int, np.integer)) and not isinstance(seed, (bool, np.bool_)):
        if seed < 0:
            raise ValueError(f"seed must be a non-negative int, a sequence of {num_envs} of them, or None, got {seed}")
        return [int(seed) + b for b in range(num_envs)]
    try:
        seeds = list(seed)
    except TypeError:
        raise TypeError(f"seed must be an int, a sequence of {num_envs} ints (one per arena) or None, "
                        f"got {type(seed).__name__}") from None
    if len(seeds) != num_envs:
        raise ValueError(f"seed must give one seed per arena ({num_envs}), got {len(seeds)}")
    for s in seeds:
        if s is not None and (isinstance(s, (bool, np.bool_)) or not isinstance(s, (int, np.integer)) or s < 0):
            raise ValueError(f"every seed must be a non-negative int or None, got {s!r}")
    return [None if s is None else int(s) for s in seeds]


class SwarmRelayVectorEnv(gym_vector.VectorEnv):
    """B independent arenas of one scenario, stepped by one compiled call (see the module docstring).

    Args:
        num_envs: B, the number of arenas (>= 1).
        config, arena, n_robots, scenario, **overrides: the scenario, as for ``swarm_relay_v0.parallel_env``.
        autoreset_mode: ``"next_step"`` (default; Gymnasium's ``AutoresetMode.NEXT_STEP``) or ``"disabled"``.
    """

    metadata: ClassVar[dict[str, Any]] = {"autoreset_mode": gym_vector.AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(self, num_envs: int = 1, config: RelayConfig | None = None, *, arena: str | None = None,
                 n_robots: int | None = None, autoreset_mode: str = "next_step", scenario: str | None = None,
                 **overrides: Any) -> None:
        if isinstance(num_envs, (bool, np.bool_)) or not isinstance(num_envs, (int, np.integer)) or not (
                1 <= num_envs <= 1_000_000):
            raise ValueError(f"num_envs must be an int in [1, 1000000], got {num_envs!r}")
        modes = {"next_step": gym_vector.AutoresetMode.NEXT_STEP, "disabled": gym_vector.AutoresetMode.DISABLED}
        if autoreset_mode not in modes:
            raise ValueError(f"autoreset_mode={autoreset_mode!r} is unknown: allowed are 'next_step', 'disabled'")
        if scenario is not None:
            from .scenarios import scenario_config

            cfg = scenario_config(scenario, config=config, arena=arena, n_robots=n_robots, **overrides)
        else:
            cfg = make_config(config, arena=arena, n_robots=n_robots, **overrides)
        self._config = cfg
        self._num_envs = b_ = int(num_envs)
        self._autoreset_mode = autoreset_mode
        self.metadata = {**self.metadata, "autoreset_mode": modes[autoreset_mode]}
        self._n_robots = n = cfg.n_robots
        self.possible_agents: list[str] = cfg.agent_ids
        self.layout = layout_for(cfg.observation_mode)
        low, high = np.tile(self.layout.low, (n, 1)), np.tile(self.layout.high, (n, 1))
        self.single_observation_space = spaces.Box(low, high, dtype=np.float32)
        self.single_action_space = spaces.Box(-1.0, 1.0, shape=(n, 2), dtype=np.float32)
        self.observation_space = spaces.Box(np.broadcast_to(low, (b_, *low.shape)),
                                            np.broadcast_to(high, (b_, *high.shape)), dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(b_, n, 2), dtype=np.float32)
        self._core = Core(cfg, b_)
        self._guard = _Guard()
        self._live = np.zeros(b_, dtype=np.bool_)  # arena b's episode runs (False: finished, or never reset)
        self._obs = np.zeros((b_, n, self.layout.size), dtype=np.float32)
        self._reset_called = False

    @property
    def config(self) -> RelayConfig:
        """The scenario of every arena (read-only: the buffers are sized for it)."""
        return self._config

    @config.setter
    def config(self, value: Any) -> None:
        raise AttributeError("env.config is fixed for the env's life (its buffers are sized for it): build a new "
                             "vector env for another config")

    @property
    def num_envs(self) -> int:  # type: ignore[override]
        """B, the number of arenas (read-only: the buffers are sized for it)."""
        return self._num_envs

    @num_envs.setter
    def num_envs(self, value: Any) -> None:
        raise AttributeError("env.num_envs is fixed for the env's life (its buffers are sized for it): build a new "
                             "vector env for another number of arenas")

    @property
    def autoreset_mode(self) -> str:
        """``"next_step"`` or ``"disabled"`` (read-only: ``metadata["autoreset_mode"]``, which Gymnasium's wrappers
        read, says the same)."""
        return self._autoreset_mode

    @autoreset_mode.setter
    def autoreset_mode(self, value: Any) -> None:
        raise AttributeError("env.autoreset_mode is fixed for the env's life (metadata['autoreset_mode'] tells "
                             "Gymnasium's wrappers): build a new vector env with autoreset_mode=...")

    # ------------------------------------------------------------------ reset
    def reset(self, *, seed: Any = None, options: dict[str, Any] | None = None
              ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        """Reset every arena (or those of ``options["reset_mask"]``, a (B,) bool array); returns the observations
        (B, N, D) and the infos (``flags``, ``metrics``, ``inboxes``, ``reset``).

        ``seed``: None (each arena's next episode of its own seed sequence; fresh entropy the first time), an int
        s (arena b gets s + b) or one seed (or None) per arena. ``options["poses"]``: start poses instead of the
        placement draw, (N, 3) for every reset arena or (B, N, 3) per arena (x, y, heading; checked as the single
        env's ``options["poses"]``).
        """
        st = self.reset_arrays(seed=seed, options=options)
        return st.observations, self._infos(st)

    def reset_arrays(self, *, seed: Any = None, options: dict[str, Any] | None = None) -> VectorStep:
        """:meth:`reset` returning a :class:`VectorStep` (zero rewards, no episode over)."""
        with self._guard:
            b_ = self.num_envs
            if options is not None and not isinstance(options, dict):
                raise TypeError(f"options must be a dict or None, got {type(options).__name__}")
            mask = np.ones(b_, dtype=np.bool_)
            if options and "reset_mask" in options:
                m = np.asarray(options["reset_mask"])
                if m.shape != (b_,) or m.dtype != np.bool_:
                    raise ValueError(f"options['reset_mask'] must be a bool array of shape ({b_},), got "
                                     f"{m.dtype} {m.shape}")
                mask = m.copy()
                if not self._reset_called and not mask.all():
                    raise ValueError("the first reset must reset every arena (reset_mask all True)")
            poses = None if not options or options.get("poses") is None else self._start_poses(options["poses"])
            seeds = _arena_seeds(seed, b_)
            core = self._core
            core.isc[:, _f.IS_MODE] = _f.MODE_SKIP
            todo = np.flatnonzero(mask).tolist()
            starts = {b: core.initial_poses(b, poses[b]) for b in todo} if poses is not None else {}
            for b in todo:  # every arena's poses were checked (initial_poses) before any arena is reset
                self._reset_arena(b, seeds[b], starts.get(b))
            obs, rewards = core.run(None)
            self._finish_call(obs, rewards, mask, [])
            self._reset_called = True
            z = np.zeros(b_, dtype=np.bool_)
            return VectorStep(obs, rewards, z, z.copy(), core.flags.copy(), [None] * b_, core.metrics_arrays(),
                              mask)

    def _start_poses(self, poses: Any) -> NDArray[np.float64]:
        """``options["poses"]`` as (B, N, 3): one (N, 3) array for every arena, or one per arena."""
        b_, n = self.num_envs, self._core.n
        try:
            p = np.array(poses, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"options['poses'] must be an array of shape ({n}, 3) or ({b_}, {n}, 3) "
                             "(x, y, heading)") from exc
        if p.shape == (n, 3):
            return np.broadcast_to(p, (b_, n, 3))
        if p.shape != (b_, n, 3):
            raise ValueError(f"options['poses'] must have shape ({n}, 3) or ({b_}, {n}, 3) (x, y, heading), "
                             f"got {p.shape}")
        return p

    def _reset_arena(self, b: int, seed: int | None, start: NDArray[np.float64] | None = None) -> None:
        """Arena b's next episode, from ``start`` (poses ``Core.initial_poses`` checked) or the placement draw."""
        core = self._core
        if self._live[b] or core.physics[b] is not None:
            core.episodes[b] += 1
        core.seed_arena(b, seed)
        core.place_arena(b, core.initial_poses(b) if start is None else start, False)
        self._live[b] = True

    def _finish_call(self, obs: NDArray[np.float32], rewards: NDArray[np.float64], reset: NDArray[np.bool_],
                     stepped: list[int]) -> None:
        """Rows of arenas the call skipped keep their observation (zero rewards); the next call steps every
        live arena."""
        core = self._core
        modes = core.isc[:, _f.IS_MODE]
        skipped = modes == _f.MODE_SKIP
        if skipped.any():
            obs[skipped] = self._obs[skipped]
            rewards[skipped] = 0.0
        modes[:] = np.where(self._live, _f.MODE_STEP, _f.MODE_SKIP)
        # a copy: ``obs`` goes to the caller, who may write into it (an in-place normalisation), and the rows of
        # the arenas this call leaves finished or not reset come back from here (only calls that reset or end an
        # episode, or skip an arena, pass here: the common step keeps no copy)
        self._obs = obs.copy()

    # ------------------------------------------------------------------ step
    def step(self, actions: Any) -> tuple[NDArray[np.float32], NDArray[np.float64], NDArray[np.bool_],
                                          NDArray[np.bool_], dict[str, Any]]:
        """Gymnasium's vector step: (observations (B, N, D), rewards (B, N), terminations (B,), truncations (B,),
        infos). See :meth:`step_arrays`."""
        st = self.step_arrays(actions)
        return st.observations, st.rewards, st.terminated, st.truncated, self._infos(st)

    def step_arrays(self, actions: Any) -> VectorStep:
        """Step every arena with ``actions`` (B, N, 2) (row [b, i]: robot i of arena b; float32, float64 or int,
        clipped into [-1, 1]); arenas whose episode ended at the last step are reset instead (``next_step``
        autoreset: their actions are ignored) or left as they are (``disabled``)."""
        lock = self._guard._lock  # the guard, inline (the hot path)
        if not lock.acquire(blocking=False):
            raise _Guard.in_use()
        try:
            obs, rewards, term, trunc, reset, inboxes = self._step(actions, True)
            core = self._core
            return VectorStep(obs, rewards, term, trunc, core.flags.copy(), inboxes, core.metrics_arrays(), reset)
        finally:
            lock.release()

    def step_lean(self, actions: Any) -> tuple[NDArray[np.float32], NDArray[np.float64], NDArray[np.bool_],
                                               NDArray[np.bool_]]:
        """:meth:`step_arrays` returning only (observations (B, N, D), rewards (B, N), terminated (B,), truncated
        (B,)), new arrays as there: for learners that step millions of times and read the rest rarely
        (:attr:`flags`, :attr:`metrics` give copies of what ``step_arrays`` returns; the rows of arenas reset by
        ``next_step`` autoreset are those whose ``truncated`` or ``terminated`` was True at the step before). It
        refuses (``ValueError``, nothing stepped) while a broadcast message waits: its delivery is in
        ``step_arrays``' inboxes only."""
        lock = self._guard._lock  # the guard, inline (the hot path)
        if not lock.acquire(blocking=False):
            raise _Guard.in_use()
        try:
            obs, rewards, term, trunc, _, _ = self._step(actions, False)
            return obs, rewards, term, trunc
        finally:
            lock.release()

    def _step(self, actions: Any, deliver: bool) -> tuple[NDArray[np.float32], NDArray[np.float64],
                                                         NDArray[np.bool_], NDArray[np.bool_], NDArray[np.bool_],
                                                         list[Inboxes | None]]:
        """The step of :meth:`step_arrays` (the guard held): observations, rewards, terminated, truncated, reset,
        inboxes (``deliver``; else no messages may wait)."""
        if not self._reset_called:
            raise RuntimeError("the vector env has not been reset: call env.reset(seed=...) first")
        b_, n = self._num_envs, self._n_robots
        arr = actions if type(actions) is np.ndarray else None
        if arr is None or arr.shape != (b_, n, 2) or not (arr.dtype is _F32 or arr.dtype is _F64) \
                or not arr.flags.c_contiguous:
            arr = _as_batch_actions(actions, b_, n)
        core = self._core
        if not deliver and any(core.outbox):
            raise ValueError("a broadcast message waits for delivery: step with step_arrays (its inboxes), not "
                             "step_lean")
        reset = np.zeros(b_, dtype=np.bool_)
        all_live = np.count_nonzero(self._live) == b_
        if not all_live and self._autoreset_mode == "next_step":
            for b in np.flatnonzero(~self._live).tolist():
                self._reset_arena(b, None)
                reset[b] = True
        stepping = None if all_live else np.flatnonzero(core.isc[:, _f.IS_MODE] == _f.MODE_STEP).tolist()
        obs, rewards = core.run(arr, stepping)
        if all_live and core.ended == 0:  # the common call: every arena stepped, none ended
            ends = np.zeros((2, b_), dtype=np.bool_)
        else:
            isc = core.isc
            ends = np.not_equal(isc.T[_TERM_TRUNC], 0, order="C")  # (2, B), new: terminated, truncated
            if not all_live:
                ends[:, isc[:, _f.IS_MODE] != _f.MODE_STEP] = False
        term, trunc = ends[0], ends[1]
        inboxes: list[Inboxes | None] = [None] * b_
        if deliver and any(core.outbox):
            for b in range(b_) if stepping is None else stepping:
                if core.outbox[b]:
                    inboxes[b] = core.deliver(b)
        if not all_live or core.ended:
            self._live[term | trunc] = False
            self._finish_call(obs, rewards, reset, [])
        else:
            self._obs = obs
        return obs, rewards, term, trunc, reset, inboxes

    @property
    def flags(self) -> NDArray[np.bool_]:
        """(B, 8, N) every robot's flags after the last step (rows
        :data:`~swarm_relay_env.relay_env.FLAG_NAMES`; a copy): what ``step_arrays`` returns as ``flags``."""
        return self._core.flags.copy()

    @staticmethod
    def _infos(st: VectorStep) -> dict[str, Any]:
        return {"flags": st.flags, "metrics": st.metrics, "inboxes": st.inboxes, "reset": st.reset}

    # ------------------------------------------------------------------ channel and views
    def broadcast(self, arena: int, agent: str | int, payload: Any) -> None:
        """Queue ``payload`` from ``agent`` (``"thymio_i"`` or i) of arena ``arena``; delivered at the next step to
        the other robots of that arena only (as the single env's ``broadcast``)."""
        with self._guard:
            b = self._arena_index(arena)
            n = self._config.n_robots
            if isinstance(agent, str):
                if not (agent.startswith("thymio_") and agent[7:].isdigit() and int(agent[7:]) < n):
                    raise KeyError(f"unknown agent {agent!r}: agents are thymio_0 .. thymio_{n - 1}")
                i = int(agent[7:])
            elif isinstance(agent, (int, np.integer)) and not isinstance(agent, (bool, np.bool_)) and 0 <= agent < n:
                i = int(agent)
            else:
                raise KeyError(f"agent must be 'thymio_i' or an index in [0, {n}), got {agent!r}")
            if not self._live[b]:
                raise ValueError(f"arena {b}'s episode is over: only live robots can broadcast")
            self._core.outbox[b].append((i, payload))

    def _arena_index(self, arena: Any) -> int:
        if isinstance(arena, (bool, np.bool_)) or not isinstance(arena, (int, np.integer)) or not (
                0 <= arena < self.num_envs):
            raise IndexError(f"arena must be an index in [0, {self.num_envs}), got {arena!r}")
        if not self._reset_called:
            raise RuntimeError("the vector env has not been reset: call env.reset(seed=...) first")
        return int(arena)

    @property
    def metrics(self) -> dict[str, NDArray[Any]]:
        """Every arena's episode metrics so far as (B,) arrays (copies)."""
        return self._core.metrics_arrays()

    @property
    def faults(self) -> NDArray[np.int64]:
        """(B, N) every robot's fault code (``swarm_relay_env.faults.FAULT_NAMES``; 0: healthy), a copy. Global
        view for analysis: controllers must not read it."""
        return self._core.fault.copy()

    def maintenance(self, arena: int) -> dict[str, Any]:
        """Arena ``arena``'s maintenance metrics of its current (or just finished) episode
        (``track_maintenance=True``; :mod:`swarm_relay_env.maintenance`)."""
        b = self._arena_index(arena)
        maint = self._core.maint
        if maint is None:
            raise RuntimeError("maintenance metrics are off: build the env with track_maintenance=True (or a "
                               "maintenance scenario, e.g. scenario='maintenance-4x4')")
        return maint.summary(b)

    @property
    def poses(self) -> NDArray[np.float64]:
        """(B, N, 3) poses of every robot (a copy). Controllers must not read this."""
        return self._core.poses.copy()

    def network(self, arena: int) -> NetworkState:
        """Arena ``arena``'s radio network after its last step (read-only copies)."""
        return self._core.network(self._arena_index(arena))

    def snapshot(self, arena: int, *, rays: bool = False) -> Snapshot:
        """Arena ``arena`` now, as plain read-only data: ``swarm_relay_env.render.Renderer(cfg, human=False)
        .draw(venv.snapshot(b))`` draws it."""
        return self._core.snapshot(self._arena_index(arena), rays=rays)

    # ------------------------------------------------------------------ copies
    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        del state["_guard"]
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._guard = _Guard()

    def __copy__(self) -> SwarmRelayVectorEnv:
        import copy

        return copy.deepcopy(self)

    def close_extras(self, **kwargs: Any) -> None:
        """Nothing to release (no worker processes)."""


def _as_batch_actions(actions: Any, num_envs: int, n: int) -> NDArray[np.float32] | NDArray[np.float64]:
    """The vector step's actions as a C-contiguous (B, N, 2) float32 / float64 array, or the error that says what
    is wrong."""
    want = f"an array of shape ({num_envs}, {n}, 2) (arena, robot, left/right wheel in [-1, 1])"
    if actions is None:
        raise TypeError(f"actions must be {want}, got None")
    try:
        arr = np.asarray(actions)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"actions must be {want}, got {type(actions).__name__}") from exc
    if arr.shape != (num_envs, n, 2):
        raise ValueError(f"actions must be {want}, got shape {arr.shape}")
    if arr.dtype.kind not in "fiu":
        raise TypeError(f"actions must be real numbers (float or int arrays), got dtype {arr.dtype}")
    if arr.dtype == _F32 and arr.dtype.isnative:
        return np.ascontiguousarray(arr, dtype=np.float32)
    return np.ascontiguousarray(arr, dtype=np.float64)
