"""Argument tables: a compiled kernel's many fixed arrays passed as four arrays instead of forty arguments.

Calling a numba function costs about 70 ns per argument (type check and unboxing). The fused step of the env takes
about 45 arguments, almost all of them buffers that stay the same for a whole episode, so that overhead was a
sixth of a step. An :class:`ArgTable` records each buffer's address and shape once (and keeps the buffer alive);
a kernel rebuilds the arrays from it with ``numba.carray``, which costs nothing at run time. Scalars go into one
int64 and one float64 array (bools as 0/1).

Every value is checked against its declared kind when the table is built (dtype, dimensions, C order), so a kernel
can never read a buffer as something it is not. The buffers must not be reallocated while the table is in use:
the env builds its tables at reset, from arrays that live as long as the episode.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numba as nb
import numpy as np
from numba.core import types as nbt
from numba.extending import intrinsic
from numpy.typing import NDArray

__all__ = ["KINDS", "ArgTable"]

#: kind -> (dtype, ndim) for arrays; "f", "i", "b" are float, int and bool scalars
KINDS: dict[str, tuple[Any, int]] = {
    "f8_1": (np.float64, 1), "f8_2": (np.float64, 2), "f8_3": (np.float64, 3),
    "i8_1": (np.int64, 1), "i8_2": (np.int64, 2), "i8_3": (np.int64, 3),
    "b_1": (np.bool_, 1), "b_2": (np.bool_, 2), "u8_1": (np.uint64, 1),
}


class ArgTable:
    """Addresses and shapes of ``values``' arrays (``kinds`` says what each value must be), and their scalars.

    ``args``: ``(addr, shapes, ints, floats)``, the four arrays a table kernel takes; array k (in order among
    the arrays) has address ``addr[k]`` and shape ``shapes[k, :ndim]``; scalar j among the ints/bools is
    ``ints[j]``, among the floats ``floats[j]``.
    """

    def __init__(self, values: Sequence[Any], kinds: Sequence[str]) -> None:
        if len(values) != len(kinds):
            raise ValueError(f"{len(values)} values for {len(kinds)} kinds")
        arrays: list[NDArray[Any]] = []
        ints: list[int] = []
        floats: list[float] = []
        for pos, (v, kind) in enumerate(zip(values, kinds)):
            if kind == "f":
                if isinstance(v, (bool, np.bool_)) or not isinstance(v, (float, int, np.floating, np.integer)):
                    raise TypeError(f"value {pos} must be a float, got {type(v).__name__}")
                floats.append(float(v))
            elif kind in ("i", "b"):
                ok = isinstance(v, (bool, np.bool_)) if kind == "b" else (
                    isinstance(v, (int, np.integer)) and not isinstance(v, (bool, np.bool_)))
                if not ok:
                    raise TypeError(f"value {pos} must be {'a bool' if kind == 'b' else 'an int'}, got {v!r}")
                ints.append(int(v))
            else:
                dtype, ndim = KINDS[kind]
                if not (isinstance(v, np.ndarray) and v.dtype == dtype and v.ndim == ndim
                        and v.flags.c_contiguous and v.flags.writeable):
                    raise TypeError(f"value {pos} must be a writeable C-contiguous {np.dtype(dtype)} array with "
                                    f"{ndim} dimensions, got {type(v).__name__} "
                                    f"{getattr(v, 'dtype', '')} {getattr(v, 'shape', '')}")
                arrays.append(v)
        self._values = tuple(values)
        self._kinds = tuple(kinds)
        #: the arrays themselves: the table keeps them alive
        self.arrays = arrays
        addr = np.array([a.ctypes.data for a in arrays], dtype=np.uint64)
        shapes = np.zeros((len(arrays), 3), dtype=np.int64)
        for k, a in enumerate(arrays):
            shapes[k, : a.ndim] = a.shape
        self.args = (addr, shapes, np.array(ints, dtype=np.int64), np.array(floats, dtype=np.float64))

    def __reduce__(self) -> tuple[Any, tuple[Any, ...]]:
        """Copies and pickles are rebuilt from the (copied) values, so their addresses are the copies' own."""
        return ArgTable, (self._values, self._kinds)


def _pointer_cast(dtype: Any) -> Any:
    """An intrinsic ``(uint64 address) -> CPointer(dtype)``."""

    def cast(typingctx, address):  # pragma: no cover - compiled
        if address != nbt.uint64:
            return None

        def codegen(context, builder, signature, args):
            return builder.inttoptr(args[0], context.get_value_type(nbt.CPointer(dtype)))

        return nbt.CPointer(dtype)(nbt.uint64), codegen

    return cast


# module-level intrinsics (numba caches kernels that use them)
_p_f8 = intrinsic(_pointer_cast(nbt.float64))
_p_i8 = intrinsic(_pointer_cast(nbt.int64))
_p_b = intrinsic(_pointer_cast(nbt.boolean))
_p_u8 = intrinsic(_pointer_cast(nbt.uint64))


@nb.njit(cache=True)
def f8_1(addr, shp, k):  # pragma: no cover - compiled
    return nb.carray(_p_f8(addr[k]), (shp[k, 0],))


@nb.njit(cache=True)
def f8_2(addr, shp, k):  # pragma: no cover - compiled
    return nb.carray(_p_f8(addr[k]), (shp[k, 0], shp[k, 1]))


@nb.njit(cache=True)
def f8_3(addr, shp, k):  # pragma: no cover - compiled
    return nb.carray(_p_f8(addr[k]), (shp[k, 0], shp[k, 1], shp[k, 2]))


@nb.njit(cache=True)
def i8_1(addr, shp, k):  # pragma: no cover - compiled
    return nb.carray(_p_i8(addr[k]), (shp[k, 0],))


@nb.njit(cache=True)
def i8_2(addr, shp, k):  # pragma: no cover - compiled
    return nb.carray(_p_i8(addr[k]), (shp[k, 0], shp[k, 1]))


@nb.njit(cache=True)
def i8_3(addr, shp, k):  # pragma: no cover - compiled
    return nb.carray(_p_i8(addr[k]), (shp[k, 0], shp[k, 1], shp[k, 2]))


@nb.njit(cache=True)
def b_1(addr, shp, k):  # pragma: no cover - compiled
    return nb.carray(_p_b(addr[k]), (shp[k, 0],))


@nb.njit(cache=True)
def b_2(addr, shp, k):  # pragma: no cover - compiled
    return nb.carray(_p_b(addr[k]), (shp[k, 0], shp[k, 1]))


@nb.njit(cache=True)
def u8_1(addr, shp, k):  # pragma: no cover - compiled
    return nb.carray(_p_u8(addr[k]), (shp[k, 0],))
