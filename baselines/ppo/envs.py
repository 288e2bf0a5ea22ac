"""The env plumbing of :mod:`baselines.ppo.ppo`: scenarios, the training env configs, the critic's features and
the env copies stepped in lock-step by the batched env.

``num_envs`` env copies, cycled over ``scenarios`` (e.g. the paper's six), are stepped in the learner's process by
the batched env (``swarm_relay_v0.vector_env``: the copies of one scenario are the arenas of one
``SwarmRelayVectorEnv``, so a vector step is one compiled call per scenario). Each copy keeps its scenario; a copy's
k-th episode uses the seed ``SeedSequence([seed, copy, k])``. The copies step bit for bit as the earlier
sub-process vector env (one ``SwarmRelayEnv`` per copy) did (tested against single envs and recorded curves).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numba as nb
import numpy as np
from numpy.typing import NDArray

from swarm_relay_env import RelayConfig, SwarmRelayVectorEnv, paper_preset
from swarm_relay_env.numba_cache import compile_on_fresh_stack
from swarm_relay_env.observations import layout_for
from swarm_relay_env.physics import numpy_block_sum

#: the longest row numpy sums as one block (physics.numpy_block_sum's limit)
_SUM_BLOCK = 128

if TYPE_CHECKING:
    from .ppo import PPOConfig

__all__ = ["ACTOR_EXTRA_INPUTS", "CRITIC_FEATURE_NAMES", "PAPER_SCENARIOS", "actor_input_names", "actor_inputs",
           "critic_feature_names", "critic_features", "difference_potentials", "fidelity_overrides",
           "parse_scenario"]

#: The paper's six configurations as "arena:robots".
PAPER_SCENARIOS: tuple[str, ...] = ("2x5:10", "2x5:15", "2x5:20", "4x4:10", "4x4:15", "4x4:20")


def parse_scenario(spec: str) -> tuple[str, int]:
    """'4x4:20' -> ('4x4', 20)."""
    arena, sep, n = str(spec).partition(":")
    if not sep or not n.isdigit() or arena not in ("2x5", "4x4") or int(n) < 1:
        raise ValueError(f"scenario {spec!r} is invalid: write 'arena:robots' with arena '2x5' or '4x4', e.g. '4x4:20'")
    return arena, int(n)


#: The env overrides of the fidelity modes training can use (the names and values of the protocol's
#: ``--fidelity`` modes that apply to every arm; ``paper`` is what ``swarm-relay reproduce`` runs every arm but
#: odNEAT with). Checked against the protocol's table by the tests.
TRAIN_FIDELITY: dict[str, dict[str, Any]] = {
    "default": {},
    "kinematic": {"physics": "kinematic"},
    "paper": {"physics": "kinematic", "wall_contact": "reference-overlap", "routing": "sequential"},
}


def fidelity_overrides(name: str) -> dict[str, Any]:
    """The env overrides of fidelity mode ``name`` (one of :data:`TRAIN_FIDELITY`)."""
    if name not in TRAIN_FIDELITY:
        raise ValueError(f"fidelity {name!r} is unknown for training: allowed are {', '.join(TRAIN_FIDELITY)}")
    return dict(TRAIN_FIDELITY[name])


def _env_config(spec: str, cfg: PPOConfig) -> RelayConfig:
    arena, n = parse_scenario(spec)
    return dataclasses.replace(
        paper_preset(arena, n), **fidelity_overrides(cfg.fidelity), max_cycles=cfg.max_cycles,
        observation_mode=cfg.observation_mode,
        reward_success=cfg.reward_success, reward_shaping=cfg.reward_shaping,
        reward_shaping_gamma=cfg.gamma if cfg.reward_shaping_gamma is None else cfg.reward_shaping_gamma,
        reward_collision=cfg.reward_collision,
    )


# ============================================================================================== actor inputs
#: Inputs the actor may read beside the env's observation, all from the robot itself: ``collided`` (its last step
#: ended in contact: a bump, which a Thymio feels through its accelerometer and its wheels) and ``prev_action``
#: (the wheel fractions it commanded at its previous decision, clipped to [-1, 1]: its own memory).
ACTOR_EXTRA_INPUTS: dict[str, tuple[str, ...]] = {
    "collided": ("collided",),
    "prev_action": ("prev_left", "prev_right"),
}
#: Row of ``collided`` in the env's flags arrays (``swarm_relay_env.FLAG_NAMES``).
COLLIDED_ROW = 5


def actor_input_names(obs_names: Sequence[str], extra: Sequence[str]) -> tuple[str, ...]:
    """The actor's input columns: the env's observation ``obs_names``, then the columns of each ``extra`` input."""
    out = list(obs_names)
    for e in extra:
        if e not in ACTOR_EXTRA_INPUTS:
            raise ValueError(f"actor input {e!r} is unknown: allowed are {', '.join(ACTOR_EXTRA_INPUTS)}")
        out += ACTOR_EXTRA_INPUTS[e]
    return tuple(out)


def actor_inputs(obs: NDArray[np.float32], collided: NDArray[np.bool_], prev_action: NDArray[np.float32],
                 extra: Sequence[str]) -> NDArray[np.float32]:
    """``(M, D + k)`` actor inputs: ``obs`` ``(M, D)``, then per ``extra`` name ``collided`` ``(M,)`` as 0/1 and
    ``prev_action`` ``(M, 2)``. With no ``extra`` the observation itself (no copy)."""
    if not extra:
        return obs
    x = np.empty((obs.shape[0], obs.shape[1] + sum(len(ACTOR_EXTRA_INPUTS.get(e, ())) for e in extra)),
                 dtype=np.float32)
    x[:, :obs.shape[1]] = obs
    return _write_extra(x, obs.shape[1], collided, prev_action, extra)


def _write_extra(x: NDArray[np.float32], col: int, collided: NDArray[np.bool_], prev_action: NDArray[np.float32],
                 extra: Sequence[str]) -> NDArray[np.float32]:
    """Write the ``extra`` inputs into the columns of ``x`` from ``col`` on (the layout of :func:`actor_inputs`)."""
    for e in extra:
        if e == "collided":
            x[:, col] = np.asarray(collided, dtype=np.float32).reshape(-1)
            col += 1
        elif e == "prev_action":
            x[:, col:col + 2] = np.asarray(prev_action, dtype=np.float32).reshape(-1, 2)
            col += 2
        else:
            raise ValueError(f"actor input {e!r} is unknown: allowed are {', '.join(ACTOR_EXTRA_INPUTS)}")
    return x


# ======================================================================================= per-robot credit
@nb.njit(cache=True)
def _difference_potentials(adj, in_home, poses, sink, comm, span, arenas, out):  # pragma: no cover
    """out[j, i] = phi(G) - phi(G without robot i) for arena ``arenas[j]``; phi is the env's connectivity
    progress (``swarm_relay_env.rewards``): how close Home's component of the radio graph reaches to Sink."""
    n = adj.shape[1]
    reach = np.empty(n, dtype=np.bool_)
    stack = np.empty(n, dtype=np.int64)
    dsink = np.empty(n)
    for j in range(arenas.shape[0]):
        b = arenas[j]
        for i in range(n):
            dx = poses[b, i, 0] - sink[0]
            dy = poses[b, i, 1] - sink[1]
            dsink[i] = np.sqrt(dx * dx + dy * dy)
        for skip in range(-1, n):  # -1: the whole graph
            top = 0
            for i in range(n):
                reach[i] = False
                if i != skip and in_home[b, i]:
                    reach[i] = True
                    stack[top] = i
                    top += 1
            c = span + comm  # Home's own distance to Sink
            while top > 0:
                top -= 1
                i = stack[top]
                c = min(c, dsink[i])
                for k in range(n):
                    if adj[b, i, k] and not reach[k] and k != skip:
                        reach[k] = True
                        stack[top] = k
                        top += 1
            phi = min(max(1.0 - (c - comm) / span, 0.0), 1.0)
            if skip < 0:
                full = phi
            else:
                out[j, skip] = full - phi


