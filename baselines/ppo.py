"""Parameter-shared PPO for ``swarm_relay_v0``: one actor and one critic shared by every robot.

Read it top to bottom, CleanRL-style, but import it: ``train(PPOConfig(...)) -> TrainResult``, and
``PPOController`` runs a trained actor as a :class:`~baselines.base.SwarmController`.

Algorithm
---------
PPO with the clipped surrogate objective (Schulman et al. 2017, "Proximal Policy Optimization Algorithms",
eq. 7), generalised advantage estimation (Schulman et al. 2016, "High-Dimensional Continuous Control Using
Generalized Advantage Estimation", eq. 16), and the implementation details listed by Huang et al. 2022 ("The 37
Implementation Details of Proximal Policy Optimization"): orthogonal initialisation, Adam with eps 1e-5, linear
learning-rate annealing, per-minibatch advantage normalisation, clipped value loss, global gradient clipping.

Multi-agent set-up (the "MAPPO" recipe of Yu et al. 2022, "The Surprising Effectiveness of PPO in Cooperative
Multi-Agent Games"): every robot of every env copy is one sample stream; all share

* the **actor**: an MLP on the robot's own observation (17 floats, mode ``"ir+comm"``) giving the mean of a
  diagonal Gaussian over the two wheel fractions (a state-independent log-std); the env clips to [-1, 1];
* the **critic** (training only): an MLP on :data:`CRITIC_FEATURE_NAMES`: the robot's own pose and observation plus
  the mean and max over all robots of (pose, observation), pooled from ``env.state()`` so one critic serves 10, 15
  or 20 robots. The controller never uses it: acting stays decentralised.

Episodes that hit ``max_cycles`` are *truncated*: their last reward is bootstrapped with ``gamma * V(final)``;
episodes that connect Home and Sink *terminate* (value 0).

Vectorisation: ``num_envs`` env copies, cycled over ``scenarios`` (e.g. the paper's six), stepped in this
process by the batched env (``swarm_relay_v0.vector_env``: the copies of one scenario are the arenas of one
``SwarmRelayVectorEnv``, so a vector step is one compiled call per scenario). Each copy keeps its scenario; a copy's
k-th episode uses the seed ``SeedSequence([seed, copy, k])``, so one ``seed`` reproduces the whole run on CPU
(``torch_threads=1`` by default for the same reason). The curve is bit-identical to the one the earlier
sub-process vector env (one ``SwarmRelayEnv`` per copy) gave for the same config (tested against curves it
recorded).

Randomness: one ``torch.Generator`` seeded from ``seed`` initialises the networks, samples actions and shuffles
minibatches; nothing touches torch's or numpy's global RNG.

Checkpoints (``torch.save`` of plain dicts and tensors, loaded with ``weights_only=True``): a format name and
version, the architecture, the observation layout names, the critic-feature names, the weights, the optimiser state,
the RNG state, the global step and the env episode counters. :func:`load_checkpoint` validates each and raises a
``ValueError`` that names what is wrong. Resuming restarts each env copy at a fresh episode (the partial episodes in
flight when the checkpoint was written are dropped; every completed update is kept).
"""

from __future__ import annotations

import copy
import csv
import dataclasses
import json
import math
import os
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

try:
    import torch
    from torch import nn
except ImportError as exc:  # pragma: no cover - exercised only without torch
    raise ImportError(
        "baselines.ppo needs PyTorch, which is not installed: pip install \"swarm-relay[rl]\""
    ) from exc

from swarm_relay_env import RelayConfig, SwarmRelayVectorEnv, paper_preset
from swarm_relay_env.adapters import arena_states
from swarm_relay_env.observations import layout_for

from .base import SwarmController, robot_seed_sequences

__all__ = [
    "CRITIC_FEATURE_NAMES",
    "DEFAULT_POLICY",
    "FORMAT",
    "FORMAT_VERSION",
    "PAPER_SCENARIOS",
    "Actor",
    "CheckpointError",
    "Critic",
    "PPOConfig",
    "PPOController",
    "TrainResult",
    "critic_features",
    "load_checkpoint",
    "parse_scenario",
    "save_checkpoint",
    "train",
]

FORMAT = "swarm-relay-ppo"
FORMAT_VERSION = 1
#: The paper's six configurations as "arena:robots".
PAPER_SCENARIOS: tuple[str, ...] = ("2x5:10", "2x5:15", "2x5:20", "4x4:10", "4x4:15", "4x4:20")
#: The policy shipped with the package (``swarm-relay run --controller ppo``).
DEFAULT_POLICY = Path(__file__).resolve().parent / "data" / "ppo_policy.pt"


