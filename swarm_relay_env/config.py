"""Scenario configuration: one frozen, keyword-only dataclass and the paper's presets.

Every number here comes from ``docs/task.md`` (the seed paper and its reference code) unless the field's
comment says **ours**. Build variants with :func:`dataclasses.replace` or :func:`make_config`; a misspelt
field or an invalid value raises at once with a message that names the field and what is allowed.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = [
    "ARENAS",
    "PAPER_ROBOT_COUNTS",
    "IR_MOUNT_DEG",
    "IR_DIRECTION_DEG",
    "RelayConfig",
    "make_config",
    "paper_preset",
]

#: Arena presets of the paper: name -> (width_m, height_m).
ARENAS: dict[str, tuple[float, float]] = {"2x5": (2.0, 5.0), "4x4": (4.0, 4.0)}
#: Group sizes of the paper's protocol.
PAPER_ROBOT_COUNTS: tuple[int, ...] = (10, 15, 20)

#: IR sensor mount angles on the rim, robot frame, degrees (0 = forward, CCW positive). docs/task.md §2.
IR_MOUNT_DEG: tuple[float, ...] = (37.0, 17.0, 0.0, -17.0, -37.0, 159.0, 201.0)
#: IR sensor look directions, robot frame, degrees; both rear sensors look straight back. docs/task.md §2.
IR_DIRECTION_DEG: tuple[float, ...] = (37.0, 17.0, 0.0, -17.0, -37.0, 180.0, 180.0)

_ROUTING_MODES = ("propagate", "sequential", "exact")
_OBS_MODES = ("ir", "ir+comm")
_WALL_MODES = ("slide", "reference", "reference-overlap")
_PHYSICS = ("pymunk", "kinematic")
_FAULT_KINDS = ("none", "robot", "radio", "wheel")
_RADIO_MODELS = ("disc", "log-distance")
_SINK_MOTIONS = ("fixed", "path", "random-waypoint")
#: the log-distance model's fields and their defaults (they need radio_model='log-distance' when changed)
_RADIO_DEFAULTS = {"radio_p0_dbm": -40.0, "radio_path_loss_exponent": 2.5, "radio_reference_distance_m": 1.0,
                   "radio_threshold_dbm": None, "radio_shadowing_sd_db": 4.0, "radio_shadowing_corr": 0.95}


@dataclass(frozen=True, kw_only=True)
class RelayConfig:
    """Everything that defines a swarm-relay scenario. Units are in the names."""

    # --- world (docs/task.md §1) ----------------------------------------------------------------------------
    arena_width_m: float = 4.0
    """Width W of the free area [-W/2, W/2]."""
    arena_height_m: float = 4.0
    """Height H of the free area [-H/2, H/2]."""
    n_robots: int = 20
    """Number of Thymio robots (agents ``thymio_0 .. thymio_{N-1}``)."""
    max_cycles: int = 10_000
    """Episode length in control steps; the episode is truncated after this many steps."""
    dt_s: float = 0.1
    """Control step."""
    physics: str = "pymunk"
    """'pymunk' (default, as the user asked): rigid bodies with motor forces and contacts solved by pymunk 7.
    'kinematic': the reference's kind of home-made kinematics, compiled (each robot moves along its wheels' arc,
    overlapping robots are pushed apart by half the overlap each, walls as ``wall_contact`` says); several times
    cheaper, no momentum, no substeps."""
    physics_substeps: int = 4
    """pymunk steps per control step (ours; the motor forces are re-applied at every substep). Unused by
    ``physics='kinematic'``."""
    wall_contact: str = "slide"
    """'slide' (ours, default): pymunk contact, a robot pushing a wall slides along it. 'reference': a robot that
    ends a step in wall contact (within 1 mm of a wall) has that step's translation undone (rotation kept), as the
    reference's kinematics. 'reference-overlap' (``physics='kinematic'`` only): the translation is undone only when
    the robot would overlap the wall; a robot resting against a wall can still drive along it (the ``paper``
    fidelity profile: closest to the reference as measured, docs/experiments.md)."""
    robot_radius_m: float = 0.08
    """Thymio II body, a disc."""
    wheel_axle_m: float = 0.10
    """Distance between the wheels (omega = (vr - vl) / axle)."""
    max_wheel_speed_mps: float = 0.2
    """Top speed of each wheel; an action of +-1 maps to +-this."""
    motor_noise_sd: float = 0.0
    """Multiplicative Gaussian noise on each wheel speed (ours: one knob for all controllers; reference: 0.05 on
    neural controllers only)."""
    actuation_delay_steps: int = 0
    """Control steps between a command and the wheels (0: a step's action moves the robot in that step). With k,
    the action of step t drives the wheels in step t + k and the wheels stand still for the first k steps. The
    reference's Thymio acts one step late for network-driven robots (odNEAT); a real Thymio's motor command also
    lands about one control cycle late. The delayed commands are part of the env's state (copies, pickles)."""
    placement_offset_m: float = 0.6
    """Initial placement square starts this far from the Home corner on both axes."""
    placement_span_m: float = 0.6364
    """Side of the initial placement square."""

    # --- IR proximity sensors (docs/task.md §2) -------------------------------------------------------------
    ir_range_m: float = 0.18
    """Sensing range, measured from the sensor's mount point on the rim."""
    ir_rays_per_sensor: int = 7
    """Rays sampling each sensor's cone."""
    ir_ray_spacing_deg: float = 15.0
    """Angle between neighbouring rays (7 rays x 15 degrees = a 90-degree cone)."""
    ir_top_k: int = 4
    """A reading is the mean of the ``ir_top_k`` largest ray values."""
    ir_detects_robots: bool = False
    """The paper's configuration senses walls only; set True to make robots visible to IR (ours)."""
    ir_noise_sd: float = 0.0
    """Multiplicative Gaussian noise on each reading (reference: 0.05 available, off in the paper)."""

    # --- communication and routes (docs/task.md §3) ---------------------------------------------------------
    comm_range_m: float = 1.0
    """Radio range, centre to centre (robot to corner point for Home and Sink)."""
    optimal_range_m: float = 0.7
    """A robot is in optimal range when no neighbour on the longest home route is this close or closer."""
    routing: str = "propagate"
    """'propagate' (ours, default): a robot learns its routes from its neighbours' previous-step routes, one hop
    per step, as a radio network would. 'sequential' (the reference): the same rule applied in place in robot id
    order within a step. 'exact': shortest-hop routes by BFS on the current graph every step."""
    broadcast_range_m: float | None = None
    """Range of the message channel (``env.broadcast``); None = unlimited (the reference's odNEAT setting)."""
    broadcast_loss: float = 0.0
    """Probability that one delivery of a broadcast message is lost (drawn from the env's seeded RNG)."""

    # --- observations, reward, episode end ---------------------------------------------------------------------
    observation_mode: str = "ir+comm"
    """'ir': the 7 IR readings (what odNEAT sees). 'ir+comm': IR plus the robot's radio knowledge."""
    reward_success: float = 10.0
    """Team bonus paid on the step the communication graph first connects Home and Sink."""
    reward_shaping: float = 1.0
    """Weight of the potential-based shaping term (progress of Home's component toward Sink, in [0, 1])."""
    reward_shaping_gamma: float = 1.0
    """Discount used in the shaping term gamma * phi(s') - phi(s)."""
    reward_collision: float = 0.01
    """Penalty paid by each robot for each step it ends in contact with a wall or another robot."""
    reward_time: float = 0.0
    """Penalty paid by every robot every step (0 by default; success bonus and discounting already favour speed)."""
    terminate_on_connection: bool = True
    """All agents terminate at the first fully connected step. False: the episode runs ``max_cycles`` steps (the
    maintenance task: connect, then keep the chain; see ``track_maintenance``)."""

    # --- maintenance metrics (ours; docs/scenarios.md) ----------------------------------------------------------
    track_maintenance: bool = False
    """Keep the maintenance metrics of each episode (``env.maintenance``; swarm_relay_env.maintenance): fraction
    of steps connected after the first connection, disconnections and their length, repair times after faults,
    relays in use against ``min_relays``, algebraic connectivity and cut vertices of the chain. Off by default
    (it costs Python work every step)."""
    maintenance_sample_steps: int = 10
    """With ``track_maintenance``: the chain's algebraic connectivity, cut vertices and relays in use are sampled
    at every step whose number is a multiple of this (the connection bookkeeping runs every step)."""

    # --- faults (ours; swarm_relay_env.faults) ---------------------------------------------------------------------
    fault_kind: str = "none"
    """'none' (default), 'robot' (the robot stops and its radio goes silent), 'radio' (only the radio goes silent)
    or 'wheel' (one wheel, drawn, is stuck at 0). When and which: the other ``fault_*`` fields."""
    fault_count: int = 0
    """Robots that fail, on the schedule of ``fault_at_step`` or ``fault_after_connection_steps``."""
    fault_at_step: int | None = None
    """The k-th of ``fault_count`` failures happens at step ``fault_at_step + k * fault_interval_steps``."""
    fault_after_connection_steps: int | None = None
    """The k-th failure happens at step ``first connection + this + k * fault_interval_steps`` (never, in an
    episode that does not connect)."""
    fault_interval_steps: int = 0
    """Steps between scheduled failures (0: all at once)."""
    fault_hazard: float = 0.0
    """Instead of a count: at every step each healthy robot fails with this probability."""
    fault_targets: str = "any"
    """'any' healthy robot, or 'chain': one on a shortest Home-Sink path (else in Home's component)."""

    # --- obstacles (ours; swarm_relay_env.obstacles, docs/scenarios.md) -------------------------------------------
    obstacles: tuple[tuple[float, float, float, float], ...] = ()
    """Static interior walls, each a segment (x0, y0, x1, y1) in arena coordinates (metres, origin at the arena's
    centre), both end points inside the arena; a rectangle is its 4 sides (``obstacles.rectangle``). IR senses
    them, both physics collide with them, the placement avoids them. Empty (default): the paper's empty arena."""
    obstacle_thickness_m: float = 0.04
    """Thickness of every interior wall (the wall is every point within half of it from its segment)."""
    radio_blocked_by_walls: bool = False
    """Line of sight: a radio link (robot-robot, or robot-station) whose straight line crosses an interior wall is
    cut. False (default): walls are transparent to the radio, as the arena's walls."""
    # --- radio model and message loss (ours; swarm_relay_env.radio, docs/scenarios.md) -------------------------
    radio_model: str = "disc"
    """'disc' (default, the paper's): linked within ``comm_range_m``. 'log-distance': received power
    P(d) = P0 - 10 n log10(d / d0) + X with log-normal shadowing X per pair, AR(1)-correlated in time; linked when
    P(d) >= the threshold (the median range is ``comm_range_m`` by default). Robots and stations alike."""
    radio_p0_dbm: float = -40.0
    """Log-distance: received power at the reference distance (dBm)."""
    radio_path_loss_exponent: float = 2.5
    """Log-distance: path-loss exponent n (2 free space, 2-4 indoors)."""
    radio_reference_distance_m: float = 1.0
    """Log-distance: reference distance d0."""
    radio_threshold_dbm: float | None = None
    """Log-distance: reception threshold (dBm); None: ``P0 - 10 n log10(comm_range_m / d0)`` (median range =
    ``comm_range_m``)."""
    radio_shadowing_sd_db: float = 4.0
    """Log-distance: sd sigma of the shadowing X (dB; 0: no fading, the disc of the median range)."""
    radio_shadowing_corr: float = 0.95
    """Log-distance: per-step correlation rho of each pair's shadowing, X_t = rho X_{t-1} + sqrt(1 - rho^2)
    sigma z (0: independent every step; 1: frozen for the episode)."""
    route_loss: float = 0.0
    """Probability that one route message (a neighbour's routes, heard once per step per ordered pair) is lost;
    robots build their routes from the messages they received. Needs routing 'propagate' or 'sequential'."""

    # --- a moving Sink (ours; swarm_relay_env.sink, docs/scenarios.md) ------------------------------------------
    sink_motion: str = "fixed"
    """'fixed' (default): the Sink stays at its corner. 'path': it follows ``sink_path`` at ``sink_speed_mps``
    (looping or ping-pong, ``sink_path_mode``). 'random-waypoint': from its corner, it walks at
    ``sink_speed_mps`` to waypoints drawn uniformly in the arena (seeded). Its radio range: ``sink_range_m``."""
    sink_path: tuple[tuple[float, float], ...] | None = None
    """With 'path': the waypoints (x, y) [m], at least two, inside the arena; the Sink starts at the first."""
    sink_path_mode: str = "loop"
    """With 'path': 'loop' (after the last waypoint, back to the first and round again) or 'ping-pong' (back
    along the path to the first, and so on)."""
    sink_speed_mps: float = 0.05
    """Speed of a moving Sink."""
    sink_range_m: float | None = None
    """The Sink's own radio range (disc model): robots within it are in Sink range (Home and Sink are linked
    directly within the smaller of the two ranges); None: ``comm_range_m``. Fixed or moving Sink."""

    def __post_init__(self) -> None:
        _check_number(self, "arena_width_m", lo=0.5, hi=100.0)
        _check_number(self, "arena_height_m", lo=0.5, hi=100.0)
        _check_int(self, "n_robots", lo=1, hi=1000)
        _check_int(self, "max_cycles", lo=1, hi=10_000_000)
        _check_number(self, "dt_s", lo=1e-4, hi=1.0)
        _check_int(self, "physics_substeps", lo=1, hi=100)
        _check_choice(self, "wall_contact", _WALL_MODES)
        _check_choice(self, "physics", _PHYSICS)
        if self.wall_contact == "reference-overlap" and self.physics != "kinematic":
            raise ValueError("RelayConfig.wall_contact='reference-overlap' needs physics='kinematic' (pymunk knows "
                             "'slide' and 'reference')")
        _check_number(self, "robot_radius_m", lo=0.005, hi=1.0)
        _check_number(self, "wheel_axle_m", lo=0.001, hi=2.0)
        _check_number(self, "max_wheel_speed_mps", lo=1e-4, hi=10.0)
        _check_number(self, "motor_noise_sd", lo=0.0, hi=1.0, lo_inclusive=True)
        _check_int(self, "actuation_delay_steps", lo=0, hi=1000)
        _check_number(self, "placement_offset_m", lo=0.0, hi=100.0, lo_inclusive=True)
        _check_number(self, "placement_span_m", lo=0.0, hi=100.0, lo_inclusive=True)
        _check_number(self, "ir_range_m", lo=1e-3, hi=10.0)
        _check_int(self, "ir_rays_per_sensor", lo=1, hi=361)
        _check_number(self, "ir_ray_spacing_deg", lo=0.0, hi=180.0, lo_inclusive=True)
        _check_int(self, "ir_top_k", lo=1, hi=self.ir_rays_per_sensor)
        _check_bool(self, "ir_detects_robots")
        _check_number(self, "ir_noise_sd", lo=0.0, hi=1.0, lo_inclusive=True)
        _check_number(self, "comm_range_m", lo=1e-3, hi=1000.0)
        _check_number(self, "optimal_range_m", lo=0.0, hi=1000.0, lo_inclusive=True)
        _check_choice(self, "routing", _ROUTING_MODES)
        if self.broadcast_range_m is not None:
            _check_number(self, "broadcast_range_m", lo=0.0, hi=1e6, lo_inclusive=True)
        _check_number(self, "broadcast_loss", lo=0.0, hi=1.0, lo_inclusive=True, hi_inclusive=True)
        _check_choice(self, "observation_mode", _OBS_MODES)
        for name in ("reward_success", "reward_shaping", "reward_collision", "reward_time"):
            _check_number(self, name, lo=-1e6, hi=1e6, lo_inclusive=True)
        _check_number(self, "reward_shaping_gamma", lo=0.0, hi=1.0, lo_inclusive=True, hi_inclusive=True)
        _check_bool(self, "terminate_on_connection")
        _check_bool(self, "track_maintenance")
        _check_int(self, "maintenance_sample_steps", lo=1, hi=10_000_000)
        self._check_faults()
        self._check_obstacles()
        self._check_radio()
        self._check_sink()
        if self.robot_radius_m * 2.0 >= min(self.arena_width_m, self.arena_height_m):
            raise ValueError(
                f"robot_radius_m={self.robot_radius_m} does not fit an arena of "
                f"{self.arena_width_m} x {self.arena_height_m} m"
            )
        side = self.placement_offset_m + self.placement_span_m + self.robot_radius_m
        if side > min(self.arena_width_m, self.arena_height_m):
            raise ValueError(
                f"placement square (placement_offset_m + placement_span_m = "
                f"{self.placement_offset_m + self.placement_span_m} m) does not fit in the "
                f"{self.arena_width_m} x {self.arena_height_m} m arena"
            )
        if self.n_robots * math.pi * self.robot_radius_m**2 > 0.6 * self.arena_width_m * self.arena_height_m:
            raise ValueError(f"n_robots={self.n_robots} robots of radius {self.robot_radius_m} m do not fit the arena")

    def _check_faults(self) -> None:
        _check_choice(self, "fault_kind", _FAULT_KINDS)
        _check_int(self, "fault_count", lo=0, hi=self.n_robots)
        for name in ("fault_at_step", "fault_after_connection_steps"):
            if getattr(self, name) is not None:
                _check_int(self, name, lo=1, hi=10_000_000)
        _check_int(self, "fault_interval_steps", lo=0, hi=10_000_000)
        _check_number(self, "fault_hazard", lo=0.0, hi=1.0, lo_inclusive=True)
        _check_choice(self, "fault_targets", ("any", "chain"))
        timed = (self.fault_at_step is not None) + (self.fault_after_connection_steps is not None)
        if self.fault_kind == "none":
            if self.fault_count or timed or self.fault_hazard or self.fault_interval_steps \
                    or self.fault_targets != "any":
                raise ValueError("RelayConfig: fault_count, fault_at_step, fault_after_connection_steps, "
                                 "fault_interval_steps, fault_hazard and fault_targets need a fault_kind ('robot', "
                                 "'radio' or 'wheel'); fault_kind is 'none'")
            return
        if self.fault_hazard > 0.0:
            if self.fault_count or timed or self.fault_interval_steps:
                raise ValueError("RelayConfig: give either fault_hazard (a per-step probability) or fault_count with "
                                 "fault_at_step / fault_after_connection_steps, not both")
            return
        if self.fault_count < 1 or timed != 1:
            raise ValueError(f"RelayConfig.fault_kind={self.fault_kind!r} needs fault_hazard > 0, or fault_count >= 1 "
                             "with exactly one of fault_at_step and fault_after_connection_steps")

    def _check_obstacles(self) -> None:
        from .obstacles import check_obstacles

        _check_number(self, "obstacle_thickness_m", lo=1e-3, hi=1.0)
        _check_bool(self, "radio_blocked_by_walls")
        obst = check_obstacles(self.obstacles, half_w=self.arena_width_m / 2.0, half_h=self.arena_height_m / 2.0)
        object.__setattr__(self, "obstacles", obst)
        if obst and self.radio_blocked_by_walls and not math.isfinite(self.chain_length_m):
            raise ValueError("RelayConfig.obstacles: with radio_blocked_by_walls=True these walls cut Sink off "
                             "from Home (no line-of-sight path joins them), so no chain can ever connect; leave a "
                             "gap, or set radio_blocked_by_walls=False")

    def _check_radio(self) -> None:
        _check_choice(self, "radio_model", _RADIO_MODELS)
        _check_number(self, "radio_p0_dbm", lo=-300.0, hi=300.0, lo_inclusive=True)
        _check_number(self, "radio_path_loss_exponent", lo=0.5, hi=10.0, lo_inclusive=True)
        _check_number(self, "radio_reference_distance_m", lo=1e-3, hi=1000.0)
        if self.radio_threshold_dbm is not None:
            _check_number(self, "radio_threshold_dbm", lo=-300.0, hi=300.0, lo_inclusive=True)
        _check_number(self, "radio_shadowing_sd_db", lo=0.0, hi=30.0, lo_inclusive=True)
        _check_number(self, "radio_shadowing_corr", lo=0.0, hi=1.0, lo_inclusive=True, hi_inclusive=True)
        _check_number(self, "route_loss", lo=0.0, hi=1.0, lo_inclusive=True, hi_inclusive=True)
        if self.radio_model == "disc":
            changed = [k for k, v in _RADIO_DEFAULTS.items() if getattr(self, k) != v]
            if changed:
                raise ValueError(f"RelayConfig: {', '.join(changed)} need radio_model='log-distance'; radio_model is "
                                 "'disc'")
        if self.route_loss > 0.0 and self.routing == "exact":
            raise ValueError("RelayConfig.route_loss needs routing 'propagate' or 'sequential' (routing='exact' is a "
                             "global shortest-path oracle: no messages to lose)")

    def _check_sink(self) -> None:
        if self.sink_range_m is not None:
            _check_number(self, "sink_range_m", lo=1e-3, hi=1000.0)
            if self.radio_model != "disc":
                raise ValueError("RelayConfig.sink_range_m is a range of the disc model; with radio_model="
                                 "'log-distance' the Sink's links follow the model")
        _check_choice(self, "sink_motion", _SINK_MOTIONS)
        _check_choice(self, "sink_path_mode", ("loop", "ping-pong"))
        _check_number(self, "sink_speed_mps", lo=0.0, hi=100.0)
        if self.sink_motion == "fixed":
            if self.sink_path is not None or self.sink_path_mode != "loop" or self.sink_speed_mps != 0.05:
                raise ValueError("RelayConfig: sink_path, sink_path_mode and sink_speed_mps need sink_motion 'path' or "
                                 "'random-waypoint'; sink_motion is 'fixed'")
            return
        if self.sink_motion == "random-waypoint":
            if self.sink_path is not None or self.sink_path_mode != "loop":
                raise ValueError("RelayConfig: sink_path and sink_path_mode need sink_motion='path' (a random "
                                 "waypoint walk draws its waypoints)")
            return
        pts = self.sink_path
        try:
            arr = np.array(pts, dtype=np.float64)
        except (TypeError, ValueError, OverflowError):
            arr = np.empty(0)
        if pts is None or arr.ndim != 2 or arr.shape[1] != 2 or arr.shape[0] < 2 or not np.isfinite(arr).all():
            raise ValueError(f"RelayConfig.sink_path={pts!r} is invalid: sink_motion='path' needs at least two "
                             "waypoints (x, y)")
        hw, hh = self.arena_width_m / 2.0, self.arena_height_m / 2.0
        out = (np.abs(arr[:, 0]) > hw + 1e-9) | (np.abs(arr[:, 1]) > hh + 1e-9)
        if out.any():
            raise ValueError(f"RelayConfig.sink_path: waypoints {np.flatnonzero(out).tolist()} are outside the arena "
                             f"(|x| <= {hw:g}, |y| <= {hh:g})")
        if not (np.hypot(*np.diff(arr, axis=0).T) > 0.0).any():
            raise ValueError("RelayConfig.sink_path: the waypoints are all the same point")
        object.__setattr__(self, "sink_path", tuple((float(x), float(y)) for x, y in arr))

    # --- derived values ---------------------------------------------------------------------------------------
    @property
    def home_xy(self) -> tuple[float, float]:
        """Home station: the corner (-W/2, -H/2)."""
        return (-self.arena_width_m / 2.0, -self.arena_height_m / 2.0)

    @property
    def sink_xy(self) -> tuple[float, float]:
        """Sink station: the opposite corner (+W/2, +H/2)."""
        return (self.arena_width_m / 2.0, self.arena_height_m / 2.0)

    @property
    def home_sink_distance_m(self) -> float:
        return math.hypot(self.arena_width_m, self.arena_height_m)

    @property
    def agent_ids(self) -> list[str]:
        return [f"thymio_{i}" for i in range(self.n_robots)]

    @property
    def max_speed_mps(self) -> float:
        return self.max_wheel_speed_mps

    @property
    def chain_length_m(self) -> float:
        """D of the bounds below: the shortest a Home-Sink relay chain can be. The straight Home-Sink distance,
        or, when interior walls block the radio (``radio_blocked_by_walls``), the shortest path from Home to Sink
        that crosses no wall (``obstacles.line_of_sight_distance``; such walls must leave a way through)."""
        return self.chain_length_to(self.sink_xy)

    def chain_length_to(self, sink_xy: tuple[float, float]) -> float:
        """``chain_length_m`` for a Sink at ``sink_xy`` (arena coordinates; a moving Sink's position)."""
        if self.obstacles and self.radio_blocked_by_walls:
            from .obstacles import line_of_sight_distance
            return line_of_sight_distance(self.home_xy, sink_xy, self.obstacles,
                                          self.arena_width_m / 2.0, self.arena_height_m / 2.0)
        return math.hypot(sink_xy[0] - self.home_xy[0], sink_xy[1] - self.home_xy[1])

    @property
    def min_relays(self) -> int:
        """Fewest robots that can connect Home and Sink: ceil(D / range) - 1, D = ``chain_length_m`` (the
        straight-line distance unless walls block the radio)."""
        return self.min_relays_to(self.sink_xy)

    def min_relays_to(self, sink_xy: tuple[float, float]) -> int:
        """``min_relays`` for a Sink at ``sink_xy`` (a moving Sink's position; -1 if walls cut it off)."""
        d = self.chain_length_to(sink_xy)
        if not math.isfinite(d):
            return -1
        return max(0, math.ceil(d / self.comm_range_m - 1e-12) - 1)

    @property
    def kinematic_floor_steps(self) -> int:
        """A lower bound on time to connectivity: the farthest relay must cover (D - range) at full speed.

        D is ``chain_length_m``, the Home-Sink distance (docs/task.md §6 "bounds": about 220-260 steps for the
        paper's arenas), or the shortest path round the walls when they block the radio (the relay nearest Sink
        must see it within range, so its path from Home is at least D - range long). The robots' start offset
        from Home is ignored, so it is a bound, not an estimate."""
        d = self.chain_length_m - self.comm_range_m
        return max(0, math.ceil(d / self.max_wheel_speed_mps / self.dt_s - 1e-9))

    @property
    def arena_name(self) -> str:
        for name, (w, h) in ARENAS.items():
            if (w, h) == (self.arena_width_m, self.arena_height_m):
                return name
        return f"{self.arena_width_m:g}x{self.arena_height_m:g}"


def _fail(cfg: Any, name: str, allowed: str) -> None:
    raise ValueError(f"RelayConfig.{name}={getattr(cfg, name)!r} is invalid: {allowed}")


def _numpy_scalar_to_python(cfg: Any, name: str) -> Any:
    """A numpy scalar field (``np.int64(5)``, ``np.float32(0.1)``, ``np.bool_(True)``) becomes the Python value
    (the frozen dataclass holds plain ints, floats and bools); other values are returned as they are."""
    v = getattr(cfg, name)
    if isinstance(v, np.generic) and isinstance(v, (np.integer, np.floating, np.bool_)):
        v = v.item()
        object.__setattr__(cfg, name, v)
    return v


def _check_number(
    cfg: Any, name: str, *, lo: float, hi: float, lo_inclusive: bool = False, hi_inclusive: bool = True
) -> None:
    v = _numpy_scalar_to_python(cfg, name)
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise TypeError(f"RelayConfig.{name} must be a number, got {type(v).__name__} {v!r}")
    ok_lo = v >= lo if lo_inclusive else v > lo
    ok_hi = v <= hi if hi_inclusive else v < hi
    try:
        finite = math.isfinite(v)
    except OverflowError:  # an int beyond float64's range (e.g. --set dt_s=1000...0)
        finite = False
    if not (finite and ok_lo and ok_hi):
        _fail(cfg, name, f"allowed is {'[' if lo_inclusive else '('}{lo}, {hi}{']' if hi_inclusive else ')'}")


def _check_int(cfg: Any, name: str, *, lo: int, hi: int) -> None:
    v = _numpy_scalar_to_python(cfg, name)
    if isinstance(v, bool) or not isinstance(v, int):
        raise TypeError(f"RelayConfig.{name} must be an int, got {type(v).__name__} {v!r}")
    if not lo <= v <= hi:
        _fail(cfg, name, f"allowed is an integer in [{lo}, {hi}]")


def _check_bool(cfg: Any, name: str) -> None:
    v = _numpy_scalar_to_python(cfg, name)
    if not isinstance(v, bool):
        raise TypeError(f"RelayConfig.{name} must be True or False, got {type(v).__name__} {v!r}")


def _check_choice(cfg: Any, name: str, choices: tuple[str, ...]) -> None:
    if getattr(cfg, name) not in choices:
        _fail(cfg, name, f"allowed values are {', '.join(repr(c) for c in choices)}")


_FIELDS = {f.name for f in dataclasses.fields(RelayConfig)}


def paper_preset(arena: str = "4x4", n_robots: int = 20) -> RelayConfig:
    """One of the paper's six configurations (arena '2x5' or '4x4', 10/15/20 robots; other counts allowed)."""
    if arena not in ARENAS:
        raise ValueError(f"arena={arena!r} is unknown: allowed values are {', '.join(repr(a) for a in ARENAS)}")
    w, h = ARENAS[arena]
    return RelayConfig(arena_width_m=w, arena_height_m=h, n_robots=n_robots)


def make_config(
    config: RelayConfig | None = None, *, arena: str | None = None, n_robots: int | None = None,
    map: str | None = None, **overrides: Any,
) -> RelayConfig:
    """Build a config from an optional base, an optional arena preset name, an optional map (a shipped map's name
    or a map file's path: its arena size, interior walls and placement, swarm_relay_env.maps), and field
    overrides (applied last).

    Unknown field names raise ``TypeError`` listing the close matches and the allowed names.
    """
    unknown = sorted(set(overrides) - _FIELDS)
    if unknown:
        import difflib

        hints = []
        for u in unknown:
            close = difflib.get_close_matches(u, sorted(_FIELDS), n=2)
            hints.append(f"{u!r}" + (f" (did you mean {' or '.join(repr(c) for c in close)}?)" if close else ""))
        raise TypeError(
            f"unknown swarm_relay_v0 argument(s): {', '.join(hints)}. Allowed: arena, map, n_robots, config, "
            f"{', '.join(sorted(_FIELDS))}"
        )
    if config is not None and not isinstance(config, RelayConfig):
        raise TypeError(f"config must be a RelayConfig, got {type(config).__name__}")
    base = config if config is not None else RelayConfig()
    if arena is not None:
        if arena not in ARENAS:
            raise ValueError(f"arena={arena!r} is unknown: allowed values are {', '.join(repr(a) for a in ARENAS)}")
        w, h = ARENAS[arena]
        overrides = {"arena_width_m": w, "arena_height_m": h, **overrides}
    if map is not None:
        if arena is not None:
            raise ValueError("give either arena=... or map=..., not both (a map sets the arena's size)")
        from .maps import load_map

        overrides = {**load_map(map), **overrides}
    if n_robots is not None:
        overrides["n_robots"] = n_robots
    return dataclasses.replace(base, **overrides) if overrides else base
