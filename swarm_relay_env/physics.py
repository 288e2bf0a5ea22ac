"""Rigid-body physics of the arena on pymunk 7: Thymio discs with differential drive inside four walls.

The only module that imports pymunk. State that matters (poses, contacts, distance) is copied into our own numpy
arrays after every step through ``pymunk.batch``, so nothing downstream touches pymunk objects.

Model (docs/task.md §1):
* a robot is a disc of radius r (0.08 m); wheel speeds vl, vr (each at most 0.2 m/s) give
  v = (vl + vr) / 2 along the heading and omega = (vr - vl) / axle (0.10 m);
* each motor acts, at every physics substep, as the force and torque that bring the body to its commanded
  velocity within that substep; contacts are solved after forces, so a robot pushing another slows down but is
  never driven through it. A new command therefore takes effect after one substep (25 ms at the defaults);
* walls are thick static segments whose inner faces are the boundary of the free area; Home and Sink are points;
  interior walls (``RelayConfig.obstacles``) are static segments of radius half their thickness, and touching one
  is a wall contact (swarm_relay_env.obstacles; the kinematic model pushes robots out of them along the normal);
* friction 0 and elasticity 0 between all shapes; ``collision_slop`` 1e-5 m (pymunk's default 0.1 is sized for
  pixels) and several substeps per control step keep penetration well under a millimetre;
* ``wall_contact='reference'`` mimics the reference's kinematics: a robot that touched a wall during a control
  step has that step's translation undone (its rotation is kept);
* as a last line of defence every centre is clamped into [-W/2 + r, W/2 - r] x [-H/2 + r, H/2 - r]; the clamp
  count is exposed (``clamped_total``) and is zero in all tests.
"""

from __future__ import annotations

import math
from typing import Any

import numba as nb
import numpy as np
import pymunk
import pymunk.batch as pb
from llvmlite import ir
from numba.core import types as nbt
from numba.cpython.unsafe.numbers import trailing_zeros
from numba.extending import intrinsic
from numpy.typing import NDArray

from . import _grid
from . import obstacles as _obstacles
from ._grid import build_cells
from .config import RelayConfig
from .numba_cache import compile_on_fresh_stack, depend_on
from .obstacles import obstacle_array, obstacle_contacts, push_out_of_obstacles, undo_obstacle_moves

__all__ = ["ArenaPhysics", "ArenaViews", "KinematicPhysics", "PymunkAddressTable", "contact_flags", "make_physics",
           "pymunk_record_layout", "resolve_overlaps"]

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
        #: whether ``_step_kernel`` can call this space (pymunk's internals are as it assumes); the addresses
        #: themselves are derived when a :class:`PymunkAddressTable` is built
        self.kernel_ok = False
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
            return
        try:
            # _step_kernel makes the same calls through raw addresses (PymunkAddressTable); the cffi objects above
            # own everything those point to and live as long as this object. It stores ``num`` as a 32-bit int.
            self.kernel_ok = bool(
                ffi.typeof(self._set_arr).item.fields[0][1].type is ffi.typeof("int") and ffi.sizeof("int") == 4
                and ffi.typeof("cpFloat") is ffi.typeof("double"))
        except (AttributeError, TypeError, KeyError, IndexError, ffi.error):  # pragma: no cover - other pymunk
            self.kernel_ok = False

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


def _space_addresses(phys: object) -> tuple[list[int], tuple[object, ...]]:
    """The 9 C addresses ``_step_kernel`` calls arena ``phys``'s space through, and the objects that own what
    they point to (kept alive with the addresses, whatever happens to the attributes they were read from).

    Derived afresh from the cffi objects pymunk and :class:`_BatchCalls` own (never from an array anyone could
    write): the space, ``cpSpaceEachBody``, ``cpSpaceStep``, the set iterator and its data, the set array's
    ``num``, the get iterator and its data, the get array's ``num``. Every object is type-checked, and both
    pymunk arrays must be bound to the physics' own record arrays with their full size (so pymunk reads and
    writes only those, and never grows them); anything else raises ``TypeError``.
    """
    if type(phys) is not ArenaPhysics:
        raise TypeError(f"pymunk addresses come only from an ArenaPhysics, got {type(phys).__name__}")
    calls = phys.__dict__.get("_calls")
    space = phys.__dict__.get("space")
    if type(calls) is not _BatchCalls or not calls.kernel_ok or type(space) is not pymunk.Space \
            or calls.space is not space:
        raise TypeError("this ArenaPhysics has no pymunk batch calls to compile against")
    ffi, lib = pb.ffi, pb.lib
    objs = {"space": space._space, "set data": calls._set_data, "get data": calls._get_data,
            "set array": calls._set_arr, "get array": calls._get_arr}
    want = {"space": "cpSpace *", "set data": "pmBatchedData *", "get data": "pmBatchedData *",
            "set array": "pmFloatArray *", "get array": "pmFloatArray *"}
    for key, ctype in want.items():
        if not isinstance(objs[key], ffi.CData) or ffi.typeof(objs[key]) is not ffi.typeof(ctype):
            raise TypeError(f"pymunk's {key} is not a {ctype}")
    if calls._set_data.floatArray != calls._set_arr or calls._get_data.floatArray != calls._get_arr:
        raise TypeError("pymunk's batch data do not point at their arrays")
    nrec, stride, sstride = pymunk_record_layout(phys.n)
    for arr, buf, rec, shape in ((calls._set_arr, calls.set_buf, phys._set_rec, (nrec, sstride)),
                                 (calls._get_arr, calls.get_buf, phys._rec, (nrec + 1, stride))):
        if (type(rec) is not np.ndarray or rec.dtype != np.float64 or not rec.flags.c_contiguous
                or rec.shape != shape or int(ffi.cast("uintptr_t", arr.arr)) != rec.ctypes.data
                or arr.max != rec.size or buf._float_arr != arr):
            raise TypeError("pymunk's batch arrays are not bound to this physics' record arrays")
    addr = [space._space, ffi.addressof(lib, "cpSpaceEachBody"), ffi.addressof(lib, "cpSpaceStep"),
            ffi.addressof(lib, "pmSpaceBodySetIteratorFuncBatched"), calls._set_data,
            ffi.addressof(calls._set_arr, "num"), ffi.addressof(lib, "pmSpaceBodyGetIteratorFuncBatched"),
            calls._get_data, ffi.addressof(calls._get_arr, "num")]
    keep = (phys.n, space, phys, space._space, calls, *objs.values(), calls.set_buf, calls.get_buf,
            calls.set_buf._float_buf, calls.get_buf._float_buf, phys._set_rec, phys._rec)
    return [int(ffi.cast("uintptr_t", a)) for a in addr], keep


