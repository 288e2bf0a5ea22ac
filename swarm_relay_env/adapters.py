"""Native RL-library adapters over the batched env (``swarm_relay_v0.vector_env``), and fixed-size infos for the
generic wrappers of the plain ParallelEnv.

=====================================  ===============================================================================
adapter                                what it is
=====================================  ===============================================================================
:func:`as_gymnasium_vector`            a Gymnasium 1.x ``VectorEnv`` with one sub-env per robot of every arena
                                       (``B * N`` sub-envs sharing one policy): gymnasium vector wrappers and
                                       CleanRL-style scripts run on it as they are
:func:`as_sb3_vec_env`                 a Stable-Baselines3 ``VecEnv`` with one slot per robot of every arena:
                                       ``PPO("MlpPolicy", vec, seed=0)`` trains on it (``seed()`` works)
:func:`as_torchrl_env`                 a TorchRL ``EnvBase`` with ``batch_size=[B]`` and an agent group of shape
                                       ``[B, N]`` (observation, action, reward, done per robot; the global ``state``
                                       per arena for centralised critics); passes ``check_env_specs``
:func:`numeric_infos`                  a PettingZoo wrapper of the plain ParallelEnv whose ``infos[agent]`` hold fixed-
                                       size numbers only, so generic wrappers that stack infos (TorchRL's
                                       ``PettingZooWrapper``) work on it
=====================================  ===============================================================================

Row order everywhere: robot i of arena b is row ``b * N + i`` (the batched env's ``(B, N, ...)`` arrays flattened).
All robots of an arena end their episode together (on connection or at ``max_cycles``).

Episode ends and resets: the Gymnasium adapter keeps the batched env's next-step autoreset (Gymnasium's default:
the step after an arena's last one returns its next episode's first observation, zero rewards). The SB3 adapter
resets an arena inside the step that ended it, as SB3 expects (the final observation goes to
``infos[k]["terminal_observation"]``, ``"TimeLimit.truncated"`` is set for ``max_cycles``). The TorchRL adapter
leaves resets to TorchRL (``"_reset"``, partial resets by arena), as TorchRL's collectors and ``rollout`` do.
An arena's next episode continues its own seed sequence (``reset(seed=s)`` of the batched env seeds arena b with
``s + b``), so one seed reproduces a whole run.

torch, stable-baselines3 and torchrl are imported inside the functions that need them: importing this module needs
neither. The SB3 and TorchRL classes are made at the first call (they subclass the libraries' base classes).
"""

from __future__ import annotations

from typing import Any

import gymnasium.vector as gym_vector
import numpy as np
from gymnasium import spaces
from gymnasium.vector.utils import batch_space
from numpy.typing import NDArray
from pettingzoo.utils.wrappers import BaseParallelWrapper

from .relay_env import FLAG_NAMES, SwarmRelayEnv
from .vector import SwarmRelayVectorEnv

__all__ = [
    "METRIC_NAMES",
    "NUMERIC_INFO_NAMES",
    "NumericInfos",
    "RobotVectorEnv",
    "arena_states",
    "as_gymnasium_vector",
    "as_sb3_vec_env",
    "as_torchrl_env",
    "numeric_infos",
]

#: The episode metrics every adapter reports per robot (the batched env's ``metrics``; ``first_connection_step``
#: is -1 while Home and Sink have not been connected).
METRIC_NAMES = ("step", "connected", "first_connection_step", "distance_m", "collisions")
#: ``infos[agent]`` of :func:`numeric_infos`: the robot's flags, its neighbour count, then the episode metrics.
NUMERIC_INFO_NAMES = (*FLAG_NAMES, "neighbours", *METRIC_NAMES)


def _check_venv(venv: Any, who: str) -> SwarmRelayVectorEnv:
    if not isinstance(venv, SwarmRelayVectorEnv):
        raise TypeError(f"{who} needs the batched env, swarm_relay_v0.vector_env(num_envs=B, ...) "
                        f"(a SwarmRelayVectorEnv), got {type(venv).__name__}")
    return venv


