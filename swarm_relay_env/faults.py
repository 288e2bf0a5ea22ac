"""Faults: robots, radios and wheels that fail during an episode (``RelayConfig.fault_*``).

Kinds (``fault_kind``):

* ``"robot"``: the robot stops (both wheels commanded to 0 from then on; it can still be pushed) and its radio goes
  silent (it neither hears nor is heard: no links, no station range, no broadcast deliveries either way);
* ``"radio"``: only the radio goes silent; the robot keeps driving as its controller says;
* ``"wheel"``: one wheel (left or right, drawn) is stuck at 0; the other still follows the controller.

When (exactly one of):

* ``fault_count`` robots, the k-th (k = 0, 1, ...) failing at step ``fault_at_step + k * fault_interval_steps``;
* ``fault_count`` robots, the k-th failing at step ``first_connection_step + fault_after_connection_steps + k *
  fault_interval_steps`` (nothing fails in an episode that never connects);
* ``fault_hazard``: at every step each healthy robot fails with this probability.

Which (``fault_targets``): ``"any"`` healthy robot, or ``"chain"``: a healthy robot on a shortest Home-Sink path of
the radio graph of the step before (when Home and Sink are not connected: one in Home's component; when that is
empty, any healthy robot). With ``fault_hazard`` and ``"chain"`` only the chain's robots are exposed.

Every choice is drawn from the arena's own fault generator (spawned from the episode's seed sequence, so one seed
reproduces the faults exactly; never global state). A failure chosen for step t acts from step t's physics on;
controllers are told nothing: a failed robot's neighbours simply stop hearing it (its observations and actions
stay in the arrays, its actions are ignored as a dead robot's would be). ``env.faults`` (global view, for
analysis) holds each robot's fault code (:data:`FAULT_NAMES`).

The compiled step applies the codes (:func:`apply_wheel_faults`, :func:`silenced_poses`): a silent robot's centre
is given to the radio network as NaN, which no range test accepts, so the network kernels are unchanged.
"""

from __future__ import annotations

from typing import Any

import numba as nb
import numpy as np
from numpy.typing import NDArray

from .numba_cache import compile_on_fresh_stack

__all__ = ["FAULT_NAMES", "FaultInjector", "apply_wheel_faults", "has_silent", "silenced_poses"]

FAULT_NONE, FAULT_ROBOT, FAULT_RADIO, FAULT_WHEEL_LEFT, FAULT_WHEEL_RIGHT = range(5)
#: fault code -> name
FAULT_NAMES = ("none", "robot", "radio", "wheel-left", "wheel-right")
_KIND_CODE = {"robot": FAULT_ROBOT, "radio": FAULT_RADIO, "wheel": FAULT_WHEEL_LEFT}


@nb.njit(cache=True)
def apply_wheel_faults(codes, wheels):  # pragma: no cover
    """Wheel speeds of failed robots: both 0 for a failed robot, the stuck one 0 for a stuck wheel (the first
    min(len(codes), len(wheels)) robots). ``wheels`` must have 2 columns or more (else ValueError)."""
    if wheels.shape[1] < 2:
        raise ValueError("apply_wheel_faults: wheels must be (N, >= 2) (left, right)")
    n = min(codes.shape[0], wheels.shape[0])
    for i in range(n):
        c = codes[i]
        if c == FAULT_ROBOT:
            wheels[i, 0] = 0.0
            wheels[i, 1] = 0.0
        elif c == FAULT_WHEEL_LEFT:
            wheels[i, 0] = 0.0
        elif c == FAULT_WHEEL_RIGHT:
            wheels[i, 1] = 0.0


@nb.njit(cache=True)
def has_silent(codes):  # pragma: no cover
    """Whether any robot's radio is silent (a failed robot or radio)."""
    for i in range(codes.shape[0]):
        if codes[i] == FAULT_ROBOT or codes[i] == FAULT_RADIO:
            return True
    return False


