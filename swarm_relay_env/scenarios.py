"""Named scenarios: a scenario is a set of :class:`~swarm_relay_env.config.RelayConfig` overrides with a name and
a description (docs/scenarios.md has the picture and the results of every built-in controller for each).

>>> from swarm_relay_env import swarm_relay_v0
>>> env = swarm_relay_v0.parallel_env(scenario="paper-2x5")            # the paper's 2 x 5 m arena, 20 robots
>>> env = swarm_relay_v0.parallel_env(scenario="maintenance-4x4", n_robots=15)   # overrides go on top

``swarm-relay scenarios`` lists them (one line each: the name, then what it is); ``swarm-relay run --scenario NAME``
and ``swarm-relay sweep --scenario NAME`` run them. A scenario's overrides are applied first, then ``arena``,
``n_robots`` and field overrides given by the caller (so ``n_robots=10`` on top of a scenario is allowed).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

from .config import RelayConfig, make_config
from .maps import load_map

__all__ = ["SCENARIOS", "Scenario", "get_scenario", "scenario_config", "scenario_names"]


@dataclass(frozen=True)
class Scenario:
    """One named scenario."""

    name: str
    """Its name (lower case, words joined by '-')."""
    summary: str
    """One line: what it is (``swarm-relay scenarios`` prints it after the name)."""
    overrides: Mapping[str, Any] = field(default_factory=dict)
    """RelayConfig fields it sets (everything else stays at the default)."""
    description: str = ""
    """A paragraph for docs/scenarios.md: what it tests and why."""

    def config(self, **overrides: Any) -> RelayConfig:
        """Its RelayConfig, with ``overrides`` (``arena``, ``n_robots`` or any field) on top."""
        return make_config(make_config(**dict(self.overrides)), **overrides)


def _paper(arena: str) -> dict[str, Any]:
    w, h = {"2x5": (2.0, 5.0), "4x4": (4.0, 4.0)}[arena]
    return {"arena_width_m": w, "arena_height_m": h, "n_robots": 20}


_BUILT_IN = (
    Scenario(
        "paper-2x5", "the paper's 2 x 5 m arena, 20 robots, success = the first connected step",
        _paper("2x5"),
        "The seed paper's first arena (docs/task.md §1): Home and Sink at opposite corners 5.39 m apart, at least "
        "5 relays needed; the episode ends at the first step the radio graph connects them."),
    Scenario(
        "paper-4x4", "the paper's 4 x 4 m arena, 20 robots, success = the first connected step",
        _paper("4x4"),
        "The seed paper's second arena (the env's default): Home and Sink 5.66 m apart, at least 5 relays."),
    Scenario(
        "maintenance-4x4", "the 4 x 4 m arena for 3,000 steps: first connection, then keeping the chain "
        "(maintenance metrics)",
        {**_paper("4x4"), "terminate_on_connection": False, "max_cycles": 3000, "track_maintenance": True},
        "The paper's 4x4 task without the early end: the episode runs its full 3,000 steps (300 s) and reports, "
        "besides the time to the first connection, how well the chain is kept afterwards (fraction of steps "
        "connected, disconnections and their length, relays in use against the minimum, algebraic connectivity "
        "and cut vertices of the chain; swarm_relay_env.maintenance)."),
    Scenario(
        "failures-4x4", "maintenance-4x4 where 30 % of the robots (6 of 20) fail 100 steps after the first "
        "connection",
        {**_paper("4x4"), "terminate_on_connection": False, "max_cycles": 3000, "track_maintenance": True,
         "fault_kind": "robot", "fault_count": 6, "fault_after_connection_steps": 100},
        "Robot failures (swarm_relay_env.faults): 10 s after the chain first connects, 6 robots drawn at random "
        "stop and fall silent at once. Does the swarm repair the chain, and how fast (repair time, connected "
        "fraction)?"),
    Scenario(
        "chain-failures-4x4", "maintenance-4x4 where a chain robot fails every 200 steps after the first "
        "connection (6 in all)",
        {**_paper("4x4"), "terminate_on_connection": False, "max_cycles": 3000, "track_maintenance": True,
         "fault_kind": "robot", "fault_count": 6, "fault_after_connection_steps": 100, "fault_interval_steps": 200,
         "fault_targets": "chain"},
        "Targeted failures: from 10 s after the first connection, every 20 s one robot on a shortest Home-Sink "
        "path stops and falls silent, so each failure breaks the chain unless the swarm keeps spare links."),
    Scenario(
        "lossy-radio-4x4", "maintenance-4x4 with a log-distance radio: fading links (4 dB shadowing), 20 % of "
        "route and broadcast messages lost",
        {**_paper("4x4"), "terminate_on_connection": False, "max_cycles": 3000, "track_maintenance": True,
         "radio_model": "log-distance", "radio_shadowing_sd_db": 4.0, "radio_shadowing_corr": 0.95,
         "route_loss": 0.2, "broadcast_loss": 0.2},
        "A realistic radio (swarm_relay_env.radio): log-distance path loss (exponent 2.5) with log-normal "
        "shadowing of 4 dB per link, correlated over about 20 steps (rho = 0.95), against a threshold whose median "
        "range is the paper's 1 m; links near the range fade in and out, and a fifth of the route and broadcast "
        "messages are lost. Long links sometimes appear (a first connection can come early) and a chain at the disc "
        "model's limits keeps breaking as its links fade: how much of the time is it connected?"),
    Scenario(
        "moving-sink-4x4", "maintenance-4x4 where the Sink moves along the top wall to (-1, 2) and back at "
        "0.02 m/s",
        {**_paper("4x4"), "terminate_on_connection": False, "max_cycles": 3000, "track_maintenance": True,
         "sink_motion": "path", "sink_path": ((2.0, 2.0), (-1.0, 2.0)), "sink_path_mode": "ping-pong",
         "sink_speed_mps": 0.02},
        "A moving target (swarm_relay_env.sink): the Sink starts at its corner and goes along the top wall to "
        "(-1, 2) and back (ping-pong, 6 m in the 300 s episode). The chain must follow it: relays near the Sink "
        "lose it and must move on. The metrics take the "
        "Sink where it is (its link to Home; k* in relays_over_min_mean); the bounds below and the reward's "
        "normalisation refer to its starting corner."),
    Scenario(
        "corridor-1x10", "a 1 x 10 m corridor, 15 robots: Home and Sink 10.05 m apart, at least 10 relays",
        {**load_map("corridor-1x10"), "n_robots": 15, "max_cycles": 3000},
        "A long thin arena (map corridor-1x10): the robots start at one end and must string out along the "
        "whole corridor; the chain needs 10 of the 15 robots, in a line, with nowhere to spread sideways."),
    Scenario(
        "l-corridor", "an L-shaped corridor 1 m wide in the 4 x 4 m arena, walls block the radio, 20 robots",
        {**load_map("l-corridor"), "n_robots": 20, "max_cycles": 3000, "radio_blocked_by_walls": True},
        "The direct line from Home to Sink is walled off (map l-corridor, radio_blocked_by_walls): the chain "
        "must follow the corridor along the bottom and up the right side, about 7 m, and turn its corner."),
    Scenario(
        "room-door", "two rooms joined by a 0.8 m door, walls block the radio, 20 robots",
        {**load_map("room-door"), "n_robots": 20, "max_cycles": 3000, "radio_blocked_by_walls": True},
        "Home's room and Sink's room are separated by a wall with one door in the middle (map room-door, "
        "radio_blocked_by_walls): the chain has to pass through the door, a bottleneck for robots and radio."),
    Scenario(
        "maze", "a small serpentine maze (four 1 m corridors) in the 4 x 4 m arena, walls block the radio, "
        "20 robots",
        {**load_map("maze"), "n_robots": 20, "max_cycles": 3000, "radio_blocked_by_walls": True},
        "Three inner walls make a serpentine of four corridors (map maze, radio_blocked_by_walls): the path from "
        "Home to Sink is about 11 m with three hairpin turns, and every turn costs relays in line of sight."),
)

#: The built-in scenarios by name (read-only).
SCENARIOS: Mapping[str, Scenario] = MappingProxyType({s.name: s for s in _BUILT_IN})


def scenario_names() -> list[str]:
    """The scenario names, in registry order."""
    return list(SCENARIOS)


def get_scenario(name: str) -> Scenario:
    """The scenario called ``name``; an unknown name raises ``ValueError`` listing the known ones."""
    if not isinstance(name, str):
        raise TypeError(f"scenario must be a scenario name (str), got {type(name).__name__} {name!r}")
    try:
        return SCENARIOS[name]
    except KeyError:
        import difflib

        close = difflib.get_close_matches(name, list(SCENARIOS), n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise ValueError(f"scenario={name!r} is unknown{hint}: allowed values are "
                         f"{', '.join(repr(s) for s in SCENARIOS)} (swarm-relay scenarios lists them)") from None


def scenario_config(name: str, *, config: RelayConfig | None = None, **overrides: Any) -> RelayConfig:
    """The RelayConfig of scenario ``name`` with ``overrides`` (``arena``, ``n_robots``, fields) on top.

    ``config`` must be None: a scenario and a full config are two answers to the same question (a ``ValueError``
    says so)."""
    sc = get_scenario(name)
    if config is not None:
        raise ValueError(f"give either scenario={name!r} or config=..., not both (a scenario is a config: add "
                         "field overrides by name instead)")
    return sc.config(**overrides)