def _arena_seed(seed: Any, num_envs: int, who: str) -> Any:
    """A reset seed of an adapter: None, an int (arena b gets seed + b) or one per arena."""
    if seed is None or isinstance(seed, (int, np.integer)):
        return seed
    seeds = list(seed)
    if len(seeds) != num_envs:
        raise ValueError(f"{who}: seed must be None, an int (arena b gets seed + b) or a list of one seed per arena "
                         f"({num_envs}), got a sequence of {len(seeds)}")
    return seeds


def arena_states(venv: SwarmRelayVectorEnv, observations: NDArray[np.float32]) -> NDArray[np.float32]:
    """Every arena's global state for centralised critics, ``(B, N * (4 + D))`` float32: row b is, bit for bit,
    what ``SwarmRelayEnv.state()`` gives for arena b (per robot x/(W/2), y/(H/2), cos h, sin h, clipped to
    [-1, 1], then every robot's observation), from the batched env's poses and the ``(B, N, D)`` observations it
    just returned."""
    cfg = venv.config
    p = venv.poses
    pose = np.stack([p[..., 0] / (cfg.arena_width_m / 2), p[..., 1] / (cfg.arena_height_m / 2), np.cos(p[..., 2]),
                     np.sin(p[..., 2])], axis=-1)
    np.clip(pose, -1.0, 1.0, out=pose)
    b_ = pose.shape[0]
    return np.concatenate([pose.reshape(b_, -1), observations.reshape(b_, -1)], axis=1).astype(np.float32)