def difference_potentials(adj: NDArray[np.bool_], in_home: NDArray[np.bool_], poses: NDArray[np.float64],
                          env_config: RelayConfig, arenas: Sequence[int]) -> NDArray[np.float64]:
    """Per-robot credit (``PPOConfig.reward_difference``): for each arena of ``arenas``, ``(N,)`` values
    phi(G) - phi(G without robot i), the part of the team's connectivity progress that robot i carries (the
    difference-reward idea of Wolpert & Tumer 2002, "Optimal payoff functions for members of collectives", on the
    env's potential). ``adj`` ``(B, N, N)``, ``in_home`` ``(B, N)``, ``poses`` ``(B, N, 3)``."""
    c = env_config
    out = np.zeros((len(arenas), adj.shape[1]))
    span = c.home_sink_distance_m - c.comm_range_m
    _difference_potentials(adj, in_home, poses, np.asarray(c.sink_xy, dtype=np.float64), float(c.comm_range_m),
                           float(span), np.asarray(list(arenas), dtype=np.int64), out)
    return out


# ============================================================================================ critic features
_POSE_NAMES = ("x", "y", "cos_heading", "sin_heading")


def critic_feature_names(obs_names: Sequence[str]) -> tuple[str, ...]:
    """The critic's input columns for actor observations ``obs_names``."""
    per = (*_POSE_NAMES, *obs_names)
    return (*(f"own_{p}" for p in per), *(f"mean_{p}" for p in per), *(f"max_{p}" for p in per),
            "arena_aspect", "robots_over_20")


