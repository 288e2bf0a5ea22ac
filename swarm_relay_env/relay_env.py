"""The swarm-relay ParallelEnv: glue between physics, sensors, comms, observations, rewards and rendering.

See :mod:`swarm_relay_env.swarm_relay_v0` for the environment's specification page.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray
from pettingzoo import ParallelEnv

from .comms import HOME, SINK, NetworkState, compute_network, connectivity_progress, neighbour_lists
from .config import RelayConfig, make_config
from .observations import ObsLayout, fill_comm_features, layout_for
from .physics import ArenaPhysics, resolve_overlaps
from .rewards import step_rewards
from .sensors import SensorGeometry, ir_readings

__all__ = ["SwarmRelayEnv", "HOME", "SINK"]

AgentID = str


class SwarmRelayEnv(ParallelEnv):
    """Thymio II robots that must form a multi-hop radio relay between Home and Sink (PettingZoo ParallelEnv)."""

    metadata = {
        "name": "swarm_relay_v0",
        "render_modes": ["human", "rgb_array"],
        "render_fps": 10,
        "is_parallelizable": True,
    }

    def __init__(
        self, config: RelayConfig | None = None, *, render_mode: str | None = None, arena: str | None = None,
        n_robots: int | None = None, render_ir: bool = False, **overrides: Any,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode={render_mode!r} is unknown: allowed values are None, 'human', 'rgb_array'")
        self.config: RelayConfig = make_config(config, arena=arena, n_robots=n_robots, **overrides)
        self.render_mode = render_mode
        self.render_ir = bool(render_ir)
        cfg = self.config
        n = cfg.n_robots
        self.possible_agents: list[AgentID] = cfg.agent_ids
        self._index = {a: i for i, a in enumerate(self.possible_agents)}
        self.agents: list[AgentID] = []
        self.layout: ObsLayout = layout_for(cfg.observation_mode)
        self._obs_space = spaces.Box(self.layout.low, self.layout.high, dtype=np.float32)
        self._act_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.observation_spaces = dict.fromkeys(self.possible_agents, self._obs_space)
        self.action_spaces = dict.fromkeys(self.possible_agents, self._act_space)
        pose_low = np.tile(np.array([-1.0, -1.0, -1.0, -1.0], dtype=np.float32), n)
        self.state_space = spaces.Box(
            np.concatenate([pose_low, np.tile(self.layout.low, n)]),
            np.concatenate([-pose_low, np.tile(self.layout.high, n)]),
            dtype=np.float32,
        )
        self._geom = SensorGeometry(cfg)
        self._home = cfg.home_xy
        self._sink = cfg.sink_xy
        self._np_random: np.random.Generator | None = None
        self._seed_seq: np.random.SeedSequence | None = None
        self._physics: ArenaPhysics | None = None
        self._renderer: Any = None
        self._ir = np.zeros((n, 7), dtype=np.float64)
        self._rays = np.zeros((n, 7, cfg.ir_rays_per_sensor), dtype=np.float64)
        self._net = NetworkState.empty(n)
        self._net_prev = NetworkState.empty(n)
        self._outbox: list[tuple[int, Any]] = []
        self._obs = np.zeros((n, self.layout.size), dtype=np.float32)
        self._step = 0

    # ------------------------------------------------------------------ spaces
    def observation_space(self, agent: AgentID) -> spaces.Box:
        self._check_agent_name(agent)
        return self._obs_space

    def action_space(self, agent: AgentID) -> spaces.Box:
        self._check_agent_name(agent)
        return self._act_space

    def _check_agent_name(self, agent: AgentID) -> None:
        if agent not in self._index:
            raise KeyError(f"unknown agent {agent!r}: agents are thymio_0 .. thymio_{self.config.n_robots - 1}")

    # ------------------------------------------------------------------ properties for tests / renderers
    @property
    def poses(self) -> NDArray[np.float64]:
        """(N, 3) x [m], y [m], heading [rad] of every robot (a copy). Controllers must not read this."""
        return self._require_physics().poses.copy()

    @property
    def network(self) -> NetworkState:
        """The radio network after the last step (global view: for tests, renderers and analysis)."""
        self._require_physics()
        return self._net

    @property
    def ir(self) -> NDArray[np.float64]:
        """(N, 7) IR readings after the last step."""
        self._require_physics()
        return self._ir.copy()

    @property
    def ray_distances(self) -> NDArray[np.float64]:
        """(N, 7, rays) hit distance of every IR ray after the last step (capped at the IR range)."""
        self._require_physics()
        return self._rays.copy()

    @property
    def step_count(self) -> int:
        return self._step

    @property
    def metrics(self) -> dict[str, Any]:
        """Episode metrics so far (the same dict every agent's ``infos[agent]['metrics']`` holds)."""
        self._require_physics()
        return dict(self._metrics)

    def _require_physics(self) -> ArenaPhysics:
        if self._physics is None:
            raise RuntimeError("the environment has not been reset: call env.reset(seed=...) first")
        return self._physics

    # ------------------------------------------------------------------ reset
    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None):  # type: ignore[override]
        cfg = self.config
        n = cfg.n_robots
        if seed is not None:
            if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
                raise ValueError(f"seed must be a non-negative int or None, got {seed!r}")
            self._seed_seq = np.random.SeedSequence(int(seed))
        elif self._seed_seq is None:
            self._seed_seq = np.random.SeedSequence()  # fresh OS entropy; never global numpy state
        # Independent streams: placement, motor noise, IR noise, channel losses. Spawning from the same sequence
        # gives the next episode its own streams when reset() is called again without a seed.
        place, motor, irn, chan = self._seed_seq.spawn(4)
        self._rng_motor = np.random.default_rng(motor)
        self._rng_ir = np.random.default_rng(irn)
        self._rng_chan = np.random.default_rng(chan)
        self._np_random = np.random.default_rng(place)
        poses = self._initial_poses(options)
        self._physics = ArenaPhysics(cfg, poses)
        self.agents = list(self.possible_agents)
        self._step = 0
        self._outbox = []
        self._net_prev = NetworkState.empty(n)
        self._net = NetworkState.empty(n)
        self._metrics: dict[str, Any] = {
            "step": 0, "connected": False, "first_connection_step": None, "distance_m": 0.0, "collisions": 0,
        }
        self._distance = np.zeros(n)
        self._sense_and_route()
        self._phi = connectivity_progress(self._net.closest_to_sink_m, cfg.home_sink_distance_m, cfg.comm_range_m)
        self._metrics["connected"] = self._net.connected
        obs = self._observations()
        infos = self._infos(np.zeros(n, dtype=np.bool_), [[] for _ in range(n)])
        if self.render_mode == "human":
            self.render()
        return obs, infos

    def _initial_poses(self, options: dict[str, Any] | None) -> NDArray[np.float64]:
        cfg = self.config
        n = cfg.n_robots
        if options is not None and not isinstance(options, dict):
            raise TypeError(f"options must be a dict or None, got {type(options).__name__}")
        options = options or {}
        # Only 'poses' is read; other keys are ignored (PettingZoo's conformance test passes arbitrary options).
        hw, hh, r = cfg.arena_width_m / 2, cfg.arena_height_m / 2, cfg.robot_radius_m
        if "poses" in options:
            poses = np.array(options["poses"], dtype=np.float64)
            if poses.shape != (n, 3):
                raise ValueError(f"options['poses'] must have shape ({n}, 3) (x, y, heading), got {poses.shape}")
            if not np.isfinite(poses).all():
                raise ValueError("options['poses'] must be finite")
            out = (np.abs(poses[:, 0]) > hw - r + 1e-9) | (np.abs(poses[:, 1]) > hh - r + 1e-9)
            if out.any():
                raise ValueError(
                    f"options['poses']: robots {np.flatnonzero(out).tolist()} are not inside the arena "
                    f"(|x| <= {hw - r:g}, |y| <= {hh - r:g})"
                )
            d = np.hypot(poses[:, None, 0] - poses[None, :, 0], poses[:, None, 1] - poses[None, :, 1])
            d[np.diag_indices(n)] = np.inf
            if (d < 2 * r - 1e-9).any():
                i, j = np.argwhere(d < 2 * r - 1e-9)[0]
                raise ValueError(f"options['poses']: robots {i} and {j} overlap (centres {d[i, j]:.4f} m apart)")
            return poses
        rng = self._np_random
        assert rng is not None
        poses = np.empty((n, 3))
        # SPEC.md 1: x = -W/2 + 0.6 + U * 0.6364 (same for y), heading uniform; drawn robot by robot as (x, y, h).
        u = rng.random((n, 3))
        poses[:, 0] = -hw + cfg.placement_offset_m + u[:, 0] * cfg.placement_span_m
        poses[:, 1] = -hh + cfg.placement_offset_m + u[:, 1] * cfg.placement_span_m
        poses[:, 2] = (u[:, 2] * 2.0 - 1.0) * math.pi
        resolve_overlaps(poses, r, hw, hh, 10_000)  # ours: deterministic pushing apart, no initial overlap
        return poses

    # ------------------------------------------------------------------ step
    def step(self, actions: dict[AgentID, Any]):  # type: ignore[override]
        phys = self._require_physics()
        if not self.agents:
            raise RuntimeError("the episode is over (all agents terminated or truncated): call env.reset()")
        cfg = self.config
        n = cfg.n_robots
        act = self._parse_actions(actions)
        wheels = act * cfg.max_wheel_speed_mps
        if cfg.motor_noise_sd > 0.0:
            wheels *= 1.0 + cfg.motor_noise_sd * self._rng_motor.standard_normal((n, 2))
            np.clip(wheels, -cfg.max_wheel_speed_mps, cfg.max_wheel_speed_mps, out=wheels)
        before = phys.poses[:, :2].copy()
        phys.step(wheels)
        self._step += 1
        step_dist = np.hypot(phys.poses[:, 0] - before[:, 0], phys.poses[:, 1] - before[:, 1])
        self._distance += step_dist
        was_connected = self._metrics["first_connection_step"] is not None
        self._net_prev, self._net = self._net, self._net_prev
        self._sense_and_route()
        net = self._net
        collided = phys.wall_contact | phys.robot_contact
        first = net.connected and not was_connected
        m = self._metrics
        m["step"] = self._step
        m["connected"] = net.connected
        if first:
            m["first_connection_step"] = self._step
        m["distance_m"] = float(self._distance.sum())
        m["collisions"] += int(collided.sum())
        phi = connectivity_progress(net.closest_to_sink_m, cfg.home_sink_distance_m, cfg.comm_range_m)
        rew = step_rewards(cfg, self._phi, phi, first, collided)
        self._phi = phi
        obs = self._observations()
        inboxes = self._deliver()
        infos = self._infos(collided, inboxes)
        agents = self.agents
        rewards = dict(zip(agents, rew.tolist()))
        term = cfg.terminate_on_connection and net.connected
        trunc = (not term) and self._step >= cfg.max_cycles
        terminations = dict.fromkeys(agents, bool(term))
        truncations = dict.fromkeys(agents, bool(trunc))
        if term or trunc:
            self.agents = []
        if self.render_mode == "human":
            self.render()
        return obs, rewards, terminations, truncations, infos

    def _parse_actions(self, actions: dict[AgentID, Any]) -> NDArray[np.float64]:
        if not isinstance(actions, dict):
            raise TypeError(f"actions must be a dict {{agent_id: array of shape (2,)}}, got {type(actions).__name__}")
        agents = self.agents
        if len(actions) != len(agents) or any(a not in actions for a in agents):
            missing = [a for a in agents if a not in actions]
            extra = [a for a in actions if a not in self._index or a not in agents]
            parts = []
            if missing:
                parts.append(f"missing actions for {missing[:5]}{' ...' if len(missing) > 5 else ''}")
            if extra:
                parts.append(f"actions for unknown or inactive agents {extra[:5]}")
            raise KeyError("; ".join(parts) + f" (expected exactly the live agents thymio_0 .. thymio_{len(agents) - 1})")
        try:
            arr = np.array([actions[a] for a in agents])
            ok = arr.shape == (len(agents), 2)
        except (ValueError, TypeError):
            ok = False
        if not ok:
            for a in agents:
                s = np.shape(actions[a])
                if s != (2,):
                    raise ValueError(f"action for {a} has shape {s}: expected (2,) (left, right wheel in [-1, 1])")
            raise ValueError("each action must be an array of shape (2,) (left, right wheel in [-1, 1])")
        if arr.dtype.kind not in "fiu":
            raise TypeError(f"actions must be real numbers (float or int arrays), got dtype {arr.dtype}")
        arr = arr.astype(np.float64)
        if not np.isfinite(arr).all():
            bad = [agents[i] for i in np.flatnonzero(~np.isfinite(arr).all(axis=1))]
            raise ValueError(f"actions must be finite: NaN or inf for {bad[:5]}")
        # Values outside [-1, 1] are clipped (RL libraries sample unbounded Gaussians).
        np.clip(arr, -1.0, 1.0, out=arr)
        return arr

    # ------------------------------------------------------------------ sensing, network, observations
    def _sense_and_route(self) -> None:
        cfg = self.config
        phys = self._physics
        assert phys is not None
        ir_readings(phys.poses, self._geom, out=self._ir, rays_out=self._rays)
        if cfg.ir_noise_sd > 0.0:
            self._ir *= 1.0 + cfg.ir_noise_sd * self._rng_ir.standard_normal(self._ir.shape)
            np.clip(self._ir, 0.0, 1.0, out=self._ir)
        compute_network(phys.poses, self._home, self._sink, cfg.comm_range_m, cfg.optimal_range_m, cfg.routing,
                        previous=self._net_prev, out=self._net)

    def _observations(self) -> dict[AgentID, NDArray[np.float32]]:
        obs = np.empty((self.config.n_robots, self.layout.size), dtype=np.float32)
        obs[:, :7] = self._ir
        if self.layout.size > 7:
            net = self._net
            fill_comm_features(obs, 7, net.in_range, net.length, net.adj, net.on_longest, net.in_optimal_range)
        self._obs = obs
        return {a: obs[self._index[a]] for a in self.agents}

    def _deliver(self) -> list[list[tuple[int, Any]]]:
        n = self.config.n_robots
        inboxes: list[list[tuple[int, Any]]] = [[] for _ in range(n)]
        if not self._outbox:
            return inboxes
        cfg = self.config
        pos = self._require_physics().poses
        rng_range = cfg.broadcast_range_m
        for sender, payload in self._outbox:
            if rng_range is None:
                receivers = np.ones(n, dtype=np.bool_)
            else:
                d = np.hypot(pos[:, 0] - pos[sender, 0], pos[:, 1] - pos[sender, 1])
                receivers = d <= rng_range
            receivers[sender] = False
            if cfg.broadcast_loss > 0.0:
                receivers &= self._rng_chan.random(n) >= cfg.broadcast_loss
            for j in np.flatnonzero(receivers).tolist():
                inboxes[j].append((sender, payload))
        self._outbox = []
        return inboxes

    def _infos(self, collided: NDArray[np.bool_], inboxes: list[list[tuple[int, Any]]]) -> dict[AgentID, dict]:
        net = self._net
        ptr, idx, d = neighbour_lists(net.adj, net.dist)
        ptr_l, idx_l, d_l = ptr.tolist(), idx.tolist(), d.tolist()
        in_home, in_sink = net.in_range.tolist()
        len_h, len_s = net.length.tolist()
        on_h, on_s = net.on_longest.tolist()
        in_opt = net.in_optimal_range.tolist()
        coll = collided.tolist()
        route_h, route_s = net.route[0], net.route[1]
        metrics = self._metrics
        infos: dict[AgentID, dict] = {}
        index = self._index
        for a in self.agents:
            i = index[a]
            p0, p1 = ptr_l[i], ptr_l[i + 1]
            lh, ls = len_h[i], len_s[i]
            infos[a] = {
                "neighbours": tuple(idx_l[p0:p1]),
                "neighbour_distances": tuple(d_l[p0:p1]),
                "home_route": (HOME, *route_h[i, :lh].tolist()) if lh >= 0 else (),
                "sink_route": (SINK, *route_s[i, :ls].tolist()) if ls >= 0 else (),
                "in_home_range": in_home[i],
                "in_sink_range": in_sink[i],
                "on_longest_home_route": on_h[i],
                "on_longest_sink_route": on_s[i],
                "in_optimal_range": in_opt[i],
                "collided": coll[i],
                "inbox": inboxes[i],
                "metrics": metrics,
            }
        return infos

    # ------------------------------------------------------------------ channel
    def broadcast(self, agent: AgentID, payload: Any) -> None:
        """Queue ``payload`` from ``agent``; it is delivered in ``infos[receiver]['inbox']`` of the next step.

        Receivers are all other robots within ``broadcast_range_m`` of the sender (unlimited when None), each
        delivery lost with probability ``broadcast_loss``. Inbox entries are ``(sender_index, payload)``.
        """
        self._require_physics()
        self._check_agent_name(agent)
        if agent not in self.agents:
            raise ValueError(f"agent {agent!r} is not live: only live agents can broadcast")
        self._outbox.append((self._index[agent], payload))

    # ------------------------------------------------------------------ state, render
    def state(self) -> NDArray[np.float32]:
        """Global state for centralised critics: per robot (x/(W/2), y/(H/2), cos h, sin h), then all observations."""
        phys = self._require_physics()
        cfg = self.config
        p = phys.poses
        pose = np.stack([p[:, 0] / (cfg.arena_width_m / 2), p[:, 1] / (cfg.arena_height_m / 2),
                         np.cos(p[:, 2]), np.sin(p[:, 2])], axis=1)
        np.clip(pose, -1.0, 1.0, out=pose)
        return np.concatenate([pose.reshape(-1), self._obs.reshape(-1)]).astype(np.float32)

    def render(self) -> NDArray[np.uint8] | None:
        if self.render_mode is None:
            import gymnasium

            gymnasium.logger.warn("render() called without render_mode; pass render_mode='rgb_array' or 'human'")
            return None
        self._require_physics()
        if self._renderer is None:
            from .render import Renderer

            self._renderer = Renderer(self.config, human=self.render_mode == "human")
        return self._renderer.draw(self, show_ir=self.render_ir)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
