"""Parameter-shared PPO for ``swarm_relay_v0``: one actor and one critic shared by every robot.

Read it top to bottom, CleanRL-style: the config (:class:`PPOConfig`), the networks (:class:`Actor`,
:class:`Critic`), then :func:`train`. The plumbing lives beside it: the env copies and the critic's features in
:mod:`baselines.ppo.envs`, the checkpoint format in :mod:`baselines.ppo.checkpoint`, the controller that runs a
trained actor (:class:`~baselines.ppo.controller.PPOController`) in :mod:`baselines.ppo.controller`.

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
* the **critic** (training only): an MLP on ``CRITIC_FEATURE_NAMES``: the robot's own pose and observation plus
  the mean and max over all robots of (pose, observation), pooled from ``env.state()`` so one critic serves 10, 15
  or 20 robots. The controller never uses it: acting stays decentralised.

Episodes that hit ``max_cycles`` are *truncated*: their last reward is bootstrapped with ``gamma * V(final)``;
episodes that connect Home and Sink *terminate* (value 0).

Vectorisation: ``num_envs`` env copies, cycled over ``scenarios`` (e.g. the paper's six), stepped in this
process by the batched env (:mod:`baselines.ppo.envs`). A copy's k-th episode uses the seed
``SeedSequence([seed, copy, k])``, so one ``seed`` reproduces the whole run on CPU (``torch_threads=1`` by default
for the same reason). The curve is bit-identical to the one the earlier sub-process vector env (one
``SwarmRelayEnv`` per copy) gave for the same config (tested against curves it recorded).

Randomness: one ``torch.Generator`` seeded from ``seed`` initialises the networks, samples actions and shuffles
minibatches; nothing touches torch's or numpy's global RNG.

Checkpoints (:mod:`baselines.ppo.checkpoint`) hold the weights, the optimiser and RNG state, the global step and
the env episode counters. Resuming restarts each env copy at a fresh episode (the partial episodes in flight when
the checkpoint was written are dropped; every completed update is kept).
"""

from __future__ import annotations

import copy
import csv
import dataclasses
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

try:
    import torch
    from torch import nn
except ImportError as exc:  # pragma: no cover - exercised only without torch
    raise ImportError(
        "baselines.ppo needs PyTorch, which is not installed: pip install \"swarm-relay[rl]\""
    ) from exc

from swarm_relay_env import paper_preset
from swarm_relay_env.observations import layout_for

from ..wall_chain import wall_chain_actions
from .checkpoint import (
    CheckpointError,
    _arch,
    _load_state,
    _policy_payload,
    actor_in_dim,
    load_checkpoint,
    save_checkpoint,
)
from .envs import PAPER_SCENARIOS, _Envs, actor_input_names, fidelity_overrides, parse_scenario

__all__ = ["BC_TEACHERS", "CURVE_FIELDS", "EVAL_FIELDS", "LEGACY_RECIPE", "TIMING_FIELDS", "Actor", "Critic", "PPOConfig", "TrainResult",
           "eval_score", "evaluate_policy", "train"]