class PymunkAddressTable:
    """The C addresses the compiled step calls pymunk through, one row of 9 per arena (zeros: no space), in
    memory nobody can write, tied to the physics objects they were derived from.

    Built only from :class:`ArenaPhysics` objects (:func:`_space_addresses` derives every address from their
    cffi objects and checks it) and held in an immutable ``bytes``: ``array`` (B, 9) uint64 is a read-only view
    of it that numpy refuses to make writeable, and the table itself cannot be changed (``__slots__``, no
    attribute can be set). It keeps alive every object the addresses point into, so replacing an attribute of a
    physics cannot free what the kernel calls through. ``owners`` are the physics objects: :meth:`check` (before
    every compiled call) refuses a table that is not one, or not built from exactly the caller's arenas, or
    whose spaces gained bodies (pymunk would grow the record arrays it does not own).
    """

    __slots__ = ("_data", "_keep", "array", "owners")

    def __init__(self, physics: list[ArenaPhysics | None] | tuple[ArenaPhysics | None, ...],
                 previous: PymunkAddressTable | None = None) -> None:
        owners = tuple(physics)
        rows = np.zeros((len(owners), 9), dtype=np.uint64)
        keep: list[tuple[object, ...]] = [()] * len(owners)
        reuse = type(previous) is PymunkAddressTable and len(previous.owners) == len(owners)
        for b, phys in enumerate(owners):
            if phys is None:
                continue
            if reuse and previous.owners[b] is phys:  # type: ignore[union-attr]
                rows[b] = previous.array[b]  # type: ignore[union-attr]
                keep[b] = previous._keep[b]  # type: ignore[union-attr]
            else:
                addr, keep[b] = _space_addresses(phys)
                rows[b] = addr
        data = rows.tobytes()
        object.__setattr__(self, "_data", data)
        object.__setattr__(self, "_keep", tuple(keep))
        object.__setattr__(self, "array", np.frombuffer(data, dtype=np.uint64).reshape(rows.shape))
        object.__setattr__(self, "owners", owners)

    def __setattr__(self, name: str, value: object) -> None:
        raise AttributeError("a PymunkAddressTable cannot be changed: build a new one")

    def __delattr__(self, name: str) -> None:
        raise AttributeError("a PymunkAddressTable cannot be changed: build a new one")

    def __reduce__(self) -> object:
        raise TypeError("pymunk addresses cannot be pickled or copied (they are valid only in this process)")

    @staticmethod
    def check(table: object, physics: list[ArenaPhysics | None] | tuple[ArenaPhysics | None, ...]
              ) -> NDArray[np.uint64]:
        """``table.array`` if ``table`` is a table built from exactly ``physics`` (by identity) whose spaces
        hold the bodies they were built with, else ``RuntimeError`` (nothing is called)."""
        # (the owners are ArenaPhysics, which compare by identity; whatever the caller's list holds, the kernel
        # gets only the addresses of the table's own owners, which it keeps alive)
        if type(table) is not PymunkAddressTable or table.owners != tuple(physics):
            raise RuntimeError("the pymunk address table does not belong to this env's arenas (an attribute was "
                               "replaced?): nothing was stepped")
        for keep in table._keep:
            if keep and len(keep[1]._bodies) != keep[0]:  # type: ignore[attr-defined]
                raise RuntimeError("bodies were added to or removed from an arena's pymunk space: the compiled "
                                   "step reads exactly the env's robots (nothing was stepped)")
        return table.array


@intrinsic
def _c_each_body(typingctx, fn, space, iterator, data):  # pragma: no cover - compiled
    """``cpSpaceEachBody(space, iterator, data)`` through its address ``fn`` (all arguments uint64 addresses)."""
    if not all(a == nbt.uint64 for a in (fn, space, iterator, data)):
        return None

    def codegen(context, builder, signature, args):
        vp = ir.IntType(8).as_pointer()
        f = builder.inttoptr(args[0], ir.FunctionType(ir.VoidType(), [vp, vp, vp]).as_pointer())
        builder.call(f, [builder.inttoptr(a, vp) for a in args[1:]])
        return context.get_dummy_value()

    return nbt.void(nbt.uint64, nbt.uint64, nbt.uint64, nbt.uint64), codegen


@intrinsic
def _c_space_step(typingctx, fn, space, dt):  # pragma: no cover - compiled
    """``cpSpaceStep(space, dt)`` through its address ``fn``."""
    if not (fn == nbt.uint64 and space == nbt.uint64 and dt == nbt.float64):
        return None

    def codegen(context, builder, signature, args):
        vp = ir.IntType(8).as_pointer()
        f = builder.inttoptr(args[0], ir.FunctionType(ir.VoidType(), [vp, ir.DoubleType()]).as_pointer())
        builder.call(f, [builder.inttoptr(args[1], vp), args[2]])
        return context.get_dummy_value()

    return nbt.void(nbt.uint64, nbt.uint64, nbt.float64), codegen


@intrinsic
def _c_store_int(typingctx, address, value):  # pragma: no cover - compiled
    """``*(int *)address = value`` (a C int, 32 bits)."""
    if not (address == nbt.uint64 and isinstance(value, nbt.Integer)):
        return None

    def codegen(context, builder, signature, args):
        i32 = ir.IntType(32)
        v = args[1]
        if value.bitwidth > 32:
            v = builder.trunc(v, i32)
        elif value.bitwidth < 32:
            v = builder.sext(v, i32) if value.signed else builder.zext(v, i32)
        builder.store(v, builder.inttoptr(args[0], i32.as_pointer()))
        return context.get_dummy_value()

    return nbt.void(address, value), codegen


_WALL_T = 0.5  # wall half-thickness [m]; thick walls cannot be tunnelled through
_CONTACT_TOL = 1e-3
#: ``RelayConfig.wall_contact`` -> the code the kinematic kernel takes (pymunk knows 'slide' and 'reference')
WALL_CODES = {"slide": 0, "reference": 1, "reference-overlap": 2}
#: Velocity kept per second of free motion: 1e-300 ** 0.025 s = 3e-8, i.e. bodies keep no momentum between
#: substeps (a Thymio's wheels and floor friction stop it at once when its motors stop).
_DAMPING = 1e-300
_CLAMP_TOL = 5e-3  # [m]: contacts resolve over a few substeps (pymunk has no continuous collision)  # a robot within this gap of a wall/robot counts as in contact [m]
_GET = pb.BodyFields.ANGLE | pb.BodyFields.POSITION | pb.BodyFields.VELOCITY | pb.BodyFields.ANGULAR_VELOCITY
_SET_FORCE = pb.BodyFields.FORCE | pb.BodyFields.TORQUE
_SET_POS = pb.BodyFields.POSITION | pb.BodyFields.ANGLE | pb.BodyFields.VELOCITY | pb.BodyFields.ANGULAR_VELOCITY


