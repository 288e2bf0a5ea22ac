"""The swarm-relay ParallelEnv: glue between physics, sensors, comms, observations, rewards and rendering.

See :mod:`swarm_relay_env.swarm_relay_v0` for the environment's specification page.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray
from pettingzoo import ParallelEnv

from ._table import ArgTable
from .channel import Inboxes
from .comms import HOME, ROUTING_CODES, SINK, NetworkState, connectivity_progress
from .config import RelayConfig, make_config
from .fused import (
    KINEMATIC_TABLE_KINDS,
    PYMUNK_TABLE_KINDS,
    int_buffer_size,
    kinematic_step_table,
    prepare_actions,
    sense_route_observe,
    step_table,
)
from .observations import ObsLayout, layout_for
from .physics import ArenaPhysics, KinematicPhysics, make_physics, resolve_overlaps
from .sensors import SensorGeometry, ir_readings

__all__ = ["FLAG_NAMES", "HOME", "SINK", "ArrayStep", "SwarmRelayEnv"]

#: ``RelayConfig.physics`` -> its fused step kernel and the kinds of that kernel's argument table
_FUSED_STEPS = {"pymunk": (step_table, PYMUNK_TABLE_KINDS), "kinematic": (kinematic_step_table, KINEMATIC_TABLE_KINDS)}

AgentID = str
_F32 = np.dtype(np.float32)
_F64 = np.dtype(np.float64)

#: Rows of :attr:`ArrayStep.flags`: the per-robot booleans of the ``infos`` entries, in this order, then whether
#: the robot has a home route and a sink route (``bool(infos[agent]["home_route"])``, ``... ["sink_route"]``).
FLAG_NAMES = (
    "in_home_range", "in_sink_range", "on_longest_home_route", "on_longest_sink_route", "in_optimal_range",
    "collided", "has_home_route", "has_sink_route",
)


class ArrayStep(NamedTuple):
    """What :meth:`SwarmRelayEnv.step_arrays` returns: the step as arrays, row / column i for robot ``thymio_i``."""

    observations: NDArray[np.float32]
    """``(n_robots, obs_dim)``: row i is ``observations["thymio_i"]`` of :meth:`SwarmRelayEnv.step`."""
    rewards: NDArray[np.float64]
    """``(n_robots,)``: the rewards."""
    terminated: bool
    """The episode ended by full connectivity (every agent's termination flag)."""
    truncated: bool
    """The episode hit ``max_cycles`` (every agent's truncation flag)."""
    flags: NDArray[np.bool_]
    """``(8, n_robots)``: the infos' booleans and whether each robot has each route, rows in :data:`FLAG_NAMES`
    order (a copy)."""
    inboxes: Inboxes | None
    """Robot i's inbox at index i (``(sender_index, payload)`` pairs, as ``infos[agent]["inbox"]``); None when
    nothing was broadcast."""


class SwarmRelayEnv(ParallelEnv):
    """Thymio II robots that must form a multi-hop radio relay between Home and Sink (PettingZoo ParallelEnv)."""

    metadata = {
        "name": "swarm_relay_v0",
        "render_modes": ["human", "rgb_array"],
        "render_fps": 10,
        "is_parallelizable": True,
    }
    #: run a noise-free step as one compiled call (``fused.step_table``); False: one call per stage (the same
    #: results; benchmarks/bench_env.py uses it for its per-stage breakdown)
    _fuse_step = True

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
        self._physics: ArenaPhysics | KinematicPhysics | None = None
        #: the fused step of this config's physics (``fused.step_table`` or ``fused.kinematic_step_table``)
        self._step_fn = _FUSED_STEPS[self.config.physics][0]
        self._renderer: Any = None
        self._ir = np.zeros((n, 7), dtype=np.float64)
        self._rays = np.zeros((n, 7, cfg.ir_rays_per_sensor), dtype=np.float64)
        self._net = NetworkState.empty(n)
        self._net_prev = NetworkState.empty(n)
        self._outbox: list[tuple[int, Any]] = []
        self._obs = np.zeros((n, self.layout.size), dtype=np.float32)
        self._step = 0
        # Per-step constants and buffers of the fused kernels (see swarm_relay_env.fused).
        self._station = np.array([cfg.home_xy, cfg.sink_xy], dtype=np.float64)
        self._routing_code = ROUTING_CODES[cfg.routing]
        self._flags = np.zeros((len(FLAG_NAMES), n), dtype=np.bool_)
        self._ibuf = np.zeros(int_buffer_size(n), dtype=np.int64)
        self._dbuf = np.zeros(max(n * (n - 1), 1), dtype=np.float64)
        self._wheels = np.zeros((n, 2), dtype=np.float64)
        self._max_speed = float(cfg.max_wheel_speed_mps)
        self._home_sink_m = cfg.home_sink_distance_m
        #: what connectivity_progress and reward_pair read from the config, for _advance
        self._reward_consts = (cfg.home_sink_distance_m - cfg.comm_range_m, cfg.comm_range_m, cfg.reward_shaping,
                               cfg.reward_shaping_gamma, cfg.reward_success, cfg.reward_time, cfg.reward_collision)
        self._sense_args: dict[int, tuple] = {}
        self._fused_args: dict[int, tuple] | None = None
        self._fused_tables: dict[int, tuple] | None = None
        self._fused_tables_arrays: dict[int, tuple] | None = None
        self._arg_tables: list[ArgTable] | None = None
        self._n_collided = 0
        self._n_nb = 0
        self._n_ints = 0
        self._delayed: NDArray[np.float64] | None = None
        self._delay_pos = 0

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

    def _require_physics(self) -> ArenaPhysics | KinematicPhysics:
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
        self._physics = make_physics(cfg, poses)
        self.agents = list(self.possible_agents)
        self._step = 0
        self._outbox = []
        self._net_prev = NetworkState.empty(n)
        self._net = NetworkState.empty(n)
        self._metrics: dict[str, Any] = {
            "step": 0, "connected": False, "first_connection_step": None, "distance_m": 0.0, "collisions": 0,
        }
        self._distance = self._physics.distance  # per robot, zero at reset (the physics is new)
        # actuation_delay_steps: the commands not yet applied, a ring buffer (oldest at _delay_pos)
        k = cfg.actuation_delay_steps
        self._delayed = np.zeros((k, n, 2), dtype=np.float64) if k > 0 else None
        self._delay_pos = 0
        self._bind_kernel_args()
        self._sense_and_route(use_contacts=False)
        self._phi = connectivity_progress(self._net.closest_to_sink_m, cfg.home_sink_distance_m, cfg.comm_range_m)
        self._metrics["connected"] = self._net.connected
        obs = self._observations()
        infos = self._infos([[] for _ in range(n)])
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
        agents = self.agents
        if self._physics is None:
            self._require_physics()
        if not agents:
            raise RuntimeError("the episode is over (all agents terminated or truncated): call env.reset()")
        fused = self._fused_args
        arr = self._action_array(actions) if fused is not None else None
        r_free, r_hit, term, trunc = self._advance(arr, actions)
        all_live = agents == self.possible_agents  # always, unless a caller edited env.agents
        obs = self._observations(all_live)
        infos = self._infos(self._deliver(), all_live)
        if self._n_collided == 0:
            rewards = dict.fromkeys(agents, r_free)
        else:
            collided = self._flag_lists[5]
            if all_live:
                rewards = {a: r_hit if c else r_free for a, c in zip(agents, collided)}
            else:
                index = self._index
                rewards = {a: r_hit if collided[index[a]] else r_free for a in agents}
        terminations = dict.fromkeys(agents, term)
        truncations = dict.fromkeys(agents, trunc)
        if term or trunc:
            self.agents = []
        if self.render_mode == "human":
            self.render()
        return obs, rewards, terminations, truncations, infos

    def step_arrays(self, actions: NDArray[np.floating] | NDArray[np.integer]) -> ArrayStep:
        """:meth:`step` without the dicts, for controllers that act for the whole swarm at once.

        ``actions`` is an ``(n_robots, 2)`` array, row i for robot i (``thymio_i``); everything else is as in
        :meth:`step` (the same checks and messages, the same physics, the same random draws), so an episode
        driven through ``step_arrays`` is bit-identical to one driven through ``step``. Returns an
        :class:`ArrayStep`: the observations as one ``(n_robots, obs_dim)`` array, the rewards, the two episode
        flags, robot i's flags (:data:`FLAG_NAMES`) and inbox. The per-agent ``infos`` (neighbour lists, routes)
        are not built; ``env.metrics`` has the episode metrics. All agents must be live (they always are unless a
        caller edited ``env.agents``).
        """
        agents = self.agents
        if self._physics is None:
            self._require_physics()
        if not agents:
            raise RuntimeError("the episode is over (all agents terminated or truncated): call env.reset()")
        if agents != self.possible_agents:
            raise RuntimeError("step_arrays needs every agent live (env.agents was edited): use env.step")
        n = self.config.n_robots
        arr = actions if type(actions) is np.ndarray else None
        if arr is not None and arr.shape == (n, 2) and (arr.dtype is _F32 or arr.dtype is _F64):
            fast = arr if self._fused_args is not None else None
        else:
            try:
                arr = np.asarray(actions)
            except (TypeError, ValueError) as exc:
                raise TypeError(f"step_arrays needs an array of shape ({n}, 2), got {type(actions).__name__}") from exc
            if arr.shape != (n, 2):
                raise ValueError(f"actions must have shape ({n}, 2) (row i: left, right wheel of thymio_i), "
                                 f"got {arr.shape}")
            if arr.dtype.kind not in "fiu":
                raise TypeError(f"actions must be real numbers (float or int arrays), got dtype {arr.dtype}")
            if arr.dtype.kind in "iu":
                arr = arr.astype(np.float64)
            fast = arr if self._fused_args is not None else None
        r_free, r_hit, term, trunc = self._advance(fast, None if fast is not None else dict(zip(agents, arr)),
                                                   self._fused_tables_arrays)
        flags = self._flags.copy()
        rewards = np.where(flags[5], r_hit, r_free) if self._n_collided else np.full(n, r_free)
        inboxes = self._deliver()
        if term or trunc:
            self.agents = []
        if self.render_mode == "human":
            self.render()
        return ArrayStep(self._obs, rewards, term, trunc, flags, inboxes)

    def reset_arrays(self, seed: int | None = None, options: dict[str, Any] | None = None) -> ArrayStep:
        """:meth:`reset`, returning what :meth:`step_arrays` returns (rewards 0, no inbox, episode not over)."""
        self.reset(seed=seed, options=options)
        n = self.config.n_robots
        return ArrayStep(self._obs, np.zeros(n), False, False, self._flags.copy(), None)

    def _advance(self, arr: NDArray[np.float32] | NDArray[np.float64] | None, actions: Any,
                 fused: dict[int, tuple] | None = None) -> tuple[float, float, bool, bool]:
        """One step of the world (physics, sensing, network, metrics) from ``arr`` (the fused path, when not
        None) or else ``actions`` (validated); returns (reward without collision, with collision, terminated,
        truncated). ``fused``: the fused kernel's argument tables (default ``_fused_tables``, which also fill the
        arrays the infos are built from)."""
        phys = self._physics
        cfg = self.config
        m = self._metrics
        was_connected = m["first_connection_step"] is not None
        if self._delayed is not None:
            arr, actions = self._delay_actions(arr, actions)
        ok = False
        if arr is not None:
            if fused is None:
                fused = self._fused_tables
            # noise-free: actions, physics, sensors, network, observations in one compiled call (the same
            # functions as below, in the same order); the network buffers swap only once it succeeded
            obs = np.empty(self._obs.shape, dtype=np.float32)
            res = self._net_prev
            ok, pen, n_out, fix, dist_sum, connected, closest, n_coll, n_nb, n_ints = self._step_fn(
                arr, obs, *fused[id(res)])
            if ok:
                phys.finish_step(pen, n_out, fix, dist_sum)
                self._net_prev, self._net = self._net, res
                # _store_sensed, inline
                res.connected = bool(connected)
                res.closest_to_sink_m = float(closest)
                self._obs = obs
                self._n_collided, self._n_nb, self._n_ints = n_coll, n_nb, n_ints
        if not ok:
            if actions is None:  # the array path's NaN/inf: the dict checks word the error
                actions = dict(zip(self.agents, arr))
            wheels = self._parse_actions(actions)  # limited and scaled to m/s; raises on invalid actions
            if cfg.motor_noise_sd > 0.0:
                wheels *= 1.0 + cfg.motor_noise_sd * self._rng_motor.standard_normal((cfg.n_robots, 2))
                np.clip(wheels, -cfg.max_wheel_speed_mps, cfg.max_wheel_speed_mps, out=wheels)
            phys.step(wheels)  # also adds this step's travel to self._distance (phys.distance)
            self._net_prev, self._net = self._net, self._net_prev
            self._sense_and_route()
        self._step = step = self._step + 1
        net = self._net
        connected = net.connected
        first = connected and not was_connected
        m["step"] = step
        m["connected"] = connected
        if first:
            m["first_connection_step"] = step
        m["distance_m"] = phys.distance_sum  # float(self._distance.sum()), summed as numpy sums
        m["collisions"] += self._n_collided
        # connectivity_progress and reward_pair, inline (the same operations; tests/env/test_rewards_channel_render)
        span, comm_range, shaping, gamma, success, time_cost, collision = self._reward_consts
        if span <= 0.0:
            phi = 1.0
        else:
            phi = float(min(1.0, max(0.0, 1.0 - (net.closest_to_sink_m - comm_range) / span)))
        team = shaping * (gamma * phi - self._phi)
        if first:
            team += success
        r_free = float(team - time_cost)
        r_hit = float(r_free - collision)
        self._phi = phi
        term = bool(cfg.terminate_on_connection and connected)
        trunc = (not term) and step >= cfg.max_cycles
        return r_free, r_hit, term, trunc

    def _delay_actions(self, arr: NDArray[np.float32] | NDArray[np.float64] | None, actions: Any
                       ) -> tuple[NDArray[np.float64] | None, Any]:
        """``actuation_delay_steps``: check this step's actions now, queue them, and return the ones issued
        ``actuation_delay_steps`` steps ago (zeros at first) as ``_advance``'s ``(arr, actions)``."""
        if arr is not None:
            if not np.isfinite(arr).all():  # the dict checks word the error
                self._check_actions(dict(zip(self.agents, arr)))
            now = np.clip(arr.astype(np.float64), -1.0, 1.0)
        else:
            now = self._check_actions(actions)
        queue = self._delayed
        k = self._delay_pos
        out = queue[k].copy()
        queue[k] = now
        self._delay_pos = (k + 1) % queue.shape[0]
        if self._fused_args is not None:
            return out, None
        return None, dict(zip(self.agents, out))

    def _action_array(self, actions: dict[AgentID, Any]) -> NDArray[np.float32] | NDArray[np.float64] | None:
        """The actions as an (N, 2) float32 or float64 array in agent order, if they are a plain dict of exactly
        the live agents holding real arrays of shape (2,); None otherwise (NaN/inf are not checked here)."""
        agents = self.agents
        if type(actions) is not dict or len(actions) != len(agents):
            return None
        try:
            arr = np.array(list(map(actions.__getitem__, agents)))
        except (KeyError, ValueError, TypeError):
            return None
        if arr.shape != self._wheels.shape:
            return None
        dt = arr.dtype
        if dt is _F32 or dt is _F64:
            return arr
        if dt.kind in "iu":
            return arr.astype(np.float64)
        return None

    def _parse_actions(self, actions: dict[AgentID, Any]) -> NDArray[np.float64]:
        """Validated wheel speeds (N, 2) in m/s: actions clipped into [-1, 1] times ``max_wheel_speed_mps``.

        A fast path handles the common case (:meth:`_action_array`, then ``fused.prepare_actions``); everything
        else, and every error, goes through :meth:`_check_actions`, which raises the messages.
        """
        arr = self._action_array(actions)
        if arr is not None and prepare_actions(arr, self._max_speed, self._wheels):
            return self._wheels
        return self._check_actions(actions) * self.config.max_wheel_speed_mps

    def _check_actions(self, actions: dict[AgentID, Any]) -> NDArray[np.float64]:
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
    def _bind_kernel_args(self) -> None:
        """The argument tuples of the compiled kernels for this episode (they hold the same arrays all episode).

        ``_sense_args``: those of ``sense_route_observe`` but the observation array, one per order of the two
        network buffers (``_net`` and ``_net_prev`` swap every step), keyed by ``id`` of the buffer it writes.
        ``_fused_args``: likewise for the fused step after the actions (physics then sense arguments); None when
        the step must run stage by stage (motor or IR noise draws in between, ``_fuse_step`` False, or pymunk
        internals that ``physics._step_kernel`` does not know).
        """
        cfg = self.config
        phys = self._physics
        assert phys is not None
        g = self._geom
        head = (phys.poses, g.mount_cs, g.ray_cs, g.radius, g.range, g.top_k, g.half_w, g.half_h, g.detect_robots,
                not cfg.ir_noise_sd > 0.0, self._ir, self._rays, self._station, float(cfg.comm_range_m),
                float(cfg.optimal_range_m), self._routing_code)
        self._sense_args = {}
        for prev, res in ((self._net_prev, self._net), (self._net, self._net_prev)):
            self._sense_args[id(res)] = head + (
                prev.route, prev.length, res.route, res.length, res.adj, res.dist, res.in_range, res.on_longest,
                res.in_optimal_range, res.home_component, phys.contacts, True, self._flags, self._ibuf, self._dbuf,
            )
        fuse = (self._fuse_step and phys.kernel_args is not None and cfg.motor_noise_sd == 0.0
                and cfg.ir_noise_sd == 0.0)
        self._fused_args = ({k: phys.kernel_args + v for k, v in self._sense_args.items()} if fuse else None)
        # the fused kernel takes them as argument tables (fused._table), one per buffer order; step_arrays builds
        # no infos, so its tables have empty info buffers (nothing is written to them)
        self._fused_tables = self._fused_tables_arrays = self._arg_tables = None
        if fuse:
            kinds = _FUSED_STEPS[cfg.physics][1]
            head = (self._max_speed, self._wheels)
            no_infos = (np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.float64))
            self._arg_tables = []  # each table holds the arrays its addresses point to
            self._fused_tables, self._fused_tables_arrays = {}, {}
            for k, v in self._fused_args.items():
                for out, args in ((self._fused_tables, v), (self._fused_tables_arrays, v[:-2] + no_infos)):
                    table = ArgTable(head + args, kinds)
                    self._arg_tables.append(table)
                    out[k] = table.args

    def _sense_and_route(self, use_contacts: bool = True) -> None:
        """IR readings, network, a new observation array and the infos' arrays, in one compiled call.

        Same results as ``ir_readings`` (then the IR noise), ``compute_network``, ``fill_comm_features`` and
        ``neighbour_lists`` one after the other (see :mod:`swarm_relay_env.fused`). ``use_contacts``: whether the
        physics' contact flags of the last step count as collisions (False at reset).
        """
        cfg = self.config
        res = self._net
        if cfg.ir_noise_sd > 0.0:
            ir_readings(self._physics.poses, self._geom, out=self._ir, rays_out=self._rays)
            self._ir *= 1.0 + cfg.ir_noise_sd * self._rng_ir.standard_normal(self._ir.shape)
            np.clip(self._ir, 0.0, 1.0, out=self._ir)
        args = self._sense_args[id(res)]
        if not use_contacts:
            args = args[:-4] + (False,) + args[-3:]
        obs = np.empty(self._obs.shape, dtype=np.float32)
        self._store_sensed(obs, *sense_route_observe(*args, obs))

    def _store_sensed(self, obs: NDArray[np.float32], connected: bool, closest: float, n_collided: int, n_nb: int,
                      n_ints: int) -> None:
        """Keep what ``sense_route_observe`` returned (``self._net`` is the network it wrote)."""
        res = self._net
        res.connected = bool(connected)
        res.closest_to_sink_m = float(closest)
        self._obs = obs
        self._n_collided, self._n_nb, self._n_ints = n_collided, n_nb, n_ints

    def _observations(self, all_live: bool | None = None) -> dict[AgentID, NDArray[np.float32]]:
        """The observation dict: one row view of the array the last :meth:`_sense_and_route` filled per agent.

        ``all_live``: ``self.agents == self.possible_agents`` when the caller knows it.
        """
        obs = self._obs
        agents = self.agents
        if all_live if all_live is not None else agents == self.possible_agents:
            return dict(zip(agents, obs))
        return {a: obs[self._index[a]] for a in agents}

    def _deliver(self) -> Inboxes | None:
        """Every robot's inbox (:class:`~swarm_relay_env.channel.Inboxes`), or None when nothing was broadcast
        (no channel draws either)."""
        if not self._outbox:
            return None
        n = self.config.n_robots
        cfg = self.config
        outbox = self._outbox
        self._outbox = []
        m = len(outbox)
        senders = np.fromiter((s for s, _ in outbox), dtype=np.int64, count=m)
        rng_range = cfg.broadcast_range_m
        if rng_range is None:
            received = np.ones((m, n), dtype=np.bool_)
        else:
            pos = self._require_physics().poses
            d = np.hypot(pos[None, :, 0] - pos[senders, 0][:, None], pos[None, :, 1] - pos[senders, 1][:, None])
            received = d <= rng_range
        received[np.arange(m), senders] = False
        if cfg.broadcast_loss > 0.0:
            # one draw per (message, robot), message by message, as the channel has always drawn them
            received &= self._rng_chan.random((m, n)) >= cfg.broadcast_loss
        return Inboxes(outbox, received)

    def _infos(self, inboxes: Inboxes | None, all_live: bool | None = None
               ) -> dict[AgentID, dict]:
        """Per-agent infos from the arrays the last :meth:`_sense_and_route` filled (see ``fused``).

        ``inboxes``: robot i's inbox list at index i (:meth:`_deliver`); None when no message was sent (every inbox a
        new empty list).
        ``all_live``: ``self.agents == self.possible_agents`` when the caller knows it.
        """
        n = self.config.n_robots
        n_nb, n_ints = self._n_nb, self._n_ints
        # slices of a tuple are tuples: neighbours and routes without a tuple() call each
        tup = tuple(self._ibuf[:n_ints].tolist())
        dists = tuple(self._dbuf[:n_nb].tolist())
        nb_ptr = tup[n_ints - 3 * n - 2:n_ints - 2 * n - 1]
        r_ptr = tup[n_ints - 2 * n - 1:]
        self._flag_lists = self._flags[:6].tolist()
        in_home, in_sink, on_h, on_s, in_opt, coll = self._flag_lists
        metrics = self._metrics
        agents = self.agents
        if inboxes is None:
            inboxes = iter(list, None)  # endless new empty lists (zip stops at the agents)
        if all_live if all_live is not None else agents == self.possible_agents:
            return {
                a: {
                    "neighbours": tup[p0:p1],
                    "neighbour_distances": dists[p0:p1],
                    "home_route": tup[r0:r1],
                    "sink_route": tup[r1:r2],
                    "in_home_range": ih,
                    "in_sink_range": is_,
                    "on_longest_home_route": oh,
                    "on_longest_sink_route": os_,
                    "in_optimal_range": io,
                    "collided": c,
                    "inbox": box,
                    "metrics": metrics,
                }
                for a, p0, p1, r0, r1, r2, ih, is_, oh, os_, io, c, box in zip(
                    agents, nb_ptr, nb_ptr[1:], r_ptr[0::2], r_ptr[1::2], r_ptr[2::2], in_home, in_sink, on_h,
                    on_s, in_opt, coll, inboxes,
                )
            }
        if inboxes is None:
            inboxes = [[] for _ in range(n)]
        infos: dict[AgentID, dict] = {}
        index = self._index
        for a in agents:
            i = index[a]
            p0, p1 = nb_ptr[i], nb_ptr[i + 1]
            r0, r1, r2 = r_ptr[2 * i], r_ptr[2 * i + 1], r_ptr[2 * i + 2]
            infos[a] = {
                "neighbours": tup[p0:p1],
                "neighbour_distances": dists[p0:p1],
                "home_route": tup[r0:r1],
                "sink_route": tup[r1:r2],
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

    # ------------------------------------------------------------------ copies
    _KERNEL_ARGS = ("_sense_args", "_fused_args", "_fused_tables", "_fused_tables_arrays", "_arg_tables")

    def __getstate__(self) -> dict[str, Any]:
        """Copies and pickles leave out the kernels' argument tuples and tables (they are keyed by buffer ids and
        hold raw addresses); :meth:`__setstate__` binds them to the copy's own buffers. (The pymunk physics
        cannot be copied: pymunk's batch buffers are C data. ``physics='kinematic'`` envs can.)"""
        state = self.__dict__.copy()
        for name in self._KERNEL_ARGS:
            state[name] = None
        state["_renderer"] = None
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._sense_args = {}
        if self._physics is not None:
            self._bind_kernel_args()

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