# ======================================================================================================== config
@dataclass(frozen=True, kw_only=True)
class PPOConfig:
    """Every knob of a training run; one line of help per field (``swarm-relay train-ppo --help`` shows them)."""

    # --- run
    seed: int = 1
    """Seeds the networks, action sampling, minibatch order and every env episode."""
    total_steps: int = 150_000
    """Environment steps of PPO, summed over env copies (one step moves every robot of one copy), after the
    ``bc_steps`` of the teacher's rollouts; the learning rate is annealed to 0 over it. The defaults are the run
    that produced the shipped policy (docs/rl.md)."""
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
    reward_difference: float = 10.0
    """Training-only per-robot credit (ours): each robot also gets this weight times the potential-based shaping
    (discount as the env's shaping) of its share of the team's progress, psi_i = phi(G) - phi(G without robot i)
    (``envs.difference_potentials``: what the team would lose without it); 0 = off."""
    fidelity: str = "paper"
    """The env's fidelity mode for training and the periodic evaluation: 'default', 'kinematic' or 'paper' (the
    protocol's ``--fidelity`` modes; 'paper' is what ``swarm-relay reproduce`` runs this arm with)."""

    # --- PPO
    num_steps: int = 128
    """Rollout length per env copy per update, in decisions (``num_steps * action_repeat`` env steps)."""
    learning_rate: float = 1e-4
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
    init_log_std: float = -1.0
    """Initial log standard deviation of the action Gaussian (std 0.37)."""
    init_forward: float = 0.5
    """Initial mean action of both wheels (a prior: drive forward at this fraction of full speed; 0 = none)."""
    observation_mode: str = "ir+comm"
    """The env's observation mode the actor reads."""
    actor_inputs: tuple[str, ...] = ("collided", "prev_action")
    """The actor's inputs beside the observation, each the robot's own (``envs.ACTOR_EXTRA_INPUTS``):
    'collided' (its last step ended in contact), 'prev_action' (its previous decision's wheel fractions)."""

    # --- behaviour cloning of a teacher (kickstarting), then PPO
    bc_teacher: str | None = "wall-chain"
    """A local controller whose rule labels the actor's samples: 'wall-chain' (``baselines.wall_chain``, needs
    'collided' in ``actor_inputs``) or None (no cloning: PPO from scratch)."""
    bc_steps: int = 60_000
    """Env steps (summed over copies) of teacher rollouts cloned before PPO starts; 0 = none."""
    bc_noise: float = 0.3
    """Std of the Gaussian noise added to the teacher's actions in those rollouts (the labels stay clean), so the
    clone also sees the states its own errors lead to."""
    bc_epochs: int = 20
    """Passes of the cloning regression (mean squared error of the actor's mean, minibatches of 4,096) over the
    samples after each round."""
    bc_rounds: int = 1
    """Rounds of cloning, ``bc_steps`` env steps each: round 0 rolls out the teacher, later rounds the clone
    itself (DAgger), all labelled by the teacher."""
    bc_coef: float = 1.0
    """Weight of the same regression loss, on the teacher's label of each rollout sample, in every PPO update
    (annealed linearly to 0 over training: a kickstarting term that keeps PPO from unlearning the clone)."""

    # --- periodic evaluation (the paper's metric: time to full connectivity)
    eval_interval: int = 10
    """Evaluate the deterministic policy every this many updates (0 = never)."""
    eval_scenarios: tuple[str, ...] = PAPER_SCENARIOS
    eval_seeds: int = 3
    """Seeds per scenario, eval_first_seed, eval_first_seed + 1, ..."""
    eval_first_seed: int = 1000
    """The first evaluation seed (the paper's run r uses seed r + 2: a recipe that keeps its best checkpoint by
    this evaluation should evaluate on other seeds than the protocol's 2..31)."""
    eval_max_cycles: int = 6_000
    """Episode cap for the periodic evaluation (the paper's is 10,000; 6,000 ranks policies at less cost)."""
    eval_deterministic: bool = True
    """Evaluate the Gaussian's mean action (True) or sampled actions seeded by the episode (False); the policy
    export of a run records it, and ``PPOController`` acts so by default."""

    def __post_init__(self) -> None:
        _positive_int(self, "bc_epochs", "bc_rounds", "total_steps", "num_envs", "max_cycles", "action_repeat", "num_steps", "update_epochs",
                      "num_minibatches", "checkpoint_interval", "torch_threads", "eval_seeds", "eval_max_cycles")
        for name in ("eval_interval", "seed", "eval_first_seed"):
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
        fidelity_overrides(self.fidelity)  # raises on an unknown mode
        if not isinstance(self.actor_inputs, tuple) or len(set(self.actor_inputs)) != len(self.actor_inputs):
            raise ValueError(f"PPOConfig.actor_inputs must be a tuple of distinct names, got {self.actor_inputs!r}")
        actor_input_names((), self.actor_inputs)  # raises on an unknown name
        if self.bc_teacher not in (None, *BC_TEACHERS):
            raise ValueError(f"PPOConfig.bc_teacher={self.bc_teacher!r} is unknown: allowed are None, "
                             f"{', '.join(map(repr, BC_TEACHERS))}")
        if self.bc_teacher is not None and "collided" not in self.actor_inputs:
            raise ValueError("PPOConfig.bc_teacher needs 'collided' in actor_inputs (the teacher's rule reads it)")
        if (self.bc_steps or self.bc_coef) and self.bc_teacher is None:
            raise ValueError("PPOConfig.bc_steps / bc_coef need a bc_teacher")
        if isinstance(self.bc_steps, bool) or not isinstance(self.bc_steps, int) or self.bc_steps < 0:
            raise ValueError(f"PPOConfig.bc_steps must be an int >= 0, got {self.bc_steps!r}")
        if not self.bc_noise >= 0.0 or not self.bc_coef >= 0.0:
            raise ValueError(f"PPOConfig.bc_noise={self.bc_noise!r} and bc_coef={self.bc_coef!r} must be >= 0")
        if not self.reward_difference >= 0.0:
            raise ValueError(f"PPOConfig.reward_difference={self.reward_difference!r} must be >= 0")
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