# ======================================================================================================== config
@dataclass(frozen=True, kw_only=True)
class PPOConfig:
    """Every knob of a training run; one line of help per field (``swarm-relay train-ppo --help`` shows them)."""

    # --- run
    seed: int = 1
    """Seeds the networks, action sampling, minibatch order and every env episode."""
    total_steps: int = 400_000
    """Environment steps to train for, summed over env copies (one step moves every robot of one copy). The
    default (with the learning rate annealed to 0 over it) is the run that produced the shipped policy; longer
    runs did not do better here (docs/rl.md)."""
    time_budget_s: float | None = None
    """Stop (and checkpoint) once training has run this long in wall time, counting the time before a resume;
    None = no limit."""
    out_dir: str = "runs/ppo"
    """Where checkpoints (checkpoint.pt, final.pt), progress.csv and TensorBoard files go."""
    resume: str | None = None
    """Continue from this checkpoint (its optimiser state, RNG state, global step and episode counters)."""
    checkpoint_interval: int = 20
    """Write ``out_dir/checkpoint.pt`` every this many updates (and at the end)."""
    torch_threads: int = 1
    """Threads for torch in the learner (a run is bit-reproducible for a given count; 1 gives the curves of earlier
    versions)."""

    # --- environments
    scenarios: tuple[str, ...] = PAPER_SCENARIOS
    """Training scenarios "arena:robots"; env copy i uses scenarios[i % len(scenarios)]."""
    num_envs: int = 6
    """Env copies stepped in lock-step."""
    max_cycles: int = 2_000
    """Training episode cap in steps (the paper's episodes are 10,000; shorter ones give more episodes)."""
    action_repeat: int = 4
    """Env steps per policy decision (the controller holds each action this long too); max_cycles must be a
    multiple of it."""
    reward_success: float = 10.0
    """Env reward: team bonus at the first connected step (the env's default)."""
    reward_shaping: float = 10.0
    """Env reward: weight of the connectivity-progress shaping (env default 1)."""
    reward_shaping_gamma: float | None = None
    """Env reward: the shaping's discount; None = PPO's ``gamma`` (policy-invariant shaping, the shipped policy's
    recipe); 1 (the env default) pays the plain progress difference phi' - phi."""
    reward_individual: float = 0.0
    """Training-only per-robot shaping (ours, not the env's reward): each robot also gets this weight times the change
    of its own potential, phi_i = [i is connected to Home] * clip(1 - (d(i, Sink) - R) / (D - R), 0, 1), computed
    from the env's network and poses like the critic's state (the actor still sees only its observation)."""
    reward_collision: float = 0.002
    """Env reward: per-robot penalty for each step ending in contact (env default 0.01, which teaches spinning in
    place: no contact, no progress)."""

    # --- PPO
    num_steps: int = 128
    """Rollout length per env copy per update, in decisions (``num_steps * action_repeat`` env steps)."""
    learning_rate: float = 1e-3
    anneal_lr: bool = True
    """Anneal the learning rate linearly to 0 over ``total_steps``."""
    gamma: float = 0.995
    """Discount per 0.1 s env step (horizon about 200 steps = 20 s); a decision of ``action_repeat`` steps is
    discounted by ``gamma ** action_repeat``."""
    gae_lambda: float = 0.95
    update_epochs: int = 4
    num_minibatches: int = 4
    clip_coef: float = 0.2
    clip_vloss: bool = True
    ent_coef: float = 0.001
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    target_kl: float | None = None
    """Stop an update's epochs early once the approximate KL exceeds this; None = never."""

    # --- networks
    actor_hidden: tuple[int, ...] = (64, 64)
    critic_hidden: tuple[int, ...] = (128, 128)
    init_log_std: float = -0.5
    """Initial log standard deviation of the action Gaussian (std 0.61)."""
    init_forward: float = 0.5
    """Initial mean action of both wheels (a prior: drive forward at this fraction of full speed; 0 = none)."""
    observation_mode: str = "ir+comm"
    """The env's observation mode the actor reads."""

    # --- periodic evaluation (the paper's metric: time to full connectivity)
    eval_interval: int = 40
    """Evaluate the deterministic policy every this many updates (0 = never)."""
    eval_scenarios: tuple[str, ...] = PAPER_SCENARIOS
    eval_seeds: int = 1
    """Seeds per scenario, 2, 3, ... (the paper's run r uses seed r + 2)."""
    eval_max_cycles: int = 10_000
    """Episode cap for evaluation (the paper: 10,000)."""

    def __post_init__(self) -> None:
        _positive_int(self, "total_steps", "num_envs", "max_cycles", "action_repeat", "num_steps", "update_epochs",
                      "num_minibatches", "checkpoint_interval", "torch_threads", "eval_seeds", "eval_max_cycles")
        for name in ("eval_interval", "seed"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise ValueError(f"PPOConfig.{name} must be an int >= 0, got {v!r}")
        if self.reward_shaping_gamma is not None and not 0.0 <= self.reward_shaping_gamma <= 1.0:
            raise ValueError(f"PPOConfig.reward_shaping_gamma={self.reward_shaping_gamma!r} must lie in [0, 1] or be None")
        for name in ("gamma", "gae_lambda"):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise ValueError(f"PPOConfig.{name}={v!r} must lie in [0, 1]")
        for name in ("learning_rate", "clip_coef", "max_grad_norm"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"PPOConfig.{name}={getattr(self, name)!r} must be > 0")
        if self.time_budget_s is not None and not self.time_budget_s > 0:
            raise ValueError(f"PPOConfig.time_budget_s={self.time_budget_s!r} must be > 0 or None")
        for name in ("scenarios", "eval_scenarios"):
            scen = getattr(self, name)
            if not isinstance(scen, tuple) or not scen:
                raise ValueError(f"PPOConfig.{name} must be a non-empty tuple of 'arena:robots', got {scen!r}")
            for s in scen:
                parse_scenario(s)
        for name in ("actor_hidden", "critic_hidden"):
            h = getattr(self, name)
            if not isinstance(h, tuple) or not h or not all(isinstance(x, int) and x > 0 for x in h):
                raise ValueError(f"PPOConfig.{name} must be a non-empty tuple of positive ints, got {h!r}")
        layout_for(self.observation_mode)  # raises on an unknown mode
        if self.max_cycles % self.action_repeat:
            raise ValueError(f"PPOConfig.max_cycles={self.max_cycles} must be a multiple of "
                             f"action_repeat={self.action_repeat} (truncation then falls on a decision boundary)")
        if self.batch_size < self.num_minibatches:
            raise ValueError(f"PPOConfig: batch of {self.batch_size} robot-steps cannot be split into "
                             f"num_minibatches={self.num_minibatches}")

    @property
    def robots_per_step(self) -> int:
        """Robot-transitions collected per vector step (sum of the copies' robot counts)."""
        return sum(parse_scenario(self.scenarios[i % len(self.scenarios)])[1] for i in range(self.num_envs))

    @property
    def batch_size(self) -> int:
        """Robot-transitions per update."""
        return self.num_steps * self.robots_per_step

    @property
    def env_steps_per_update(self) -> int:
        return self.num_steps * self.num_envs * self.action_repeat

    @property
    def num_updates(self) -> int:
        return max(1, math.ceil(self.total_steps / self.env_steps_per_update))

    def to_dict(self) -> dict[str, Any]:
        return {f.name: (list(v) if isinstance(v := getattr(self, f.name), tuple) else v)
                for f in dataclasses.fields(self)}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], **overrides: Any) -> PPOConfig:
        """Rebuild a config (e.g. the one stored in a checkpoint); unknown keys raise. ``num_workers`` (the
        sub-process count of earlier versions, which stepped the copies in worker processes) is dropped: the
        batched env steps every copy in this process."""
        names = {f.name for f in dataclasses.fields(cls)}
        merged = {k: v for k, v in {**d, **overrides}.items() if k not in _RETIRED_FIELDS}
        unknown = sorted(set(merged) - names)
        if unknown:
            raise ValueError(f"unknown PPOConfig field(s) {unknown}: known fields are {sorted(names)}")
        kw = {k: tuple(v) if isinstance(v, list) else v for k, v in merged.items()}
        return cls(**kw)


#: Fields of earlier versions' configs that :meth:`PPOConfig.from_dict` drops (they no longer mean anything).
_RETIRED_FIELDS = ("num_workers",)


def _positive_int(cfg: PPOConfig, *names: str) -> None:
    for name in names:
        v = getattr(cfg, name)
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise ValueError(f"PPOConfig.{name} must be an int >= 1, got {v!r}")


def parse_scenario(spec: str) -> tuple[str, int]:
    """'4x4:20' -> ('4x4', 20)."""
    arena, sep, n = str(spec).partition(":")
    if not sep or not n.isdigit() or arena not in ("2x5", "4x4") or int(n) < 1:
        raise ValueError(f"scenario {spec!r} is invalid: write 'arena:robots' with arena '2x5' or '4x4', e.g. '4x4:20'")
    return arena, int(n)


