"""odNEAT for the connectivity task, the paper's third arm (docs/task.md §4, docs/odneat_algorithm.md
decision table).

Every robot runs its own odNEAT learner (:class:`odneat.OdneatSwarm` holds them all in arrays, compiled calls for
the whole group). A robot's network sees the robot's **7 IR readings** (observation columns
``swarm_relay_env.observations.IR_NAMES``, in [0, 1]) and drives its **2 wheels**: an output o in [0, 1] becomes the
wheel fraction ``2 o - 1`` (ours; with ``reference_output_mapping=True``, the reference's ``0.8 o - 0.6`` m/s clamped
to +-0.2 m/s, divided by the robot's top speed). Genomes travel over the env's broadcast channel (``env.broadcast``,
range ``broadcast_range_m``, unlimited by default as in the reference): every 10 steps a robot sends its active
genome (a :class:`odneat.GenomeMessage`) with probability species score / sum of scores.

One step of robot i, with the flags of its own ``infos`` entry (what its radio told it after the last step):

1. **Energy of the last step** (docs/task.md §4), for the controller that chose the last action: on the
   longest home route and in optimal range -> ``energy := 1``; else collided during the last step ->
   ``energy := 0``; else ``energy -= 0.001``; clamped to [1e-5, 1000]. Then the learner's end of cycle
   (:mod:`odneat.learner`): received genomes, age, replacement when ``energy <= 1e-5`` and ``age >= 500``,
   fitness sample, maybe a broadcast.
2. **Act**: the active network steps once on the IR readings. If the robot is on the longest home route and in
   optimal range, its motors are forced to stand still (the network's output is overridden).

So the energy of the stand-still state and the override come from the same flags; a new controller starts at
energy 0.01; messages returned in step t are broadcast before the env step and processed in step t + 1.

Motor noise: the reference multiplied neural controllers' wheel speeds by ``1 + N(0, 0.05)``. Here that is the
env's ``motor_noise_sd`` (one knob for all robots, default 0); the odNEAT arm of our protocol keeps the default 0 so
that all three arms run the same env and are compared within one results variant (docs/odneat.md says how much
the noise matters).

``save_networks=DIR`` writes every robot's network at the start and at the end of the episode (the paper's two
network figures): ``robot_03_start.dot`` / ``.json`` / ``.png`` and ``robot_03_end.*``, plus ``networks.json``
(per robot and moment: genome id, hidden nodes, links, fitness, energy, file names). The JSON files are odNEAT
genome files (:func:`odneat.load_genome` reads them); the pictures come from :func:`odneat.viz.render` (Graphviz,
else matplotlib) and are skipped with one warning when neither is installed.
"""

from __future__ import annotations

import dataclasses
import difflib
import json
import math
import os
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numba
import numpy as np
from numpy.typing import NDArray

from odneat import (
    REFERENCE,
    DependencyNotInstalled,
    GenomeMessage,
    OdneatConfig,
    OdneatSwarm,
    outputs_to_wheel_speeds,
    render,
    save_genome,
    to_dot,
)
from odneat import kernels as _odneat_kernels
from odneat import network as _odneat_network
from odneat.network import REFERENCE_WHEEL_LIMIT_MPS
from odneat.numba_cache import depend_on as _depend_on
from odneat.swarm import quiet_cycle
from swarm_relay_env import FLAG_NAMES
from swarm_relay_env.channel import Inboxes
from swarm_relay_env.numba_cache import compile_on_fresh_stack
from swarm_relay_env.observations import IR_NAMES

from .base import CONTROLLER_SPAWN_KEY, Action, SwarmController

__all__ = [
    "COLLISION_ENERGY",
    "ENERGY_DECAY",
    "N_INPUTS",
    "N_OUTPUTS",
    "PRESETS",
    "STAND_STILL_ENERGY",
    "OdneatController",
]

