"""Observation layout: a named, frozen description of every observation column.

Mode ``"ir"`` holds the 7 IR readings (what odNEAT sees). Mode ``"ir+comm"`` (default) appends what a robot knows
from its radio. Every column lies in [0, 1]:

===  ======================  =====================================================================================
idx  name                    meaning
===  ======================  =====================================================================================
0-4  ir_front_*              front IR sensors at 37, 17, 0, -17, -37 degrees (0 = nothing within 0.18 m, 1 = touch)
5-6  ir_back_left/right      rear IR sensors (mounted at 159 / 201 degrees, both looking straight back)
7    in_home_range           1 if Home is within communication range
8    in_sink_range           1 if Sink is within communication range
9    has_home_route          1 if the robot holds a home route
10   has_sink_route          1 if the robot holds a sink route
11   home_hops               hop count of the home route / N (1.0 when there is no route)
12   sink_hops               hop count of the sink route / N (1.0 when there is no route)
13   neighbours              number of robots in communication range / (N - 1) (0 when N = 1)
14   on_longest_home_route   1 if the robot is on the longest home route
15   in_optimal_range        1 if no neighbour on the longest home route is within 0.7 m
16   full_connection         1 if the robot holds both a home and a sink route (it relays Home to Sink)
===  ======================  =====================================================================================
"""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np
from numpy.typing import NDArray

from .numba_cache import compile_on_fresh_stack

__all__ = ["COMM_NAMES", "IR_NAMES", "ObsLayout", "fill_comm_features", "fill_comm_features_degrees",
           "layout_for"]

IR_NAMES = ("ir_front_left", "ir_front_left_centre", "ir_front_centre", "ir_front_right_centre",
            "ir_front_right", "ir_back_left", "ir_back_right")
COMM_NAMES = ("in_home_range", "in_sink_range", "has_home_route", "has_sink_route", "home_hops", "sink_hops",
              "neighbours", "on_longest_home_route", "in_optimal_range", "full_connection")


@dataclass(frozen=True)
class ObsLayout:
    """Column names and slices of one observation mode; ``index(name)`` gives a column."""

    mode: str
    names: tuple[str, ...]

    @property
    def size(self) -> int:
        return len(self.names)

    @property
    def ir(self) -> slice:
        return slice(0, len(IR_NAMES))

    @property
    def comm(self) -> slice:
        return slice(len(IR_NAMES), self.size)

    def index(self, name: str) -> int:
        try:
            return self.names.index(name)
        except ValueError:
            raise KeyError(f"observation column {name!r} is not in mode {self.mode!r}: columns are {self.names}") from None

    @property
    def low(self) -> NDArray[np.float32]:
        return np.zeros(self.size, dtype=np.float32)

    @property
    def high(self) -> NDArray[np.float32]:
        return np.ones(self.size, dtype=np.float32)


def layout_for(mode: str) -> ObsLayout:
    if mode == "ir":
        return ObsLayout("ir", IR_NAMES)
    if mode == "ir+comm":
        return ObsLayout("ir+comm", IR_NAMES + COMM_NAMES)
    raise ValueError(f"observation_mode={mode!r} is unknown: allowed values are 'ir', 'ir+comm'")


@nb.njit(cache=True)
def fill_comm_features(out, col0, in_range, length, adj, on_longest, in_optimal):  # pragma: no cover
    """Write the 10 radio columns (starting at ``col0``) of every robot into ``out``. ``adj`` must be at least
    (N, N) for N = ``length.shape[1]``; the other arrays as :func:`fill_comm_features_degrees` checks (else
    ValueError)."""
    n = length.shape[1]
    if adj.shape[0] < n or adj.shape[1] < n:
        raise ValueError("fill_comm_features: adj must be at least (N, N), N = length.shape[1]")
    degree = np.zeros(n, dtype=np.int64)
    for i in range(n):
        for j in range(n):
            if adj[i, j]:
                degree[i] += 1
    fill_comm_features_degrees(out, col0, in_range, length, degree, on_longest, in_optimal)


@nb.njit(cache=True)
def fill_comm_features_degrees(out, col0, in_range, length, degree, on_longest, in_optimal):  # pragma: no cover
    """:func:`fill_comm_features` with every robot's number of neighbours given (``degree``), as the step has
    them from its neighbour lists (counting them in the dense ``adj`` reads N^2 entries).

    Checked (else ValueError, nothing written), with N = ``length.shape[1]``: ``length``, ``in_range`` and
    ``on_longest`` have 2 rows (home, sink) of at least N, ``degree`` and ``in_optimal`` at least N entries, ``out``
    at least N rows and ``0 <= col0`` with ``col0 + 10 <= out.shape[1]``."""
    n = length.shape[1]
    if length.shape[0] < 2 or in_range.shape[0] < 2 or in_range.shape[1] < n or on_longest.shape[0] < 2 \
            or on_longest.shape[1] < n or degree.shape[0] < n or in_optimal.shape[0] < n:
        raise ValueError("fill_comm_features_degrees: length, in_range, on_longest must be at least (2, N), "
                         "degree and in_optimal at least (N,), N = length.shape[1]")
    if out.shape[0] < n or col0 < 0 or col0 + 10 > out.shape[1]:
        raise ValueError("fill_comm_features_degrees: out must have at least N rows and columns col0 .. col0 + 9 "
                         "(0 <= col0 <= out.shape[1] - 10)")
    for i in range(n):
        cnt = degree[i]
        hh = length[0, i]
        sh = length[1, i]
        out[i, col0 + 0] = 1.0 if in_range[0, i] else 0.0
        out[i, col0 + 1] = 1.0 if in_range[1, i] else 0.0
        out[i, col0 + 2] = 1.0 if hh >= 0 else 0.0
        out[i, col0 + 3] = 1.0 if sh >= 0 else 0.0
        out[i, col0 + 4] = (hh + 1.0) / n if hh >= 0 else 1.0
        out[i, col0 + 5] = (sh + 1.0) / n if sh >= 0 else 1.0
        out[i, col0 + 6] = cnt / (n - 1.0) if n > 1 else 0.0
        out[i, col0 + 7] = 1.0 if on_longest[0, i] else 0.0
        out[i, col0 + 8] = 1.0 if in_optimal[i] else 0.0
        out[i, col0 + 9] = 1.0 if (hh >= 0 and sh >= 0) else 0.0


compile_on_fresh_stack(globals())