def _env_config(spec: str, cfg: PPOConfig) -> RelayConfig:
    arena, n = parse_scenario(spec)
    return dataclasses.replace(
        paper_preset(arena, n), max_cycles=cfg.max_cycles, observation_mode=cfg.observation_mode,
        reward_success=cfg.reward_success, reward_shaping=cfg.reward_shaping,
        reward_shaping_gamma=cfg.gamma if cfg.reward_shaping_gamma is None else cfg.reward_shaping_gamma,
        reward_collision=cfg.reward_collision,
    )


# ============================================================================================ critic features
_POSE_NAMES = ("x", "y", "cos_heading", "sin_heading")


def _critic_feature_names(obs_names: Sequence[str]) -> tuple[str, ...]:
    per = (*_POSE_NAMES, *obs_names)
    return (*(f"own_{p}" for p in per), *(f"mean_{p}" for p in per), *(f"max_{p}" for p in per),
            "arena_aspect", "robots_over_20")


#: What the critic sees per robot (mode "ir+comm"): pooled from ``env.state()``, so it is the same size for any N.
CRITIC_FEATURE_NAMES: tuple[str, ...] = _critic_feature_names(layout_for("ir+comm").names)


def critic_features(state: NDArray[np.float32], n: int, obs_dim: int, env_config: RelayConfig) -> NDArray[np.float32]:
    """(N, F) critic inputs from ``env.state()`` (per robot: x/(W/2), y/(H/2), cos h, sin h, then observations)."""
    pose = state[: 4 * n].reshape(n, 4)
    obs = state[4 * n:].reshape(n, obs_dim)
    per = np.concatenate([pose, obs], axis=1)
    w, h = env_config.arena_width_m, env_config.arena_height_m
    pooled = np.concatenate([per.mean(axis=0), per.max(axis=0), [w / (w + h), n / 20.0]]).astype(np.float32)
    return np.concatenate([per, np.broadcast_to(pooled, (n, pooled.size))], axis=1).astype(np.float32)


# ================================================================================================ vector env
def _critic_features_batch(states: NDArray[np.float32], n: int, obs_dim: int,
                           env_config: RelayConfig) -> NDArray[np.float32]:
    """:func:`critic_features` of B arenas at once: ``(B, S)`` states (``adapters.arena_states``, row b = arena
    b's ``env.state()``) -> ``(B, N, F)``, bit for bit what :func:`critic_features` gives on each row."""
    b_ = states.shape[0]
    per = np.concatenate([states[:, : 4 * n].reshape(b_, n, 4), states[:, 4 * n:].reshape(b_, n, obs_dim)], axis=2)
    w, h = env_config.arena_width_m, env_config.arena_height_m
    extra = np.broadcast_to(np.array([w / (w + h), n / 20.0]).astype(np.float32), (b_, 2))
    pooled = np.concatenate([per.mean(axis=1), per.max(axis=1), extra], axis=1)
    return np.concatenate([per, np.broadcast_to(pooled[:, None, :], (b_, n, pooled.shape[1]))], axis=2)


class _Scenario:
    """The env copies of one scenario: one batched env (``swarm_relay_v0.vector_env``, no autoreset) whose arena
    b is env copy ``copies[b]``; ``rows`` are those copies' robot rows in the learner's batch."""

    def __init__(self, spec: str, env_config: RelayConfig, copies: list[int], rows: NDArray[np.int64]) -> None:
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
        self._sink = np.asarray(c.sink_xy, dtype=np.float64)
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

    def cfeat(self, obs: NDArray[np.float32]) -> NDArray[np.float32]:
        return _critic_features_batch(arena_states(self.venv, obs), self.n, obs.shape[2], self.config)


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
            self.groups.append(_Scenario(spec, _env_config(spec, cfg), copies, rows))
        #: per scenario: the return (mean over robots) of each arena's episode so far
        self.ep_return = [np.zeros(len(g.copies)) for g in self.groups]
        self.phi = [np.zeros((len(g.copies), g.n)) for g in self.groups]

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
        obs = g.venv.reset_arrays(seed=seeds, options={"reset_mask": mask}).observations
        if self.w_ind:
            self.phi[gi][arenas] = g.potential(arenas)
        return obs, g.cfeat(obs)

    def reset(self) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
        obs = np.empty((self.num_robots, self.groups[0].venv.layout.size), dtype=np.float32)
        cfeat: NDArray[np.float32] | None = None
        for g in self.groups:
            o, c = self._reset(g, list(range(len(g.copies))))
            if cfeat is None:
                cfeat = np.empty((self.num_robots, c.shape[2]), dtype=np.float32)
            rows = g.rows_slice if g.rows_slice is not None else g.rows
            obs[rows], cfeat[rows] = o.reshape(-1, o.shape[2]), c.reshape(-1, c.shape[2])
        assert cfeat is not None
        return obs, cfeat

    def step(self, actions: NDArray[np.float32]) -> dict[str, Any]:
        """Hold ``actions`` (R, 2) for ``action_repeat`` env steps (fewer for a copy whose episode ends); a copy's
        reward of the decision is sum_i gamma^i r_i over its steps. Copies whose episode ended are reset."""
        obs_out = np.empty((self.num_robots, self.groups[0].venv.layout.size), dtype=np.float32)
        cfeat_out: NDArray[np.float32] | None = None
        reward = np.empty(self.num_robots, dtype=np.float32)
        ended_rows = np.zeros(self.num_robots, dtype=np.bool_)
        trunc_rows: list[tuple[slice, NDArray[np.float32]]] = []
        episodes: list[tuple[int, dict[str, Any]]] = []
        for gi, g in enumerate(self.groups):
            b_ = len(g.copies)
            rows = g.rows_slice if g.rows_slice is not None else g.rows
            act = np.ascontiguousarray(actions[rows].reshape(b_, g.n, 2))
            r = np.zeros((b_, g.n), dtype=np.float64)
            ended = np.zeros(b_, dtype=np.bool_)
            trunc = np.zeros(b_, dtype=np.bool_)
            ep_ret = self.ep_return[gi]
            for i in range(self.repeat):
                st = g.venv.step_arrays(act)
                ri = st.rewards
                any_ended = bool(ended.any())
                if self.w_ind:
                    live = np.flatnonzero(~ended).tolist()
                    phi = g.potential(live)
                    ri = ri.copy()
                    ri[live] += self.w_ind * (phi - self.phi[gi][live])
                    self.phi[gi][live] = phi
                if any_ended:  # arenas whose episode ended earlier in this decision: no more reward
                    live_now = ~ended
                    r[live_now] += self.gamma**i * ri[live_now]
                    ep_ret[live_now] += ri[live_now].mean(axis=1)
                else:
                    r += self.gamma**i * ri
                    ep_ret += ri.mean(axis=1)
                end = st.terminated | st.truncated
                if end.any():
                    trunc |= st.truncated & ~st.terminated
                    ended |= end
                    if ended.all():
                        break
            obs = st.observations
            reward[rows] = r.astype(np.float32).reshape(-1)
            done = np.flatnonzero(ended).tolist()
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
                    if trunc[b]:
                        trunc_rows.append((sl, final_cfeat[b]))
                obs, cfeat = self._reset(g, done)
            else:
                cfeat = g.cfeat(obs)
            if cfeat_out is None:
                cfeat_out = np.empty((self.num_robots, cfeat.shape[2]), dtype=np.float32)
            obs_out[rows] = obs.reshape(-1, obs.shape[2])
            cfeat_out[rows] = cfeat.reshape(-1, cfeat.shape[2])
        # copy order, as the learner's rows
        trunc_rows.sort(key=lambda t: t[0].start)
        episodes.sort(key=lambda e: e[0])
        return {"obs": obs_out, "cfeat": cfeat_out, "reward": reward, "ended": ended_rows, "truncated": trunc_rows,
                "episodes": [e for _, e in episodes]}

    def close(self) -> None:
        for g in self.groups:
            g.venv.close()