#: Network inputs: the 7 IR readings (observation columns 0-6 in both observation modes).
N_INPUTS = len(IR_NAMES)
#: Network outputs: left and right wheel.
N_OUTPUTS = 2
#: Energy of a robot on the longest home route and in optimal range (docs/task.md §4).
STAND_STILL_ENERGY = 1.0
#: Energy after a collision (docs/task.md §4).
COLLISION_ENERGY = 0.0
#: Energy lost per step otherwise (docs/task.md §4).
ENERGY_DECAY = 0.001

@numba.njit(cache=True)
def _energy_rule(held, collided, energy, is_delta):  # pragma: no cover - compiled
    """docs/task.md §4 per robot: held (on the longest home route and in optimal range) -> set 1; else
    collided -> set 0; else add -0.001 (``is_delta``)."""
    for i in range(held.shape[0]):
        if held[i]:
            energy[i] = STAND_STILL_ENERGY
            is_delta[i] = False
        elif collided[i]:
            energy[i] = COLLISION_ENERGY
            is_delta[i] = False
        else:
            energy[i] = -ENERGY_DECAY
            is_delta[i] = True


@numba.njit(cache=True)
def _prepare(observations, flags, inputs, held, energy, is_delta):  # pragma: no cover - compiled
    """From ``env.step_arrays``' arrays: ``inputs`` (the IR columns as float64), ``held`` (flags rows 2 and 4:
    on the longest home route and in optimal range) and the energy rule of :func:`_energy_rule` (row 5:
    collided)."""
    for i in range(inputs.shape[0]):
        for k in range(inputs.shape[1]):
            inputs[i, k] = observations[i, k]
        held[i] = flags[2, i] and flags[4, i]
    _energy_rule(held, flags[5], energy, is_delta)


@numba.njit(cache=True)
def _wheel_fractions(out, gain, offset, clip, held, acts):  # pragma: no cover - compiled
    """``acts = float32(out * gain + offset)`` (clipped to [-1, 1] if ``clip``), rows of ``held`` robots 0 (the
    stand-still override); returns the number of held robots. The same arithmetic as numpy's, element by element."""
    n_held = 0
    for i in range(out.shape[0]):
        if held[i]:
            n_held += 1
            for k in range(out.shape[1]):
                acts[i, k] = 0.0
            continue
        for k in range(out.shape[1]):
            w = out[i, k] * gain + offset
            if clip:
                w = min(max(w, -1.0), 1.0)
            acts[i, k] = w
    return n_held


@numba.njit(cache=True)
def _quiet_act(observations, flags, inputs, held, energy, is_delta, gain, offset, clip, acts, e_lim, energies,
               age, cycle, tick_flags, act, pfit, pcnt, e_min, maturation_cycles, sample_every, broadcast_period,
               out, bact, order, bias, ptr, src, weight, n_eval, slope):  # pragma: no cover - compiled
    """A whole control step without received genomes in one call: :func:`_prepare`, the swarm's fused cycle end
    and networks' step (:func:`odneat.swarm.quiet_cycle`, arguments :meth:`odneat.OdneatSwarm.quiet_args`) and,
    when that flagged no robot, :func:`_wheel_fractions`. Returns (flagged, held robots); flagged != 0: no network
    stepped."""
    _prepare(observations, flags, inputs, held, energy, is_delta)
    flagged = quiet_cycle(energy, is_delta, e_lim, energies, age, cycle, tick_flags, act, pfit, pcnt, e_min,
                          maturation_cycles, sample_every, broadcast_period, inputs, out, bact, order, bias, ptr,
                          src, weight, n_eval, slope)
    if flagged != 0:
        return flagged, 0
    return 0, _wheel_fractions(out, gain, offset, clip, held, acts)


# the fused kernel compiles in odneat's kernels: its disk cache goes stale when those change
_depend_on((_quiet_act,), (_odneat_kernels, _odneat_network))

_CONFIG_FIELDS = tuple(f.name for f in dataclasses.fields(OdneatConfig))


