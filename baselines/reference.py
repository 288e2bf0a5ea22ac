"""The reference's numbers (SPEC.md 6 and 7) as data, for side-by-side reports and fidelity checks.

"Reference" is the seed paper's own Java simulator (JBotEvolver with the paper's extension), re-run on this kind of
machine: 30 runs per cell, run r with seed r + 2. Random walk and pre-programmed are bit-exactly reproducible
there (these cells equal the paper's box plots); its odNEAT is unseeded, so that column is one fresh sample.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = [
    "CONTROLLER_LABELS",
    "PAPER_ODNEAT_MEDIANS",
    "PAPER_WELCH_P",
    "REFERENCE_RUNS",
    "REFERENCE_SPEED_S",
    "REFERENCE_TIME",
    "ReferenceCell",
    "reference_cell",
    "seed_of_run",
]

#: Runs per cell in the paper's protocol.
REFERENCE_RUNS = 30

#: Display names of the paper's controllers, by our controller name.
CONTROLLER_LABELS: dict[str, str] = {
    "random-walk": "random walk",
    "home-route": "pre-programmed",
    "odneat": "odNEAT",
    "ppo": "PPO (ours)",
}


@dataclass(frozen=True)
class ReferenceCell:
    """Time to full connectivity in one cell of the reference: median [Q1, Q3] in steps, connected runs of 30."""

    median: float
    q1: float
    q3: float
    connected: int
    runs: int = REFERENCE_RUNS

    @property
    def success_rate(self) -> float:
        return self.connected / self.runs


def _c(median: float, q1: float, q3: float, connected: int) -> ReferenceCell:
    return ReferenceCell(median, q1, q3, connected)


#: SPEC.md 6: (arena, robots, controller) -> reference cell.
REFERENCE_TIME: dict[tuple[str, int, str], ReferenceCell] = {
    ("2x5", 10, "random-walk"): _c(7384, 4671, 10000, 20),
    ("2x5", 10, "home-route"): _c(3377, 2608, 5628, 30),
    ("2x5", 10, "odneat"): _c(3225, 1737, 5411, 29),
    ("2x5", 15, "random-walk"): _c(1909, 1232, 2784, 30),
    ("2x5", 15, "home-route"): _c(1960, 1670, 2568, 30),
    ("2x5", 15, "odneat"): _c(956, 533, 2010, 30),
    ("2x5", 20, "random-walk"): _c(1014, 823, 1496, 30),
    ("2x5", 20, "home-route"): _c(1234, 898, 2359, 30),
    ("2x5", 20, "odneat"): _c(470, 266, 1160, 30),
    ("4x4", 10, "random-walk"): _c(10000, 10000, 10000, 1),
    ("4x4", 10, "home-route"): _c(8970, 4440, 10000, 18),
    ("4x4", 10, "odneat"): _c(7047, 4468, 10000, 18),
    ("4x4", 15, "random-walk"): _c(3478, 1479, 5924, 26),
    ("4x4", 15, "home-route"): _c(2248, 1480, 3332, 29),
    ("4x4", 15, "odneat"): _c(1585, 1096, 3648, 30),
    ("4x4", 20, "random-walk"): _c(1674, 913, 2391, 30),
    ("4x4", 20, "home-route"): _c(1488, 925, 2086, 30),
    ("4x4", 20, "odneat"): _c(757, 403, 1259, 30),
}

#: The paper's own odNEAT medians, read from its box plots: (arena, robots) -> steps.
PAPER_ODNEAT_MEDIANS: dict[tuple[str, int], float] = {
    ("2x5", 10): 3314, ("2x5", 15): 1162, ("2x5", 20): 394,
    ("4x4", 10): 6986, ("4x4", 15): 2097, ("4x4", 20): 618,
}

#: The paper's Welch t-tests odNEAT vs pre-programmed that were significant (20 robots); 10 and 15 were not.
PAPER_WELCH_P: dict[tuple[str, int], float] = {("4x4", 20): 0.03858, ("2x5", 20): 2.603e-07}

#: SPEC.md 7: wall time of one 10,000-step episode in the reference (simulation loop only), seconds:
#: (controller, robots) -> seconds.
REFERENCE_SPEED_S: dict[tuple[str, int], float] = {
    ("random-walk", 20): 5.7, ("random-walk", 10): 3.5, ("home-route", 20): 5.9,
    ("odneat", 20): 9.7, ("odneat", 10): 5.1,
}


def reference_cell(arena: str, n_robots: int, controller: str) -> ReferenceCell | None:
    """The reference cell for a configuration, or None if the reference has none (other arenas, counts, PPO)."""
    return REFERENCE_TIME.get((arena, int(n_robots), controller))


def seed_of_run(run: int) -> int:
    """The reference's seed of run ``run`` (0-based): run r uses seed r + 2 (SPEC.md 5)."""
    if isinstance(run, bool) or not isinstance(run, int) or run < 0:
        raise ValueError(f"run must be a non-negative int, got {run!r}")
    return run + 2
