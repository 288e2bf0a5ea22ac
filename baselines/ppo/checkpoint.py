"""The checkpoint format of :mod:`baselines.ppo`: writing (atomically), reading and validating.

Checkpoints are ``torch.save`` files of plain dicts and tensors, loaded with ``weights_only=True``: a format name
and version, the architecture, the observation layout names, the critic-feature names, the weights, and for
training checkpoints the optimiser state, the RNG state, the global step and the env episode counters.
:func:`load_checkpoint` validates each (bounds on the architecture first, then the stored tensors' shapes, dtypes
and values) and raises a :class:`CheckpointError` (a ``ValueError``) that names what is wrong, so a truncated,
foreign, crafted or mismatched file is refused before any network is built.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

try:
    import torch
    from torch import nn
except ImportError as exc:  # pragma: no cover - exercised only without torch
    raise ImportError(
        "baselines.ppo needs PyTorch, which is not installed: pip install \"swarm-relay[rl]\""
    ) from exc

from swarm_relay_env.observations import layout_for

from .envs import ACTOR_EXTRA_INPUTS, actor_input_names, critic_feature_names

if TYPE_CHECKING:
    from .ppo import Actor, PPOConfig

__all__ = ["FORMAT", "FORMAT_VERSION", "CheckpointError", "actor_in_dim", "export_policy", "load_checkpoint",
           "save_checkpoint"]

FORMAT = "swarm-relay-ppo"
#: 2: the architecture names the actor's inputs beside the observation (``arch["actor_inputs"]``; version-1 files
#: have none and still load).
FORMAT_VERSION = 2


class CheckpointError(ValueError):
    """A checkpoint file that cannot be used (truncated, wrong format/version, architecture or observations)."""


def _arch(cfg: PPOConfig) -> dict[str, Any]:
    obs_dim = layout_for(cfg.observation_mode).size
    return {"obs_dim": obs_dim, "action_dim": 2, "actor_hidden": list(cfg.actor_hidden),
            "critic_dim": len(critic_feature_names(layout_for(cfg.observation_mode).names)),
            "critic_hidden": list(cfg.critic_hidden), "activation": "tanh", "action_repeat": cfg.action_repeat,
            "actor_inputs": list(cfg.actor_inputs)}


def actor_in_dim(arch: dict[str, Any]) -> int:
    """The actor's input width: the observation, then the columns of ``arch["actor_inputs"]``."""
    return len(actor_input_names(range(arch["obs_dim"]), arch.get("actor_inputs", [])))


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
        "critic_features": list(critic_feature_names(layout.names)),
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
    arch.setdefault("actor_inputs", [])  # version 1: none
    extra = arch["actor_inputs"]
    if (not isinstance(extra, list) or not all(isinstance(e, str) and e in ACTOR_EXTRA_INPUTS for e in extra)
            or len(set(extra)) != len(extra)):
        raise CheckpointError(f"{str(path)!r}: architecture actor_inputs={extra!r} must be a list of distinct names "
                              f"among {list(ACTOR_EXTRA_INPUTS)}")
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
    return {**_mlp_shapes("mean", actor_in_dim(arch), arch["actor_hidden"], 2), "log_std": (2,)}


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


def export_policy(checkpoint: str | os.PathLike[str], dest: str | os.PathLike[str], **info: Any) -> Path:
    """Write a policy-only copy of ``checkpoint`` (actor weights, architecture, layout; no optimiser) to ``dest``."""
    ck = load_checkpoint(checkpoint)
    keep = ("format", "version", "arch", "obs_layout", "critic_features", "actor", "global_step", "update", "config")
    payload = {k: ck[k] for k in keep if k in ck}
    payload["info"] = json.dumps(info)
    return save_checkpoint(dest, payload)