#: Named configurations for ``config="NAME"`` (sweep files and the CLI cannot build an OdneatConfig).
PRESETS: dict[str, OdneatConfig] = {"default": OdneatConfig(), "reference": REFERENCE}


def _build_config(config: OdneatConfig | str | None, overrides: Mapping[str, Any]) -> OdneatConfig:
    if isinstance(config, str):
        if config not in PRESETS:
            raise ValueError(f"config={config!r} is unknown: allowed names are {', '.join(map(repr, PRESETS))}")
        config = PRESETS[config]
    if config is not None and not isinstance(config, OdneatConfig):
        raise TypeError(f"config must be an odneat.OdneatConfig, a preset name or None, got {type(config).__name__}")
    if "backend" in overrides:
        raise TypeError("OdneatController got backend=: the option was removed, odNEAT has one implementation "
                        "(odneat.OdneatSwarm, the compiled kernels); drop it")
    unknown = sorted(set(overrides) - set(_CONFIG_FIELDS))
    if unknown:
        hints = []
        for u in unknown:
            close = difflib.get_close_matches(u, _CONFIG_FIELDS, n=2)
            hints.append(repr(u) + (f" (did you mean {' or '.join(map(repr, close))}?)" if close else ""))
        raise TypeError(
            f"OdneatController got unknown option(s) {', '.join(hints)}: allowed are config, save_networks, "
            f"render_networks and the OdneatConfig fields {', '.join(_CONFIG_FIELDS)}"
        )
    base = config if config is not None else OdneatConfig()
    return dataclasses.replace(base, **overrides) if overrides else base