#: What the critic sees per robot (mode "ir+comm"): pooled from ``env.state()``, so it is the same size for any N.
CRITIC_FEATURE_NAMES: tuple[str, ...] = critic_feature_names(layout_for("ir+comm").names)


def critic_features(state: NDArray[np.float32], n: int, obs_dim: int, env_config: RelayConfig) -> NDArray[np.float32]:
    """(N, F) critic inputs from ``env.state()`` (per robot: x/(W/2), y/(H/2), cos h, sin h, then observations)."""
    pose = state[: 4 * n].reshape(n, 4)
    obs = state[4 * n:].reshape(n, obs_dim)
    per = np.concatenate([pose, obs], axis=1)
    w, h = env_config.arena_width_m, env_config.arena_height_m
    pooled = np.concatenate([per.mean(axis=0), per.max(axis=0), [w / (w + h), n / 20.0]]).astype(np.float32)
    return np.concatenate([per, np.broadcast_to(pooled, (n, pooled.size))], axis=1).astype(np.float32)


# ================================================================================================ vector env
@nb.njit(cache=True)
def _critic_features_kernel(poses, cos_h, sin_h, obs, half_w, half_h, extra, out):  # pragma: no cover
    """out[b] = :func:`critic_features` of arena b, bit for bit: the pose columns as ``SwarmRelayEnv.state()``
    gives them (x / (W/2), y / (H/2), cos h, sin h clipped to [-1, 1], then float32), the observation, the mean
    over robots (a float32 sum in robot order, divided in float64 as numpy's ``mean`` does), the max, ``extra``."""
    b_, n, d = obs.shape
    p = 4 + d
    for b in range(b_):
        for i in range(n):
            out[b, i, 0] = min(max(poses[b, i, 0] / half_w, -1.0), 1.0)
            out[b, i, 1] = min(max(poses[b, i, 1] / half_h, -1.0), 1.0)
            out[b, i, 2] = min(max(cos_h[b, i], -1.0), 1.0)
            out[b, i, 3] = min(max(sin_h[b, i], -1.0), 1.0)
            for k in range(d):
                out[b, i, 4 + k] = obs[b, i, k]
        for k in range(p):
            s = np.float32(0.0)
            m = out[b, 0, k]
            for i in range(n):
                x = out[b, i, k]
                s += x
                if not m > x:  # numpy's maximum: the later operand when equal
                    m = x
            mean = np.float32(np.float64(s) / np.float64(n))
            for i in range(n):
                out[b, i, p + k] = mean
                out[b, i, 2 * p + k] = m
        for i in range(n):
            out[b, i, 3 * p] = extra[0]
            out[b, i, 3 * p + 1] = extra[1]


