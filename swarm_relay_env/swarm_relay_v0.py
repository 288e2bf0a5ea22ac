"""swarm_relay_v0: Thymio II robots self-organise into a multi-hop radio relay between two corner stations.

Description
-----------
N Thymio II robots start in a small square near the **Home** station in one corner of a walled arena (2 x 5 m or
4 x 4 m); the **Sink** station sits in the opposite corner. Using only their IR proximity sensors and what they hear
from neighbours within radio range (1 m), the robots must place themselves as a relay chain so that Home and Sink
are connected through the communication graph. The task and its numbers come from Hansen, Nichele, Yazidi,
Haugerud, Mofrad and Alcocer, "Achieving Connectivity Between Wide Areas Through Self-Organising Robot Swarms Using
Embodied Evolution" (the seed paper); physics runs on pymunk 7.

Agents
------
``thymio_0 .. thymio_{N-1}`` (N = ``n_robots``, default 20), all acting simultaneously (native ``ParallelEnv``; the
AEC version ``env()`` goes through ``parallel_to_aec``).

Actions
-------
``Box(-1, 1, (2,), float32)``: left and right wheel speed as fractions of 0.2 m/s. Values outside [-1, 1] are
clipped; NaN/inf, a wrong shape, a non-numeric dtype, or missing/unknown agent ids raise.
Differential drive: v = (vl + vr) / 2, omega = (vr - vl) / 0.10 m.

Observations
------------
``Box(0, 1, (D,), float32)``, layout named in :mod:`swarm_relay_env.observations` (``env.layout``):

=========  ===  ================================================================================================
mode       D    columns
=========  ===  ================================================================================================
"ir"       7    IR readings: front 37, 17, 0, -17, -37 degrees, back left, back right (1 = touching)
"ir+comm"  17   IR, then in_home_range, in_sink_range, has_home_route, has_sink_route, home_hops, sink_hops,
                neighbours, on_longest_home_route, in_optimal_range, full_connection (default)
=========  ===  ================================================================================================

IR: each sensor is a 90-degree cone of 7 rays 15 degrees apart, range 0.18 m from its rim mount point; ray value
(0.18 - d) / 0.18; reading = mean of the 4 largest ray values. The paper's configuration senses walls only
(``ir_detects_robots=False``).

Infos
-----
``infos[agent]`` holds only what that robot could know: ``neighbours`` (robot indices within radio range),
``neighbour_distances`` (m), ``home_route`` / ``sink_route`` (tuples ``(HOME, r_a, ..., r_k)`` with
``HOME = -1``, ``SINK = -2``; ``()`` when none), ``in_home_range``, ``in_sink_range``, ``on_longest_home_route``,
``on_longest_sink_route``, ``in_optimal_range``, ``collided`` (touched a wall or robot this step), ``inbox``
(``[(sender_index, payload), ...]`` from :meth:`SwarmRelayEnv.broadcast`), and ``metrics`` (episode metrics shared
by all agents: ``step``, ``connected``, ``first_connection_step``, ``distance_m``, ``collisions``).

Rewards
-------
See :mod:`swarm_relay_env.rewards`: a team success bonus (10) at the first connected step, potential-based shaping on
how far Home's connected component reaches toward Sink, a per-robot collision penalty (0.01), an optional time
penalty.

Termination vs truncation
-------------------------
With ``terminate_on_connection=True`` (default) every agent terminates at the first step at which the
communication graph connects Home and Sink. Otherwise every agent is truncated after ``max_cycles`` steps
(default 10,000 = 1,000 s).

Arguments
---------
``parallel_env(config=None, *, render_mode=None, arena=None, n_robots=None, render_ir=False, scenario=None,
**overrides)``: ``scenario`` names a set of overrides (:mod:`swarm_relay_env.scenarios`; the other arguments go on
top of it);
``arena`` is "2x5" or "4x4" (the paper's presets), ``n_robots`` any count (the paper: 10, 15, 20), and every field
of :class:`~swarm_relay_env.config.RelayConfig` may be overridden by name. A misspelt name or invalid value raises
at once, naming the field and what is allowed. Default: the paper's 4x4 arena with 20 robots.

The unwrapped env also exposes ``config``, ``poses`` ((N, 3) x, y, heading), ``network``, ``ir``, ``state()`` /
``state_space`` (for centralised critics), and ``broadcast(agent, payload)`` (the message channel). Controllers
must not read ``poses``, ``network`` or ``state()``.

Batched env
-----------
``vector_env(num_envs=B, arena=..., n_robots=..., **overrides)``: B independent arenas stepped by one compiled
call, every array with a leading batch axis, Gymnasium 1.x's next-step autoreset, per-arena seeds (arena b seeded
with s_b runs exactly the episodes of a single env seeded with s_b) and a channel per arena
(``broadcast(b, agent, payload)``). See :mod:`swarm_relay_env.vector`.

Version history
---------------
* v0: first release.
"""

from __future__ import annotations

from typing import Any

from pettingzoo.utils.conversions import parallel_to_aec, parallel_to_aec_wrapper

from .relay_env import SwarmRelayEnv
from .vector import SwarmRelayVectorEnv

__all__ = ["SwarmRelayEnv", "SwarmRelayVectorEnv", "env", "parallel_env", "raw_env", "vector_env"]


def parallel_env(**kwargs: Any) -> SwarmRelayEnv:
    """The native ParallelEnv."""
    return SwarmRelayEnv(**kwargs)


def vector_env(num_envs: int = 1, **kwargs: Any) -> SwarmRelayVectorEnv:
    """``num_envs`` independent arenas stepped by one compiled call (a ``gymnasium.vector.VectorEnv``; see
    :mod:`swarm_relay_env.vector`): observations (B, N, D), actions (B, N, 2), rewards (B, N), terminated /
    truncated (B,), Gymnasium's next-step autoreset. The other arguments are those of :func:`parallel_env`
    (no rendering)."""
    return SwarmRelayVectorEnv(num_envs, **kwargs)


def raw_env(**kwargs: Any) -> parallel_to_aec_wrapper:
    """The AEC conversion of the ParallelEnv, without the order-enforcing wrapper."""
    return parallel_to_aec_wrapper(SwarmRelayEnv(**kwargs))


def env(**kwargs: Any):
    """The AEC environment (``parallel_to_aec`` of the ParallelEnv, order enforced)."""
    return parallel_to_aec(SwarmRelayEnv(**kwargs))
