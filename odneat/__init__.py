"""odNEAT: online, distributed neuroevolution of augmenting topologies.

The algorithm of Silva, Urbano, Oliveira & Christensen, "odNEAT: an algorithm for distributed online, onboard
evolution of robot behaviours", *ALIFE 13* (2012), pp. 251-258, doi:10.7551/978-0-262-31050-5-ch034, and
Silva, Urbano, Correia & Christensen, "odNEAT: an algorithm for decentralised online evolution of robotic
controllers", *Evolutionary Computation* 23(3):421-449 (2015), doi:10.1162/EVCO_a_00141. The full
specification and its sources are in ``docs/odneat_algorithm.md``; its decision table is this package's
default configuration (:class:`OdneatConfig`).

Algorithm
---------
Every robot runs its own :class:`OdneatLearner` and never synchronises with the others. It keeps

* an **active genome** (a NEAT genome: node and link genes with innovation ids) that drives the robot through
  a recurrent network with the steepened sigmoid ``1 / (1 + exp(-4.9 x))`` and a fixed bias of +1 per node;
* an **internal population** of at most ``pop_max`` (40) genomes in NEAT species (compatibility distance
  ``c_e E/N + c_d D/N + c_w W``, threshold 3.0, random representative), with fitness sharing
  (adjusted fitness = fitness / species size, species score = mean adjusted fitness);
* a **virtual energy** level, set or changed by the task every control cycle and clamped to
  [``e_min``, ``e_max``]; the active genome's **fitness** is the running mean of its sampled energy;
* a **tabu list** of recently evicted genomes that filters received genomes.

Every ``broadcast_period`` cycles the robot sends its active genome with probability species score / sum of
scores. A received genome it already holds (same genome id) gets one fitness sample (the sender's energy); a
new one is checked against the tabu list and inserted, evicting the genome with the lowest adjusted fitness
(never the active one). When the energy reaches ``e_min`` after the maturation period (500 cycles) the robot
breeds a new controller from its population: a species by roulette on the scores, parents by two binary
tournaments, optional crossover, then add-link, add-node and weight mutation. Innovation ids are robot-local
counters with the robot id packed in (no central database, no wall clock), so a run is reproducible from one
seed. :mod:`odneat.learner` documents the exact order of one cycle.

Structure
---------
There is one implementation. :class:`OdneatSwarm` holds every robot's population, species, tabu list, energy
and counters in the named arrays of :class:`odneat.state.SwarmArrays` (a row per robot) and runs the event
logic (speciation, insertion and eviction, the tabu list, receiving genomes, the cycle's end, the broadcast
draw, parent selection) as the compiled kernels of :mod:`odneat.kernels`, one call for all robots. The readable
per-robot API is a view onto one row: :class:`OdneatLearner` (alone, a one-robot swarm of its own),
:class:`Population` and :class:`TabuList` (alone, a one-row state of their own); their queries read the arrays
and their changes are the same kernels.

Deviation switches
------------------
Each reference-code behaviour we changed is a bool switch of :class:`OdneatConfig` (``False`` = ours):

* ``reference_output_mapping``: wheel speed ``0.8 o - 0.6`` clamped to +-0.2 m/s, not ``(2o - 1) v_max``;
* ``reference_weight_replace_inverted``: a changed weight is re-drawn with probability
  ``1 - p_weight_replace``;
* ``inherit_parent_fitness``: a clone child keeps its parent's fitness and sample count instead of 0 / 0;
* ``topological_equality``: genomes with equal genes (weights ignored) count as the same genome, so received
  weight-only variants are dropped; ours compares genome ids;
* ``jbot_eviction_order``: evict before inserting (JBotEvolver) instead of inserting and evicting the worst;
* ``reference_mean_normalisation``: JBotEvolver's division of the score sum by the number of species;
* ``reference_nan_distance``: genomes without matching genes are never compatible (Java's 0/0).

Other choices: the tabu list is on (the reference had it commented out; ``tabu``); crossover probability
``p_crossover`` 0.0 (the reference; the odNEAT paper used 0.25); ``add_node_style`` "redirect" (the reference)
or "neat"; ``tabu_expiry_policy`` "cycles_since_match" or "last_k_received"; ``tabu_add_failed_active``.

Ablations (the odNEAT paper's): ``exchange`` (no genome exchange when ``False``), ``tabu`` (no tabu list),
``maturation`` (no maturation period), ``single_species`` (one species, no niching).

The preset :data:`REFERENCE` switches the reference behaviour back on.
"""

from __future__ import annotations

from odneat.channel import GenomeMessage
from odneat.config import REFERENCE, OdneatConfig
from odneat.crossover import crossover
from odneat.distance import compatibility_distance, compatibility_terms
from odneat.genes import LinkGene, NodeGene, NodeType
from odneat.genome import Genome, Individual, genome_id_for, initial_genome
from odneat.innovation import InnovationCounter
from odneat.learner import OdneatLearner
from odneat.mutation import add_link, add_node, mutate, mutate_weights
from odneat.network import CompiledNetwork, Network, NetworkBank, compile_genome, outputs_to_wheel_speeds
from odneat.population import Population, Species
from odneat.serialization import GenomeFormatError, genome_from_json, genome_to_json, load_genome, save_genome
from odneat.state import SwarmArrays
from odneat.swarm import OdneatSwarm, spawn_generators
from odneat.tabu import TabuList
from odneat.viz import DependencyNotInstalled, render, to_dot

__all__ = [
    "REFERENCE",
    "CompiledNetwork",
    "DependencyNotInstalled",
    "Genome",
    "GenomeFormatError",
    "GenomeMessage",
    "Individual",
    "InnovationCounter",
    "LinkGene",
    "Network",
    "NetworkBank",
    "NodeGene",
    "NodeType",
    "OdneatConfig",
    "OdneatLearner",
    "OdneatSwarm",
    "Population",
    "Species",
    "SwarmArrays",
    "TabuList",
    "add_link",
    "add_node",
    "compatibility_distance",
    "compatibility_terms",
    "compile_genome",
    "crossover",
    "genome_from_json",
    "genome_id_for",
    "genome_to_json",
    "initial_genome",
    "load_genome",
    "mutate",
    "mutate_weights",
    "outputs_to_wheel_speeds",
    "render",
    "save_genome",
    "spawn_generators",
    "to_dot",
]


#: names of the two-implementation era, with what replaced them
_REMOVED = {
    "CompiledSwarm": "odneat.CompiledSwarm was merged into odneat.OdneatSwarm (odNEAT has one implementation: "
                     "the compiled kernels on named arrays)",
    "make_swarm": "odneat.make_swarm was removed: build odneat.OdneatSwarm(n_robots, n_inputs, n_outputs, config, "
                  "seed) (odNEAT has one implementation; there is no backend to choose)",
    "BACKENDS": "odneat.BACKENDS was removed: odNEAT has one implementation, odneat.OdneatSwarm",
}


def __getattr__(name: str) -> object:
    if name in _REMOVED:
        raise AttributeError(_REMOVED[name])
    raise AttributeError(f"module 'odneat' has no attribute {name!r}")
