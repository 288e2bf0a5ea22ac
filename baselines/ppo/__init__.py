"""Parameter-shared PPO for ``swarm_relay_v0`` (``pip install "swarm-relay[rl]"``).

The algorithm reads top to bottom in :mod:`baselines.ppo.ppo` (config, networks, ``train``), CleanRL-style; the
rest is plumbing beside it:

==========================  ==========================================================================
module                      what
==========================  ==========================================================================
``baselines.ppo.ppo``       :class:`PPOConfig`, :class:`Actor`, :class:`Critic`, :func:`train`
``baselines.ppo.envs``      scenarios, the training env configs, the critic's features, the env copies
``baselines.ppo.checkpoint``  the checkpoint format: save (atomic), load, validation, export
``baselines.ppo.controller``  :class:`PPOController` (``--controller ppo``) and the shipped policy
==========================  ==========================================================================

Everything public is importable from ``baselines.ppo``: ``train(PPOConfig(...)) -> TrainResult``,
``PPOController(checkpoint)``, ``load_checkpoint(path)``. The training CLI is ``swarm_relay.train_ppo``
(``swarm-relay train-ppo``).
"""

from __future__ import annotations

from .checkpoint import (
    FORMAT,
    FORMAT_VERSION,
    MAX_CHECKPOINT_LAYERS,
    MAX_CHECKPOINT_PARAMS,
    MAX_CHECKPOINT_WIDTH,
    CheckpointError,
    export_policy,
    load_checkpoint,
    save_checkpoint,
)
from .controller import DEFAULT_POLICY, PPOController
from .envs import CRITIC_FEATURE_NAMES, PAPER_SCENARIOS, critic_features, parse_scenario
from .ppo import (
    BC_TEACHERS,
    CURVE_FIELDS,
    EVAL_FIELDS,
    LEGACY_RECIPE,
    TIMING_FIELDS,
    Actor,
    Critic,
    PPOConfig,
    TrainResult,
    eval_score,
    evaluate_policy,
    train,
)

__all__ = [
    "BC_TEACHERS",
    "CRITIC_FEATURE_NAMES",
    "CURVE_FIELDS",
    "DEFAULT_POLICY",
    "EVAL_FIELDS",
    "FORMAT",
    "FORMAT_VERSION",
    "LEGACY_RECIPE",
    "MAX_CHECKPOINT_LAYERS",
    "MAX_CHECKPOINT_PARAMS",
    "MAX_CHECKPOINT_WIDTH",
    "PAPER_SCENARIOS",
    "TIMING_FIELDS",
    "Actor",
    "CheckpointError",
    "Critic",
    "PPOConfig",
    "PPOController",
    "TrainResult",
    "critic_features",
    "eval_score",
    "evaluate_policy",
    "export_policy",
    "load_checkpoint",
    "parse_scenario",
    "save_checkpoint",
    "train",
]
