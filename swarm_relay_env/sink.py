"""A moving Sink (``RelayConfig.sink_motion``).

* ``"fixed"`` (default, the paper's): the Sink stays at the corner (+W/2, +H/2).
* ``"path"``: the Sink moves along the polyline ``sink_path`` (its first waypoint is where it starts) at
  ``sink_speed_mps``. Its position after step t is the point at arc length ``s = sink_speed_mps * dt_s * t``
  (computed from t, so it does not drift): with ``sink_path_mode="loop"`` along the closed path (the last waypoint
  joined back to the first), ``s`` taken modulo the closed length; with ``"ping-pong"`` along the open path and
  back, ``s`` modulo twice its length (at the far end it turns round).
* ``"random-waypoint"``: the Sink starts at its corner and walks straight at ``sink_speed_mps`` to a waypoint
  drawn uniformly in the arena ([-W/2, W/2] x [-H/2, H/2]); a step that would pass the waypoint ends on it (the
  rest of that step's distance is not carried over) and the next waypoint is drawn. No pauses. The draws come
  from the arena's own Sink generator (spawned from the episode's seed sequence, only for this mode).

The Sink is moved before each step's sensing (its position is per-arena state in the compiled step's buffer, so
copies and pickles carry it); its radio is as before (``comm_range_m``, or ``sink_range_m``, or the log-distance
radio model).
``Snapshot.sink_xy`` holds it, so pictures draw it where it is. What stays tied to the start corner: the reward
potential's span (``home_sink_distance_m - comm_range_m``), ``min_relays`` (k* of the maintenance metrics) and
whether Home and Sink are linked directly in the maintenance metrics' chain graph.
"""

from __future__ import annotations

import bisect
import itertools
import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["SinkMover", "path_position"]


class _Path:
    """A polyline's points and cumulative lengths (closed for 'loop'), for :func:`path_position`."""

    def __init__(self, points: NDArray[np.float64], mode: str) -> None:
        pts = [(float(x), float(y)) for x, y in np.asarray(points, dtype=np.float64)]
        if mode == "loop":
            pts.append(pts[0])
        self.pts = pts
        self.seg = [math.hypot(b[0] - a[0], b[1] - a[1]) for a, b in itertools.pairwise(pts)]
        self.cum = [0.0]
        for d in self.seg:
            self.cum.append(self.cum[-1] + d)
        self.mode = mode

    def at(self, s: float) -> tuple[float, float]:
        total = self.cum[-1]
        if self.mode == "loop":
            u = math.fmod(s, total)
        else:
            u = math.fmod(s, 2.0 * total)
            if u > total:
                u = 2.0 * total - u
        k = min(bisect.bisect_right(self.cum, u) - 1, len(self.seg) - 1)
        while self.seg[k] == 0.0 and k > 0:  # a repeated waypoint: the segment before it
            k -= 1
        f = (u - self.cum[k]) / self.seg[k] if self.seg[k] > 0.0 else 0.0
        f = min(max(f, 0.0), 1.0)
        (x0, y0), (x1, y1) = self.pts[k], self.pts[k + 1]
        return x0 + f * (x1 - x0), y0 + f * (y1 - y0)


def path_position(points: NDArray[np.float64], s: float, mode: str) -> tuple[float, float]:
    """The point at arc length ``s`` >= 0 along ``points`` (K, 2): ``mode`` 'loop' (closed path, repeating) or
    'ping-pong' (the open path forth and back, repeating)."""
    return _Path(points, mode).at(s)


class SinkMover:
    """The Python side of a moving Sink: where each arena's Sink is before each step, written into the compiled
    step's buffer ``sink`` (B, 4): x, y, and (random waypoint) the current waypoint."""

    def __init__(self, cfg: Any) -> None:
        self.mode = cfg.sink_motion
        self.path = None if cfg.sink_path is None else _Path(np.array(cfg.sink_path), cfg.sink_path_mode)
        self.step_m = float(cfg.sink_speed_mps) * float(cfg.dt_s)
        self.hw, self.hh = cfg.arena_width_m / 2.0, cfg.arena_height_m / 2.0
        self.start = cfg.sink_xy if self.path is None else self.path.pts[0]

    def _waypoint(self, rng: np.random.Generator) -> tuple[float, float]:
        u = rng.random(2)
        return (u[0] * 2.0 - 1.0) * self.hw, (u[1] * 2.0 - 1.0) * self.hh

    def reset(self, b: int, rng: np.random.Generator | None, sink: NDArray[np.float64]) -> None:
        """Arena b's Sink at its start (and, random waypoint, its first waypoint drawn)."""
        sink[b, 0], sink[b, 1] = self.start
        if self.mode == "random-waypoint":
            sink[b, 2], sink[b, 3] = self._waypoint(rng)

    def step(self, b: int, step: int, rng: np.random.Generator | None, sink: NDArray[np.float64]) -> None:
        """Arena b's Sink where it is after step ``step`` (its coming step)."""
        if self.mode == "path":
            sink[b, :2] = self.path.at(self.step_m * step)
            return
        x, y, tx, ty = sink[b]
        dx, dy = tx - x, ty - y
        d = math.hypot(dx, dy)
        if d <= self.step_m:
            sink[b, 0], sink[b, 1] = tx, ty
            sink[b, 2], sink[b, 3] = self._waypoint(rng)
        else:
            sink[b, 0], sink[b, 1] = x + dx / d * self.step_m, y + dy / d * self.step_m