#: Minibatch size of the cloning regression.
BC_MINIBATCH = 4096
#: Teachers for behaviour cloning: name -> the rule (observations (M, 17), collided (M,)) -> actions (M, 2).
BC_TEACHERS: dict[str, Callable[..., Any]] = {"wall-chain": wall_chain_actions}

#: The recipe before the learned arm's round (PPO from scratch on the default env, the shipped policy of
#: version 1): the fields whose defaults changed, at their old values. ``PPOConfig(**LEGACY_RECIPE, ...)`` gives
#: the curves the earlier code recorded (tests/rl/data, benchmarks/bench_ppo.py).
LEGACY_RECIPE: dict[str, Any] = {
    "fidelity": "default", "actor_inputs": (), "reward_difference": 0.0, "learning_rate": 1e-3,
    "init_log_std": -0.5, "bc_teacher": None, "bc_steps": 0, "bc_coef": 0.0, "eval_interval": 40, "eval_seeds": 1,
    "eval_first_seed": 2, "eval_max_cycles": 10_000, "total_steps": 400_000,
}

#: Fields of earlier versions' configs that :meth:`PPOConfig.from_dict` drops (they no longer mean anything).
_RETIRED_FIELDS = ("num_workers",)


def _positive_int(cfg: PPOConfig, *names: str) -> None:
    for name in names:
        v = getattr(cfg, name)
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise ValueError(f"PPOConfig.{name} must be an int >= 1, got {v!r}")


