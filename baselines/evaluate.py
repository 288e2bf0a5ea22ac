"""One evaluation path for every controller: run an episode, return the paper's metrics."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

from swarm_relay_env import RelayConfig, SwarmRelayEnv

from .base import SwarmController

__all__ = ["EpisodeResult", "run_episode"]


@dataclass
class EpisodeResult:
    """Metrics of one episode (SPEC.md 5)."""

    controller: str
    arena: str
    n_robots: int
    seed: int
    connected: bool
    time_to_connectivity: int
    """1-based step of the first fully connected step; ``max_cycles`` (10,000) if never (censored)."""
    steps: int
    distance_m: float
    """Sum over robots of each step's displacement (pushes included)."""
    collisions: int
    """Robot-steps that ended in contact with a wall or another robot."""
    wall_time_s: float
    extra: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def run_episode(
    controller: SwarmController,
    config: RelayConfig,
    seed: int,
    *,
    env: SwarmRelayEnv | None = None,
    on_step: Callable[[SwarmRelayEnv], None] | None = None,
    render_mode: str | None = None,
) -> EpisodeResult:
    """Run ``controller`` for one episode of ``config`` with ``seed`` (the env and the controller both use it).

    The controller sees only ``observations`` and ``infos``; its ``outgoing()`` messages go through the env's
    broadcast channel. A controller with ``supports_arrays`` is driven through ``env.step_arrays`` and
    ``act_arrays`` instead (the same episode without per-agent dicts). ``on_step(env)`` is called after reset
    and after every step (rendering, video capture).
    """
    if env is None:
        env = SwarmRelayEnv(config, render_mode=render_mode)
    t0 = time.perf_counter()
    inputs: tuple[Any, ...]
    if controller.supports_arrays:
        # the same episode without per-agent dicts: env.step_arrays + controller.act_arrays (bit-identical)
        start = env.reset_arrays(seed=seed)
        inputs = (start.observations, start.flags, start.inboxes)
        act: Callable[..., Any] = controller.act_arrays
        step_arrays = env.step_arrays

        def advance(actions: Any) -> tuple[Any, ...]:
            o, _rew, _term, _trunc, flags, inboxes = step_arrays(actions)
            return o, flags, inboxes
    else:
        inputs = env.reset(seed=seed)
        act = controller.act
        step = env.step

        def advance(actions: Any) -> tuple[Any, ...]:
            obs, _rew, _term, _trunc, infos = step(actions)
            return obs, infos
    controller.reset(list(env.agents), seed, env.config)
    if on_step is not None:
        on_step(env)
    steps = 0
    while env.agents:
        actions = act(*inputs)
        if controller.uses_channel:
            for agent, payload in controller.outgoing().items():
                env.broadcast(agent, payload)
        inputs = advance(actions)
        steps += 1
        if on_step is not None:
            on_step(env)
    controller.on_episode_end()
    m = env.metrics
    first = m["first_connection_step"]
    return EpisodeResult(
        controller=controller.name,
        arena=env.config.arena_name,
        n_robots=env.config.n_robots,
        seed=seed,
        connected=first is not None,
        time_to_connectivity=int(first) if first is not None else int(env.config.max_cycles),
        steps=steps,
        distance_m=float(m["distance_m"]),
        collisions=int(m["collisions"]),
        wall_time_s=time.perf_counter() - t0,
        extra=controller.summary(),
    )