# ================================================================================================== networks
def _linear(n_in: int, n_out: int, gain: float, gen: torch.Generator) -> nn.Linear:
    """A Linear layer with orthogonal weights drawn from ``gen`` and zero bias (no global RNG touched)."""
    layer = torch.nn.utils.skip_init(nn.Linear, n_in, n_out)
    nn.init.orthogonal_(layer.weight, gain, generator=gen)
    nn.init.zeros_(layer.bias)
    return layer


def _mlp(n_in: int, hidden: Sequence[int], n_out: int, out_gain: float, gen: torch.Generator) -> nn.Sequential:
    layers: list[nn.Module] = []
    for h in hidden:
        layers += [_linear(n_in, h, math.sqrt(2.0), gen), nn.Tanh()]
        n_in = h
    layers.append(_linear(n_in, n_out, out_gain, gen))
    return nn.Sequential(*layers)


class Actor(nn.Module):
    """Shared policy: own observation -> mean of a diagonal Gaussian over (left, right) wheel fractions."""

    def __init__(self, obs_dim: int, hidden: Sequence[int], init_log_std: float, gen: torch.Generator,
                 init_forward: float = 0.0) -> None:
        super().__init__()
        self.mean = _mlp(obs_dim, hidden, 2, 0.01, gen)
        with torch.no_grad():
            self.mean[-1].bias.fill_(float(init_forward))
        self.log_std = nn.Parameter(torch.full((2,), float(init_log_std)))

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.mean(obs)

    def log_prob_entropy(self, obs: torch.Tensor, action: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        mu = self.mean(obs)
        log_std = self.log_std.expand_as(mu)
        logp = (-0.5 * ((action - mu) / log_std.exp()) ** 2 - log_std - 0.5 * math.log(2 * math.pi)).sum(-1)
        entropy = (0.5 + 0.5 * math.log(2 * math.pi) + log_std).sum(-1)
        return logp, entropy

    def sample(self, obs: torch.Tensor, gen: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
        mu = self.mean(obs)
        std = self.log_std.exp().expand_as(mu)
        action = mu + std * torch.randn(mu.shape, generator=gen)
        logp, _ = self.log_prob_entropy(obs, action)
        return action, logp


class Critic(nn.Module):
    """Shared value function on the pooled critic features."""

    def __init__(self, feat_dim: int, hidden: Sequence[int], gen: torch.Generator) -> None:
        super().__init__()
        self.v = _mlp(feat_dim, hidden, 1, 1.0, gen)

    def forward(self, feats: torch.Tensor) -> torch.Tensor:
        return self.v(feats).squeeze(-1)


# =============================================================================================== checkpoints
class CheckpointError(ValueError):
    """A checkpoint file that cannot be used (truncated, wrong format/version, architecture or observations)."""


def _arch(cfg: PPOConfig) -> dict[str, Any]:
    obs_dim = layout_for(cfg.observation_mode).size
    return {"obs_dim": obs_dim, "action_dim": 2, "actor_hidden": list(cfg.actor_hidden),
            "critic_dim": len(_critic_feature_names(layout_for(cfg.observation_mode).names)),
            "critic_hidden": list(cfg.critic_hidden), "activation": "tanh", "action_repeat": cfg.action_repeat}


def save_checkpoint(path: str | os.PathLike[str], payload: dict[str, Any]) -> Path:
    """Write ``payload`` atomically (a temporary file renamed over ``path``): an interrupted write never leaves a
    truncated checkpoint behind."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    torch.save(payload, tmp)
    os.replace(tmp, path)
    return path


def _policy_payload(cfg: PPOConfig, actor: Actor) -> dict[str, Any]:
    layout = layout_for(cfg.observation_mode)
    return {
        "format": FORMAT, "version": FORMAT_VERSION, "arch": _arch(cfg),
        "obs_layout": {"mode": layout.mode, "names": list(layout.names)},
        "critic_features": list(_critic_feature_names(layout.names)),
        "actor": {k: v.detach().clone() for k, v in actor.state_dict().items()},
    }


def load_checkpoint(
    path: str | os.PathLike[str], *, require_training_state: bool = False,
    expect_obs_names: Sequence[str] | None = None,
) -> dict[str, Any]:
    """Read and validate a checkpoint; raise :class:`CheckpointError` (a ``ValueError``) naming what is wrong."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"PPO checkpoint {str(path)!r} does not exist")
    try:
        ck = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001 - torch raises RuntimeError, EOFError, UnpicklingError, ...
        raise CheckpointError(
            f"{str(path)!r} is not a readable PPO checkpoint (truncated or corrupt file?): {type(exc).__name__}: "
            f"{str(exc).splitlines()[0] if str(exc) else ''}"
        ) from None
    if not isinstance(ck, dict) or ck.get("format") != FORMAT:
        got = ck.get("format") if isinstance(ck, dict) else type(ck).__name__
        raise CheckpointError(f"{str(path)!r} is not a swarm-relay PPO checkpoint: format is {got!r}, "
                              f"expected {FORMAT!r}")
    if not isinstance(ck.get("version"), int) or ck["version"] > FORMAT_VERSION or ck["version"] < 1:
        raise CheckpointError(f"{str(path)!r} has checkpoint version {ck.get('version')!r}; this code reads "
                              f"versions 1..{FORMAT_VERSION}")
    for key in ("arch", "obs_layout", "actor"):
        if key not in ck:
            raise CheckpointError(f"{str(path)!r} lacks the {key!r} entry (truncated or hand-edited checkpoint?)")
    arch = ck["arch"]
    needed = ("obs_dim", "action_dim", "actor_hidden", "critic_dim", "critic_hidden", "activation", "action_repeat")
    if not isinstance(arch, dict) or any(k not in arch for k in needed):
        raise CheckpointError(f"{str(path)!r}: architecture entry {arch!r} lacks some of {needed}")
    if (arch["action_dim"] != 2 or arch["activation"] != "tanh" or not _is_int(arch["action_repeat"])
            or arch["action_repeat"] < 1):
        raise CheckpointError(f"{str(path)!r}: unsupported architecture action_dim={arch['action_dim']}, "
                              f"activation={arch['activation']!r}, action_repeat={arch['action_repeat']!r} (this code "
                              "builds action_dim=2, tanh, action_repeat >= 1)")
    _check_arch_sizes(path, arch)
    layout = ck["obs_layout"]
    if (not isinstance(layout, dict) or not isinstance(layout.get("names"), (list, tuple))
            or not all(isinstance(n, str) for n in layout["names"])):
        raise CheckpointError(f"{str(path)!r}: the observation layout must be a dict with a list of column names, "
                              f"got {type(layout).__name__}")
    # the weights' shapes, dtypes and values, checked against the architecture before any network is built
    _check_state(path, "actor", ck["actor"], _actor_shapes(arch))
    if "critic" in ck:
        _check_state(path, "critic", ck["critic"], _critic_shapes(arch))
    names = list(layout["names"])
    if len(names) != arch["obs_dim"]:
        raise CheckpointError(f"{str(path)!r}: observation layout has {len(names)} columns but the actor expects "
                              f"obs_dim={arch['obs_dim']}")
    if expect_obs_names is not None and list(expect_obs_names) != names:
        raise CheckpointError(_layout_mismatch(path, names, list(expect_obs_names)))
    if require_training_state:
        for key in ("critic", "optimizer", "global_step", "update", "torch_rng", "config", "env_episodes"):
            if key not in ck:
                raise CheckpointError(f"{str(path)!r} cannot be resumed: it lacks {key!r} (a policy-only export?)")
        for key in ("global_step", "update"):
            if not _is_int(ck[key]) or ck[key] < 0:
                raise CheckpointError(f"{str(path)!r}: {key} must be an integer >= 0, got {ck[key]!r}")
        rng = ck["torch_rng"]
        if not isinstance(rng, torch.Tensor) or rng.dtype != torch.uint8 or rng.dim() != 1:
            raise CheckpointError(f"{str(path)!r}: torch_rng must be a generator state (a 1-D uint8 tensor)")
        if not isinstance(ck["optimizer"], dict) or not isinstance(ck["config"], dict):
            raise CheckpointError(f"{str(path)!r}: the optimizer and config entries must be dicts")
    return ck


#: Bounds on a checkpoint's architecture, checked before any network is built: a crafted file must not make
#: this process allocate more than a few tens of MB (the shipped policy is far smaller).
MAX_CHECKPOINT_LAYERS = 8
MAX_CHECKPOINT_WIDTH = 4096
MAX_CHECKPOINT_PARAMS = 8_000_000


def _is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _check_arch_sizes(path: Any, arch: dict[str, Any]) -> None:
    for key in ("obs_dim", "critic_dim"):
        v = arch[key]
        if not _is_int(v) or not 1 <= v <= MAX_CHECKPOINT_WIDTH:
            raise CheckpointError(f"{str(path)!r}: architecture {key}={v!r} must be an integer in "
                                  f"[1, {MAX_CHECKPOINT_WIDTH}]")
    for key in ("actor_hidden", "critic_hidden"):
        v = arch[key]
        if (not isinstance(v, (list, tuple)) or len(v) > MAX_CHECKPOINT_LAYERS
                or not all(_is_int(h) and 1 <= h <= MAX_CHECKPOINT_WIDTH for h in v)):
            raise CheckpointError(f"{str(path)!r}: architecture {key}={v!r} must be a list of at most "
                                  f"{MAX_CHECKPOINT_LAYERS} layer widths in [1, {MAX_CHECKPOINT_WIDTH}]")
    for what, shapes in (("actor", _actor_shapes(arch)), ("critic", _critic_shapes(arch))):
        n = sum(math.prod(s) for s in shapes.values())
        if n > MAX_CHECKPOINT_PARAMS:
            raise CheckpointError(f"{str(path)!r}: the {what} architecture has {n:,} parameters, more than the "
                                  f"{MAX_CHECKPOINT_PARAMS:,} this code loads (a damaged or crafted file?)")


def _mlp_shapes(prefix: str, n_in: int, hidden: Sequence[int], n_out: int) -> dict[str, tuple[int, ...]]:
    """The state-dict shapes of :func:`_mlp` (Linear layers at even indices of the Sequential)."""
    out: dict[str, tuple[int, ...]] = {}
    for i, n in enumerate([*hidden, n_out]):
        out[f"{prefix}.{2 * i}.weight"] = (n, n_in)
        out[f"{prefix}.{2 * i}.bias"] = (n,)
        n_in = n
    return out


def _actor_shapes(arch: dict[str, Any]) -> dict[str, tuple[int, ...]]:
    return {**_mlp_shapes("mean", arch["obs_dim"], arch["actor_hidden"], 2), "log_std": (2,)}


def _critic_shapes(arch: dict[str, Any]) -> dict[str, tuple[int, ...]]:
    return _mlp_shapes("v", arch["critic_dim"], arch["critic_hidden"], 1)


def _check_state(path: Any, what: str, state: Any, shapes: dict[str, tuple[int, ...]]) -> None:
    if not isinstance(state, dict):
        raise CheckpointError(f"{str(path)!r}: the {what} weights are not a state dict")
    missing = sorted(set(shapes) - set(state))
    extra = sorted(set(state) - set(shapes), key=str)
    if missing or extra:
        raise CheckpointError(f"{str(path)!r}: {what} weights do not match the architecture (missing {missing}, "
                              f"unexpected {extra})")
    for k, shape in shapes.items():
        v = state[k]
        if not isinstance(v, torch.Tensor) or not v.is_floating_point():
            got = v.dtype if isinstance(v, torch.Tensor) else type(v).__name__
            raise CheckpointError(f"{str(path)!r}: {what} weight {k!r} must be a floating-point tensor, got {got}")
        if tuple(v.shape) != shape:
            raise CheckpointError(f"{str(path)!r}: {what} weight {k!r} has shape {tuple(v.shape)}, the "
                                  f"architecture needs {shape} (wrong architecture)")
        if not bool(torch.isfinite(v).all()):
            raise CheckpointError(f"{str(path)!r}: {what} weight {k!r} holds NaN or infinite values (a diverged "
                                  "or damaged checkpoint)")


def _layout_mismatch(path: Any, trained: list[str], env: list[str]) -> str:
    diff = [f"column {i}: trained {a!r}, env {b!r}" for i, (a, b) in enumerate(zip(trained, env)) if a != b]
    return (f"{str(path)!r} was trained on a different observation layout: {len(trained)} columns {trained} "
            f"vs the env's {len(env)} columns {env}" + (f" ({'; '.join(diff[:3])})" if diff else "")
            + ". Use the env's observation_mode the policy was trained with.")


def _build_actor(ck: dict[str, Any], path: Any) -> Actor:
    arch = ck["arch"]
    actor = Actor(arch["obs_dim"], arch["actor_hidden"], 0.0, torch.Generator().manual_seed(0))
    _load_state(actor, ck["actor"], "actor", path)
    return actor


def _load_state(module: nn.Module, state: Any, what: str, path: Any) -> None:
    if not isinstance(state, dict):
        raise CheckpointError(f"{str(path)!r}: the {what} weights are not a state dict")
    own = module.state_dict()
    missing = sorted(set(own) - set(state))
    extra = sorted(set(state) - set(own))
    if missing or extra:
        raise CheckpointError(f"{str(path)!r}: {what} weights do not match the architecture (missing {missing}, "
                              f"unexpected {extra})")
    for k, v in own.items():
        if tuple(state[k].shape) != tuple(v.shape):
            raise CheckpointError(f"{str(path)!r}: {what} weight {k!r} has shape {tuple(state[k].shape)}, the "
                                  f"architecture needs {tuple(v.shape)} (wrong architecture)")
    module.load_state_dict(state)


# ================================================================================================== training
@dataclass
class TrainResult:
    """What :func:`train` returns."""

    checkpoint: Path
    """The final checkpoint (``out_dir/final.pt``)."""
    global_step: int
    updates: int
    wall_time_s: float
    stopped_by: str
    """'steps' (reached total_steps) or 'time' (time_budget_s ran out)."""
    curve: list[dict[str, Any]] = field(default_factory=list)
    """One row per update (the rows of ``progress.csv``)."""
    evaluations: list[dict[str, Any]] = field(default_factory=list)
    """One row per periodic evaluation (the rows of ``eval.csv``)."""


CURVE_FIELDS = ("update", "global_step", "robot_steps", "episodes", "success_rate", "episode_time", "episode_return",
                "reward_mean", "value_loss", "policy_loss", "entropy", "approx_kl", "clipfrac", "explained_var",
                "learning_rate", "action_std", "wall_time_s", "steps_per_s", "rollout_s", "update_s")
EVAL_FIELDS = ("update", "global_step", "scenario", "episodes", "connected", "median_time", "mean_time",
               "wall_time_s")
#: Columns that depend on the machine's speed, not on the seed.
TIMING_FIELDS = ("wall_time_s", "steps_per_s", "rollout_s", "update_s")


class _CsvLog:
    """A CSV file of rows; on resume, rows after the checkpoint's update are dropped (they will be redone)."""

    def __init__(self, path: Path, fields: Sequence[str], resume_update: int | None) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        kept: list[dict[str, str]] = []
        if resume_update is not None and path.exists():
            with open(path, newline="") as f:
                kept = [r for r in csv.DictReader(f) if r.get("update", "").isdigit()
                        and int(r["update"]) <= resume_update]
        self._f = open(path, "w", newline="")  # noqa: SIM115 - held open for the run, closed by close()
        self._w = csv.DictWriter(self._f, fieldnames=list(fields), extrasaction="ignore")
        self._w.writeheader()
        for r in kept:
            self._w.writerow(r)

    def write(self, row: Mapping[str, Any]) -> None:
        self._w.writerow(row)
        self._f.flush()

    def close(self) -> None:
        self._f.close()


def evaluate_policy(
    actor: Actor, cfg: PPOConfig, *, scenarios: Sequence[str] | None = None, seeds: Sequence[int] | None = None,
    max_cycles: int | None = None,
) -> list[dict[str, Any]]:
    """Time to full connectivity of the deterministic policy per scenario (seeds 2, 3, ... by default)."""
    from .evaluate import run_episode

    ctrl = PPOController._from_actor(actor, layout_for(cfg.observation_mode).names, cfg.action_repeat)
    rows = []
    for spec in scenarios or cfg.eval_scenarios:
        arena, n = parse_scenario(spec)
        env_cfg = dataclasses.replace(paper_preset(arena, n), max_cycles=max_cycles or cfg.eval_max_cycles,
                                      observation_mode=cfg.observation_mode)
        t0 = time.perf_counter()
        res = [run_episode(ctrl, env_cfg, s) for s in (seeds or range(2, 2 + cfg.eval_seeds))]
        times = [r.time_to_connectivity for r in res]
        rows.append({"scenario": spec, "episodes": len(res), "connected": sum(r.connected for r in res),
                     "median_time": float(np.median(times)), "mean_time": float(np.mean(times)),
                     "wall_time_s": round(time.perf_counter() - t0, 3)})
    return rows


def train(config: PPOConfig, *, on_update: Callable[[dict[str, Any]], None] | None = None,
          on_eval: Callable[[list[dict[str, Any]]], None] | None = None) -> TrainResult:
    """Train (or resume) a parameter-shared PPO policy; write checkpoints and CSV logs under ``config.out_dir``.

    ``on_update(row)`` is called after every update with the ``progress.csv`` row; ``on_eval(rows)`` after every
    periodic evaluation. A ``KeyboardInterrupt`` writes ``checkpoint.pt`` (the last completed update) and is
    re-raised, so ``resume=out_dir/checkpoint.pt`` continues the run.
    """
    cfg = config
    t_start = time.perf_counter()
    threads_before = torch.get_num_threads()
    torch.set_num_threads(cfg.torch_threads)
    out = Path(cfg.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    layout = layout_for(cfg.observation_mode)
    arch = _arch(cfg)

    # --- 1. networks, optimiser and the one generator -----------------------------------------------------------
    gen = torch.Generator().manual_seed(cfg.seed)
    actor = Actor(arch["obs_dim"], cfg.actor_hidden, cfg.init_log_std, gen, cfg.init_forward)
    critic = Critic(arch["critic_dim"], cfg.critic_hidden, gen)
    params = [*actor.parameters(), *critic.parameters()]
    optimizer = torch.optim.Adam(params, lr=cfg.learning_rate, eps=1e-5)
    global_step, update, wall_before, episodes_started = 0, 0, 0.0, None
    if cfg.resume is not None:
        ck = load_checkpoint(cfg.resume, require_training_state=True, expect_obs_names=layout.names)
        if ck["arch"] != arch:
            diff = {k: (ck["arch"].get(k), arch[k]) for k in arch if ck["arch"].get(k) != arch[k]}
            raise CheckpointError(f"{cfg.resume!r} has a different architecture than the config "
                                  f"(checkpoint, config): {diff}")
        _load_state(actor, ck["actor"], "actor", cfg.resume)
        _load_state(critic, ck["critic"], "critic", cfg.resume)
        try:
            optimizer.load_state_dict(ck["optimizer"])
        except (ValueError, KeyError, RuntimeError) as exc:
            raise CheckpointError(f"{cfg.resume!r}: optimiser state does not fit the networks: {exc}") from None
        gen.set_state(ck["torch_rng"])
        global_step, update = int(ck["global_step"]), int(ck["update"])
        wall_before = float(ck.get("wall_time_s", 0.0))
        episodes_started = ck["env_episodes"]

    def checkpoint_payload() -> dict[str, Any]:
        payload = _policy_payload(cfg, actor)
        payload.update({
            "critic": {k: v.detach().clone() for k, v in critic.state_dict().items()},
            "optimizer": copy.deepcopy(optimizer.state_dict()), "torch_rng": gen.get_state(),
            "global_step": global_step, "update": update, "env_episodes": list(envs.episodes),
            "config": cfg.to_dict(),
            "wall_time_s": wall_before + time.perf_counter() - t_start,
        })
        return payload

    # --- 2. environments and rollout storage --------------------------------------------------------------------
    envs = _Envs(cfg, episodes_started)
    T, R = cfg.num_steps, envs.num_robots
    gamma = cfg.gamma**cfg.action_repeat  # discount per decision
    obs_buf = torch.zeros((T, R, arch["obs_dim"]))
    cfeat_buf = torch.zeros((T, R, arch["critic_dim"]))
    act_buf = torch.zeros((T, R, 2))
    logp_buf = torch.zeros((T, R))
    rew_buf = torch.zeros((T, R))
    ended_buf = torch.zeros((T, R))
    val_buf = torch.zeros((T, R))
    resume_update = update if cfg.resume is not None else None
    progress = _CsvLog(out / "progress.csv", CURVE_FIELDS, resume_update)
    eval_log = _CsvLog(out / "eval.csv", EVAL_FIELDS, resume_update)
    curve: list[dict[str, Any]] = []
    evaluations: list[dict[str, Any]] = []
    stopped_by = "steps"
    last_good: dict[str, Any] | None = None
    try:
        next_obs_np, next_cfeat_np = envs.reset()
        next_obs, next_cfeat = torch.from_numpy(next_obs_np), torch.from_numpy(next_cfeat_np)
        while update < cfg.num_updates:
            if cfg.time_budget_s is not None and wall_before + time.perf_counter() - t_start >= cfg.time_budget_s:
                stopped_by = "time"
                break
            t_update = time.perf_counter()
            if cfg.anneal_lr:
                optimizer.param_groups[0]["lr"] = cfg.learning_rate * (1.0 - update / cfg.num_updates)

            # --- 3. rollout: every robot of every copy acts from its own observation --------------------------
            finished: list[dict[str, Any]] = []
            for t in range(T):
                with torch.no_grad():
                    action, logp = actor.sample(next_obs, gen)
                    value = critic(next_cfeat)
                obs_buf[t], cfeat_buf[t], act_buf[t], logp_buf[t], val_buf[t] = (
                    next_obs, next_cfeat, action, logp, value)
                res = envs.step(action.numpy())
                reward = torch.from_numpy(res["reward"])
                # Truncated episodes (max_cycles) did not end in the MDP: bootstrap their last reward with V(final).
                for sl, final_cfeat in res["truncated"]:
                    with torch.no_grad():
                        reward[sl] += gamma * critic(torch.from_numpy(final_cfeat))
                rew_buf[t] = reward
                ended_buf[t] = torch.from_numpy(res["ended"].astype(np.float32))
                next_obs, next_cfeat = torch.from_numpy(res["obs"]), torch.from_numpy(res["cfeat"])
                finished += res["episodes"]
            global_step += cfg.env_steps_per_update
            t_rollout = time.perf_counter() - t_update

            # --- 4. GAE over decisions: A_t = delta_t + g * lambda * (1 - ended_t) * A_{t+1}, g = gamma^repeat ----
            with torch.no_grad():
                next_value = critic(next_cfeat)
                adv = torch.zeros((T, R))
                last = torch.zeros(R)
                for t in reversed(range(T)):
                    v_next = next_value if t == T - 1 else val_buf[t + 1]
                    live = 1.0 - ended_buf[t]
                    delta = rew_buf[t] + gamma * v_next * live - val_buf[t]
                    last = delta + gamma * cfg.gae_lambda * live * last
                    adv[t] = last
                returns = adv + val_buf

            # --- 5. PPO update over minibatches of robot-steps -------------------------------------------------
            b_obs, b_cfeat = obs_buf.reshape(T * R, -1), cfeat_buf.reshape(T * R, -1)
            b_act, b_logp = act_buf.reshape(T * R, 2), logp_buf.reshape(-1)
            b_adv, b_ret, b_val = adv.reshape(-1), returns.reshape(-1), val_buf.reshape(-1)
            n = T * R
            mb = n // cfg.num_minibatches
            clipfracs, approx_kl = [], torch.tensor(0.0)
            pg_loss = v_loss = entropy = torch.tensor(0.0)
            for _epoch in range(cfg.update_epochs):
                perm = torch.randperm(n, generator=gen)
                for start in range(0, mb * cfg.num_minibatches, mb):
                    idx = perm[start:start + mb]
                    new_logp, ent = actor.log_prob_entropy(b_obs[idx], b_act[idx])
                    log_ratio = new_logp - b_logp[idx]
                    ratio = log_ratio.exp()
                    with torch.no_grad():
                        approx_kl = ((ratio - 1) - log_ratio).mean()  # Schulman's low-variance KL estimator
                        clipfracs.append(((ratio - 1.0).abs() > cfg.clip_coef).float().mean().item())
                    a = b_adv[idx]
                    a = (a - a.mean()) / (a.std() + 1e-8)
                    pg_loss = torch.max(-a * ratio, -a * ratio.clamp(1 - cfg.clip_coef, 1 + cfg.clip_coef)).mean()
                    new_v = critic(b_cfeat[idx])
                    if cfg.clip_vloss:
                        v_clipped = b_val[idx] + (new_v - b_val[idx]).clamp(-cfg.clip_coef, cfg.clip_coef)
                        v_loss = 0.5 * torch.max((new_v - b_ret[idx]) ** 2, (v_clipped - b_ret[idx]) ** 2).mean()
                    else:
                        v_loss = 0.5 * ((new_v - b_ret[idx]) ** 2).mean()
                    entropy = ent.mean()
                    loss = pg_loss - cfg.ent_coef * entropy + cfg.vf_coef * v_loss
                    optimizer.zero_grad()
                    loss.backward()
                    nn.utils.clip_grad_norm_(params, cfg.max_grad_norm)
                    optimizer.step()
                if cfg.target_kl is not None and approx_kl.item() > cfg.target_kl:
                    break
            update += 1

            # --- 6. logging, evaluation, checkpoints ----------------------------------------------------------
            var_y = b_ret.var()
            explained = float("nan") if var_y == 0 else float(1 - (b_ret - b_val).var() / var_y)
            elapsed = wall_before + time.perf_counter() - t_start
            row = {
                "update": update, "global_step": global_step, "robot_steps": update * T * R,
                "episodes": len(finished),
                "success_rate": _mean([e["connected"] for e in finished]),
                "episode_time": _mean([e["time"] for e in finished]),
                "episode_return": _mean([e["return"] for e in finished]),
                "reward_mean": rew_buf.mean().item(), "value_loss": v_loss.item(), "policy_loss": pg_loss.item(),
                "entropy": entropy.item(), "approx_kl": approx_kl.item(), "clipfrac": _mean(clipfracs),
                "explained_var": explained, "learning_rate": optimizer.param_groups[0]["lr"],
                "action_std": actor.log_std.exp().mean().item(), "wall_time_s": round(elapsed, 3),
                "steps_per_s": round(cfg.env_steps_per_update / max(time.perf_counter() - t_update, 1e-9), 1),
                "rollout_s": round(t_rollout, 3), "update_s": round(time.perf_counter() - t_update - t_rollout, 3),
            }
            progress.write(row)
            curve.append(row)
            last_good = checkpoint_payload()  # what an interrupt from here on saves
            if on_update is not None:
                on_update(row)
            if cfg.eval_interval and (update % cfg.eval_interval == 0 or update == cfg.num_updates):
                rows = [{"update": update, "global_step": global_step, **r} for r in evaluate_policy(actor, cfg)]
                for r in rows:
                    eval_log.write(r)
                evaluations += rows
                if on_eval is not None:
                    on_eval(rows)
            if update % cfg.checkpoint_interval == 0:
                save_checkpoint(out / "checkpoint.pt", last_good)
        final = checkpoint_payload()
    except KeyboardInterrupt:
        # The weights may be half-way through an update: save the snapshot of the last completed one.
        save_checkpoint(out / "checkpoint.pt", last_good if last_good is not None else checkpoint_payload())
        raise
    finally:
        envs.close()
        progress.close()
        eval_log.close()
        torch.set_num_threads(threads_before)
    save_checkpoint(out / "checkpoint.pt", final)
    path = save_checkpoint(out / "final.pt", final)
    return TrainResult(checkpoint=path, global_step=global_step, updates=update,
                       wall_time_s=wall_before + time.perf_counter() - t_start, stopped_by=stopped_by,
                       curve=curve, evaluations=evaluations)


def _mean(xs: Sequence[float]) -> float:
    return float(np.mean(xs)) if len(xs) else float("nan")


def export_policy(checkpoint: str | os.PathLike[str], dest: str | os.PathLike[str], **info: Any) -> Path:
    """Write a policy-only copy of ``checkpoint`` (actor weights, architecture, layout; no optimiser) to ``dest``."""
    ck = load_checkpoint(checkpoint)
    keep = ("format", "version", "arch", "obs_layout", "critic_features", "actor", "global_step", "update", "config")
    payload = {k: ck[k] for k in keep if k in ck}
    payload["info"] = json.dumps(info)
    return save_checkpoint(dest, payload)


# ================================================================================================ controller
class PPOController(SwarmController):
    """Runs a trained shared actor on every robot's own observation (one batched forward pass per step).

    Args:
        checkpoint: a checkpoint or policy file from :func:`train`; None = the policy shipped with the package.
        deterministic: act with the Gaussian's mean (clipped to [-1, 1]); False samples, seeded by the episode.
    """

    name = "ppo"

    def __init__(self, checkpoint: str | os.PathLike[str] | None = None, deterministic: bool = True) -> None:
        if not isinstance(deterministic, bool):
            raise TypeError(f"deterministic must be True or False, got {deterministic!r}")
        path = Path(checkpoint) if checkpoint is not None else DEFAULT_POLICY
        if checkpoint is None and not path.is_file():
            raise FileNotFoundError(f"the shipped PPO policy {str(path)!r} is missing from this installation; "
                                    "pass checkpoint=PATH (swarm-relay run --controller ppo --checkpoint PATH)")
        ck = load_checkpoint(path)
        self._init(_build_actor(ck, path), ck["obs_layout"]["names"], deterministic, path, ck["arch"]["action_repeat"])

    @classmethod
    def _from_actor(cls, actor: Actor, obs_names: Sequence[str], action_repeat: int,
                    deterministic: bool = True) -> PPOController:
        self = cls.__new__(cls)
        self._init(actor, obs_names, deterministic, "<in-memory actor>", action_repeat)
        return self

    def _init(self, actor: Actor, obs_names: Sequence[str], deterministic: bool, source: Any, repeat: int) -> None:
        self.actor = actor.eval()
        self.obs_names = tuple(obs_names)
        self.deterministic = deterministic
        self.source = str(source)
        #: Env steps each decision is held for (as in training). Every robot counts its own steps.
        self.action_repeat = int(repeat)
        self._gen = torch.Generator()
        self._held: dict[str, Any] = {}
        self._held_rows: NDArray[np.float32] | None = None
        self._t = 0

    def reset(self, agents: Sequence[str], seed: int | None, env_config: Any) -> None:
        mode = getattr(env_config, "observation_mode", None)
        if mode is not None:
            names = list(layout_for(mode).names)
            if names != list(self.obs_names):
                raise CheckpointError(_layout_mismatch(self.source, list(self.obs_names), names))
        ss = robot_seed_sequences(seed, 1)[0]  # the controllers' streams, independent of the env's for this seed
        self._gen.manual_seed(int(ss.generate_state(1, dtype=np.uint64)[0] >> np.uint64(1)))
        self._held, self._t = {}, 0
        self._held_rows: NDArray[np.float32] | None = None

    def act(self, observations: Mapping[str, NDArray[np.float32]], infos: Mapping[str, dict]) -> dict[str, Any]:
        agents = list(observations)
        if not agents:
            return {}
        t, self._t = self._t, self._t + 1
        if t % self.action_repeat and all(a in self._held for a in agents):
            return {a: self._held[a] for a in agents}
        a = self._policy(np.stack([observations[a] for a in agents]))
        self._held = dict(zip(agents, a))
        return dict(self._held)

    #: :meth:`act_arrays` is :meth:`act` on ``env.step_arrays``' observation array (the same actions)
    supports_arrays = True

    def act_arrays(
        self, observations: NDArray[np.float32], flags: NDArray[np.bool_], inboxes: list[list[tuple[int, Any]]] | None
    ) -> NDArray[np.float32]:
        """:meth:`act` for every robot from ``env.step_arrays``' ``(N, obs_dim)`` observations."""
        t, self._t = self._t, self._t + 1
        if t % self.action_repeat and self._held_rows is not None:
            return self._held_rows.copy()
        self._held_rows = self._policy(np.asarray(observations))
        return self._held_rows.copy()

    def _policy(self, obs: NDArray[np.float32]) -> NDArray[np.float32]:
        """The actor's actions (clamped to [-1, 1]) for the ``(N, obs_dim)`` observations."""
        obs = obs.astype(np.float32, copy=False)
        if obs.ndim != 2 or obs.shape[1] != len(self.obs_names):
            raise CheckpointError(f"{self.source!r} expects observations of {len(self.obs_names)} columns "
                                  f"{list(self.obs_names)}, got shape {obs.shape}")
        with torch.inference_mode():
            x = torch.from_numpy(obs)
            if self.deterministic:
                a = self.actor(x)
            else:
                a, _ = self.actor.sample(x, self._gen)
            return a.clamp(-1.0, 1.0).numpy()

    def summary(self) -> dict[str, Any]:
        return {"checkpoint": self.source, "deterministic": self.deterministic, "action_repeat": self.action_repeat}