@nb.njit(cache=True)
def silenced_poses(poses, codes):  # pragma: no cover
    """A copy of ``poses`` in which silent robots sit at NaN (the radio network links nothing to them): the first
    min(len(codes), len(poses)) robots. ``poses`` must have 2 columns or more (else ValueError)."""
    if poses.shape[1] < 2:
        raise ValueError("silenced_poses: poses must be (N, >= 2) (x, y in columns 0 and 1)")
    out = poses.copy()
    n = min(codes.shape[0], poses.shape[0])
    for i in range(n):
        if codes[i] == FAULT_ROBOT or codes[i] == FAULT_RADIO:
            out[i, 0] = np.nan
            out[i, 1] = np.nan
    return out


class FaultInjector:
    """Decides, before each step of each arena, which robots fail (the Python side of the faults; the env's
    ``Core`` calls it and writes the codes into the compiled step's buffer)."""

    def __init__(self, cfg: Any, num_envs: int) -> None:
        self.kind = _KIND_CODE[cfg.fault_kind]
        self.count = cfg.fault_count
        self.at_step = cfg.fault_at_step
        self.after = cfg.fault_after_connection_steps
        self.interval = cfg.fault_interval_steps
        self.hazard = cfg.fault_hazard
        self.chain = cfg.fault_targets == "chain"
        self.done = [0] * num_envs  # scheduled failures so far, per arena

    def reset(self, b: int) -> None:
        self.done[b] = 0

    def _due(self, b: int, step: int, first: int) -> int:
        """How many scheduled failures fall on ``step``."""
        k = self.done[b]
        if k >= self.count:
            return 0
        base = self.at_step if self.at_step is not None else (first + self.after if first >= 0 else None)
        if base is None:
            return 0
        if self.interval == 0:
            return self.count - k if step == base else 0
        return 1 if step == base + k * self.interval else 0

    def draws(self, b: int, step: int, first: int) -> bool:
        """Whether arena b's ``step`` draws anything (a hazard draws every step; a schedule only when one is due)."""
        return self.hazard > 0.0 or self._due(b, step, first) > 0

    def _candidates(self, codes: NDArray[np.int64], adj: NDArray[np.bool_], in_range: NDArray[np.bool_],
                    home_comp: NDArray[np.bool_], stations_linked: bool) -> NDArray[np.int64]:
        healthy = codes == FAULT_NONE
        if self.chain:
            from .maintenance import _shortest_path, station_graph

            path = _shortest_path(station_graph(adj, in_range, stations_linked), 0, 1)
            on = np.zeros_like(healthy)
            if path is not None:
                on[np.array(path[1:-1], dtype=np.int64) - 2] = True
            else:
                on = home_comp.copy()
            if (on & healthy).any() or self.hazard > 0.0:
                return np.flatnonzero(on & healthy)
        return np.flatnonzero(healthy)

    def before_step(self, b: int, step: int, first: int, codes: NDArray[np.int64], rng: np.random.Generator,
                    adj: NDArray[np.bool_], in_range: NDArray[np.bool_], home_comp: NDArray[np.bool_],
                    stations_linked: bool) -> list[int]:
        """The robots that fail at arena b's ``step`` (written into ``codes``), in the order drawn."""
        failed: list[int] = []
        if self.hazard > 0.0:
            u = rng.random(codes.shape[0])  # one draw per robot per step, whatever its state
            hit = u < self.hazard
            if hit.any():  # only then who is exposed matters (no draw depends on it)
                cand = self._candidates(codes, adj, in_range, home_comp, stations_linked)
                failed = [int(i) for i in cand if hit[i]]
        else:
            due = self._due(b, step, first)
            for _ in range(due):
                cand = self._candidates(codes, adj, in_range, home_comp, stations_linked)
                self.done[b] += 1
                if cand.size == 0:
                    continue
                i = int(cand[rng.integers(cand.size)])
                codes[i] = -1  # taken (its code is set below)
                failed.append(i)
        for i in failed:
            codes[i] = self.kind if self.kind != FAULT_WHEEL_LEFT else FAULT_WHEEL_LEFT + int(rng.integers(2))
        return failed


compile_on_fresh_stack(globals())