# ================================================================================================ fixed-size infos
class NumericInfos(BaseParallelWrapper):
    """The ParallelEnv with ``infos[agent]`` reduced to fixed-size numbers (:data:`NUMERIC_INFO_NAMES`): the
    robot's eight flags (bool), its neighbour count (int) and the episode metrics (``first_connection_step`` -1
    while none). Variable-size entries (neighbour lists, routes, inbox) and the nested ``metrics`` dict are left
    out: this is what generic wrappers that stack infos into arrays (TorchRL's ``PettingZooWrapper``) need.
    Observations, rewards and episode ends are the env's own."""

    def __init__(self, env: Any) -> None:
        if not isinstance(env.unwrapped, SwarmRelayEnv):
            raise TypeError(f"numeric_infos wraps swarm_relay_v0.parallel_env(...), got {type(env).__name__}")
        super().__init__(env)

    @staticmethod
    def _numeric(infos: dict[str, dict[str, Any]]) -> dict[str, dict[str, Any]]:
        out = {}
        for agent, info in infos.items():
            m = info["metrics"]
            first = m["first_connection_step"]
            out[agent] = {
                **{k: bool(info[k]) for k in FLAG_NAMES[:6]},
                "has_home_route": bool(info["home_route"]), "has_sink_route": bool(info["sink_route"]),
                "neighbours": len(info["neighbours"]),
                "step": int(m["step"]), "connected": bool(m["connected"]),
                "first_connection_step": -1 if first is None else int(first),
                "distance_m": float(m["distance_m"]), "collisions": int(m["collisions"]),
            }
        return out

    def reset(self, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        obs, infos = self.env.reset(seed=seed, options=options)
        return obs, self._numeric(infos)

    def step(self, actions: dict) -> tuple[dict, dict, dict, dict, dict]:
        obs, rewards, terms, truncs, infos = self.env.step(actions)
        return obs, rewards, terms, truncs, self._numeric(infos)

    def state(self) -> NDArray[np.float32]:
        return self.env.state()


def numeric_infos(env: Any) -> NumericInfos:
    """Wrap ``swarm_relay_v0.parallel_env(...)`` so that ``infos[agent]`` holds fixed-size numbers only
    (:class:`NumericInfos`); e.g. ``PettingZooWrapper(numeric_infos(swarm_relay_v0.parallel_env()))``."""
    return NumericInfos(env)


# ================================================================================================ Gymnasium
class RobotVectorEnv(gym_vector.VectorEnv):
    """The batched env as a Gymnasium ``VectorEnv`` of ``B * N`` sub-envs, sub-env ``b * N + i`` being robot i of
    arena b (parameter sharing: one policy acts for every robot).

    ``single_observation_space`` is ``Box(0, 1, (D,))``, ``single_action_space`` ``Box(-1, 1, (2,))``; a step takes
    ``(B * N, 2)`` actions and returns ``(B * N, D)`` observations, ``(B * N,)`` rewards and termination /
    truncation flags (an arena's flag repeated for each of its robots). Autoreset: the batched env's (next step,
    Gymnasium's default; with ``autoreset_mode="disabled"``, ``reset(options={"reset_mask": m})`` takes Gymnasium's
    ``(B * N,)`` mask, all robots of an arena alike). ``reset(seed=s)``: arena b gets ``s + b``; a list seeds arena
    by arena (B seeds).

    ``infos``: per sub-env arrays (each with its ``"_name"`` mask, all True, as Gymnasium's vector infos have):
    ``arena``, ``robot``, the robot's flags (:data:`~swarm_relay_env.relay_env.FLAG_NAMES`) and its arena's
    episode metrics (:data:`METRIC_NAMES`, plus ``arena_episode``: episodes that arena finished before; not
    ``episode``, which ``gymnasium.wrappers.vector.RecordEpisodeStatistics`` writes).
    """

    def __init__(self, venv: SwarmRelayVectorEnv) -> None:
        self.venv = _check_venv(venv, "as_gymnasium_vector")
        b_, n = venv.num_envs, venv.config.n_robots
        self.num_arenas, self.n_robots = b_, n
        self.num_envs = b_ * n
        lay = venv.layout
        self.single_observation_space = spaces.Box(lay.low.astype(np.float32), lay.high.astype(np.float32),
                                                   dtype=np.float32)
        self.single_action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.metadata = {"autoreset_mode": venv.metadata["autoreset_mode"], "render_modes": []}
        self._arena = np.repeat(np.arange(b_), n)
        self._robot = np.tile(np.arange(n), b_)
        self._mask = np.ones(self.num_envs, dtype=np.bool_)

    def reset(self, *, seed: Any = None, options: dict[str, Any] | None = None
              ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        if options and "reset_mask" in options:  # Gymnasium's per-sub-env mask -> the batched env's per-arena one
            m = np.asarray(options["reset_mask"])
            if m.shape != (self.num_envs,) or m.dtype != np.bool_:
                raise ValueError(f"options['reset_mask'] must be a bool array of shape ({self.num_envs},) (one per "
                                 f"robot), got {m.dtype} {m.shape}")
            per_arena = m.reshape(self.num_arenas, self.n_robots)
            if not (per_arena == per_arena[:, :1]).all():
                raise ValueError("options['reset_mask'] must mark all robots of an arena alike: an arena's robots "
                                 "are reset together")
            options = {**options, "reset_mask": per_arena[:, 0].copy()}
        st = self.venv.reset_arrays(seed=_arena_seed(seed, self.num_arenas, "as_gymnasium_vector"),
                                    options=options)
        return st.observations.reshape(self.num_envs, -1), self._infos(st)

    def step(self, actions: Any) -> tuple[NDArray[np.float32], NDArray[np.float64], NDArray[np.bool_],
                                          NDArray[np.bool_], dict[str, Any]]:
        a = np.asarray(actions)
        if a.shape != (self.num_envs, 2):
            raise ValueError(f"actions must have shape ({self.num_envs}, 2) (one row per robot of every arena: "
                             f"row b * {self.n_robots} + i is robot i of arena b), got {a.shape}")
        st = self.venv.step_arrays(a.reshape(self.num_arenas, self.n_robots, 2))
        n = self.n_robots
        return (st.observations.reshape(self.num_envs, -1), st.rewards.reshape(-1), np.repeat(st.terminated, n),
                np.repeat(st.truncated, n), self._infos(st))

    def _infos(self, st: Any) -> dict[str, Any]:
        n = self.n_robots
        flags = st.flags.transpose(0, 2, 1).reshape(self.num_envs, len(FLAG_NAMES))
        infos: dict[str, Any] = {"arena": self._arena, "robot": self._robot}
        for j, name in enumerate(FLAG_NAMES):
            infos[name] = flags[:, j]
        for name, v in st.metrics.items():  # "episode" is renamed: RecordEpisodeStatistics writes that key
            infos["arena_episode" if name == "episode" else name] = np.repeat(v, n)
        for name in list(infos):
            infos["_" + name] = self._mask
        return infos

    def close_extras(self, **kwargs: Any) -> None:
        self.venv.close()


def as_gymnasium_vector(venv: SwarmRelayVectorEnv) -> RobotVectorEnv:
    """The batched env as a Gymnasium ``VectorEnv`` with one sub-env per robot of every arena
    (:class:`RobotVectorEnv`)."""
    return RobotVectorEnv(venv)


# ================================================================================================ Stable-Baselines3
_CLASSES: dict[str, type] = {}


def _sb3_class() -> type:
    if "sb3" in _CLASSES:
        return _CLASSES["sb3"]
    try:
        from stable_baselines3.common.vec_env import VecEnv
    except ImportError as exc:
        raise ImportError("as_sb3_vec_env needs stable-baselines3: pip install \"swarm-relay[rl-libs]\"") from exc

    class SB3RobotVecEnv(VecEnv):
        """The batched env as a Stable-Baselines3 ``VecEnv``: slot ``b * N + i`` is robot i of arena b.

        A step that ends arena b's episode resets it at once (SB3's convention): its robots' ``dones`` are True,
        their observations are the next episode's first, and ``infos[k]["terminal_observation"]`` holds the
        final one (``"TimeLimit.truncated"``: the episode hit ``max_cycles``). ``seed(s)`` gives slot k the seed
        ``s + k`` (SB3's rule); arena b takes its first robot's slot seed, ``s + b * N``, at the next ``reset()``.
        Attribute calls (``get_attr``, ``set_attr``, ``env_method``) reach the one batched env, shared by every
        slot.
        """

        def __init__(self, venv: SwarmRelayVectorEnv) -> None:
            self.venv = _check_venv(venv, "as_sb3_vec_env")
            self.num_arenas, self.n_robots = venv.num_envs, venv.config.n_robots
            lay = venv.layout
            obs_space = spaces.Box(lay.low.astype(np.float32), lay.high.astype(np.float32), dtype=np.float32)
            super().__init__(self.num_arenas * self.n_robots, obs_space,
                             spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32))
            self._actions: NDArray[Any] | None = None

        def reset(self) -> NDArray[np.float32]:
            n = self.n_robots
            seeds = [self._seeds[b * n] for b in range(self.num_arenas)]
            st = self.venv.reset_arrays(seed=None if all(s is None for s in seeds) else seeds)
            self._reset_seeds()
            self._reset_options()
            self.reset_infos = [{} for _ in range(self.num_envs)]
            return st.observations.reshape(self.num_envs, -1)

        def step_async(self, actions: NDArray[Any]) -> None:
            a = np.asarray(actions)
            if a.shape != (self.num_envs, 2):
                raise ValueError(f"actions must have shape ({self.num_envs}, 2) (slot b * {self.n_robots} + i is "
                                 f"robot i of arena b), got {a.shape}")
            self._actions = a

        def step_wait(self) -> tuple[NDArray[np.float32], NDArray[np.float32], NDArray[np.bool_], list[dict]]:
            if self._actions is None:
                raise RuntimeError("step_wait() without step_async(actions)")
            n = self.n_robots
            st = self.venv.step_arrays(self._actions.reshape(self.num_arenas, n, 2))
            self._actions = None
            obs = st.observations.reshape(self.num_envs, -1)
            ended = st.terminated | st.truncated
            infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
            if ended.any():
                for b in np.flatnonzero(ended).tolist():
                    timeout = bool(st.truncated[b] and not st.terminated[b])
                    for k in range(b * n, (b + 1) * n):
                        infos[k] = {"terminal_observation": obs[k].copy(), "TimeLimit.truncated": timeout}
                obs = self.venv.reset_arrays(options={"reset_mask": ended}).observations.reshape(self.num_envs, -1)
            return obs, st.rewards.reshape(-1).astype(np.float32), np.repeat(ended, n), infos

        def close(self) -> None:
            self.venv.close()

        def _indices(self, indices: Any) -> list[int]:
            if indices is None:
                return list(range(self.num_envs))
            if isinstance(indices, (int, np.integer)):
                return [int(indices)]
            return list(indices)

        def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
            value = getattr(self.venv, attr_name)
            return [value for _ in self._indices(indices)]

        def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
            setattr(self.venv, attr_name, value)

        def env_method(self, method_name: str, *method_args: Any, indices: Any = None, **method_kwargs: Any
                       ) -> list[Any]:
            result = getattr(self.venv, method_name)(*method_args, **method_kwargs)
            return [result for _ in self._indices(indices)]

        def env_is_wrapped(self, wrapper_class: type, indices: Any = None) -> list[bool]:
            return [False for _ in self._indices(indices)]

    _CLASSES["sb3"] = SB3RobotVecEnv
    return SB3RobotVecEnv


def as_sb3_vec_env(venv: SwarmRelayVectorEnv) -> Any:
    """The batched env as a Stable-Baselines3 ``VecEnv`` with one slot per robot of every arena (``B * N``
    slots, parameter sharing): ``stable_baselines3.PPO("MlpPolicy", as_sb3_vec_env(venv), seed=0)`` trains on it.
    Needs stable-baselines3 (imported here)."""
    return _sb3_class()(venv)


# ================================================================================================ TorchRL
def _torchrl_class() -> type:
    if "torchrl" in _CLASSES:
        return _CLASSES["torchrl"]
    try:
        import torch
        from tensordict import TensorDict
        from torchrl.data import Bounded, Categorical, Composite, Unbounded
        from torchrl.envs import EnvBase
    except ImportError as exc:
        raise ImportError("as_torchrl_env needs torch and torchrl: pip install \"swarm-relay[rl-libs]\"") from exc

    class SwarmRelayTorchRLEnv(EnvBase):
        """The batched env as a TorchRL ``EnvBase``: ``batch_size=[B]`` (one entry per arena) and an agent group
        (default ``"thymio"``) of shape ``[B, N]``:

        ==================================  ===================  =============================================
        key                                 shape                 meaning
        ==================================  ===================  =============================================
        (group, "observation")              [B, N, D] float32    each robot's observation
        (group, "action")                   [B, N, 2] float32    wheel fractions in [-1, 1]
        (group, "reward")                   [B, N, 1] float32    each robot's reward
        (group, "done" / "terminated" /     [B, N, 1] bool       its arena's flags, repeated per robot (for
        "truncated")                                             per-agent value targets, MAPPO-style)
        "done" / "terminated" / "truncated" [B, 1] bool          the arena's episode ended / by connection /
                                                                 at ``max_cycles``
        "state" (``state=True``)            [B, N * (4 + D)]     the arena's global state for centralised
                                                                 critics, as ``SwarmRelayEnv.state()``
        ==================================  ===================  =============================================

        Resets: ``reset()`` resets every arena; a ``"_reset"`` entry (``[B, 1]``, or the group's ``[B, N, 1]``)
        resets only the arenas it marks, as TorchRL's collectors and ``rollout`` ask for done arenas; the
        others go on. ``set_seed(s)``: the next reset seeds arena b with ``s + b`` (each arena then continues its
        own seed sequence).
        """

        def __init__(self, venv: SwarmRelayVectorEnv, group: str = "thymio", state: bool = True,
                     device: Any = "cpu") -> None:
            self.venv = _check_venv(venv, "as_torchrl_env")
            if not isinstance(group, str) or not group or group in ("done", "terminated", "truncated", "state"):
                raise ValueError(f"group must be a non-empty name other than done/terminated/truncated/state, "
                                 f"got {group!r}")
            b_, n = venv.num_envs, venv.config.n_robots
            super().__init__(batch_size=torch.Size([b_]), device=device)
            self.group, self.with_state = group, bool(state)
            self.num_arenas, self.n_robots = b_, n
            lay = venv.layout
            d = lay.size
            low = torch.as_tensor(np.broadcast_to(lay.low, (b_, n, d)).copy(), dtype=torch.float32)
            high = torch.as_tensor(np.broadcast_to(lay.high, (b_, n, d)).copy(), dtype=torch.float32)
            obs = {group: Composite(observation=Bounded(low, high, shape=(b_, n, d), dtype=torch.float32,
                                                        device=device), shape=(b_, n), device=device)}
            if self.with_state:
                obs["state"] = Bounded(-1.0, 1.0, shape=(b_, n * (4 + d)), dtype=torch.float32, device=device)
            self.full_observation_spec = Composite(obs, shape=(b_,), device=device)
            self.full_action_spec = Composite(
                {group: Composite(action=Bounded(-1.0, 1.0, shape=(b_, n, 2), dtype=torch.float32, device=device),
                                  shape=(b_, n), device=device)}, shape=(b_,), device=device)
            self.full_reward_spec = Composite(
                {group: Composite(reward=Unbounded(shape=(b_, n, 1), dtype=torch.float32, device=device),
                                  shape=(b_, n), device=device)}, shape=(b_,), device=device)

            def flags(*shape: int) -> dict[str, Any]:
                return {k: Categorical(2, shape=shape, dtype=torch.bool, device=device)
                        for k in ("done", "terminated", "truncated")}

            self.full_done_spec = Composite(
                {**flags(b_, 1), group: Composite(flags(b_, n, 1), shape=(b_, n), device=device)},
                shape=(b_,), device=device)
            self._next_seed: int | None = None
            self._was_reset = False

        def _out(self, obs: NDArray[np.float32], rewards: NDArray[np.float64] | None,
                 term: NDArray[np.bool_], trunc: NDArray[np.bool_]) -> Any:
            b_, n = self.num_arenas, self.n_robots
            dev = self.device
            t = torch.from_numpy(term.reshape(b_, 1)).to(dev)
            tr = torch.from_numpy(trunc.reshape(b_, 1)).to(dev)
            dn = t | tr
            grp: dict[str, Any] = {"observation": torch.from_numpy(obs).to(dev),
                                   "done": dn[:, None].expand(b_, n, 1).clone(),
                                   "terminated": t[:, None].expand(b_, n, 1).clone(),
                                   "truncated": tr[:, None].expand(b_, n, 1).clone()}
            if rewards is not None:
                grp["reward"] = torch.from_numpy(rewards.astype(np.float32).reshape(b_, n, 1)).to(dev)
            out: dict[str, Any] = {self.group: TensorDict(grp, batch_size=(b_, n), device=dev),
                                   "done": dn, "terminated": t, "truncated": tr}
            if self.with_state:
                out["state"] = torch.from_numpy(arena_states(self.venv, obs)).to(dev)
            return TensorDict(out, batch_size=(b_,), device=dev)

        def _reset(self, tensordict: Any = None, **kwargs: Any) -> Any:
            b_ = self.num_arenas
            mask = None
            if tensordict is not None:
                r = tensordict.get("_reset", None)
                g = tensordict.get((self.group, "_reset"), None)
                if r is not None:
                    mask = r.reshape(b_, -1).any(-1).cpu().numpy()
                if g is not None:
                    gm = g.reshape(b_, -1).any(-1).cpu().numpy()
                    mask = gm if mask is None else mask | gm
            seed, self._next_seed = self._next_seed, None
            if mask is None or mask.all() or not self._was_reset:
                st = self.venv.reset_arrays(seed=seed)
                self._was_reset = True
            else:
                seeds = None if seed is None else [seed + b for b in range(b_)]
                st = self.venv.reset_arrays(seed=seeds, options={"reset_mask": mask})
            z = np.zeros(b_, dtype=np.bool_)
            return self._out(st.observations, None, z, z)

        def _step(self, tensordict: Any) -> Any:
            a = tensordict.get((self.group, "action")).detach().cpu().numpy()
            st = self.venv.step_arrays(a)
            return self._out(st.observations, st.rewards, st.terminated, st.truncated)

        def _set_seed(self, seed: int | None) -> None:
            if seed is not None and (isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0):
                raise ValueError(f"seed must be a non-negative int or None, got {seed!r}")
            self._next_seed = None if seed is None else int(seed)

        def close(self, *, raise_if_closed: bool = True) -> None:
            self.venv.close()
            super().close(raise_if_closed=raise_if_closed)

    _CLASSES["torchrl"] = SwarmRelayTorchRLEnv
    return SwarmRelayTorchRLEnv


def as_torchrl_env(venv: SwarmRelayVectorEnv, *, group: str = "thymio", state: bool = True,
                   device: Any = "cpu") -> Any:
    """The batched env as a TorchRL ``EnvBase`` with ``batch_size=[B]`` and the agent group ``group`` of shape
    ``[B, N]`` (observation, action, reward and done flags per robot; ``state=True`` adds each arena's global
    state). Works with TorchRL's collectors, ``rollout`` and multi-agent losses. Needs torch and torchrl (imported
    here)."""
    return _torchrl_class()(venv, group=group, state=state, device=device)

