"""The reference's numbers as data, for side-by-side reports and fidelity checks (docs/task.md §6).

"Reference" is the seed paper's own Java simulator (JBotEvolver with the paper's extension), re-run on this kind of
machine. Every one of its runs is shipped with the package (``swarm_relay/data/reference_runs.csv``, 1,021 runs):

* random walk and pre-programmed: 30 runs per cell, run r with seed r + 2; they are bit-exactly reproducible in the
  reference, and these runs equal the paper's own box plots;
* odNEAT: unseeded in the reference, so its runs are independent samples, pooled from several re-runs: 60 to 200
  runs per cell (a 30-run median of this arm moves by hundreds of steps between samples).

:data:`REFERENCE_TIME` holds each cell's median [Q1, Q3] (numpy's linear quartiles, as our own cells) and success
count, computed from those runs; :func:`reference_runs` gives the runs themselves (for Mann-Whitney tests, bootstrap
intervals and box plots).
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import numpy as np

__all__ = [
    "CONTROLLER_LABELS",
    "PAPER_ODNEAT_MEDIANS",
    "PAPER_WELCH_P",
    "REFERENCE_RUNS",
    "REFERENCE_RUNS_FILE",
    "REFERENCE_SPEED_S",
    "REFERENCE_TIME",
    "ReferenceCell",
    "reference_cell",
    "reference_runs",
    "seed_of_run",
]

#: Runs per cell in the paper's protocol.
REFERENCE_RUNS = 30

#: The reference's per-run results, one row per run: controller, arena, robots, note, sample,
#: time_to_connectivity, distance_reported_m (the reference's own distance, heuristics only).
REFERENCE_RUNS_FILE = Path(__file__).with_name("data") / "reference_runs.csv"

#: Display names of the paper's controllers, by our controller name.
CONTROLLER_LABELS: dict[str, str] = {
    "random-walk": "random walk",
    "home-route": "pre-programmed",
    "odneat": "odNEAT",
    "wall-chain": "wall chain (ours)",
    "ppo": "learned: PPO (ours)",
}

#: A run that never connects counts as this many steps (the paper's budget).
_BUDGET = 10_000


@dataclass(frozen=True)
class ReferenceCell:
    """Time to full connectivity in one cell of the reference: median [Q1, Q3] in steps, connected runs."""

    median: float
    q1: float
    q3: float
    connected: int
    runs: int = REFERENCE_RUNS

    @property
    def success_rate(self) -> float:
        return self.connected / self.runs


@cache
def _load_runs() -> dict[tuple[str, int, str], np.ndarray]:
    groups: dict[tuple[str, int, str], list[int]] = {}
    with REFERENCE_RUNS_FILE.open(newline="") as fh:
        for row in csv.DictReader(fh):
            key = (row["arena"], int(row["robots"]), row["controller"])
            groups.setdefault(key, []).append(int(row["time_to_connectivity"]))
    out = {}
    for k, v in groups.items():
        a = np.array(v, dtype=np.float64)
        a.flags.writeable = False
        out[k] = a
    return out


def reference_runs(arena: str, n_robots: int, controller: str) -> np.ndarray | None:
    """Time to connectivity of every reference run of a cell (read-only; a run that never connects is 10,000),
    or None where the reference has none (other arenas, counts, PPO)."""
    return _load_runs().get((arena, int(n_robots), controller))


def _cell(times: np.ndarray) -> ReferenceCell:
    q1, med, q3 = np.percentile(times, [25, 50, 75])
    return ReferenceCell(float(med), float(q1), float(q3), int((times < _BUDGET).sum()), len(times))


#: (arena, robots, controller) -> reference cell, from the shipped runs.
REFERENCE_TIME: dict[tuple[str, int, str], ReferenceCell] = {k: _cell(v) for k, v in sorted(_load_runs().items())}

#: The paper's own odNEAT medians, read from its box plots: (arena, robots) -> steps.
PAPER_ODNEAT_MEDIANS: dict[tuple[str, int], float] = {
    ("2x5", 10): 3314, ("2x5", 15): 1162, ("2x5", 20): 394,
    ("4x4", 10): 6986, ("4x4", 15): 2097, ("4x4", 20): 618,
}

#: The paper's Welch t-tests odNEAT vs pre-programmed that were significant (20 robots); 10 and 15 were not.
PAPER_WELCH_P: dict[tuple[str, int], float] = {("4x4", 20): 0.03858, ("2x5", 20): 2.603e-07}

#: docs/task.md §7: wall time of one 10,000-step episode in the reference (simulation loop only), seconds:
#: (controller, robots) -> seconds.
REFERENCE_SPEED_S: dict[tuple[str, int], float] = {
    ("random-walk", 20): 5.7, ("random-walk", 10): 3.5, ("home-route", 20): 5.9,
    ("odneat", 20): 9.7, ("odneat", 10): 5.1,
}


def reference_cell(arena: str, n_robots: int, controller: str) -> ReferenceCell | None:
    """The reference cell for a configuration, or None if the reference has none (other arenas, counts, PPO)."""
    return REFERENCE_TIME.get((arena, int(n_robots), controller))


def seed_of_run(run: int) -> int:
    """The reference's seed of run ``run`` (0-based): run r uses seed r + 2 (docs/task.md §5)."""
    if isinstance(run, bool) or not isinstance(run, int) or run < 0:
        raise ValueError(f"run must be a non-negative int, got {run!r}")
    return run + 2