@nb.njit(cache=True)
def _decision_sums(step_rewards, steps, discounts, r, ep_return):  # pragma: no cover
    """A decision's rewards from its held steps' rewards ``step_rewards[:steps]`` (S, B, N), bit for bit as
    numpy computes them: ``r[b, i]`` = 0.0 + d_0 r_0[b, i] + d_1 r_1[b, i] + ... added in step order (``r +=
    d * r_s``), and ``ep_return[b]`` += the mean over robots of each step's reward in step order (numpy's mean: its
    block sum of the row divided by N; N <= 128)."""
    b_, n = step_rewards.shape[1], step_rewards.shape[2]
    for b in range(b_):
        for i in range(n):
            acc = 0.0
            for s in range(steps):
                acc += discounts[s] * step_rewards[s, b, i]
            r[b, i] = acc
        ret = ep_return[b]
        for s in range(steps):
            ret += numpy_block_sum(step_rewards[s, b], n) / n
        ep_return[b] = ret


def decision_rewards(step_rewards: NDArray[np.float64], steps: int, discounts: NDArray[np.float64],
                     ep_return: NDArray[np.float64]) -> NDArray[np.float64]:
    """A decision's reward ``r`` (B, N) = sum_s discounts[s] r_s from its held steps' rewards
    ``step_rewards[:steps]`` (S, B, N), and each arena's return ``ep_return`` (B,) advanced by the mean over robots
    of every step's reward, step by step; as ``r = 0; r += d_s * r_s`` and ``ep_return += r_s.mean(axis=1)`` in
    step order, bit for bit (one compiled call for up to 128 robots)."""
    n = step_rewards.shape[2]
    r = np.empty(step_rewards.shape[1:])
    if n <= _SUM_BLOCK:
        _decision_sums(step_rewards, steps, discounts, r, ep_return)
        return r
    r[:] = 0.0  # (numpy halves longer rows: its own sums)
    for s in range(steps):
        r += discounts[s] * step_rewards[s]
    for m in np.add.reduce(step_rewards[:steps], axis=2) / n:
        ep_return += m
    return r


class _Scenario:
    """The env copies of one scenario: one batched env (``swarm_relay_v0.vector_env``, no autoreset) whose arena
    b is env copy ``copies[b]``; ``rows`` are those copies' robot rows in the learner's batch."""

    def __init__(self, spec: str, env_config: RelayConfig, copies: list[int], rows: NDArray[np.int64],
                 repeat: int = 1) -> None:
        self.spec = spec
        self.config = env_config
        self.copies = copies
        self.rows = rows
        #: ``rows`` as a slice when they are contiguous (one copy, or consecutive copies)
        self.rows_slice = (slice(int(rows[0]), int(rows[-1]) + 1) if np.array_equal(rows, np.arange(rows[0],
                           rows[-1] + 1)) else None)
        self.n = env_config.n_robots
        self.venv = SwarmRelayVectorEnv(len(copies), config=env_config, autoreset_mode="disabled")
        c = env_config
        w, h = c.arena_width_m, c.arena_height_m
        self._half_w, self._half_h = w / 2, h / 2
        self._extra = np.array([w / (w + h), self.n / 20.0]).astype(np.float32)
        self._sink = np.asarray(c.sink_xy, dtype=np.float64)
        self._comm = float(c.comm_range_m)
        self._diff_span = float(c.home_sink_distance_m - c.comm_range_m)  # as difference_potentials computes it
        self._all_arenas = np.arange(len(copies), dtype=np.int64)
        #: the rewards of a decision's ``repeat`` held steps (``_Envs.step``'s scratch: (repeat, B, N))
        self.step_rewards = np.empty((repeat, len(copies), self.n))
        self._span = float(np.hypot(*(self._sink - np.asarray(c.home_xy)))) - c.comm_range_m

    def potential(self, arenas: Sequence[int]) -> NDArray[np.float64]:
        """phi_i of ``PPOConfig.reward_individual`` for the given arenas, ``(len(arenas), N)``: how far robot i,
        if connected to Home, reaches toward Sink."""
        c = self.config
        poses = self.venv.poses
        out = np.zeros((len(arenas), self.n))
        for j, b in enumerate(arenas):
            d = np.hypot(*(poses[b, :, :2] - self._sink).T)
            out[j] = self.venv.network(b).home_component * np.clip(1.0 - (d - c.comm_range_m) / self._span, 0.0, 1.0)
        return out

    def difference(self, arenas: Sequence[int] | None = None) -> NDArray[np.float64]:
        """:func:`difference_potentials` of the given arenas (None: all) after their last step,
        ``(len(arenas), N)``."""
        core = self.venv._core  # the batched env's live buffers, read only (no copies per env step)
        if arenas is None:  # the common case, without difference_potentials' per-call set-up
            out = np.zeros((len(self.copies), self.n))
            _difference_potentials(core.adj, core.in_range[:, 0], core.poses, self._sink, self._comm,
                                   self._diff_span, self._all_arenas, out)
            return out
        return difference_potentials(core.adj, core.in_range[:, 0], core.poses, self.config, arenas)

    def cfeat(self, obs: NDArray[np.float32], out: NDArray[np.float32] | None = None) -> NDArray[np.float32]:
        """:func:`critic_features` of every arena after the last step, ``(B, N, F)`` (into ``out`` if given), from
        the batched env's poses and its observations ``obs`` ``(B, N, D)``."""
        poses = self.venv._core.poses  # the batched env's live buffer, read only (no copy per env step)
        b_, n, d = obs.shape
        if out is None:
            out = np.empty((b_, n, 3 * (4 + d) + 2), dtype=np.float32)
        h = poses[:, :, 2]
        _critic_features_kernel(poses, np.cos(h), np.sin(h), obs, self._half_w, self._half_h, self._extra, out)
        return out


