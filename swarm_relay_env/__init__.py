"""swarm_relay_env: the Thymio relay arena as a PettingZoo ParallelEnv (``swarm_relay_v0``).

>>> from swarm_relay_env import swarm_relay_v0
>>> env = swarm_relay_v0.parallel_env(arena="2x5", n_robots=15)
>>> obs, infos = env.reset(seed=0)
"""

from __future__ import annotations

from . import swarm_relay_v0
from .comms import HOME, SINK
from .config import ARENAS, PAPER_ROBOT_COUNTS, RelayConfig, make_config, paper_preset
from .relay_env import FLAG_NAMES, ArrayStep, SwarmRelayEnv
from .scenarios import SCENARIOS, Scenario, scenario_config
from .snapshot import Snapshot
from .vector import SwarmRelayVectorEnv, VectorStep

__all__ = [
    "ARENAS",
    "FLAG_NAMES",
    "HOME",
    "PAPER_ROBOT_COUNTS",
    "SCENARIOS",
    "SINK",
    "ArrayStep",
    "RelayConfig",
    "Scenario",
    "Snapshot",
    "SwarmRelayEnv",
    "SwarmRelayVectorEnv",
    "VectorStep",
    "__version__",
    "make_config",
    "paper_preset",
    "register_envs",
    "scenario_config",
    "swarm_relay_v0",
]
__version__ = "0.1.0"

PARALLEL_ID = "swarm_relay/SwarmRelay-v0"


def register_envs() -> None:
    """Register ``swarm_relay/SwarmRelay-v0`` in PettingZoo's registry (PettingZoo >= 1.27; idempotent)."""
    try:
        from pettingzoo.env_registry.registration import aec_registry, parallel_registry, register
    except ImportError:  # pragma: no cover - older PettingZoo has no registry
        return
    if PARALLEL_ID not in parallel_registry:
        register("parallel", PARALLEL_ID, entry_point="swarm_relay_env.swarm_relay_v0:parallel_env")
    if PARALLEL_ID not in aec_registry:
        register("aec", PARALLEL_ID, entry_point="swarm_relay_env.swarm_relay_v0:env")


register_envs()
