"""Controllers for swarm-relay: random walk, the pre-programmed chain builder, odNEAT and PPO, with their registry.

Every controller implements the protocol of :mod:`baselines.base`; :mod:`baselines.controllers` registers the
built-in ones by name (lazily: torch is imported only when ``ppo`` is built), and ``make_controller(name)`` builds
one. The episode loop that runs a controller is :mod:`baselines.evaluate`. The experiment tooling (CLI, sweeps,
results, report) is the separate package :mod:`swarm_relay`, which imports this one, never the reverse.
"""

from .controllers import (
    CONTROLLERS,
    controller_identity,
    controller_names,
    make_controller,
    register_controller,
)

__all__ = ["CONTROLLERS", "controller_identity", "controller_names", "make_controller", "register_controller"]
