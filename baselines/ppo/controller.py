"""``PPOController``: a trained shared actor as a :class:`~baselines.base.SwarmController` (``--controller ppo``).

Every robot's action comes from its own inputs (its observation, and the extra inputs the policy was trained with:
its bump flag, its previous decision) through one batched forward pass per decision, in numpy (the actor's weights
copied out of torch once: a forward pass over 20 robots costs a few microseconds, no torch call per step); a
decision is held for the policy's ``action_repeat`` env steps, as in training.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

try:
    import torch
except ImportError as exc:  # pragma: no cover - exercised only without torch
    raise ImportError(
        "baselines.ppo needs PyTorch, which is not installed: pip install \"swarm-relay[rl]\""
    ) from exc

from swarm_relay_env.observations import layout_for

from ..base import SwarmController, robot_seed_sequences
from .checkpoint import CheckpointError, _layout_mismatch, load_checkpoint
from .envs import COLLIDED_ROW, actor_input_names, actor_inputs

__all__ = ["DEFAULT_POLICY", "PPOController"]

#: The policy shipped with the package (``swarm-relay run --controller ppo``).
DEFAULT_POLICY = Path(__file__).resolve().parent.parent / "data" / "ppo_policy.pt"


class _NumpyActor:
    """The actor's mean network as float32 numpy arrays (``tanh`` hidden layers, a linear output) and its action
    std, from the actor's state dict (``mean.0.weight``, ``mean.0.bias``, ``mean.2.weight``, ..., ``log_std``;
    shapes validated by :func:`~baselines.ppo.checkpoint.load_checkpoint` or made by ``train``)."""

    def __init__(self, state: Mapping[str, Any]) -> None:
        layers = sorted({int(k.split(".")[1]) for k in state if k.startswith("mean.")})

        def arr(t: Any) -> NDArray[np.float32]:
            return np.asarray(t.detach().cpu().numpy() if isinstance(t, torch.Tensor) else t, dtype=np.float32)

        self.weights = [np.ascontiguousarray(arr(state[f"mean.{i}.weight"]).T) for i in layers]
        self.biases = [arr(state[f"mean.{i}.bias"]) for i in layers]
        self.std = np.exp(arr(state["log_std"])).astype(np.float32)

    def mean(self, x: NDArray[np.float32]) -> NDArray[np.float32]:
        """The Gaussian's mean for inputs ``x`` ``(M, D)``."""
        last = len(self.weights) - 1
        for k, (w, b) in enumerate(zip(self.weights, self.biases)):
            x = x @ w
            x += b
            if k < last:
                np.tanh(x, out=x)
        return x


