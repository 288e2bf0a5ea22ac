"""The swarm-relay ParallelEnv: glue between physics, sensors, comms, observations, rewards and rendering.

See :mod:`swarm_relay_env.swarm_relay_v0` for the environment's specification page.
"""

from __future__ import annotations

from typing import Any, ClassVar, NamedTuple

import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray
from pettingzoo import ParallelEnv

from . import fused as _f
from .channel import Inboxes
from .comms import HOME, SINK, NetworkState
from .config import RelayConfig, make_config
from .observations import ObsLayout, layout_for
from .physics import ArenaPhysics, KinematicPhysics
from .scenarios import scenario_config
from .snapshot import Snapshot
from .vector import Core, _Guard

__all__ = ["FLAG_NAMES", "HOME", "SINK", "ArrayStep", "SwarmRelayEnv"]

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
    """Thymio II robots that must form a multi-hop radio relay between Home and Sink (PettingZoo ParallelEnv).

    A step is one call of the batched compiled step (:func:`swarm_relay_env.fused.batch_step`) on a batch of one
    arena (:class:`swarm_relay_env.vector.Core`), the same code the batched env runs for B arenas. One env must
    not be used from two threads at once: a call while another thread is inside ``reset`` / ``step`` raises
    ``RuntimeError`` ("env is in use by another thread"). ``config`` is fixed for the env's life.
    """

    metadata: ClassVar[dict[str, Any]] = {
        "name": "swarm_relay_v0",
        "render_modes": ["human", "rgb_array"],
        "render_fps": 10,
        "is_parallelizable": True,
    }

    def __init__(
        self, config: RelayConfig | None = None, *, render_mode: str | None = None, arena: str | None = None,
        n_robots: int | None = None, render_ir: bool = False, scenario: str | None = None, **overrides: Any,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode={render_mode!r} is unknown: allowed values are None, 'human', 'rgb_array'")
        cfg = _build_config(config, scenario, arena, n_robots, overrides)
        self._config: RelayConfig = cfg
        self.render_mode = render_mode
        self.render_ir = bool(render_ir)
        n = cfg.n_robots
        self._possible: list[AgentID] = cfg.agent_ids  # robot i is agent i: possible_agents hands out copies
        self._index = {a: i for i, a in enumerate(self._possible)}
        self.agents: list[AgentID] = []
        self.layout: ObsLayout = layout_for(cfg.observation_mode)
        self._obs_space = spaces.Box(self.layout.low, self.layout.high, dtype=np.float32)
        self._act_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.observation_spaces = dict.fromkeys(self._possible, self._obs_space)
        self.action_spaces = dict.fromkeys(self._possible, self._act_space)
        pose_low = np.tile(np.array([-1.0, -1.0, -1.0, -1.0], dtype=np.float32), n)
        self.state_space = spaces.Box(
            np.concatenate([pose_low, np.tile(self.layout.low, n)]),
            np.concatenate([-pose_low, np.tile(self.layout.high, n)]),
            dtype=np.float32,
        )
        self._renderer: Any = None
        self._guard = _Guard()
        self._core = Core(cfg, 1)
        self._isc0 = self._core.isc[0]  # arena 0's int scalars and flags (views of the batch's buffers)
        self._flags0 = self._core.flags[0]
        self._live = False
        self._obs = np.zeros((n, self.layout.size), dtype=np.float32)  # what the last reset returned
        self._n_robots = n

    @property
    def config(self) -> RelayConfig:
        """The scenario (read-only: the env's buffers are sized for it; make a new env for another config)."""
        return self._config

    @config.setter
    def config(self, value: Any) -> None:
        raise AttributeError("env.config is fixed for the env's life (its buffers are sized for it): build a new "
                             "env, e.g. swarm_relay_v0.parallel_env(config=dataclasses.replace(env.config, ...))")

    @property
    def possible_agents(self) -> list[AgentID]:
        """``thymio_0 .. thymio_{N-1}`` (a new list: robot i is agent i for the env's life, so editing it changes
        nothing)."""
        return list(self._possible)

    @possible_agents.setter
    def possible_agents(self, value: Any) -> None:
        raise AttributeError("env.possible_agents is fixed for the env's life (robot i is thymio_i): build a new env "
                             "for another number of robots")

    # ------------------------------------------------------------------ spaces
    def observation_space(self, agent: AgentID) -> spaces.Box:
        self._check_agent_name(agent)
        return self._obs_space

    def action_space(self, agent: AgentID) -> spaces.Box:
        self._check_agent_name(agent)
        return self._act_space

    def _check_agent_name(self, agent: AgentID) -> None:
        if agent not in self._index:
            raise KeyError(f"unknown agent {agent!r}: agents are thymio_0 .. thymio_{self._n_robots - 1}")

    # ------------------------------------------------------------------ properties for tests / renderers
    @property
    def poses(self) -> NDArray[np.float64]:
        """(N, 3) x [m], y [m], heading [rad] of every robot (a copy). Controllers must not read this."""
        self._require_reset()
        return self._core.poses[0].copy()

    @property
    def network(self) -> NetworkState:
        """The radio network after the last step (global view: for tests, renderers and analysis); its arrays
        are read-only copies."""
        self._require_reset()
        return self._core.network(0)

    @property
    def ir(self) -> NDArray[np.float64]:
        """(N, 7) IR readings after the last step."""
        self._require_reset()
        return self._core.ir[0].copy()

    @property
    def ray_distances(self) -> NDArray[np.float64]:
        """(N, 7, rays) hit distance of every IR ray after the last step (capped at the IR range)."""
        self._require_reset()
        return self._core.ray_distances(0)

    @property
    def step_count(self) -> int:
        return int(self._core.isc[0, _f.IS_STEP])

    @property
    def metrics(self) -> dict[str, Any]:
        """Episode metrics so far (a new dict: ``step``, ``connected``, ``first_connection_step``, ``distance_m``,
        ``collisions``)."""
        self._require_reset()
        return self._core.metrics(0)

    @property
    def faults(self) -> NDArray[np.int64]:
        """(N,) every robot's fault code (``swarm_relay_env.faults.FAULT_NAMES``; 0: healthy), a copy. Global view
        for analysis and pictures: controllers must not read it (a real robot learns of a failure only by no
        longer hearing its neighbour)."""
        self._require_reset()
        return self._core.fault[0].copy()

    @property
    def maintenance(self) -> dict[str, Any]:
        """The episode's maintenance metrics so far (``track_maintenance=True``; a new dict, keys in
        :mod:`swarm_relay_env.maintenance`)."""
        self._require_reset()
        maint = self._core.maint
        if maint is None:
            raise RuntimeError("maintenance metrics are off: build the env with track_maintenance=True (or a "
                               "maintenance scenario, e.g. scenario='maintenance-4x4')")
        return maint.summary(0)

    @property
    def _physics(self) -> ArenaPhysics | KinematicPhysics | None:
        return self._core.physics[0]

    @property
    def _phi(self) -> float:
        """The connectivity potential after the last step (``comms.connectivity_progress``)."""
        return float(self._core.fsc[0, _f.FS_PHI])

    @property
    def _delayed(self) -> NDArray[np.float64] | None:
        """``actuation_delay_steps``: the queued commands (slot ``k`` is used ``k`` steps after the next slot)."""
        return self._core.queue[0] if self._core.delay else None

    def _require_reset(self) -> None:
        if self._core.physics[0] is None:
            raise RuntimeError("the environment has not been reset: call env.reset(seed=...) first")

    # ------------------------------------------------------------------ reset
    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None):  # type: ignore[override]
        with self._guard:
            self._reset(seed, options, True)
            obs = dict(zip(self.agents, self._obs))
            infos = self._infos(None, self._core.metrics(0))
        if self.render_mode == "human":
            self.render()
        return obs, infos

    def reset_arrays(self, seed: int | None = None, options: dict[str, Any] | None = None) -> ArrayStep:
        """:meth:`reset`, returning what :meth:`step_arrays` returns (rewards 0, no inbox, episode not over)."""
        with self._guard:
            self._reset(seed, options, False)
            out = ArrayStep(self._obs, np.zeros(self._n_robots), False, False, self._core.flags[0].copy(), None)
        if self.render_mode == "human":
            self.render()
        return out

    def _reset(self, seed: Any, options: Any, infos: bool) -> None:
        if options is not None and not isinstance(options, dict):
            raise TypeError(f"options must be a dict or None, got {type(options).__name__}")
        core = self._core
        core.seed_arena(0, seed)
        # Only 'poses' is read; other keys are ignored (PettingZoo's conformance test passes arbitrary options).
        self._place(core.initial_poses(0, (options or {}).get("poses")), infos)

    def _place(self, p: NDArray[np.float64], infos: bool) -> None:
        core = self._core
        self.agents = []
        self._live = False
        core.place_arena(0, p, infos)
        obs, _rew = core.run(None)
        self._obs = obs[0]
        core.isc[0, _f.IS_MODE] = _f.MODE_STEP
        self.agents = list(self._possible)
        self._live = True

    # ------------------------------------------------------------------ step
    def step(self, actions: dict[AgentID, Any]):  # type: ignore[override]
        with self._guard:
            self._check_live()
            arr = self._action_array(actions)
            if arr is None:
                arr = self._check_actions(actions)
            core = self._core
            core.isc[0, _f.IS_INFOS] = 1
            obs_b, _rew = core.run(arr[None], _ONE)
            obs = obs_b[0]
            agents = self.agents
            isc = core.isc[0]
            metrics = core.metrics(0)
            infos = self._infos(core.deliver(0), metrics)
            fsc = core.fsc[0]
            r_free = float(fsc[_f.FS_RFREE])
            if isc[_f.IS_NCOLL] == 0:
                rewards = dict.fromkeys(agents, r_free)
            else:
                r_hit = float(fsc[_f.FS_RHIT])
                rewards = {a: r_hit if c else r_free for a, c in zip(agents, self._flag_lists[5])}
            term, trunc = bool(isc[_f.IS_TERM]), bool(isc[_f.IS_TRUNC])
            observations = dict(zip(agents, obs))
            terminations = dict.fromkeys(agents, term)
            truncations = dict.fromkeys(agents, trunc)
            if term or trunc:
                self._end()
        if self.render_mode == "human":
            self.render()
        return observations, rewards, terminations, truncations, infos

    def step_arrays(self, actions: NDArray[np.floating] | NDArray[np.integer]) -> ArrayStep:
        """:meth:`step` without the dicts, for controllers that act for the whole swarm at once.

        ``actions`` is an ``(n_robots, 2)`` array, row i for robot i (``thymio_i``); everything else is as in
        :meth:`step` (the same checks and messages, the same physics, the same random draws), so an episode
        driven through ``step_arrays`` is bit-identical to one driven through ``step``. Returns an
        :class:`ArrayStep`: the observations as one ``(n_robots, obs_dim)`` array, the rewards, the two episode
        flags, robot i's flags (:data:`FLAG_NAMES`) and inbox. The per-agent ``infos`` (neighbour lists, routes)
        are not built; ``env.metrics`` has the episode metrics. Any real dtype is accepted (float16, big-endian
        and integer arrays are converted).
        """
        lock = self._guard._lock  # the guard, inline (the hot path)
        if not lock.acquire(blocking=False):
            raise _Guard.in_use()
        try:
            agents = self.agents
            if not self._live or type(agents) is not list or agents != self._possible:
                self._check_live()
            n = self._n_robots
            arr = actions if type(actions) is np.ndarray else None
            if arr is None or arr.shape != (n, 2) or not (arr.dtype is _F32 or arr.dtype is _F64) \
                    or not arr.flags.c_contiguous:
                arr = _as_action_array(actions, n)
            core = self._core
            isc = self._isc0
            isc[_f.IS_INFOS] = 0
            obs_b, rew_b = core.run(arr[None], _ONE)
            obs = obs_b[0]
            term, trunc = isc[_f.IS_TERM] != 0, isc[_f.IS_TRUNC] != 0
            out = ArrayStep(obs, rew_b[0], bool(term), bool(trunc), self._flags0.copy(),
                            core.deliver(0) if core.outbox[0] else None)
            if term or trunc:
                self._end()
        finally:
            lock.release()
        if self.render_mode == "human":
            self.render()
        return out

    def _check_live(self) -> None:
        """The episode runs and ``env.agents`` is intact (checked before anything moves)."""
        if not self._live:
            if self._core.physics[0] is None:
                raise RuntimeError("the environment has not been reset: call env.reset(seed=...) first")
            raise RuntimeError("the episode is over (all agents terminated or truncated): call env.reset()")
        if type(self.agents) is not list or self.agents != self._possible:
            raise RuntimeError(
                "env.agents was edited: step needs every agent live while the episode runs (env.agents is the env's "
                "own list; read it, do not change it), so nothing was stepped; call env.reset() to start again")

    def _end(self) -> None:
        self.agents = []
        self._live = False

    def _action_array(self, actions: Any) -> NDArray[np.float32] | NDArray[np.float64] | None:
        """The actions as an (N, 2) float32 or float64 array in agent order, if they are a plain dict of exactly
        the live agents holding real arrays of shape (2,); None otherwise (NaN/inf are not checked here)."""
        agents = self.agents
        if type(actions) is not dict or len(actions) != len(agents):
            return None
        try:
            arr = np.array(list(map(actions.__getitem__, agents)))
        except (KeyError, ValueError, TypeError):
            return None
        if arr.shape != (self._n_robots, 2):
            return None
        dt = arr.dtype
        if dt is _F32 or dt is _F64:
            return arr
        if dt.kind in "iuf":
            return arr.astype(np.float64)
        return None

    def _check_actions(self, actions: Any) -> NDArray[np.float64]:
        """The actions of :meth:`step` as an (N, 2) float64 array, or the error that says what is wrong."""
        if actions is None:
            raise TypeError("actions must be a dict {agent_id: array of shape (2,)} for every live agent, got None "
                            "(step(None) is not a no-op: give every agent an action, e.g. zeros to stand still)")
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
        return arr

    # ------------------------------------------------------------------ infos
    def _infos(self, inboxes: Inboxes | None, metrics: dict[str, Any]) -> dict[AgentID, dict]:
        """Per-agent infos from the buffers the last step filled (see ``fused.sense_route_observe``).

        ``inboxes``: robot i's inbox list at index i; None when no message was sent (every inbox a new empty
        list). ``metrics``: this step's metrics (one new dict shared by the agents of this step).
        """
        core = self._core
        n = self._n_robots
        isc = core.isc[0]
        n_nb, n_ints = int(isc[_f.IS_NNB]), int(isc[_f.IS_NINTS])
        # slices of a tuple are tuples: neighbours and routes without a tuple() call each
        tup = tuple(core.ibuf[0, :n_ints].tolist())
        dists = tuple(core.dbuf[0, :n_nb].tolist())
        nb_ptr = tup[n_ints - 3 * n - 2:n_ints - 2 * n - 1]
        r_ptr = tup[n_ints - 2 * n - 1:]
        self._flag_lists = core.flags[0, :6].tolist()
        in_home, in_sink, on_h, on_s, in_opt, coll = self._flag_lists
        if inboxes is None:
            inboxes = iter(list, None)  # endless new empty lists (zip stops at the agents)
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
                self.agents, nb_ptr, nb_ptr[1:], r_ptr[0::2], r_ptr[1::2], r_ptr[2::2], in_home, in_sink, on_h,
                on_s, in_opt, coll, inboxes,
            )
        }

    # ------------------------------------------------------------------ channel
    def broadcast(self, agent: AgentID, payload: Any) -> None:
        """Queue ``payload`` from ``agent``; it is delivered in ``infos[receiver]['inbox']`` of the next step.

        Receivers are all other robots within ``broadcast_range_m`` of the sender (unlimited when None), each
        delivery lost with probability ``broadcast_loss``. Inbox entries are ``(sender_index, payload)``.
        """
        with self._guard:
            self._require_reset()
            self._check_agent_name(agent)
            if agent not in self.agents:
                raise ValueError(f"agent {agent!r} is not live: only live agents can broadcast")
            self._core.outbox[0].append((self._index[agent], payload))

    # ------------------------------------------------------------------ state, render
    def state(self) -> NDArray[np.float32]:
        """Global state for centralised critics: per robot (x/(W/2), y/(H/2), cos h, sin h), then all observations
        (those the last step or reset returned, built again from the env's own state: edits a caller makes to the
        observation arrays it was given do not show here)."""
        self._require_reset()
        cfg = self._config
        p = self._core.poses[0]
        pose = np.stack([p[:, 0] / (cfg.arena_width_m / 2), p[:, 1] / (cfg.arena_height_m / 2),
                         np.cos(p[:, 2]), np.sin(p[:, 2])], axis=1)
        np.clip(pose, -1.0, 1.0, out=pose)
        return np.concatenate([pose.reshape(-1), self._core.observations(0).reshape(-1)]).astype(np.float32)

    def render(self) -> NDArray[np.uint8] | None:
        if self.render_mode is None:
            import gymnasium

            gymnasium.logger.warn("render() called without render_mode; pass render_mode='rgb_array' or 'human'")
            return None
        self._require_reset()
        if self._renderer is None:
            from .render import Renderer

            self._renderer = Renderer(self._config, human=self.render_mode == "human",
                                      fps=self.metadata["render_fps"])
        return self._renderer.draw(self.snapshot(rays=self.render_ir), show_ir=self.render_ir)

    def snapshot(self, *, rays: bool = False) -> Snapshot:
        """The arena now, as plain read-only data (what :meth:`render` draws); ``rays``: include every IR ray's
        hit distance."""
        self._require_reset()
        return self._core.snapshot(0, rays=rays)

    # ------------------------------------------------------------------ copies
    def __getstate__(self) -> dict[str, Any]:
        """Copies and pickles carry the whole state (``physics='kinematic'``; a reset pymunk env raises
        ``TypeError``: its space cannot be copied exactly). The renderer and the thread guard are not copied."""
        state = self.__dict__.copy()
        state["_renderer"] = None
        for name in ("_guard", "_isc0", "_flags0"):
            del state[name]
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._guard = _Guard()
        self._isc0 = self._core.isc[0]
        self._flags0 = self._core.flags[0]

    def __copy__(self) -> SwarmRelayEnv:
        """``copy.copy(env)`` is a deep, independent copy (a shallow one would share the physics)."""
        import copy

        return copy.deepcopy(self)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def _build_config(config: RelayConfig | None, scenario: str | None, arena: str | None, n_robots: int | None,
                  overrides: dict[str, Any]) -> RelayConfig:
    """The env's config: a scenario's (``swarm_relay_env.scenarios``) or ``config``'s, with the overrides on top."""
    if scenario is not None:
        return scenario_config(scenario, config=config, arena=arena, n_robots=n_robots, **overrides)
    return make_config(config, arena=arena, n_robots=n_robots, **overrides)


#: the arenas a single env's step runs
_ONE = (0,)


def _as_action_array(actions: Any, n: int) -> NDArray[np.float32] | NDArray[np.float64]:
    """``step_arrays``' actions as a C-contiguous (n, 2) float32 / float64 array, or the error that says what is
    wrong (float16, big-endian and integer arrays are converted)."""
    if actions is None:
        raise TypeError(f"step_arrays needs an array of shape ({n}, 2) (row i: left, right wheel of thymio_i), "
                        "got None")
    try:
        arr = np.asarray(actions)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"step_arrays needs an array of shape ({n}, 2), got {type(actions).__name__}") from exc
    if arr.shape != (n, 2):
        raise ValueError(f"actions must have shape ({n}, 2) (row i: left, right wheel of thymio_i), got {arr.shape}")
    if arr.dtype.kind not in "fiu":
        raise TypeError(f"actions must be real numbers (float or int arrays), got dtype {arr.dtype}")
    if arr.dtype == _F32 and arr.dtype.isnative:
        return np.ascontiguousarray(arr, dtype=np.float32)
    return np.ascontiguousarray(arr, dtype=np.float64)