#: up to this many robots, ``contact_flags`` and ``resolve_overlaps`` visit all pairs (as a one-cell grid would)
#: without building cell lists
_ALL_PAIRS_MAX = 32
#: The most robots an env may have whose compiled step leaves every cell-list path out (``cells`` None in
#: :func:`contact_flags`, :func:`resolve_overlaps`, the physics kernels and ``comms._network_degrees``): at
#: this size every kernel takes its all-pairs path anyway, so numba need not compile the others (docs/performance.md,
#: cold start).
SMALL_MAX = _ALL_PAIRS_MAX


@nb.njit(cache=True, inline="always")
def _robot_contacts_all_pairs(pos, d2min, robot_out):  # pragma: no cover
    """:func:`contact_flags`' robot contacts for a handful of robots: every ordered pair (x_j - x_i is exactly
    -(x_i - x_j): the same test both ways), a row at a time on contiguous copies of the centres, no branch: a
    loop the compiler vectorises."""
    n = pos.shape[0]
    xy = np.empty((2, n), dtype=np.float64)
    for i in range(n):
        xy[0, i] = pos[i, 0]
        xy[1, i] = pos[i, 1]
    xs = xy[0]
    ys = xy[1]
    for i in range(n):
        xi = xs[i]
        yi = ys[i]
        hits = 0
        for j in range(n):
            dx = xi - xs[j]
            dy = yi - ys[j]
            hits += np.int64(dx * dx + dy * dy <= d2min)
        robot_out[i] |= hits > 1  # (itself: distance 0)


