"""The one configuration object of odNEAT: :class:`OdneatConfig`.

Defaults are the project's decision table (``docs/odneat_algorithm.md``, decision table): the seed paper's
reference configuration with its bugs fixed. Every reference quirk is a named bool switch (default ``False`` =
fixed behaviour) and every ablation of the odNEAT paper is a switch (default = full algorithm). Variants come
from :func:`dataclasses.replace`; the preset :data:`REFERENCE` switches the reference's quirks back on.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Literal

__all__ = ["REFERENCE", "AddNodeStyle", "OdneatConfig", "TabuExpiryPolicy"]

AddNodeStyle = Literal["redirect", "neat"]
TabuExpiryPolicy = Literal["cycles_since_match", "last_k_received"]

_ADD_NODE_STYLES: tuple[str, ...] = ("redirect", "neat")
_TABU_POLICIES: tuple[str, ...] = ("cycles_since_match", "last_k_received")


@dataclass(frozen=True, kw_only=True)
class OdneatConfig:
    """All odNEAT parameters (keyword-only, immutable, validated on construction).

    Internal population and speciation (docs/odneat_algorithm.md §6):
        pop_max (40): capacity of each robot's internal population.
        c_excess (1.0), c_disjoint (1.0), c_weight (0.4): compatibility-distance coefficients.
        compat_threshold (3.0): a genome joins the first species whose random representative is closer than
            this.

    Tabu list (§8):
        tabu_threshold (1.0): a received genome closer than this to an entry is rejected.
        tabu_expiry (50): an entry not matched for this many cycles (or received genomes) is dropped.
        tabu_capacity (30): at most this many entries; the oldest go first.
        tabu_expiry_policy ("cycles_since_match"): "cycles_since_match" (JBotEvolver) or "last_k_received"
            (the EC-2015 reading: an entry expires when none of the last ``tabu_expiry`` received genomes
            matched).
        tabu_add_failed_active (False): also put a replaced (failed) controller in the tabu list.

    Virtual energy, fitness and maturation (§7):
        e_min (1e-05), e_max (1000.0): energy is clamped to [e_min, e_max]; e_min is also the replacement
            level.
        e_default (0.01): energy of a newly installed controller.
        maturation_cycles (500): a controller is replaced only when energy <= e_min and age >= this.
        fitness_sample_every (1): the running-mean fitness takes one energy sample every this many cycles
            (``k_sample`` in docs/odneat_algorithm.md §7).

    Exchange (§9):
        broadcast_period (10): a broadcast is attempted every this many cycles.
        broadcast_range_m (inf): communication range; applied by the caller that delivers messages.

    Reproduction (§5):
        p_crossover (0.0): crossover probability when two parents were selected (the odNEAT paper used 0.25).
        p_add_link (0.05), add_link_tries (30): add-link probability and attempts to find an unlinked pair.
        p_add_node (0.08): add-node probability.
        add_node_style ("redirect"): "redirect" (reference: re-point the split gene, +1 node / +1 link) or
            "neat" (disable the split gene, +1 node / +2 links).
        p_weight_mutate (0.8): per-link probability that a weight changes.
        p_weight_replace (0.05): probability that a changed weight is re-drawn rather than perturbed.
        weight_perturb (0.5): perturbation is uniform in [-weight_perturb, +weight_perturb].
        weight_range (10.0): weights are drawn from and clamped to [-weight_range, +weight_range].

    Network (§3):
        activation_slope (4.9): slope of the steepened sigmoid 1 / (1 + exp(-slope * x)).
        node_bias (1.0): fixed bias of every hidden and output node (never evolved).
        max_wheel_speed_mps (0.2): wheel speed of an output of 1 under the (2o - 1) mapping.

    Reference quirks (``False`` = fixed; ``True`` reproduces the reference code):
        reference_output_mapping (False): wheel speed 0.8 o - 0.6 clamped to [-0.2, 0.2] m/s.
        reference_weight_replace_inverted (False): a changed weight is replaced with probability
            1 - p_weight_replace (the reference's inverted test).
        inherit_parent_fitness (False): a clone child (no crossover) keeps its parent's fitness and sample
            count.
        topological_equality (False): a received genome whose genes equal (weights ignored) a local genome
            with another id is silently dropped.
        jbot_eviction_order (False): evict the worst genome before adding a new one (received genomes are then
            always accepted); the default adds first and evicts the worst afterwards.
        reference_mean_normalisation (False): divide the sum of species scores by the number of species before
            the roulette and the broadcast probability (JBotEvolver).
        reference_nan_distance (False): two genomes with no matching gene are never compatible (Java's 0/0 =
            NaN) instead of having a zero weight term.

    Ablations (the odNEAT paper's):
        exchange (True): broadcast and receive genomes.
        tabu (True): filter received genomes through the tabu list.
        maturation (True): protect a controller for ``maturation_cycles``.
        single_species (False): one species for all genomes (no niching).
    """

    # internal population and speciation
    pop_max: int = 40
    c_excess: float = 1.0
    c_disjoint: float = 1.0
    c_weight: float = 0.4
    compat_threshold: float = 3.0
    # tabu list
    tabu_threshold: float = 1.0
    tabu_expiry: int = 50
    tabu_capacity: int = 30
    tabu_expiry_policy: TabuExpiryPolicy = "cycles_since_match"
    tabu_add_failed_active: bool = False
    # energy, fitness, maturation
    e_min: float = 1e-5
    e_max: float = 1000.0
    e_default: float = 0.01
    maturation_cycles: int = 500
    fitness_sample_every: int = 1
    # exchange
    broadcast_period: int = 10
    broadcast_range_m: float = math.inf
    # reproduction
    p_crossover: float = 0.0
    p_add_link: float = 0.05
    add_link_tries: int = 30
    p_add_node: float = 0.08
    add_node_style: AddNodeStyle = "redirect"
    p_weight_mutate: float = 0.8
    p_weight_replace: float = 0.05
    weight_perturb: float = 0.5
    weight_range: float = 10.0
    # network
    activation_slope: float = 4.9
    node_bias: float = 1.0
    max_wheel_speed_mps: float = 0.2
    # reference quirks
    reference_output_mapping: bool = False
    reference_weight_replace_inverted: bool = False
    inherit_parent_fitness: bool = False
    topological_equality: bool = False
    jbot_eviction_order: bool = False
    reference_mean_normalisation: bool = False
    reference_nan_distance: bool = False
    # ablations
    exchange: bool = True
    tabu: bool = True
    maturation: bool = True
    single_species: bool = False

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.type == "bool":
                if not isinstance(value, bool):
                    raise TypeError(f"OdneatConfig.{f.name} must be a bool, got {value!r}")
            elif f.type == "int":
                if isinstance(value, bool) or not isinstance(value, int):
                    raise TypeError(f"OdneatConfig.{f.name} must be an int, got {value!r}")
            elif f.type == "float":
                if isinstance(value, bool) or not isinstance(value, (int, float)):
                    raise TypeError(f"OdneatConfig.{f.name} must be a number, got {value!r}")
                if isinstance(value, float) and math.isnan(value):
                    raise ValueError(f"OdneatConfig.{f.name} must not be NaN")
                if not _finite(value) and (f.name != "broadcast_range_m" or isinstance(value, int)):
                    raise ValueError(f"OdneatConfig.{f.name} must be finite, got {value!r}")
        for name in (
            "pop_max",
            "tabu_expiry",
            "tabu_capacity",
            "fitness_sample_every",
            "broadcast_period",
            "add_link_tries",
        ):
            _require(name, getattr(self, name) >= 1, "an int >= 1", getattr(self, name))
            hi = _INT_MAX.get(name, _INT64_SAFE)
            _require(name, getattr(self, name) <= hi, f"an int in [1, {hi}]", getattr(self, name))
        _require("maturation_cycles", self.maturation_cycles >= 0, "an int >= 0", self.maturation_cycles)
        _require("maturation_cycles", self.maturation_cycles <= _INT64_SAFE, f"an int in [0, {_INT64_SAFE}]",
                 self.maturation_cycles)
        for name in ("c_excess", "c_disjoint", "c_weight", "weight_perturb"):
            _require(name, getattr(self, name) >= 0.0, "a number >= 0", getattr(self, name))
        for name in (
            "compat_threshold",
            "tabu_threshold",
            "weight_range",
            "activation_slope",
            "max_wheel_speed_mps",
            "broadcast_range_m",
        ):
            _require(name, getattr(self, name) > 0.0, "a number > 0", getattr(self, name))
        for name in ("p_crossover", "p_add_link", "p_add_node", "p_weight_mutate", "p_weight_replace"):
            _require(name, 0.0 <= getattr(self, name) <= 1.0, "a probability in [0, 1]", getattr(self, name))
        _require("e_max", self.e_max > self.e_min, f"a number > e_min ({self.e_min!r})", self.e_max)
        _require(
            "e_default",
            self.e_min <= self.e_default <= self.e_max,
            f"a number in [e_min, e_max] = [{self.e_min!r}, {self.e_max!r}]",
            self.e_default,
        )
        _require(
            "add_node_style",
            self.add_node_style in _ADD_NODE_STYLES,
            f"one of {_ADD_NODE_STYLES}",
            self.add_node_style,
        )
        _require(
            "tabu_expiry_policy",
            self.tabu_expiry_policy in _TABU_POLICIES,
            f"one of {_TABU_POLICIES}",
            self.tabu_expiry_policy,
        )

    @property
    def effective_maturation_cycles(self) -> int:
        """Age a controller must reach before it can be replaced (0 when the maturation ablation is on)."""
        return self.maturation_cycles if self.maturation else 0


#: upper bounds of int fields: the population and tabu arrays grow as pop_max**2 and tabu_capacity per robot, and
#: add_link_tries is a loop count of every add-link mutation; the others are int64 counters in the kernels
_INT_MAX = {"pop_max": 1000, "tabu_capacity": 10_000, "add_link_tries": 1_000_000}
_INT64_SAFE = 2**62


def _finite(value: float) -> bool:
    try:
        return math.isfinite(value)
    except OverflowError:  # an int beyond float64's range
        return False


def _require(name: str, ok: bool, allowed: str, value: object) -> None:
    if not ok:
        raise ValueError(f"OdneatConfig.{name} must be {allowed}, got {value!r}")


#: The seed paper's reference code (JBotEvo, a fork of the Thymio odNEAT port) with its quirks switched
#: back on: no tabu list, the inverted weight-replacement test, clones inheriting fitness, topology-based
#: genome identity and the double-mapped wheel output. Eviction order and normalisation follow that port
#: ([T] in docs/odneat_algorithm.md §0).
REFERENCE: OdneatConfig = OdneatConfig(
    reference_output_mapping=True,
    reference_weight_replace_inverted=True,
    inherit_parent_fitness=True,
    topological_equality=True,
    tabu=False,
)