class _Envs:
    """``num_envs`` env copies stepped in lock-step in this process; the robots of all copies, in copy order, are
    the R rows of the learner's batch.

    Copy i plays ``scenarios[i % len(scenarios)]``; the copies of one scenario are the arenas of one batched env
    (:class:`~swarm_relay_env.vector.SwarmRelayVectorEnv`), so a vector step is one compiled call per scenario.
    Copy i's k-th episode is seeded with ``SeedSequence([seed, i, k])`` (the batched env's arena b seeded with s
    runs exactly the episode of a single env reset with seed s).
    """

    def __init__(self, cfg: PPOConfig, episodes_started: Sequence[int] | None = None) -> None:
        specs = [cfg.scenarios[i % len(cfg.scenarios)] for i in range(cfg.num_envs)]
        eps = list(episodes_started) if episodes_started is not None else [0] * cfg.num_envs
        if len(eps) != cfg.num_envs:
            raise ValueError(f"checkpoint has episode counters for {len(eps)} env copies, config has {cfg.num_envs}")
        self.specs = specs
        self.robots = [parse_scenario(s)[1] for s in specs]
        #: Episodes started per copy.
        self.episodes = [int(e) for e in eps]
        self.offsets = np.concatenate([[0], np.cumsum(self.robots)]).astype(np.int64)
        self.num_robots = int(self.offsets[-1])
        self.seed, self.repeat, self.gamma, self.w_ind = cfg.seed, cfg.action_repeat, cfg.gamma, cfg.reward_individual
        self.groups: list[_Scenario] = []
        for spec in dict.fromkeys(specs):
            copies = [i for i, s in enumerate(specs) if s == spec]
            rows = np.concatenate([np.arange(self.offsets[i], self.offsets[i + 1]) for i in copies])
            self.groups.append(_Scenario(spec, _env_config(spec, cfg), copies, rows, cfg.action_repeat))
        #: per scenario: the return (mean over robots) of each arena's episode so far
        self.ep_return = [np.zeros(len(g.copies)) for g in self.groups]
        self.phi = [np.zeros((len(g.copies), g.n)) for g in self.groups]
        self.w_diff = cfg.reward_difference
        self.shaping_gamma = cfg.gamma if cfg.reward_shaping_gamma is None else cfg.reward_shaping_gamma
        self.psi = [np.zeros((len(g.copies), g.n)) for g in self.groups]
        #: the actor's extra inputs (``PPOConfig.actor_inputs``) and the state they need per robot row
        self.extra = tuple(cfg.actor_inputs)
        self.prev_action = np.zeros((self.num_robots, 2), dtype=np.float32)
        self.collided = np.zeros(self.num_robots, dtype=np.bool_)
        actor_input_names((), self.extra)  # raises on an unknown name
        self._obs_dim = self.groups[0].venv.layout.size
        self._extra_dim = sum(len(ACTOR_EXTRA_INPUTS[e]) for e in self.extra)
        self._cfeat_dim = 3 * (4 + self._obs_dim) + 2
        #: gamma ** i, the discount of a decision's i-th env step
        self._discounts = np.array([self.gamma**i for i in range(self.repeat)], dtype=np.float64)

    def _episode_seed(self, copy: int) -> int:
        return int(np.random.SeedSequence([self.seed, copy, self.episodes[copy]]).generate_state(1)[0])

    def _reset(self, g: _Scenario, arenas: list[int]) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
        """New episodes in ``arenas`` of ``g`` (each with its copy's next episode seed); observations and critic
        features of every arena of ``g``."""
        gi = self.groups.index(g)
        seeds: list[int | None] = [None] * len(g.copies)
        mask = np.zeros(len(g.copies), dtype=np.bool_)
        for b in arenas:
            i = g.copies[b]
            seeds[b] = self._episode_seed(i)
            self.episodes[i] += 1
            self.ep_return[gi][b] = 0.0
            mask[b] = True
        st = g.venv.reset_arrays(seed=seeds, options={"reset_mask": mask})
        obs = st.observations
        if self.w_ind:
            self.phi[gi][arenas] = g.potential(arenas)
        if self.w_diff:
            self.psi[gi][arenas] = g.difference(arenas)
        if self.extra:
            for b in arenas:
                sl = self._copy_rows(g.copies[b])
                self.prev_action[sl] = 0.0
                self.collided[sl] = st.flags[b, COLLIDED_ROW]
        return obs, g.cfeat(obs)

    def _copy_rows(self, copy: int) -> slice:
        return slice(int(self.offsets[copy]), int(self.offsets[copy + 1]))

    def _new_obs(self) -> NDArray[np.float32]:
        """An uninitialised ``(R, D + k)`` array of actor inputs (the env observation, then the extra inputs)."""
        return np.empty((self.num_robots, self._obs_dim + self._extra_dim), dtype=np.float32)

    def _fill_extra(self, x: NDArray[np.float32]) -> NDArray[np.float32]:
        """Write the extra inputs (:func:`actor_inputs`' columns after the observation) into the actor inputs
        ``x``."""
        return _write_extra(x, self._obs_dim, self.collided, self.prev_action, self.extra)

    def reset(self) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
        obs = self._new_obs()
        cfeat: NDArray[np.float32] | None = None
        for g in self.groups:
            o, c = self._reset(g, list(range(len(g.copies))))
            if cfeat is None:
                cfeat = np.empty((self.num_robots, c.shape[2]), dtype=np.float32)
            rows = g.rows_slice if g.rows_slice is not None else g.rows
            obs[rows, :o.shape[2]], cfeat[rows] = o.reshape(-1, o.shape[2]), c.reshape(-1, c.shape[2])
        assert cfeat is not None
        return self._fill_extra(obs), cfeat

    def step(self, actions: NDArray[np.float32]) -> dict[str, Any]:
        """Hold ``actions`` (R, 2) for ``action_repeat`` env steps (fewer for a copy whose episode ends); a copy's
        reward of the decision is sum_i gamma^i r_i over its steps. Copies whose episode ended are reset."""
        obs_out = self._new_obs()
        cfeat_out = np.empty((self.num_robots, self._cfeat_dim), dtype=np.float32)
        reward = np.empty(self.num_robots, dtype=np.float32)
        ended_rows = np.zeros(self.num_robots, dtype=np.bool_)
        done = [self._step_group(gi, actions, obs_out, cfeat_out, reward, ended_rows)
                for gi in range(len(self.groups))]
        trunc_rows = [t for d in done for t in d[0]]
        episodes = [e for d in done for e in d[1]]
        # copy order, as the learner's rows
        trunc_rows.sort(key=lambda t: t[0].start)
        episodes.sort(key=lambda e: e[0])
        return {"obs": self._fill_extra(obs_out), "cfeat": cfeat_out, "reward": reward, "ended": ended_rows,
                "truncated": trunc_rows, "episodes": [e for _, e in episodes]}

    def _step_group(self, gi: int, actions: NDArray[np.float32], obs_out: NDArray[np.float32],
                    cfeat_out: NDArray[np.float32], reward: NDArray[np.float32], ended_rows: NDArray[np.bool_]
                    ) -> tuple[list[tuple[slice, NDArray[np.float32]]], list[tuple[int, dict[str, Any]]]]:
        """:meth:`step` of scenario ``gi``: writes its rows of the outputs; returns its truncated copies' (rows,
        final critic features) and its finished episodes (copy, record)."""
        g = self.groups[gi]
        trunc_rows: list[tuple[slice, NDArray[np.float32]]] = []
        episodes: list[tuple[int, dict[str, Any]]] = []
        shaped = bool(self.w_ind or self.w_diff)
        b_ = len(g.copies)
        rows = g.rows_slice if g.rows_slice is not None else g.rows
        # float64 once per decision: the env reads actions as float64 (float32 -> float64 is exact) and would
        # convert them at each of the held steps
        act = actions[rows].reshape(b_, g.n, 2).astype(np.float64)
        ended = trunc = None  # (created at the first episode end: most decisions end none)
        ep_ret = self.ep_return[gi]
        step_rewards = g.step_rewards
        steps = 0
        for i in range(self.repeat):
            obs, ri, term, tr = g.venv.step_lean(act)  # (no flags, metrics, inboxes: read when needed)
            if shaped and ended is None and not self.w_ind:
                # every arena live (the common case): the same operations on whole arrays, no fancy indexing
                psi = g.difference()
                ri = ri + self.w_diff * (self.shaping_gamma * psi - self.psi[gi])
                self.psi[gi] = psi
            elif shaped:
                live = list(range(b_)) if ended is None else np.flatnonzero(~ended).tolist()
                ri = ri.copy()
                if self.w_ind:
                    phi = g.potential(live)
                    ri[live] += self.w_ind * (phi - self.phi[gi][live])
                    self.phi[gi][live] = phi
                if self.w_diff:  # per-robot credit: potential-based shaping on each robot's share of phi
                    psi = g.difference(live)
                    ri[live] += self.w_diff * (self.shaping_gamma * psi - self.psi[gi][live])
                    self.psi[gi][live] = psi
            # Arenas whose episode ended earlier in this decision are skipped by the env (autoreset off): their
            # rewards are 0.0, so adding them changes neither r nor the return (both are never -0.0).
            step_rewards[i] = ri
            steps += 1
            if np.count_nonzero(term) or np.count_nonzero(tr):  # (count_nonzero: a quarter of .any()'s cost)
                if ended is None:
                    ended, trunc = np.zeros(b_, dtype=np.bool_), np.zeros(b_, dtype=np.bool_)
                trunc |= tr & ~term
                ended |= term | tr
                if np.count_nonzero(ended) == b_:
                    break
        r = decision_rewards(step_rewards, steps, self._discounts, ep_ret)
        reward[rows] = r.astype(np.float32).reshape(-1)
        if self.extra:
            self.prev_action[rows] = np.clip(actions[rows], -1.0, 1.0)
            self.collided[rows] = g.venv.flags[:, COLLIDED_ROW].reshape(-1)  # (the last step's flags)
        done = np.flatnonzero(ended).tolist() if ended is not None else []
        # contiguous rows: the critic features are written in place
        cf_view = cfeat_out[rows].reshape(b_, g.n, -1) if g.rows_slice is not None and not done else None
        if done:
            m = g.venv.metrics
            final_cfeat = g.cfeat(obs)
            for b in done:
                i = g.copies[b]
                sl = slice(int(self.offsets[i]), int(self.offsets[i + 1]))
                ended_rows[sl] = True
                first = int(m["first_connection_step"][b])
                episodes.append((i, {"scenario": g.spec, "connected": first >= 0,
                                     "time": first if first >= 0 else int(g.config.max_cycles),
                                     "return": float(ep_ret[b])}))
                if trunc is not None and trunc[b]:
                    trunc_rows.append((sl, final_cfeat[b]))
            obs, cfeat = self._reset(g, done)
        else:
            cfeat = g.cfeat(obs, cf_view)
        obs_out[rows, :obs.shape[2]] = obs.reshape(-1, obs.shape[2])
        if cf_view is None:
            cfeat_out[rows] = cfeat.reshape(-1, cfeat.shape[2])
        return trunc_rows, episodes

    def close(self) -> None:
        for g in self.groups:
            g.venv.close()


compile_on_fresh_stack(globals())
