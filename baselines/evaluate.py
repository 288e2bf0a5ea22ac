"""One evaluation path for every controller: run an episode, return the paper's metrics."""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from swarm_relay_env import RelayConfig, SwarmRelayEnv, SwarmRelayVectorEnv

from .base import SwarmController

__all__ = ["EpisodeResult", "run_episode", "run_episodes_batched"]


@dataclass
class EpisodeResult:
    """Metrics of one episode (docs/task.md §5)."""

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
    maintenance: dict[str, Any] | None = None
    """The episode's maintenance metrics (``track_maintenance=True``; ``swarm_relay_env.maintenance``), else None."""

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
        maintenance=env.maintenance if env.config.track_maintenance else None,
    )


def run_episodes_batched(
    make_controller: Callable[[], SwarmController], config: RelayConfig, seeds: Sequence[int], *, num_envs: int = 8,
) -> list[EpisodeResult]:
    """:func:`run_episode` for every seed of ``seeds``, ``num_envs`` episodes at a time on one batched env
    (``swarm_relay_v0.vector_env``, autoreset disabled: a finished arena starts the next seed's episode).

    Each arena has its own controller (``make_controller()`` per episode), driven through ``act_arrays`` on its
    rows of the batch, its messages broadcast in its own arena. Returns the results in the order of ``seeds``, each
    the same as :func:`run_episode` gives for that seed (``wall_time_s``: the episode's share of the batch's time,
    from its reset to its last step). Controllers without ``act_arrays`` cannot run on the batch (the batch builds
    no per-agent infos).
    """
    seeds = list(seeds)
    if not seeds:
        return []
    b_ = max(1, min(int(num_envs), len(seeds)))
    venv = SwarmRelayVectorEnv(b_, config, autoreset_mode="disabled")
    agents = list(config.agent_ids)
    n = config.n_robots
    results: list[EpisodeResult | None] = [None] * len(seeds)
    slot_task: list[int] = [-1] * b_  # which seed index each arena runs (-1: none)
    ctrls: list[SwarmController | None] = [None] * b_
    steps = [0] * b_
    t_start = [0.0] * b_
    next_task = 0

    def start(slots: list[int], obs: Any, flags: Any) -> None:
        for b in slots:
            c = make_controller()
            if not c.supports_arrays:
                raise TypeError(f"controller {c.name!r} has no act_arrays: it cannot run on the batched env")
            c.reset(agents, seeds[slot_task[b]], config)
            ctrls[b] = c
            steps[b] = 0
            t_start[b] = time.perf_counter()
            inputs[b] = (obs[b], flags[b], None)

    inputs: list[tuple[Any, ...] | None] = [None] * b_
    first = list(range(b_))
    for b in first:
        slot_task[b] = next_task
        next_task += 1
    obs, info = venv.reset(seed=[seeds[slot_task[b]] for b in range(b_)])
    start(first, obs, info["flags"])
    actions = np.zeros((b_, n, 2), dtype=np.float32)
    while any(t >= 0 for t in slot_task):
        for b in range(b_):
            c = ctrls[b]
            if slot_task[b] < 0 or c is None:
                continue
            actions[b] = c.act_arrays(*inputs[b])  # type: ignore[misc]
            if c.uses_channel:
                for agent, payload in c.outgoing().items():
                    venv.broadcast(b, agent, payload)
        st = venv.step_arrays(actions)
        ended = []
        for b in range(b_):
            if slot_task[b] < 0:
                continue
            steps[b] += 1
            inputs[b] = (st.observations[b], st.flags[b], st.inboxes[b])
            if st.terminated[b] or st.truncated[b]:
                c = ctrls[b]
                assert c is not None
                c.on_episode_end()
                m = st.metrics
                first_step = int(m["first_connection_step"][b])
                results[slot_task[b]] = EpisodeResult(
                    controller=c.name, arena=config.arena_name, n_robots=n, seed=seeds[slot_task[b]],
                    connected=first_step >= 0,
                    time_to_connectivity=first_step if first_step >= 0 else int(config.max_cycles),
                    steps=steps[b], distance_m=float(m["distance_m"][b]), collisions=int(m["collisions"][b]),
                    wall_time_s=time.perf_counter() - t_start[b], extra=c.summary(),
                    maintenance=venv.maintenance(b) if config.track_maintenance else None,
                )
                ctrls[b] = None
                if next_task < len(seeds):
                    slot_task[b] = next_task
                    next_task += 1
                    ended.append(b)
                else:
                    slot_task[b] = -1
        if ended:
            mask = np.zeros(b_, dtype=np.bool_)
            mask[ended] = True
            seed_list: list[int | None] = [None] * b_
            for b in ended:
                seed_list[b] = seeds[slot_task[b]]
            obs, info = venv.reset(seed=seed_list, options={"reset_mask": mask})
            start(ended, obs, info["flags"])
    return [r for r in results if r is not None]
