"""``PPOController``: a trained shared actor as a :class:`~baselines.base.SwarmController` (``--controller ppo``).

Every robot's action comes from its own observation through one batched forward pass per decision; a decision is
held for the policy's ``action_repeat`` env steps, as in training.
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
from .checkpoint import CheckpointError, _layout_mismatch, _load_state, load_checkpoint
from .ppo import Actor

__all__ = ["DEFAULT_POLICY", "PPOController"]

#: The policy shipped with the package (``swarm-relay run --controller ppo``).
DEFAULT_POLICY = Path(__file__).resolve().parent.parent / "data" / "ppo_policy.pt"


def _build_actor(ck: dict[str, Any], path: Any) -> Actor:
    arch = ck["arch"]
    actor = Actor(arch["obs_dim"], arch["actor_hidden"], 0.0, torch.Generator().manual_seed(0))
    _load_state(actor, ck["actor"], "actor", path)
    return actor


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