@nb.njit(cache=True)
def contact_flags(pos, radius, half_w, half_h, tol, wall_out, robot_out, cells=True):  # pragma: no cover
    """OR into ``wall_out``/``robot_out`` whether each robot touches a wall / another robot (within ``tol``).

    Robot pairs are found through cell lists (``_grid.build_cells``): O(N) at constant density (all pairs up to
    ``_ALL_PAIRS_MAX`` robots). ``cells`` None: all pairs whatever N, and numba compiles no cell-list code (the
    compiled step of an env of at most :data:`SMALL_MAX` robots). ``pos`` must be (N, >= 2) and ``wall_out``,
    ``robot_out`` at least N long (else ValueError, nothing written).
    """
    n = pos.shape[0]
    if pos.shape[1] < 2 or wall_out.shape[0] < n or robot_out.shape[0] < n:
        raise ValueError("contact_flags: pos must be (N, >= 2) and wall_out, robot_out at least (N,)")
    lim_x = half_w - radius - tol
    lim_y = half_h - radius - tol
    d2min = (2.0 * radius + tol) ** 2
    for i in range(n):
        x = pos[i, 0]
        y = pos[i, 1]
        if x <= -lim_x or x >= lim_x or y <= -lim_y or y >= lim_y:
            wall_out[i] = True
    if cells is None:  # (pruned when numba compiles: a test on the argument's type)
        _robot_contacts_all_pairs(pos, d2min, robot_out)
        return
    if n <= _ALL_PAIRS_MAX:  # a handful of robots: all pairs, no cells to build
        _robot_contacts_all_pairs(pos, d2min, robot_out)
        return
    _, _, _, ncx, ncy, g = build_cells(pos, 2.0 * radius + tol, 2 * n + 16)
    s0 = 2 * n
    for i in range(n):
        x = pos[i, 0]
        y = pos[i, 1]
        a = g[i] % ncx
        for b in range(max(g[i] // ncx - 1, 0), min(g[i] // ncx + 2, ncy)):
            for q in range(g[s0 + b * ncx + max(a - 1, 0)], g[s0 + b * ncx + min(a + 2, ncx)]):
                j = g[n + q]
                if j <= i:
                    continue
                dx = x - pos[j, 0]
                dy = y - pos[j, 1]
                if dx * dx + dy * dy <= d2min:
                    robot_out[i] = True
                    robot_out[j] = True


@nb.njit(cache=True, inline="always")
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


#: numpy adds up to this many float64 values as one block (its pairwise summation's PW_BLOCKSIZE)
_SUM_BLOCK = 128


@nb.njit(cache=True, inline="always")
def numpy_block_sum(a, n):  # pragma: no cover
    """``a[:n].sum()`` for n <= 128, bit for bit as numpy adds a block (8 interleaved partial sums, combined
    pairwise, then the remainder in order). tests/env/test_speed_refactor_equivalence.py checks it against the
    installed numpy. (Longer arrays numpy halves recursively; callers use numpy for those.) ``0 <= n <= len(a)``
    (else ValueError).
    """
    if n < 0 or n > a.shape[0]:
        raise ValueError("numpy_block_sum: n must be in [0, len(a)]")
    if n < 8:
        res = 0.0
        for i in range(n):
            res += a[i]
        return res
    r0, r1, r2, r3, r4, r5, r6, r7 = a[0], a[1], a[2], a[3], a[4], a[5], a[6], a[7]
    i = 8
    end8 = n - (n % 8)
    while i < end8:
        r0 += a[i]
        r1 += a[i + 1]
        r2 += a[i + 2]
        r3 += a[i + 3]
        r4 += a[i + 4]
        r5 += a[i + 5]
        r6 += a[i + 6]
        r7 += a[i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[i]
        i += 1
    return res


@nb.njit(cache=True)
def _pre_step(rec, fparams, iparams, wheels, out, poses, start):  # pragma: no cover
    """The motor forces of this control step (``_motor_kernel``) and a copy of the poses it starts from."""
    _motor_kernel(rec, fparams, iparams, wheels, out)
    for i in range(poses.shape[0]):
        start[i, 0] = poses[i, 0]
        start[i, 1] = poses[i, 1]
        start[i, 2] = poses[i, 2]


@nb.njit(cache=True)
def _post_step(rec, iparams, poses, start, reference, radius, half_w, half_h, lims, contacts,
               distance, segs, cells=True):  # pragma: no cover
    """Everything after the substeps, in the order ArenaPhysics.step documents.

    Reads the poses from the batch records, sets the contact flags, undoes wall-contact translations
    (``reference``), measures the wall penetration, clamps, and adds each robot's travelled distance to
    ``distance``. ``lims`` = (lim_x, lim_y, clamp_x, clamp_y). Returns (penetration, clamped count, poses changed,
    ``distance.sum()`` (0.0 for more than ``_SUM_BLOCK`` robots: ``finish_step`` asks numpy then)). ``segs``: the
    interior walls (obstacles.obstacle_array; touching one is a wall contact), or None (none: numba compiles no
    wall code). ``cells``: as :func:`resolve_overlaps` takes it.
    """
    n = iparams[0]
    ang = iparams[1]
    pos = iparams[2]
    for i in range(n):
        poses[i, 0] = rec[i, pos]
        poses[i, 1] = rec[i, pos + 1]
        poses[i, 2] = rec[i, ang]
        contacts[0, i] = False
        contacts[1, i] = False
    contact_flags(poses, radius, half_w, half_h, _CONTACT_TOL, contacts[0], contacts[1], cells)
    if segs is not None and segs.shape[0] > 0:
        obstacle_contacts(poses, radius, segs, _CONTACT_TOL, contacts[0])
    fix = False
    if reference:
        any_wall = False
        for i in range(n):
            if contacts[0, i]:
                any_wall = True
        if any_wall:
            for i in range(n):
                if contacts[0, i]:
                    poses[i, 0] = start[i, 0]
                    poses[i, 1] = start[i, 1]
            resolve_overlaps(poses, radius, half_w, half_h, np.int64(10), cells)  # an int64, not a literal
            fix = True
    lim_x, lim_y, clamp_x, clamp_y = lims[0], lims[1], lims[2], lims[3]
    mx = abs(poses[0, 0])
    my = abs(poses[0, 1])
    for i in range(1, n):
        ax = abs(poses[i, 0])
        ay = abs(poses[i, 1])
        mx = max(mx, ax)
        my = max(my, ay)
    pen = mx - lim_x
    pen_y = my - lim_y
    if pen_y > pen:  # noqa: PLR1730 - exactly Python's max(pen, pen_y), also for 0.0 / -0.0
        pen = pen_y
    n_out = 0
    for i in range(n):
        if abs(poses[i, 0]) > clamp_x or abs(poses[i, 1]) > clamp_y:
            n_out += 1
    if n_out > 0:
        for i in range(n):
            for k in range(2):
                lim = lim_x if k == 0 else lim_y
                v = poses[i, k]
                if v < -lim:
                    poses[i, k] = -lim
                elif v > lim:
                    poses[i, k] = lim
        fix = True
    for i in range(n):
        distance[i] += math.hypot(poses[i, 0] - start[i, 0], poses[i, 1] - start[i, 1])
    return pen, n_out, fix, numpy_block_sum(distance, n) if n <= _SUM_BLOCK else 0.0


@nb.njit(cache=True)
def _step_kernel(wheels, addr, n_set, h, substeps, rec, fparams, iparams, set_rec, poses, start, reference,
                 radius, half_w, half_h, lims, contacts, distance, segs, cells=True):  # pragma: no cover
    """A whole control step in one compiled call: ``_pre_step``, the same pymunk C calls as
    ``_BatchCalls.set_and_step`` and ``_BatchCalls.get`` (through the addresses ``addr``), ``_post_step``
    (``cells``: as :func:`resolve_overlaps` takes it)."""
    _pre_step(rec, fparams, iparams, wheels, set_rec, poses, start)
    space, each_body, space_step = addr[0], addr[1], addr[2]
    for _ in range(substeps):
        _c_store_int(addr[5], 0)  # the set iterator walks the array from its start
        _c_each_body(each_body, space, addr[3], addr[4])
        _c_store_int(addr[5], n_set)
        _c_space_step(space_step, space, h)  # Chipmunk clears forces after every step: set them again
    _c_store_int(addr[8], 0)
    _c_each_body(each_body, space, addr[6], addr[7])
    return _post_step(rec, iparams, poses, start, reference, radius, half_w, half_h, lims, contacts, distance,
                      segs, cells)


@nb.njit(cache=True, inline="always")
def _push_pair(pos, i, j, radius, far2):  # pragma: no cover
    """Push robots i < j apart by half their overlap each if they overlap; return whether they were pushed."""
    dx = pos[j, 0] - pos[i, 0]
    dy = pos[j, 1] - pos[i, 1]
    d2 = dx * dx + dy * dy
    if d2 > far2:
        return False
    d = math.sqrt(d2)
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
        return True
    return False


@nb.njit(cache=True)
def _pass_piece(pos, radius, far2, reach, i0, after, cand, active, moved):  # pragma: no cover
    """Part of a ``resolve_overlaps`` pass on fresh cell lists: pairs (i0, j > after), then (i, j > i) for
    i > i0, until a push moves a robot too far from its cell. Returns (i, j) to resume from, or (-1, -1) at the
    end of the pass. (A separate function, so the cell arrays are never reassigned inside the pair loops: numba
    compiles those loops much tighter then.)

    Only pairs with an ``active`` robot (moved since the start of the previous pass) are tested: any other pair
    was apart after its visit in the previous pass (a push leaves a pair 2e-7 m apart) and has not moved since.
    A pushed robot becomes active and is flagged in ``moved``.
    """
    n = pos.shape[0]
    x0, y0, side, ncx, ncy, g = build_cells(pos, 2.0 * reach, 2 * n + 16)
    s0 = 2 * n
    margin = 0.5 * (side - reach) - 1e-9 * side
    check = side < math.inf  # an unbounded cell holds everything: no robot can leave it
    n_active = np.zeros(ncx * ncy, dtype=np.int64)  # active robots per cell
    for i in range(n):
        if active[i]:
            n_active[g[i]] += 1
    for i in range(i0, n):
        a = g[i] % ncx
        b_lo = max(g[i] // ncx - 1, 0)
        b_hi = min(g[i] // ncx + 2, ncy)
        if not active[i]:  # only pairs with an active partner: any near?
            near = 0
            for b in range(b_lo, b_hi):
                for c in range(b * ncx + max(a - 1, 0), b * ncx + min(a + 2, ncx)):
                    near += n_active[c]
            if near == 0:
                continue
        # partners: the 3 x 3 cells' robots with a higher id (or above ``after``), sorted by id
        lo = after if i == i0 else i
        m = 0
        for b in range(b_lo, b_hi):
            for q in range(g[s0 + b * ncx + max(a - 1, 0)], g[s0 + b * ncx + min(a + 2, ncx)]):
                if g[n + q] > lo:
                    cand[m] = g[n + q]
                    m += 1
        # Shell sort (Knuth's gaps; insertion sort for short lists): cheap for the usual handful, fine for a crowd
        gap = 1
        while gap < m // 3:
            gap = 3 * gap + 1
        while gap > 0:
            for k in range(gap, m):
                v = cand[k]
                q = k - gap
                while q >= 0 and cand[q] > v:
                    cand[q + gap] = cand[q]
                    q -= gap
                cand[q + gap] = v
            gap //= 3
        for k in range(m):
            j = cand[k]
            if not (active[i] or active[j]):
                continue
            if _push_pair(pos, i, j, radius, far2):
                moved[i] = True
                moved[j] = True
                if not active[i]:
                    active[i] = True
                    n_active[g[i]] += 1
                if not active[j]:
                    active[j] = True
                    n_active[g[j]] += 1
                if check:  # both still within ``margin`` of the cells they were binned in?
                    for r in (i, j):
                        ax = x0 + (g[r] % ncx) * side
                        ay = y0 + (g[r] // ncx) * side
                        if not (ax - margin <= pos[r, 0] <= ax + side + margin
                                and ay - margin <= pos[r, 1] <= ay + side + margin):
                            return i, j
    return -1, -1


@nb.njit(cache=True)
def resolve_overlaps(pos, radius, half_w, half_h, max_iter=1000, cells=True):  # pragma: no cover
    """Push overlapping discs apart (half the overlap each, in id order) and clamp them into the arena.

    Deterministic; used for the initial placement and by both physics. Returns the number of passes used.

    A pass visits every pair (i, j), i < j, in lexicographic order and pushes it apart if it overlaps at that
    moment, so a push changes what later pairs see. Only pairs within ``reach = 2r (1 + 1e-6)^(1/2)`` can
    overlap; they are found through cell lists (``_grid.build_cells``) of side at least ``2 reach``: while
    every robot lies within ``margin = (side - reach) / 2 - rounding`` of the cell it was binned in, two robots
    within ``reach`` of each other are in the same or adjacent cells. Robot i's partners are its cells' robots of
    higher id, in increasing id order; as soon as a push moves a robot past that margin, the cells are rebuilt and
    i's remaining partners listed again. After the first pass only pairs with a robot moved since the start of
    the previous pass (pushed or clamped) are tested (``_pass_piece``; up to ``_ALL_PAIRS_MAX`` robots, with the
    active robots as the bits of one integer). The pairs skipped are exactly pairs the
    all-pairs loop finds apart (no effect), so the result is bit-identical to it, in O(N) per pass at constant
    density and O(moved robots) for later passes. Up to ``_ALL_PAIRS_MAX`` robots it loops over all pairs
    directly (cheaper than building cells). ``cells`` None: all pairs whatever N (at most 64 robots: the active
    set is one 64-bit integer), and numba compiles no cell-list code (the step of an env of at most
    :data:`SMALL_MAX` robots). ``pos`` must be (N, >= 2) (else ValueError).
    """
    n = pos.shape[0]
    if pos.shape[1] < 2:
        raise ValueError("resolve_overlaps: pos must be (N, >= 2) (x, y in columns 0 and 1)")
    lo_x = -half_w + radius
    lo_y = -half_h + radius
    # pairs clearly apart (squared distance above (2r)^2 by a relative margin far above rounding) are skipped
    # without the square root; every other pair is tested exactly as written below
    far2 = 4.0 * radius * radius * (1.0 + 1e-6)
    reach = math.sqrt(far2)
    if cells is not None:  # (pruned when numba compiles, as is the _resolve_with_cells call)
        if n > _ALL_PAIRS_MAX:
            return _resolve_with_cells(pos, radius, lo_x, lo_y, far2, reach, max_iter)
    elif n > 64:
        raise ValueError("resolve_overlaps: cells None needs at most 64 robots (the active set is one integer)")
    # a handful of robots (n <= _ALL_PAIRS_MAX < 64): all pairs (one cell), no lists to build and nothing to
    # allocate; the active robots are the bits of ``act`` (first pass: all), and after the first pass only pairs
    # with an active robot are tested
    act = ~np.uint64(0)
    for it in range(max_iter):
        moved = False
        pushed = np.uint64(0)
        for i in range(n):
            bi = np.uint64(1) << np.uint64(i)
            j = i + 1
            while j < n:
                if not act & bi:  # i at rest: on to its next active partner
                    rest = act >> np.uint64(j)
                    if rest == 0:
                        break
                    j += np.int64(trailing_zeros(rest))
                if _push_pair(pos, i, j, radius, far2):
                    moved = True
                    bj = np.uint64(1) << np.uint64(j)
                    act |= bi | bj
                    pushed |= bi | bj
                j += 1
        act = pushed  # next pass: the robots pushed in this one, or clamped (below)
        for i in range(n):
            x = pos[i, 0]
            y = pos[i, 1]
            pos[i, 0] = min(max(x, lo_x), -lo_x)
            pos[i, 1] = min(max(y, lo_y), -lo_y)
            act |= np.uint64((pos[i, 0] != x) | (pos[i, 1] != y)) << np.uint64(i)
        if not moved:
            return it
    return max_iter


@nb.njit(cache=True)
def _resolve_with_cells(pos, radius, lo_x, lo_y, far2, reach, max_iter):  # pragma: no cover
    """:func:`resolve_overlaps` for more than ``_ALL_PAIRS_MAX`` robots: each pass in pieces on fresh cell lists
    (:func:`_pass_piece`), the active robots in arrays. Returns the number of passes used."""
    n = pos.shape[0]
    cand = np.empty(n, dtype=np.int64)
    active = np.ones(n, dtype=np.bool_)  # first pass: every pair
    moved_now = np.zeros(n, dtype=np.bool_)
    for it in range(max_iter):
        moved = False
        i0 = np.int64(0)  # not literals: one compiled _pass_piece
        after = np.int64(0)
        while i0 >= 0:  # a pass, in pieces: each piece ends where the cells must be rebuilt
            i0, after = _pass_piece(pos, radius, far2, reach, i0, after, cand, active, moved_now)
        for i in range(n):
            x = pos[i, 0]
            y = pos[i, 1]
            pos[i, 0] = min(max(x, lo_x), -lo_x)
            pos[i, 1] = min(max(y, lo_y), -lo_y)
            moved = moved or moved_now[i]  # pushed in this pass
            # next pass: the robots pushed or clamped in this one
            active[i] = moved_now[i] or pos[i, 0] != x or pos[i, 1] != y
            moved_now[i] = False
        if not moved:
            return it
    return max_iter


class ArenaViews:
    """The arrays a physics keeps its state in; by default its own, in the batched env views into the batch's
    buffers (``swarm_relay_env.vector``), so that the compiled step and the physics object share them.

    ``poses`` (N, 3), ``start`` (N, 3), ``contacts`` (2, N) bool, ``distance`` (N,), ``fs`` (2,): wall
    penetration so far and the summed distance, ``clamped`` (1,) int64; pymunk only: ``rec`` (records + 1,
    stride) and ``set_rec`` (records, set stride) (see :func:`pymunk_record_layout`).
    """

    def __init__(self, n: int, physics: str = "kinematic") -> None:
        self.poses = np.zeros((n, 3), dtype=np.float64)
        self.start = np.zeros((n, 3), dtype=np.float64)
        self.contacts = np.zeros((2, n), dtype=np.bool_)
        self.distance = np.zeros(n, dtype=np.float64)
        self.fs = np.zeros(2, dtype=np.float64)
        self.clamped = np.zeros(1, dtype=np.int64)
        if physics == "pymunk":
            nrec, stride, sstride = pymunk_record_layout(n)
            self.rec = np.zeros((nrec + 1, stride), dtype=np.float64)
            self.set_rec = np.zeros((nrec, sstride), dtype=np.float64)


def pymunk_record_layout(n: int) -> tuple[int, int, int]:
    """(records, read stride, set stride) of ``pymunk.batch`` for an arena of ``n`` robots: one record per body
    (the robots, then the static body) and the floats per record of the fields read and set."""
    return n + 1, pb.get_body_layout(_GET).float_stride, pb.get_body_layout(_SET_FORCE).float_stride


class _ArenaState:
    """What both physics keep for the env: poses, contacts flags, distance travelled, penetration and clamp
    counters, in the arrays of ``views`` (an :class:`ArenaViews`; new ones by default)."""

    def __init__(self, cfg: RelayConfig, poses: NDArray[np.float64], views: ArenaViews | None = None) -> None:
        self.cfg = cfg
        n = cfg.n_robots
        self.n = n
        self.radius = cfg.robot_radius_m
        self.half_w = cfg.arena_width_m / 2.0
        self.half_h = cfg.arena_height_m / 2.0
        if views is None:
            views = ArenaViews(n, "pymunk" if isinstance(self, ArenaPhysics) else "kinematic")
        self.views = views
        self.poses = views.poses
        self.poses[:] = np.asarray(poses, dtype=np.float64)
        self.contacts = views.contacts  # [wall, robot] contact during the last step
        self.contacts[:] = False
        self.wall_contact = self.contacts[0]
        self.robot_contact = self.contacts[1]
        #: distance travelled by each robot since this physics was created [m]
        self.distance = views.distance
        self.distance[:] = 0.0
        self._start = views.start
        self._start[:] = 0.0
        self._fs = views.fs
        self._fs[:] = 0.0
        self._clamped = views.clamped
        self._clamped[:] = 0
        #: the interior walls (obstacles.obstacle_array: read-only (M, 5))
        self._segs = obstacle_array(cfg)
        #: what the step kernels get for them: None without walls (numba compiles no wall code then)
        self._kernel_segs = self._segs if self._segs.shape[0] else None

    @property
    def clamped_total(self) -> int:
        """Robot-steps whose centre had to be clamped back into the arena (zero in all tests)."""
        return int(self._clamped[0])

    @property
    def max_wall_penetration(self) -> float:
        """The deepest a centre went beyond its limit [m] (0.0 when never)."""
        return float(self._fs[0])

    @property
    def distance_sum(self) -> float:
        """``float(distance.sum())`` after the last step."""
        return float(self._fs[1])

    def finish_step(self, pen: float, n_out: int, fix: bool, distance_sum: float) -> None:
        """Book-keeping after a step kernel: penetration and clamp counters and the summed distance (``fix``: the
        kernel changed poses after the physics step; see ArenaPhysics). ``fused.batch_step`` does the same in
        compiled code."""
        self._fs[1] = distance_sum if self.n <= _SUM_BLOCK else float(self.distance.sum())
        if pen > self._fs[0]:  # noqa: PLR1730 - exactly Python's max(a, b), signed zeros included
            self._fs[0] = pen
        if n_out:
            self._clamped[0] += n_out


class ArenaPhysics(_ArenaState):
    """A fresh pymunk ``Space`` with walls and N Thymio bodies; poses live in ``self.poses`` (N, 3)."""

    def __init__(self, cfg: RelayConfig, poses: NDArray[np.float64], views: ArenaViews | None = None) -> None:
        super().__init__(cfg, poses, views)
        n = self.n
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
        for x0, y0, x1, y1, ht in self._segs:  # interior walls: static segments like the arena's walls
            seg = pymunk.Segment(space.static_body, (float(x0), float(y0)), (float(x1), float(y1)), float(ht))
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
        self.n_records = self._check_order()
        # Both batch buffers are bound once to numpy arrays of ours, so no copy or view is made per substep.
        # The read array has one spare record so that pymunk never needs to grow (reallocate) it.
        if (self.n_records, self._stride, self._set_stride) != pymunk_record_layout(n):  # pragma: no cover
            raise RuntimeError("pymunk.batch's record layout differs from pymunk_record_layout")
        # The buffers are bound to the numpy arrays themselves, never to a memoryview of them: this physics is
        # freed by the cyclic GC (its address table refers back to it), and CPython 3.11's GC can clear a
        # memoryview that cffi still holds an export of, after which freeing the memoryview dereferences NULL (a
        # segfault). numpy arrays are not tracked by the GC, so they are never cleared early.
        self._rec = self.views.rec
        self._rec[:] = 0.0
        self._buf = pb.Buffer()
        self._buf.set_float_buf(self._rec.reshape(-1))
        self._set_rec = self.views.set_rec
        self._set_rec[:] = 0.0
        self._set_buf = pb.Buffer()
        self._set_buf.set_float_buf(self._set_rec.reshape(-1))
        self._fparams = _frozen([cfg.wheel_axle_m, mass, moment, self.h, cfg.dt_s], np.float64)
        self._calls = _BatchCalls(space, self._buf, self._set_buf)
        self._iparams = _frozen([n, self._ang_off, self._pos_off, self._vel_off, self._angvel_off,
                                 self._force_off, self._torque_off], np.int64)  # record offsets the kernel reads
        self._substeps = cfg.physics_substeps
        calls = self._calls
        self._n_set = int(self._set_buf._float_arr.num) if calls.kernel_ok else 0
        self._reference = cfg.wall_contact == "reference"
        lim_x = self.half_w - self.radius
        lim_y = self.half_h - self.radius
        # pymunk leaves contacts overlapping by about collision_slop; only clearly deeper penetration is clamped
        self._lims = _frozen([lim_x, lim_y, lim_x + _CLAMP_TOL, lim_y + _CLAMP_TOL], np.float64)
        #: the arguments of ``_step_kernel`` after the wheel speeds and the addresses (None: pymunk internals
        #: differ, no kernel)
        self.kernel_args: tuple | None = None
        #: the addresses ``_step_kernel`` calls through (None: no kernel)
        self._table: PymunkAddressTable | None = None
        if calls.kernel_ok:
            self.kernel_args = (
                self._n_set, self.h, self._substeps, self._rec, self._fparams,
                self._iparams, self._set_rec, self.poses, self._start, self._reference, self.radius, self.half_w,
                self.half_h, self._lims, self.contacts, self.distance, self._kernel_segs,
            )
            self._table = PymunkAddressTable([self])
        self._read()
    def _check_order(self) -> int:
        buf = pb.Buffer()
        pb.get_space_bodies(self.space, pb.BodyFields.BODY_ID, buf)
        ids = np.frombuffer(buf.int_buf(), dtype=np.uintp).tolist()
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
        buf.set_float_buf(rec.reshape(-1))  # the array, not a memoryview (see __init__)
        pb.set_space_bodies(self.space, _SET_POS, buf)
        for b in self.bodies:  # positions changed by hand: let pymunk refresh its spatial index
            self.space.reindex_shapes_for_body(b)

    def step(self, wheel_mps: NDArray[np.float64]) -> None:
        """Advance one control step with wheel speeds (N, 2) in m/s (left, right), already limited.

        In order: motor forces from the headings at the start of the step; ``physics_substeps`` pymunk steps;
        poses read back; contact flags; with ``wall_contact='reference'`` the translation of robots touching a
        wall undone and overlaps pushed apart; wall penetration recorded; centres clamped into the arena;
        travelled distance added to ``distance`` (per robot, since creation). All of it is one compiled call,
        ``_step_kernel``, which makes pymunk's C calls itself (``_pre_step``, substeps, ``_post_step`` from Python
        if pymunk's internals are not as expected).
        """
        wheels = _checked_wheels(wheel_mps, self.n)
        if self.kernel_args is not None:
            addr = PymunkAddressTable.check(self._table, (self,))[0]
            self._check_kernel_args()
            self.finish_step(*_step_kernel(wheels, addr, *self.kernel_args))
        else:  # pymunk internals other than _step_kernel expects (and the equivalence test)
            calls = self._calls
            _pre_step(self._rec, self._fparams, self._iparams, wheels, self._set_rec, self.poses, self._start)
            calls.set_and_step(self.h, self._substeps)
            calls.get()
            self.finish_step(*_post_step(self._rec, self._iparams, self.poses, self._start, self._reference,
                                         self.radius, self.half_w, self.half_h, self._lims, self.contacts,
                                         self.distance, self._kernel_segs))

    def _check_kernel_args(self) -> None:
        """``kernel_args`` are still the ones built at construction (the kernel indexes those arrays with the
        sizes pymunk's records were laid out for)."""
        ka = self.kernel_args
        ok = (type(ka) is tuple and len(ka) == 17 and ka[16] is self._kernel_segs and ka[0] == self._n_set and ka[3] is self._rec
              and ka[4] is self._fparams and ka[5] is self._iparams and ka[6] is self._set_rec
              and ka[13] is self._lims and _state_arrays_ok(self, ka[7], ka[8], ka[14], ka[15]))
        nrec, stride, sstride = pymunk_record_layout(self.n)
        ok = ok and self._rec.shape == (nrec + 1, stride) and self._set_rec.shape == (nrec, sstride) and (
            self._n_set == nrec * sstride)
        if not ok:
            raise RuntimeError("ArenaPhysics.kernel_args were replaced: set it to None (the Python path) or build "
                               "a new physics")

    def finish_step(self, pen: float, n_out: int, fix: bool, distance_sum: float) -> None:
        """The counters (``_ArenaState.finish_step``), and the corrected poses pushed back into pymunk when
        ``_step_kernel`` / ``_post_step`` changed them."""
        super().finish_step(pen, n_out, fix, distance_sum)
        if fix:
            self._write_poses(self.poses)


def _frozen(values: list[float] | list[int], dtype: type) -> NDArray[Any]:
    """A 1-d array in an immutable ``bytes`` (numpy refuses to make it writeable)."""
    return np.frombuffer(np.array(values, dtype=dtype).tobytes(), dtype=dtype)


def _state_arrays_ok(phys: _ArenaState, poses: object, start: object, contacts: object, distance: object) -> bool:
    """The state arrays a step kernel gets are the physics' own, with the shapes it was built with."""
    n = phys.n
    return (poses is phys.poses and start is phys._start and contacts is phys.contacts
            and distance is phys.distance and phys.poses.shape == (n, 3) and phys._start.shape == (n, 3)
            and phys.contacts.shape == (2, n) and phys.distance.shape == (n,))


def _checked_wheels(wheel_mps: object, n: int) -> NDArray[np.float64]:
    """Wheel speeds as a C-contiguous (n, 2) float64 array, or ``ValueError`` (the kernels index it by robot)."""
    wheels = np.ascontiguousarray(wheel_mps, dtype=np.float64)
    if wheels.shape != (n, 2):
        raise ValueError(f"wheel speeds must have shape ({n}, 2) (left, right per robot), got {wheels.shape}")
    return wheels


#: Push-apart passes per control step of ``physics='kinematic'`` (each pass: every overlapping pair, in id order).
KINEMATIC_PASSES = 10


@nb.njit(cache=True)
def _kinematic_kernel(wheels, dt, axle, radius, half_w, half_h, reference, max_passes, poses, start, contacts,
                      distance, segs, cells=True):  # pragma: no cover
    """One control step of ``physics='kinematic'``; returns what ``_post_step`` returns.

    In order: every robot moves along the arc its wheel speeds drive for ``dt`` (exact for constant speeds: the
    chord ``v dt sinc(w dt / 2)`` along the mid-step heading, then the heading turns by ``w dt``); a robot whose
    new centre lies within ``_CONTACT_TOL`` of a wall (or beyond) is in wall contact: ``reference`` (a
    :data:`WALL_CODES` value) 1 undoes its translation (rotation kept), 2 undoes it only where the robot would
    overlap the wall (its centre beyond the boundary), else it is clamped onto the boundary (it slides along it);
    overlapping robots are pushed apart by half the overlap each (``resolve_overlaps``: up to ``max_passes``
    passes in id order, clamped into the arena after each pass); contact flags on the final poses (OR the wall
    contacts of the move); travelled distance added to ``distance``. Interior walls ``segs``
    (obstacles.obstacle_array; empty or None: nothing of this is done, None: not even compiled): after the moves, with ``reference`` 1 / 2 the
    translation of a robot that touches / would overlap one is undone, then every robot still overlapping one is
    pushed out along its normal, and again after the robots are pushed apart; touching one is a wall contact.
    ``cells``: as :func:`resolve_overlaps` takes it.
    """
    n = poses.shape[0]
    lim_x = half_w - radius
    lim_y = half_h - radius
    band_x = lim_x - _CONTACT_TOL
    band_y = lim_y - _CONTACT_TOL
    for i in range(n):
        x0 = poses[i, 0]
        y0 = poses[i, 1]
        th = poses[i, 2]
        start[i, 0] = x0
        start[i, 1] = y0
        start[i, 2] = th
        contacts[0, i] = False
        contacts[1, i] = False
        vl = wheels[i, 0]
        vr = wheels[i, 1]
        v = 0.5 * (vl + vr)
        w = (vr - vl) / axle
        half = 0.5 * w * dt
        chord = v * dt
        if abs(half) > 1e-12:
            chord *= math.sin(half) / half
        a = th + half
        x = x0 + chord * math.cos(a)
        y = y0 + chord * math.sin(a)
        poses[i, 2] = th + w * dt
        if x <= -band_x or x >= band_x or y <= -band_y or y >= band_y:
            contacts[0, i] = True
            # WALL_CODES: 1 undoes the translation on wall contact, 2 only when the robot would overlap the wall
            if reference == 1 or (reference == 2 and (x < -lim_x or x > lim_x or y < -lim_y or y > lim_y)):
                x = x0
                y = y0
        poses[i, 0] = min(max(x, -lim_x), lim_x)
        poses[i, 1] = min(max(y, -lim_y), lim_y)
    if segs is not None and segs.shape[0] > 0:
        if reference != 0:
            undo_obstacle_moves(poses, start, radius, segs, _CONTACT_TOL if reference == 1 else 0.0,
                                contacts[0])
        push_out_of_obstacles(poses, radius, segs, half_w, half_h)
    resolve_overlaps(poses, radius, half_w, half_h, max_passes, cells)
    if segs is not None and segs.shape[0] > 0:
        push_out_of_obstacles(poses, radius, segs, half_w, half_h)
        obstacle_contacts(poses, radius, segs, _CONTACT_TOL, contacts[0])
    contact_flags(poses, radius, half_w, half_h, _CONTACT_TOL, contacts[0], contacts[1], cells)
    pen = -math.inf
    for i in range(n):
        pen = max(pen, abs(poses[i, 0]) - lim_x, abs(poses[i, 1]) - lim_y)
        distance[i] += math.hypot(poses[i, 0] - start[i, 0], poses[i, 1] - start[i, 1])
    return pen, 0, False, numpy_block_sum(distance, n) if n <= _SUM_BLOCK else 0.0


class KinematicPhysics(_ArenaState):
    """``physics='kinematic'``: the arena without pymunk, one compiled call per control step (``_kinematic_kernel``).

    The reference's kind of model (docs/task.md §1): robots have no mass or momentum, a robot moves exactly as
    its wheels drive it unless a wall or another robot is in the way, overlapping robots are pushed apart by
    half the overlap each, walls per ``wall_contact``. It exposes what the env reads from
    :class:`ArenaPhysics` (poses, contacts, distance, counters, ``kernel_args``). Centres never leave
    [-W/2 + r, W/2 - r] x [-H/2 + r, H/2 - r] (the clamp is part of the model, so ``clamped_total`` stays 0);
    robots can overlap only where more than ``KINEMATIC_PASSES`` passes would be needed to separate a crowd,
    by a fraction of a millimetre.
    """

    def __init__(self, cfg: RelayConfig, poses: NDArray[np.float64], views: ArenaViews | None = None) -> None:
        super().__init__(cfg, poses, views)
        #: the arguments of ``_kinematic_kernel`` after the wheel speeds
        self.kernel_args = (float(cfg.dt_s), float(cfg.wheel_axle_m), self.radius, self.half_w, self.half_h,
                            WALL_CODES[cfg.wall_contact], KINEMATIC_PASSES, self.poses, self._start,
                            self.contacts, self.distance, self._kernel_segs)

    def step(self, wheel_mps: NDArray[np.float64]) -> None:
        """Advance one control step with wheel speeds (N, 2) in m/s (left, right), already limited."""
        wheels = _checked_wheels(wheel_mps, self.n)
        ka = self.kernel_args
        if not (type(ka) is tuple and len(ka) == 12 and _state_arrays_ok(self, ka[7], ka[8], ka[9], ka[10])
                and ka[11] is self._kernel_segs):
            raise RuntimeError("KinematicPhysics.kernel_args were replaced: build a new physics")
        self.finish_step(*_kinematic_kernel(wheels, *ka))


depend_on((contact_flags, _push_pair, _pass_piece, resolve_overlaps, _resolve_with_cells, _post_step,
           _step_kernel, _kinematic_kernel), (_grid, _obstacles))


def make_physics(cfg: RelayConfig, poses: NDArray[np.float64], views: ArenaViews | None = None
                 ) -> ArenaPhysics | KinematicPhysics:
    """The physics ``cfg.physics`` names, starting from ``poses`` (N, 3), its state in ``views`` (its own
    arrays by default)."""
    if cfg.physics == "kinematic":
        return KinematicPhysics(cfg, poses, views)
    return ArenaPhysics(cfg, poses, views)


compile_on_fresh_stack(globals())
