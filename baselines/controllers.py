"""Built-in controllers, registered by name with lazy imports (torch is imported only when 'ppo' is built).

=============  =====================================  ===============================================
name           class                                  what it is
=============  =====================================  ===============================================
random-walk    baselines.random_walk.RandomWalk       docs/task.md §4: a new direction every 100 steps
home-route     baselines.home_route.HomeRoute         docs/task.md §4: pre-programmed "longest home route"
odneat         baselines.odneat_controller.Odneat...  odNEAT per robot, genomes over the env channel
ppo            baselines.ppo.PPOController            parameter-shared PPO policy (needs the rl extra)
wall-chain     baselines.wall_chain.WallChain         ours: a relay along the walls (the PPO recipe's teacher)
=============  =====================================  ===============================================
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
from collections.abc import Callable
from pathlib import Path
from typing import Any

from .base import SwarmController

CONTROLLERS: dict[str, Callable[..., SwarmController]] = {}
_IDENTITIES: dict[str, Callable[..., dict[str, Any]]] = {}


def register_controller(name: str, factory: Callable[..., SwarmController],
                        identity: Callable[..., dict[str, Any]] | None = None) -> None:
    """Make ``name`` usable in ``swarm-relay run --controller NAME`` and in sweeps.

    ``identity(**options)``, if given, returns what else decides the controller's behaviour for those options
    beyond the package version (e.g. the content hash of a policy file): it goes into the results' run keys, so a
    resumed sweep never reuses runs of another policy.
    """
    if not name or not all(c.isalnum() or c in "-_" for c in name):
        raise ValueError(f"controller name {name!r} must be non-empty letters, digits, '-' or '_'")
    CONTROLLERS[name] = factory
    if identity is None:
        _IDENTITIES.pop(name, None)
    else:
        _IDENTITIES[name] = identity


def controller_identity(name: str, **options: Any) -> dict[str, Any]:
    """What, besides ``options`` and the package version, identifies controller ``name``'s behaviour ({} for
    controllers whose behaviour is their code)."""
    fn = _IDENTITIES.get(name)
    return dict(fn(**options)) if fn is not None else {}


def _policy_identity(checkpoint: Any = None, **_: Any) -> dict[str, Any]:
    """The PPO arm is its policy file: the SHA-256 of the file's bytes (the shipped one by default)."""
    path = Path(checkpoint) if checkpoint is not None else Path(__file__).with_name("data") / "ppo_policy.pt"
    try:
        digest = hashlib.sha256(path.read_bytes()).hexdigest()[:16]
    except OSError:
        return {}  # building the controller reports the missing file
    return {"policy_sha256": digest}


def controller_names() -> list[str]:
    return sorted(CONTROLLERS)


def make_controller(name: str, **kwargs: Any) -> SwarmController:
    """Build a registered controller by name; unknown names raise with the list of known ones."""
    if name not in CONTROLLERS:
        raise ValueError(f"unknown controller {name!r}: known controllers are {', '.join(sorted(CONTROLLERS))}")
    return CONTROLLERS[name](**kwargs)


_BUILTIN = {
    "random-walk": "baselines.random_walk:RandomWalk",
    "home-route": "baselines.home_route:HomeRoute",
    "odneat": "baselines.odneat_controller:OdneatController",
    "ppo": "baselines.ppo:PPOController",
    "wall-chain": "baselines.wall_chain:WallChain",
}


def _lazy(target: str):
    module, _, attr = target.partition(":")

    def factory(**kwargs: Any) -> SwarmController:
        return getattr(importlib.import_module(module), attr)(**kwargs)

    factory.__doc__ = f"Builds {target} (imported on first use)."
    return factory


for _name, _target in _BUILTIN.items():
    if importlib.util.find_spec(_target.partition(":")[0]) is not None:
        register_controller(_name, _lazy(_target), _policy_identity if _name == "ppo" else None)