class PPOController(SwarmController):
    """Runs a trained shared actor on every robot's own inputs (one batched numpy forward pass per decision).

    Args:
        checkpoint: a checkpoint or policy file from :func:`train`; None = the policy shipped with the package.
        deterministic: act with the Gaussian's mean (clipped to [-1, 1]); False samples, seeded by the episode.
            None (default): what the policy file records (``PPOConfig.eval_deterministic`` of its training), else
            True.
    """

    name = "ppo"

    def __init__(self, checkpoint: str | os.PathLike[str] | None = None, deterministic: bool | None = None) -> None:
        if deterministic is not None and not isinstance(deterministic, bool):
            raise TypeError(f"deterministic must be True, False or None, got {deterministic!r}")
        path = Path(checkpoint) if checkpoint is not None else DEFAULT_POLICY
        if checkpoint is None and not path.is_file():
            raise FileNotFoundError(f"the shipped PPO policy {str(path)!r} is missing from this installation; "
                                    "pass checkpoint=PATH (swarm-relay run --controller ppo --checkpoint PATH)")
        ck = load_checkpoint(path)
        if deterministic is None:
            stored = ck.get("config", {}).get("eval_deterministic", True) if isinstance(ck.get("config"), dict) \
                else True
            deterministic = stored if isinstance(stored, bool) else True
        self._init(ck["actor"], ck["obs_layout"]["names"], deterministic, path, ck["arch"]["action_repeat"],
                   tuple(ck["arch"]["actor_inputs"]))

    @classmethod
    def _from_actor(cls, actor: torch.nn.Module, obs_names: Sequence[str], action_repeat: int,
                    deterministic: bool = True, extra_inputs: Sequence[str] = ()) -> PPOController:
        """A controller on a copy of an in-memory actor's weights (``baselines.ppo.Actor``)."""
        self = cls.__new__(cls)
        self._init(actor.state_dict(), obs_names, deterministic, "<in-memory actor>", action_repeat,
                   tuple(extra_inputs))
        return self

    def _init(self, state: Mapping[str, Any], obs_names: Sequence[str], deterministic: bool, source: Any,
              repeat: int, extra: tuple[str, ...]) -> None:
        self._np = _NumpyActor(state)
        self.obs_names = tuple(obs_names)
        #: the actor's extra inputs (``PPOConfig.actor_inputs``) and all its input columns
        self.extra_inputs = extra
        self.input_names = actor_input_names(self.obs_names, extra)
        self.deterministic = deterministic
        self.source = str(source)
        #: Env steps each decision is held for (as in training). Every robot counts its own steps.
        self.action_repeat = int(repeat)
        self._rng = np.random.default_rng(0)
        self._held: dict[str, Any] = {}
        self._held_rows: NDArray[np.float32] | None = None
        self._prev: dict[str, NDArray[np.float32]] = {}
        self._t = 0

    def reset(self, agents: Sequence[str], seed: int | None, env_config: Any) -> None:
        mode = getattr(env_config, "observation_mode", None)
        if mode is not None:
            names = list(layout_for(mode).names)
            if names != list(self.obs_names):
                raise CheckpointError(_layout_mismatch(self.source, list(self.obs_names), names))
        ss = robot_seed_sequences(seed, 1)[0]  # the controllers' streams, independent of the env's for this seed
        self._rng = np.random.default_rng(ss)
        self._held, self._t = {}, 0
        self._held_rows = None
        self._prev = {}

    def act(self, observations: Mapping[str, NDArray[np.float32]], infos: Mapping[str, dict]) -> dict[str, Any]:
        agents = list(observations)
        if not agents:
            return {}
        t, self._t = self._t, self._t + 1
        if t % self.action_repeat and all(a in self._held for a in agents):
            return {a: self._held[a] for a in agents}
        zero = np.zeros(2, dtype=np.float32)
        collided = np.array([bool(infos[a].get("collided", False)) for a in agents]) if self.extra_inputs else None
        prev = np.stack([self._prev.get(a, zero) for a in agents]) if self.extra_inputs else None
        a = self._policy(np.stack([observations[a] for a in agents]), collided, prev)
        self._held = dict(zip(agents, a))
        self._prev = dict(self._held)
        return dict(self._held)

    #: :meth:`act_arrays` is :meth:`act` on ``env.step_arrays``' arrays (the same actions)
    supports_arrays = True

    def act_arrays(
        self, observations: NDArray[np.float32], flags: NDArray[np.bool_], inboxes: list[list[tuple[int, Any]]] | None
    ) -> NDArray[np.float32]:
        """:meth:`act` for every robot from ``env.step_arrays``' ``(N, obs_dim)`` observations and flags."""
        t, self._t = self._t, self._t + 1
        if t % self.action_repeat and self._held_rows is not None:
            return self._held_rows.copy()
        obs = np.asarray(observations)
        collided = prev = None
        if self.extra_inputs:
            collided = np.asarray(flags)[COLLIDED_ROW]
            prev = self._held_rows if self._held_rows is not None else np.zeros((obs.shape[0], 2), dtype=np.float32)
        self._held_rows = self._policy(obs, collided, prev)
        return self._held_rows.copy()

    def _policy(self, obs: NDArray[np.float32], collided: NDArray[np.bool_] | None,
                prev: NDArray[np.float32] | None) -> NDArray[np.float32]:
        """The actor's actions (clipped to [-1, 1]) for the ``(N, obs_dim)`` observations (and extra inputs)."""
        obs = obs.astype(np.float32, copy=False)
        if obs.ndim != 2 or obs.shape[1] != len(self.obs_names):
            raise CheckpointError(f"{self.source!r} expects observations of {len(self.obs_names)} columns "
                                  f"{list(self.obs_names)}, got shape {obs.shape}")
        x = actor_inputs(obs, collided, prev, self.extra_inputs) if self.extra_inputs else obs
        a = self._np.mean(x)
        if not self.deterministic:
            a += self._np.std * self._rng.standard_normal(a.shape, dtype=np.float32)
        np.clip(a, -1.0, 1.0, out=a)
        return a

    def summary(self) -> dict[str, Any]:
        return {"checkpoint": self.source, "deterministic": self.deterministic, "action_repeat": self.action_repeat}
