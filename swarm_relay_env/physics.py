"""Rigid-body physics of the arena on pymunk 7: Thymio discs with differential drive inside four walls.

The only module that imports pymunk. State that matters (poses, contacts, distance) is copied into our own numpy
arrays after every step through ``pymunk.batch``, so nothing downstream touches pymunk objects.

Model (SPEC.md 1):
* a robot is a disc of radius r (0.08 m); wheel speeds vl, vr (each at most 0.2 m/s) give
  v = (vl + vr) / 2 along the heading and omega = (vr - vl) / axle (0.10 m);
* each motor acts, at every physics substep, as the force and torque that bring the body to its commanded
  velocity within that substep; contacts are solved after forces, so a robot pushing another slows down but is
  never driven through it. A new command therefore takes effect after one substep (25 ms at the defaults);
* walls are thick static segments whose inner faces are the boundary of the free area; Home and Sink are points;
* friction 0 and elasticity 0 between all shapes; ``collision_slop`` 1e-5 m (pymunk's default 0.1 is sized for
  pixels) and several substeps per control step keep penetration well under a millimetre;
* ``wall_contact='reference'`` mimics the reference's kinematics: a robot that touched a wall during a control
  step has that step's translation undone (its rotation is kept);
* as a last line of defence every centre is clamped into [-W/2 + r, W/2 - r] x [-H/2 + r, H/2 - r]; the clamp
  count is exposed (``clamped_total``) and is zero in all tests.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
import pymunk
import pymunk.batch as pb
from numpy.typing import NDArray

from .config import RelayConfig

__all__ = ["ArenaPhysics", "resolve_overlaps", "contact_flags"]

class _BatchCalls:
    """The three pymunk calls of the hot loop, with their cffi arguments built once.

    ``pymunk.batch.get_space_bodies`` / ``set_space_bodies`` and ``Space.step`` rebuild small cffi structs and
    run Python checks on every call; here those are made once per space. Semantics are those of the public
    functions (this space never adds or removes shapes during a step and uses no callbacks). Falls back to the
    public API if pymunk's internals differ.
    """

    def __init__(self, space: pymunk.Space, get_buf: pb.Buffer, set_buf: pb.Buffer) -> None:
        self.space = space
        self.get_buf = get_buf
        self.set_buf = set_buf
        try:
            ffi, lib = pb.ffi, pb.lib
            self._lib = lib
            self._cp_space = space._space
            self._get_data = ffi.new("pmBatchedData *")
            self._get_data.fields = _GET.value
            self._get_data.floatArray = get_buf._float_arr
            self._get_data.intArray = get_buf._int_arr
            self._set_data = ffi.new("pmBatchedData *")
            self._set_data.fields = _SET_FORCE.value
            self._set_data.floatArray = set_buf._float_arr
            self._set_data.intArray = set_buf._int_arr
            self._get_fn = ffi.addressof(lib, "pmSpaceBodyGetIteratorFuncBatched")
            self._set_fn = ffi.addressof(lib, "pmSpaceBodySetIteratorFuncBatched")
            self._set_arr = set_buf._float_arr
            self._get_arr = get_buf._float_arr
            self.fast = True
        except (AttributeError, TypeError):  # pragma: no cover - other pymunk versions
            self.fast = False

    def get(self) -> None:
        if self.fast:
            self._get_arr.num = 0
            self._lib.cpSpaceEachBody(self._cp_space, self._get_fn, self._get_data)
        else:  # pragma: no cover
            self.get_buf.clear()
            pb.get_space_bodies(self.space, _GET, self.get_buf)

    def set_and_step(self, h: float, substeps: int) -> None:
        if self.fast:
            arr, n_set = self._set_arr, self._set_arr.num
            lib, sp, fn, data = self._lib, self._cp_space, self._set_fn, self._set_data
            for _ in range(substeps):
                arr.num = 0  # the set iterator walks the array from its start
                lib.cpSpaceEachBody(sp, fn, data)
                arr.num = n_set
                lib.cpSpaceStep(sp, h)  # Chipmunk clears forces after every step: set them again
        else:  # pragma: no cover
            for _ in range(substeps):
                pb.set_space_bodies(self.space, _SET_FORCE, self.set_buf)
                self.space.step(h)


_WALL_T = 0.5  # wall half-thickness [m]; thick walls cannot be tunnelled through
_CONTACT_TOL = 1e-3
#: Velocity kept per second of free motion: 1e-300 ** 0.025 s = 3e-8, i.e. bodies keep no momentum between
#: substeps (a Thymio's wheels and floor friction stop it at once when its motors stop).
_DAMPING = 1e-300
_CLAMP_TOL = 5e-3  # [m]: contacts resolve over a few substeps (pymunk has no continuous collision)  # a robot within this gap of a wall/robot counts as in contact [m]
_GET = pb.BodyFields.ANGLE | pb.BodyFields.POSITION | pb.BodyFields.VELOCITY | pb.BodyFields.ANGULAR_VELOCITY
_SET_FORCE = pb.BodyFields.FORCE | pb.BodyFields.TORQUE
_SET_POS = pb.BodyFields.POSITION | pb.BodyFields.ANGLE | pb.BodyFields.VELOCITY | pb.BodyFields.ANGULAR_VELOCITY


@nb.njit(cache=True)
def contact_flags(pos, radius, half_w, half_h, tol, wall_out, robot_out):  # pragma: no cover
    """OR into ``wall_out``/``robot_out`` whether each robot touches a wall / another robot (within ``tol``)."""
    n = pos.shape[0]
    lim_x = half_w - radius - tol
    lim_y = half_h - radius - tol
    d2min = (2.0 * radius + tol) ** 2
    for i in range(n):
        x = pos[i, 0]
        y = pos[i, 1]
        if x <= -lim_x or x >= lim_x or y <= -lim_y or y >= lim_y:
            wall_out[i] = True
        for j in range(i + 1, n):
            dx = x - pos[j, 0]
            dy = y - pos[j, 1]
            if dx * dx + dy * dy <= d2min:
                robot_out[i] = True
                robot_out[j] = True


@nb.njit(cache=True)
def _motor_kernel(rec, fparams, iparams, wheels, out):  # pragma: no cover
    """Force and torque, held for the whole control step, that drive each body at its wheel-commanded velocity.

    The space's damping wipes a body's velocity at every substep (``_DAMPING``), so a constant force F gives the
    velocity F h / m before contacts are solved; F = m v / h, along the heading at mid-step (the midpoint rule
    for a differential-drive arc), and likewise for the torque. Chipmunk integrates forces into velocities
    *before* it solves contacts, so such a motor is limited by contacts (a velocity written directly would be
    integrated into positions unchecked).
    """
    axle, mass, moment, h, dt = fparams[0], fparams[1], fparams[2], fparams[3], fparams[4]
    n, ang, fx, tq = iparams[0], iparams[1], iparams[5], iparams[6]
    for i in range(n):
        vl = wheels[i, 0]
        vr = wheels[i, 1]
        v = 0.5 * (vl + vr)
        w = (vr - vl) / axle
        a = rec[i, ang] + 0.5 * w * dt
        out[i, fx] = mass * v * math.cos(a) / h
        out[i, fx + 1] = mass * v * math.sin(a) / h
        out[i, tq] = moment * w / h


@nb.njit(cache=True)
def resolve_overlaps(pos, radius, half_w, half_h, max_iter=1000):  # pragma: no cover
    """Push overlapping discs apart (half the overlap each, in id order) and clamp them into the arena.

    Deterministic; used for the initial placement. Returns the number of passes used.
    """
    n = pos.shape[0]
    lo_x = -half_w + radius
    lo_y = -half_h + radius
    for it in range(max_iter):
        moved = False
        for i in range(n):
            for j in range(i + 1, n):
                dx = pos[j, 0] - pos[i, 0]
                dy = pos[j, 1] - pos[i, 1]
                d = math.sqrt(dx * dx + dy * dy)
                overlap = 2.0 * radius - d
                if overlap > 1e-9:
                    if d < 1e-12:  # coincident centres: separate along x (deterministic)
                        ux, uy = 1.0, 0.0
                    else:
                        ux, uy = dx / d, dy / d
                    push = 0.5 * overlap + 1e-7
                    pos[i, 0] -= ux * push
                    pos[i, 1] -= uy * push
                    pos[j, 0] += ux * push
                    pos[j, 1] += uy * push
                    moved = True
        for i in range(n):
            pos[i, 0] = min(max(pos[i, 0], lo_x), -lo_x)
            pos[i, 1] = min(max(pos[i, 1], lo_y), -lo_y)
        if not moved:
            return it
    return max_iter


class ArenaPhysics:
    """A fresh pymunk ``Space`` with walls and N Thymio bodies; poses live in ``self.poses`` (N, 3)."""

    def __init__(self, cfg: RelayConfig, poses: NDArray[np.float64]) -> None:
        self.cfg = cfg
        n = cfg.n_robots
        self.n = n
        self.radius = cfg.robot_radius_m
        self.half_w = cfg.arena_width_m / 2.0
        self.half_h = cfg.arena_height_m / 2.0
        self.h = cfg.dt_s / cfg.physics_substeps
        space = pymunk.Space()
        space.collision_slop = 1e-5
        space.collision_bias = pow(1.0 - 0.3, 60.0)  # resolve overlaps quickly (per second, pymunk semantics)
        space.iterations = 10
        space.damping = _DAMPING
        self.space = space
        hw, hh, t = self.half_w, self.half_h, _WALL_T
        big = max(hw, hh) + 2 * t
        for a, b in (((-big, -hh - t), (big, -hh - t)), ((-big, hh + t), (big, hh + t)),
                     ((-hw - t, -big), (-hw - t, big)), ((hw + t, -big), (hw + t, big))):
            seg = pymunk.Segment(space.static_body, a, b, t)
            seg.friction = 0.0
            seg.elasticity = 0.0
            space.add(seg)
        mass = 0.27  # kg (Thymio II); mass only matters for robot-robot pushes, all robots alike
        moment = pymunk.moment_for_circle(mass, 0.0, self.radius)
        self.bodies: list[pymunk.Body] = []
        for i in range(n):
            body = pymunk.Body(mass, moment)
            body.position = (float(poses[i, 0]), float(poses[i, 1]))
            body.angle = float(poses[i, 2])
            shape = pymunk.Circle(body, self.radius)
            shape.friction = 0.0
            shape.elasticity = 0.0
            space.add(body, shape)
            self.bodies.append(body)
        layout = pb.get_body_layout(_GET)
        self._ang_off = layout[pb.BodyFields.ANGLE][0]
        self._pos_off = layout[pb.BodyFields.POSITION][0]
        self._stride = layout.float_stride
        self._vel_off = layout[pb.BodyFields.VELOCITY][0]
        self._angvel_off = layout[pb.BodyFields.ANGULAR_VELOCITY][0]
        set_layout = pb.get_body_layout(_SET_FORCE)
        self._force_off = set_layout[pb.BodyFields.FORCE][0]
        self._torque_off = set_layout[pb.BodyFields.TORQUE][0]
        self._set_stride = set_layout.float_stride
        self.mass = mass
        self.moment = moment
        pos_layout = pb.get_body_layout(_SET_POS)
        self._pos_layout = pos_layout
        self.poses = np.array(poses, dtype=np.float64, copy=True)
        self.clamped_total = 0
        self.max_wall_penetration = 0.0
        self.n_records = self._check_order()
        # Both batch buffers are bound once to numpy arrays of ours, so no copy or view is made per substep.
        # The read array has one spare record so that pymunk never needs to grow (reallocate) it.
        self._rec = np.zeros((self.n_records + 1, self._stride), dtype=np.float64)
        self._buf = pb.Buffer()
        self._buf.set_float_buf(memoryview(self._rec.reshape(-1)))
        self._set_rec = np.zeros((self.n_records, self._set_stride), dtype=np.float64)
        self._set_buf = pb.Buffer()
        self._set_buf.set_float_buf(memoryview(self._set_rec.reshape(-1)))
        self._fparams = np.array([cfg.wheel_axle_m, mass, moment, self.h, cfg.dt_s], dtype=np.float64)
        self._calls = _BatchCalls(space, self._buf, self._set_buf)
        self._iparams = np.array([n, self._ang_off, self._pos_off, self._vel_off, self._angvel_off,
                                  self._force_off, self._torque_off], dtype=np.int64)
        self.contacts = np.zeros((2, n), dtype=np.bool_)  # [wall, robot] contact during the last step
        self.wall_contact = self.contacts[0]
        self.robot_contact = self.contacts[1]
        self._read()
    def _check_order(self) -> int:
        buf = pb.Buffer()
        pb.get_space_bodies(self.space, pb.BodyFields.BODY_ID, buf)
        ids = list(memoryview(buf.int_buf()).cast("P"))
        # pymunk.batch also lists the static body (after the robots); its records stay zero.
        if ids[: self.n] != [b.id for b in self.bodies]:  # pragma: no cover - pymunk invariant
            raise RuntimeError("pymunk.batch body order differs from insertion order")
        return len(ids)

    def _fetch(self) -> None:
        self._calls.get()

    def _read(self) -> None:
        self._fetch()
        rec = self._rec
        n = self.n
        self.poses[:, 0] = rec[:n, self._pos_off]
        self.poses[:, 1] = rec[:n, self._pos_off + 1]
        self.poses[:, 2] = rec[:n, self._ang_off]

    def _write_poses(self, poses: NDArray[np.float64]) -> None:
        lay = self._pos_layout
        rec = np.zeros((self.n_records, lay.float_stride), dtype=np.float64)
        p = lay[pb.BodyFields.POSITION][0]
        n = self.n
        rec[:n, p] = poses[:, 0]
        rec[:n, p + 1] = poses[:, 1]
        rec[:n, lay[pb.BodyFields.ANGLE][0]] = poses[:, 2]
        buf = pb.Buffer()
        buf.set_float_buf(memoryview(rec).cast("B"))
        pb.set_space_bodies(self.space, _SET_POS, buf)
        for b in self.bodies:  # positions changed by hand: let pymunk refresh its spatial index
            self.space.reindex_shapes_for_body(b)

    def step(self, wheel_mps: NDArray[np.float64]) -> None:
        """Advance one control step with wheel speeds (N, 2) in m/s (left, right), already limited."""
        start = self.poses.copy()
        self.contacts[:] = False
        wheels = np.ascontiguousarray(wheel_mps, dtype=np.float64)
        _motor_kernel(self._rec, self._fparams, self._iparams, wheels, self._set_rec)
        self._calls.set_and_step(self.h, self.cfg.physics_substeps)
        self._read()
        contact_flags(self.poses, self.radius, self.half_w, self.half_h, _CONTACT_TOL,
                      self.wall_contact, self.robot_contact)
        fix = False
        if self.cfg.wall_contact == "reference" and self.wall_contact.any():
            idx = self.wall_contact
            self.poses[idx, 0] = start[idx, 0]
            self.poses[idx, 1] = start[idx, 1]
            # as the reference: robots that now overlap are pushed apart by half the overlap each
            resolve_overlaps(self.poses, self.radius, self.half_w, self.half_h, 10)
            fix = True
        lim_x = self.half_w - self.radius
        lim_y = self.half_h - self.radius
        pen = max(float(np.abs(self.poses[:, 0]).max()) - lim_x, float(np.abs(self.poses[:, 1]).max()) - lim_y)
        self.max_wall_penetration = max(self.max_wall_penetration, pen)
        # pymunk leaves contacts overlapping by about collision_slop; only clamp clearly deeper penetration
        out = (np.abs(self.poses[:, 0]) > lim_x + _CLAMP_TOL) | (np.abs(self.poses[:, 1]) > lim_y + _CLAMP_TOL)
        if out.any():
            self.clamped_total += int(out.sum())
            np.clip(self.poses[:, 0], -lim_x, lim_x, out=self.poses[:, 0])
            np.clip(self.poses[:, 1], -lim_y, lim_y, out=self.poses[:, 1])
            fix = True
        if fix:
            self._write_poses(self.poses)