# ================================================================================================== networks
def _linear(n_in: int, n_out: int, gain: float, gen: torch.Generator) -> nn.Linear:
    """A Linear layer with orthogonal weights drawn from ``gen`` and zero bias (no global RNG touched).

    The layer is built without ``nn.Linear``'s own initialisation (which draws from the global RNG), then
    filled: the same as ``torch.nn.utils.skip_init(nn.Linear, ...)``, which builds on the meta device, whose
    first use imports about 1 s of torch's Python decompositions."""
    layer = nn.Linear.__new__(nn.Linear)
    nn.Module.__init__(layer)
    layer.in_features, layer.out_features = n_in, n_out
    layer.weight = nn.Parameter(torch.empty(n_out, n_in))
    layer.bias = nn.Parameter(torch.empty(n_out))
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
        return self._log_prob_entropy(self.mean(obs), action)

    def _log_prob_entropy(self, mu: torch.Tensor, action: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        log_std = self.log_std.expand_as(mu)
        # (logp before entropy: the order of their graphs is the order in which backward sums log_std's gradient)
        logp = self._log_prob(mu, action, log_std)
        return logp, (0.5 + 0.5 * math.log(2 * math.pi) + log_std).sum(-1)

    @staticmethod
    def _log_prob(mu: torch.Tensor, action: torch.Tensor, log_std: torch.Tensor) -> torch.Tensor:
        return (-0.5 * ((action - mu) / log_std.exp()) ** 2 - log_std - 0.5 * math.log(2 * math.pi)).sum(-1)

    def sample(self, obs: torch.Tensor, gen: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
        """An action drawn from ``gen`` and its log-probability (one forward pass: the mean is computed once)."""
        mu = self.mean(obs)
        std = self.log_std.exp().expand_as(mu)
        action = mu + std * torch.randn(mu.shape, generator=gen)
        return action, self._log_prob(mu, action, self.log_std.expand_as(mu))  # (no entropy: not needed here)


class Critic(nn.Module):
    """Shared value function on the pooled critic features."""

    def __init__(self, feat_dim: int, hidden: Sequence[int], gen: torch.Generator) -> None:
        super().__init__()
        self.v = _mlp(feat_dim, hidden, 1, 1.0, gen)

    def forward(self, feats: torch.Tensor) -> torch.Tensor:
        return self.v(feats).squeeze(-1)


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
    best_checkpoint: Path | None = None
    """``out_dir/best.pt``: the policy of the periodic evaluation with the lowest :func:`eval_score` (None when
    no evaluation ran)."""


def eval_score(rows: Sequence[Mapping[str, Any]]) -> float:
    """How good one periodic evaluation is (lower is better): the mean over its scenarios of the log of the median
    time to connectivity (runs that never connect count as the episode cap), so that halving the time counts the
    same in every scenario, the slow 10-robot ones and the fast 20-robot ones."""
    return float(np.mean([math.log(max(float(r["median_time"]), 1.0)) for r in rows]))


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
    """Time to full connectivity of the policy per scenario on ``cfg``'s fidelity mode (the mean action, or sampled
    actions with ``eval_deterministic=False``), seeds ``eval_first_seed``, ... by default."""
    from ..evaluate import run_episode
    from .controller import PPOController

    ctrl = PPOController._from_actor(actor, layout_for(cfg.observation_mode).names, cfg.action_repeat,
                                     deterministic=cfg.eval_deterministic, extra_inputs=cfg.actor_inputs)
    rows = []
    for spec in scenarios or cfg.eval_scenarios:
        arena, n = parse_scenario(spec)
        env_cfg = dataclasses.replace(paper_preset(arena, n), **fidelity_overrides(cfg.fidelity),
                                      max_cycles=max_cycles or cfg.eval_max_cycles,
                                      observation_mode=cfg.observation_mode)
        t0 = time.perf_counter()
        first = cfg.eval_first_seed
        res = [run_episode(ctrl, env_cfg, s) for s in (seeds or range(first, first + cfg.eval_seeds))]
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
    actor = Actor(actor_in_dim(arch), cfg.actor_hidden, cfg.init_log_std, gen, cfg.init_forward)
    critic = Critic(arch["critic_dim"], cfg.critic_hidden, gen)
    params = [*actor.parameters(), *critic.parameters()]
    optimizer = torch.optim.Adam(params, lr=cfg.learning_rate, eps=1e-5, foreach=True)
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
    obs_buf = torch.zeros((T, R, actor_in_dim(arch)))
    cfeat_buf = torch.zeros((T, R, arch["critic_dim"]))
    act_buf = torch.zeros((T, R, 2))
    logp_buf = torch.zeros((T, R))
    rew_buf = torch.zeros((T, R))
    ended_buf = torch.zeros((T, R))
    val_buf = torch.zeros((T, R))
    label_buf = torch.zeros((T, R, 2)) if cfg.bc_coef else None
    obs_np, cfeat_np, act_np, logp_np = obs_buf.numpy(), cfeat_buf.numpy(), act_buf.numpy(), logp_buf.numpy()
    rew_np, ended_np, val_np = rew_buf.numpy(), ended_buf.numpy(), val_buf.numpy()
    label_np = label_buf.numpy() if label_buf is not None else None
    resume_update = update if cfg.resume is not None else None
    progress = _CsvLog(out / "progress.csv", CURVE_FIELDS, resume_update)
    eval_log = _CsvLog(out / "eval.csv", EVAL_FIELDS, resume_update)
    curve: list[dict[str, Any]] = []
    evaluations: list[dict[str, Any]] = []
    stopped_by = "steps"
    last_good: dict[str, Any] | None = None
    best_score: float | None = None
    if cfg.resume is not None and (out / "best.pt").is_file():
        prior = load_checkpoint(out / "best.pt")
        best_score = float(prior["eval_score"]) if isinstance(prior.get("eval_score"), float) else None
    n_obs = layout_for(cfg.observation_mode).size
    col_collided = actor_input_names(layout.names, cfg.actor_inputs).index("collided") if cfg.bc_teacher else -1

    def teacher_np(xn: np.ndarray) -> np.ndarray:
        """The teacher's label for actor inputs ``xn`` (R, D + k): its rule on the observation and the bump flag."""
        return BC_TEACHERS[cfg.bc_teacher](xn[:, :n_obs], xn[:, col_collided] > 0.5)

    def teacher(x: torch.Tensor) -> torch.Tensor:
        return torch.from_numpy(teacher_np(x.numpy()))

    def evaluate(upd: int) -> None:
        nonlocal best_score
        rows = [{"update": upd, "global_step": global_step, **r} for r in evaluate_policy(actor, cfg)]
        for r in rows:
            eval_log.write(r)
        evaluations.extend(rows)
        score = eval_score(rows)
        if best_score is None or score < best_score:  # keep the best policy, not the last
            best_score = score
            best = _policy_payload(cfg, actor)
            best.update({"global_step": global_step, "update": upd, "config": cfg.to_dict(), "eval_score": score})
            save_checkpoint(out / "best.pt", best)
        if on_eval is not None:
            on_eval(rows)

    try:
        next_obs_np, next_cfeat_np = envs.reset()
        next_obs, next_cfeat = torch.from_numpy(next_obs_np), torch.from_numpy(next_cfeat_np)
        # --- 2b. behaviour cloning: roll out the (noisy) teacher, regress the actor's mean on its clean labels ----
        # (DAgger, Ross et al. 2011: round 0 rolls out the teacher, later rounds the clone; all labelled by the
        # teacher, aggregated, and fitted again after each round)
        if cfg.bc_steps and update == 0:
            xs, ys = [], []
            bc_opt = torch.optim.Adam(actor.mean.parameters(), lr=1e-3, eps=1e-5, foreach=True)
            for rnd in range(cfg.bc_rounds):
                for _ in range(max(1, cfg.bc_steps // (cfg.num_envs * cfg.action_repeat))):
                    label = teacher(next_obs)
                    xs.append(next_obs)
                    ys.append(label)
                    if rnd:
                        with torch.no_grad():
                            label = actor(next_obs)
                    noisy = label + cfg.bc_noise * torch.randn(label.shape, generator=gen)
                    res = envs.step(noisy.numpy())
                    next_obs_np, next_cfeat_np = res["obs"], res["cfeat"]
                    next_obs, next_cfeat = torch.from_numpy(next_obs_np), torch.from_numpy(next_cfeat_np)
                bx, by = torch.cat(xs), torch.cat(ys)
                m = min(BC_MINIBATCH, bx.shape[0])
                for _epoch in range(cfg.bc_epochs):
                    perm = torch.randperm(bx.shape[0], generator=gen)
                    # the epoch's samples in minibatch order: a minibatch is a slice
                    ex, ey = torch.index_select(bx, 0, perm), torch.index_select(by, 0, perm)
                    for start in range(0, bx.shape[0] - m + 1, m):
                        bc_loss = ((actor(ex[start:start + m]) - ey[start:start + m]) ** 2).mean()
                        bc_opt.zero_grad()
                        bc_loss.backward()
                        bc_opt.step()
                global_step += cfg.bc_steps
            if cfg.eval_interval:
                evaluate(0)
        while update < cfg.num_updates:
            if cfg.time_budget_s is not None and wall_before + time.perf_counter() - t_start >= cfg.time_budget_s:
                stopped_by = "time"
                break
            t_update = time.perf_counter()
            if cfg.anneal_lr:
                optimizer.param_groups[0]["lr"] = cfg.learning_rate * (1.0 - update / cfg.num_updates)

            # --- 3. rollout: every robot of every copy acts from its own observation --------------------------
            # (the buffers are filled through their numpy views: one copy per array, no torch indexing per step)
            finished: list[dict[str, Any]] = []
            with torch.no_grad():
                for t in range(T):
                    action, logp = actor.sample(next_obs, gen)
                    value = critic(next_cfeat)
                    obs_np[t], cfeat_np[t] = next_obs_np, next_cfeat_np
                    act_np[t], logp_np[t], val_np[t] = action.numpy(), logp.numpy(), value.numpy()
                    if label_np is not None:
                        label_np[t] = teacher_np(next_obs_np)
                    res = envs.step(act_np[t])
                    if res["truncated"]:
                        # Truncated episodes (max_cycles) did not end in the MDP: bootstrap their last reward
                        # with V(final).
                        reward = torch.from_numpy(res["reward"])
                        for sl, final_cfeat in res["truncated"]:
                            reward[sl] += gamma * critic(torch.from_numpy(final_cfeat))
                    rew_np[t] = res["reward"]
                    ended_np[t] = res["ended"]
                    next_obs_np, next_cfeat_np = res["obs"], res["cfeat"]
                    next_obs, next_cfeat = torch.from_numpy(next_obs_np), torch.from_numpy(next_cfeat_np)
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
            b_label = label_buf.reshape(T * R, 2) if label_buf is not None else None
            bc_w = cfg.bc_coef * (1.0 - update / cfg.num_updates)
            n = T * R
            mb = n // cfg.num_minibatches
            clipfracs, approx_kl = [], torch.tensor(0.0)
            pg_loss = v_loss = entropy = torch.tensor(0.0)
            for _epoch in range(cfg.update_epochs):
                perm = torch.randperm(n, generator=gen)
                # the epoch's samples in minibatch order, one gather per buffer (a minibatch is then a slice;
                # index_select: the rows of b[perm], at a third of advanced indexing's cost)
                e_obs, e_act, e_logp, e_adv, e_cfeat, e_ret, e_val = (
                    torch.index_select(b, 0, perm) for b in (b_obs, b_act, b_logp, b_adv, b_cfeat, b_ret, b_val))
                e_label = torch.index_select(b_label, 0, perm) if b_label is not None else None
                for start in range(0, mb * cfg.num_minibatches, mb):
                    sl = slice(start, start + mb)
                    mb_obs = e_obs[sl]
                    new_logp, ent = actor.log_prob_entropy(mb_obs, e_act[sl])
                    log_ratio = new_logp - e_logp[sl]
                    ratio = log_ratio.exp()
                    with torch.no_grad():
                        approx_kl = ((ratio - 1) - log_ratio).mean()  # Schulman's low-variance KL estimator
                        clipfracs.append(((ratio - 1.0).abs() > cfg.clip_coef).float().mean().item())
                    a = e_adv[sl]
                    a = (a - a.mean()) / (a.std() + 1e-8)
                    pg_loss = torch.max(-a * ratio, -a * ratio.clamp(1 - cfg.clip_coef, 1 + cfg.clip_coef)).mean()
                    new_v = critic(e_cfeat[sl])
                    mb_ret = e_ret[sl]
                    if cfg.clip_vloss:
                        mb_val = e_val[sl]
                        v_clipped = mb_val + (new_v - mb_val).clamp(-cfg.clip_coef, cfg.clip_coef)
                        v_loss = 0.5 * torch.max((new_v - mb_ret) ** 2, (v_clipped - mb_ret) ** 2).mean()
                    else:
                        v_loss = 0.5 * ((new_v - mb_ret) ** 2).mean()
                    entropy = ent.mean()
                    loss = pg_loss - cfg.ent_coef * entropy + cfg.vf_coef * v_loss
                    if e_label is not None:  # kickstarting: stay near the teacher's labels, less so over time
                        loss = loss + bc_w * ((actor(mb_obs) - e_label[sl]) ** 2).mean()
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
                evaluate(update)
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
    best_path = out / "best.pt"
    return TrainResult(checkpoint=path, global_step=global_step, updates=update,
                       wall_time_s=wall_before + time.perf_counter() - t_start, stopped_by=stopped_by,
                       curve=curve, evaluations=evaluations, best_checkpoint=best_path if best_path.is_file() else None)


def _mean(xs: Sequence[float]) -> float:
    return float(np.mean(xs)) if len(xs) else float("nan")