class OdneatController(SwarmController):
    """odNEAT on every robot, genomes exchanged over the env channel (see the module docstring).

    Args:
        config: the odNEAT parameters (default :class:`odneat.OdneatConfig`, the project's decision table), or a
            name in :data:`PRESETS` ("reference": :data:`odneat.REFERENCE`, the reference code's quirks).
        save_networks: a directory; every robot's network is written there at the start and end of each episode.
        render_networks: with ``save_networks``, also draw PNG pictures (default True).
        **overrides: :class:`odneat.OdneatConfig` fields replacing those of ``config`` (e.g. ``p_crossover=0.25``).
    """

    name = "odneat"
    uses_channel = True

    def __init__(
        self,
        config: OdneatConfig | str | None = None,
        save_networks: str | os.PathLike[str] | None = None,
        *,
        render_networks: bool = True,
        **overrides: Any,
    ) -> None:
        self.config = _build_config(config, overrides)
        if save_networks is not None and not isinstance(save_networks, (str, os.PathLike)):
            raise TypeError(f"save_networks must be a directory path or None, got {type(save_networks).__name__}")
        self.save_networks = None if save_networks is None else Path(save_networks)
        if self.save_networks is not None and self.save_networks.exists() and not self.save_networks.is_dir():
            raise ValueError(f"save_networks={str(self.save_networks)!r} is a file: give a directory (it is created "
                             "if missing)")
        if not isinstance(render_networks, bool):
            raise TypeError(f"render_networks must be True or False, got {render_networks!r}")
        self.render_networks = render_networks
        self.swarm: OdneatSwarm | None = None
        self._agents: list[str] = []
        self._outbox: dict[str, GenomeMessage] = {}
        self._started = False
        self._gain = 1.0
        self._offset = -1.0
        self._speed_scale = 1.0
        self._clip = False
        self._hold_steps = 0
        self._foreign = 0
        self._saved: dict[str, list[dict[str, Any]]] = {}
        self._warned_render = False

    # ------------------------------------------------------------------ protocol
    def reset(self, agents: Sequence[str], seed: int | None, env_config: Any = None) -> None:
        """Fresh learners for ``agents`` (robot ids 0 .. N-1 in this order), seeded from the episode ``seed``."""
        agents = list(agents)
        if not agents:
            raise ValueError("OdneatController.reset needs at least one agent")
        # The same streams as baselines.base.robot_seed_sequences(seed, N): independent of the env's own.
        root = np.random.SeedSequence(seed, spawn_key=(CONTROLLER_SPAWN_KEY,))
        self.swarm = OdneatSwarm(len(agents), N_INPUTS, N_OUTPUTS, self.config, root)
        self._agents = agents
        n = len(agents)
        self._buffers = (np.empty((n, N_INPUTS), dtype=np.float64), np.empty(n, dtype=np.bool_),
                         np.empty(n, dtype=np.float64), np.empty(n, dtype=np.bool_))
        #: a cycle without received genomes is fused with the networks' step and the wheels (_quiet_act)
        self._quiet = not self.config.reference_output_mapping
        self._out = np.empty((n, N_OUTPUTS), dtype=np.float64)
        self._outbox = {}
        self._started = False
        self._hold_steps = 0
        self._foreign = 0
        self._saved = {}
        vmax = getattr(env_config, "max_wheel_speed_mps", None)
        vmax = float(vmax) if vmax is not None else self.config.max_wheel_speed_mps
        if not (math.isfinite(vmax) and vmax > 0.0):
            raise ValueError(f"env_config.max_wheel_speed_mps must be a positive number, got {vmax!r}")
        # ours: wheel fraction = (2 o - 1) * v_net / v_robot, exactly 2 o - 1 when both are 0.2 m/s
        ratio = self.config.max_wheel_speed_mps / vmax
        self._gain, self._offset = 2.0 * ratio, -ratio
        self._speed_scale = 1.0 / vmax
        # outputs lie in [0, 1]: the fractions can leave [-1, 1] only when the network's top speed exceeds the robot's
        top = REFERENCE_WHEEL_LIMIT_MPS if self.config.reference_output_mapping else self.config.max_wheel_speed_mps
        self._clip = top > vmax
        if self.save_networks is not None:
            self._write_networks("start")

    def act(self, observations: Mapping[str, NDArray[np.float32]], infos: Mapping[str, dict]) -> dict[str, Action]:
        if self.swarm is None:  # used as a bare policy without reset(): start a fresh, unseeded episode
            self.reset(list(observations), None)
        agents = self._agents
        n = len(agents)
        if len(observations) != n:
            self._check_agents(observations)
        flags = np.zeros((3, n), dtype=np.bool_)  # on the longest home route, in optimal range, collided
        rows: list[NDArray[np.float32]] = []
        boxes: list[list[tuple[int, Any]]] | None = None
        try:
            for i, a in enumerate(agents):
                info = infos[a]
                rows.append(observations[a])
                flags[0, i] = info["on_longest_home_route"]
                flags[1, i] = info["in_optimal_range"]
                flags[2, i] = info["collided"]
                inbox = info["inbox"]
                if inbox:
                    if boxes is None:
                        boxes = [[] for _ in range(n)]
                    boxes[i] = inbox
        except KeyError:
            self._check_agents(observations)
            raise
        held = flags[0] & flags[1]
        energy = np.empty(n, dtype=np.float64)
        is_delta = np.empty(n, dtype=np.bool_)
        _energy_rule(held, flags[2], energy, is_delta)
        acts = self._cycle(np.array(rows, dtype=np.float64)[:, :N_INPUTS], held, energy, is_delta, boxes)
        return dict(zip(agents, acts))

    #: :meth:`act_arrays` is :meth:`act` on the arrays of ``env.step_arrays`` (the same results, bit for bit)
    supports_arrays = True

    def act_arrays(
        self, observations: NDArray[np.float32], flags: NDArray[np.bool_], inboxes: list[list[tuple[int, Any]]] | None
    ) -> NDArray[np.float32]:
        """:meth:`act` for the arrays of ``env.step_arrays`` (row i: robot i); returns ``(N, 2)`` float32."""
        if self.swarm is None:
            raise RuntimeError("OdneatController.act_arrays needs reset(agents, seed, env_config) first")
        n = len(self._agents)
        # the compiled step reads columns 0..6 of every row and rows 2, 4, 5 of flags without bounds checks:
        # everything it indexes is checked here
        if not isinstance(observations, np.ndarray) or not isinstance(flags, np.ndarray):
            raise TypeError(
                "act_arrays needs numpy arrays (the arrays of env.step_arrays), got "
                f"{type(observations).__name__} and {type(flags).__name__}"
            )
        if observations.ndim != 2 or observations.shape[0] != n or flags.shape != (len(FLAG_NAMES), n):
            raise ValueError(
                f"act_arrays needs observations of shape ({n}, obs_dim) and flags of shape ({len(FLAG_NAMES)}, {n}) "
                f"(the arrays of env.step_arrays), got {observations.shape} and {flags.shape}"
            )
        if observations.shape[1] < N_INPUTS:
            raise ValueError(
                f"act_arrays needs observations with at least {N_INPUTS} columns (the IR readings {', '.join(IR_NAMES)} "
                f"first), got shape {observations.shape}"
            )
        if observations.dtype != np.float32:
            raise TypeError(f"act_arrays: observations must be float32 (as env.step_arrays gives), got {observations.dtype}")
        if flags.dtype != np.bool_:
            raise TypeError(f"act_arrays: flags must be bool (as env.step_arrays gives), got {flags.dtype}")
        if inboxes is not None and len(inboxes) != n:
            raise ValueError(f"inboxes must have one entry per robot ({n}), got {len(inboxes)}")
        inputs, held, energy, is_delta = self._buffers
        swarm = self.swarm
        if inboxes is None and self._started and self._quiet:
            # no genome arrived: the whole step in one compiled call (the swarm's quiet cycle, fused)
            acts = np.empty((n, N_OUTPUTS), dtype=np.float32)
            a = swarm.quiet_args()
            flagged, n_held = _quiet_act(observations, flags, inputs, held, energy, is_delta, self._gain,
                                         self._offset, self._clip, acts, *a[:12], self._out, *a[12:])
            if flagged == 0:
                self._outbox = {}
                self._hold_steps += n_held
                return acts
            if flagged < 0:  # a NaN energy (cannot come from the energy rule): the swarm words the error
                swarm.update_energies(energy, is_delta=is_delta)
            swarm.quiet_flagged(flagged)
            self._outbox = self._sent_dict(swarm.finish_flagged())
            return self._actions(swarm.act_all(inputs), held)
        _prepare(observations, flags, inputs, held, energy, is_delta)  # FLAG_NAMES rows 2, 4, 5
        return self._cycle(inputs, held, energy, is_delta, inboxes)

    def _cycle(
        self, inputs: NDArray[np.float64], held: NDArray[np.bool_], energy: NDArray[np.float64],
        is_delta: NDArray[np.bool_], inboxes: list[list[tuple[int, Any]]] | None,
    ) -> NDArray[np.float32]:
        """One control step of every robot (the module docstring's 1 and 2); ``held``: on the longest home route
        and in optimal range; ``energy`` / ``is_delta``: the energy rule's values; returns the wheel fractions
        ``(N, 2)``."""
        swarm = self.swarm
        assert swarm is not None
        boxes: list[list[GenomeMessage]] | None = None
        packed: tuple[list[GenomeMessage], NDArray[np.bool_]] | None = None
        if inboxes is not None:
            # another protocol's packets on the shared channel are not ours to read (counted)
            received = getattr(inboxes, "received", None)
            if isinstance(received, np.ndarray):  # the env's Inboxes: every message once, and who got it
                msgs = inboxes.messages  # type: ignore[union-attr]
                keep = [k for k, (_s, p) in enumerate(msgs) if type(p) is GenomeMessage]
                if len(keep) < len(msgs):
                    self._foreign += int(np.delete(received, keep, axis=0).sum())
                    received = received[keep]
                packed = ([msgs[k][1] for k in keep], received)
            else:
                boxes = [[p for _s, p in inbox if type(p) is GenomeMessage] for inbox in inboxes]
                self._foreign += sum(map(len, inboxes)) - sum(map(len, boxes))
        # 1. finish the last cycle: its energy, received genomes, replacement, broadcast
        outbox: dict[str, GenomeMessage] = {}
        if self._started:
            if packed is not None:
                sent = swarm.end_step_packed(energy, *packed, is_delta=is_delta)
            else:
                sent = swarm.end_step_all(energy, boxes, is_delta=is_delta)
            outbox = self._sent_dict(sent)
        self._outbox = outbox
        self._started = True
        # 2. act: every network steps once on its IR readings; the stand-still rule overrides the motors
        return self._actions(swarm.act_all(inputs), held)

    #: the longest made-up episode :meth:`compile_kernels` runs (a ``maturation_cycles`` beyond it leaves the
    #: replacement kernels to the real episodes)
    COMPILE_STEPS_MAX = 3000

    def compile_kernels(self) -> bool:
        """Every compiled kernel of odNEAT's that a real episode runs, compiled (or loaded from the disk cache)
        without an env: 8 robots driven through :meth:`act_arrays` for ``maturation_cycles`` + 300 steps (at most
        :data:`COMPILE_STEPS_MAX`) on made-up IR readings and flags (half the robots collided, a fifth held,
        drawn each step), every broadcast genome delivered to most of the others (as ``env.step_arrays``' inboxes,
        and every other time as plain lists), so that broadcasts, receipt, tabu, speciation and replacement
        (selection, crossover, mutation) all run (:meth:`summary` counts them). Calls no kernel of the env's.
        The controller must be :meth:`reset` before real use."""
        n = 8
        rng = np.random.default_rng(0)
        agents = [f"robot_{i}" for i in range(n)]
        self.reset(agents, 0, None)
        obs = np.zeros((n, N_INPUTS + 3), dtype=np.float32)
        flags = np.zeros((len(FLAG_NAMES), n), dtype=np.bool_)
        held_rows = (FLAG_NAMES.index("on_longest_home_route"), FLAG_NAMES.index("in_optimal_range"))
        collided = FLAG_NAMES.index("collided")
        inboxes: Any = None
        packed = True
        for _ in range(min(self.COMPILE_STEPS_MAX, int(self.config.maturation_cycles) + 300)):
            obs[:, :N_INPUTS] = rng.random((n, N_INPUTS), dtype=np.float32)
            held = rng.random(n) < 0.2
            flags[held_rows[0]] = held
            flags[held_rows[1]] = held
            flags[collided] = ~held & (rng.random(n) < 0.5)
            self.act_arrays(obs, flags, inboxes)
            sent = [(agents.index(a), msg) for a, msg in self.outgoing().items()]
            inboxes = None
            if sent:
                received = rng.random((len(sent), n)) < 0.7
                received[np.arange(len(sent)), [s for s, _ in sent]] = False
                box = Inboxes(sent, received)
                inboxes = box if packed else [list(b) for b in box]
                packed = not packed
        return True

    def _sent_dict(self, sent: list[GenomeMessage | None]) -> dict[str, GenomeMessage]:
        agents = self._agents
        return {agents[i]: msg for i, msg in enumerate(sent) if msg is not None}

    def _actions(self, out: NDArray[np.float64], held: NDArray[np.bool_]) -> NDArray[np.float32]:
        """The wheel fractions ``(N, 2)`` from the networks' outputs; held robots stand still."""
        acts = np.empty(out.shape, dtype=np.float32)
        if self.config.reference_output_mapping:
            wheels = outputs_to_wheel_speeds(out, self.config) * self._speed_scale
            self._hold_steps += _wheel_fractions(wheels, 1.0, 0.0, self._clip, held, acts)
        else:
            self._hold_steps += _wheel_fractions(out, self._gain, self._offset, self._clip, held, acts)
        return acts

    def _check_agents(self, observations: Mapping[str, Any]) -> None:
        agents = self._agents
        missing = [a for a in agents if a not in observations]
        extra = [a for a in observations if a not in agents]
        if missing or extra:
            raise KeyError(
                f"OdneatController needs an observation (and an infos entry) for exactly the agents given to "
                f"reset(): missing {missing[:5]}, unknown {extra[:5]}"
            )

    def outgoing(self) -> dict[str, GenomeMessage]:
        """The genomes broadcast this step: ``{agent: GenomeMessage}``."""
        return dict(self._outbox)

    def on_episode_end(self) -> None:
        """Write the final networks (with ``save_networks``)."""
        if self.save_networks is not None and self.swarm is not None:
            self._write_networks("end")

    def summary(self) -> dict[str, Any]:
        """Totals over robots (controllers generated, genomes received / accepted, ...) and the final networks."""
        if self.swarm is None:
            return {}
        stats = self.swarm.stats()
        hidden = [int(s["hidden_nodes"]) for s in stats]
        links = [int(s["links"]) for s in stats]

        def total(key: str) -> int:
            return int(sum(int(s[key]) for s in stats))

        out: dict[str, Any] = {
            "controllers_generated": total("controllers_generated"),
            "replacements": total("replacements"),
            "broadcasts": total("broadcasts"),
            "genomes_received": total("genomes_received"),
            "genomes_accepted": total("genomes_accepted"),
            "genomes_known": total("genomes_known"),
            "genomes_rejected_tabu": total("genomes_rejected_tabu"),
            "genomes_dropped_duplicate": total("genomes_dropped_duplicate"),
            "hidden_nodes_end": int(sum(hidden)),
            "hidden_nodes_max_end": int(max(hidden)),
            "robots_with_hidden_nodes_end": int(sum(h > 0 for h in hidden)),
            "links_end": int(sum(links)),
            "links_mean_end": round(float(np.mean(links)), 3),
            "hidden_nodes_per_robot_end": hidden,
            "links_per_robot_end": links,
            "mean_energy_end": round(float(np.mean([s["energy"] for s in stats])), 6),
            "stand_still_robot_steps": int(self._hold_steps),
        }
        if self._foreign:
            out["foreign_messages_ignored"] = int(self._foreign)
        if self.save_networks is not None:
            out["networks_dir"] = str(self.save_networks)
        return out

    # ------------------------------------------------------------------ network files
    def _write_networks(self, moment: str) -> None:
        swarm = self.swarm
        assert swarm is not None and self.save_networks is not None
        d = self.save_networks
        d.mkdir(parents=True, exist_ok=True)
        width = max(2, len(str(len(self._agents) - 1)))
        rows = []
        fitness, energy, stats = swarm.fitnesses, swarm.energies, swarm.stats()
        for i in range(len(self._agents)):
            g = swarm.active_genome(i)
            stem = f"robot_{i:0{width}d}_{moment}"
            title = f"robot {i} ({self._agents[i]}), {moment}: genome {g.genome_id}"
            (d / f"{stem}.dot").write_text(to_dot(g, title=title), encoding="utf-8")
            save_genome(g, d / f"{stem}.json")
            files = [f"{stem}.dot", f"{stem}.json"]
            if self.render_networks and not self._warned_render:
                try:
                    render(g, d / f"{stem}.png", title=title)
                    files.append(f"{stem}.png")
                except DependencyNotInstalled as exc:
                    self._warned_render = True
                    warnings.warn(f"network pictures skipped: {exc}", stacklevel=3)
            rows.append({
                "robot": i, "agent": self._agents[i], "genome_id": g.genome_id, "hidden_nodes": g.n_hidden,
                "links": g.n_enabled_links, "fitness": float(fitness[i]), "energy": float(energy[i]),
                "controllers_generated": int(stats[i]["controllers_generated"]), "files": files,
            })
        self._saved[moment] = rows
        (d / "networks.json").write_text(json.dumps(self._saved, indent=1) + "\n", encoding="utf-8")


compile_on_fresh_stack(globals())
