"""Sweeps: the paper's protocol (or any subset) in parallel worker processes, resumable, with a progress bar.

* A :class:`SweepSpec` names the grid: controllers x arenas x group sizes x runs, plus the fidelity mode (a named
  set of env overrides, :data:`FIDELITY_MODES`), further env overrides and controller options. The default is the
  paper's protocol for the heuristic controllers: random walk and pre-programmed x {2x5, 4x4} x {10, 15, 20} robots
  x 30 runs, run r with seed r + 2 (docs/task.md §5).
* :func:`run_sweep` skips every run already in the results file (same key, see :mod:`swarm_relay.results`), runs the
  rest in ``spawn`` worker processes (all cores by default; ``workers=1`` runs in-process) or on a Ray cluster
  (``backend='ray'``), and appends each finished run from the parent process, atomically. A killed sweep loses at
  most the runs that were in flight; rerunning the same command resumes it.
* A worker process that dies (the OOM killer, a signal) loses only the run it was running: the sweep starts a new
  worker and runs that run again, up to ``retries`` more times, then reports it as failed; the sweep finishes.
* Runs are dispatched longest-expected first (from the reference medians), so the pool does not idle on one long
  4x4 run at the end.
"""

from __future__ import annotations

import collections
import datetime as _dt
import os
import signal
import time
import traceback
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from baselines import controller_identity
from swarm_relay_env import ARENAS, PAPER_ROBOT_COUNTS, RelayConfig, make_config
from swarm_relay_env.scenarios import get_scenario, scenario_config

from .reference import REFERENCE_RUNS, reference_cell, seed_of_run
from .results import ResultsStore, RunKey, code_version, env_version

__all__ = [
    "DEFAULT_CONTROLLERS",
    "FIDELITY_ARM_OVERRIDES",
    "FIDELITY_MODES",
    "FIDELITY_NOTES",
    "SweepError",
    "SweepOutcome",
    "SweepSpec",
    "Task",
    "arm_overrides_of",
    "build_config",
    "check_controllers",
    "check_workers",
    "default_workers",
    "fidelity_overrides",
    "load_sweep_toml",
    "make_tasks",
    "max_workers",
    "run_sweep",
    "run_task",
    "run_tasks",
]

#: Named sets of env-config overrides. 'default' is the env as shipped (ours). 'reference' mimics the reference's
#: kinematics (a robot touching a wall has that step's translation undone) and its routing (one in-place
#: distance-vector pass in robot id order per step). The mode's name and the resulting config are both in every
#: result's code version, so runs of different modes never mix.
FIDELITY_MODES: dict[str, dict[str, Any]] = {
    "default": {},
    "reference": {"wall_contact": "reference", "routing": "sequential"},
    "reference-walls": {"wall_contact": "reference"},
    "kinematic": {"physics": "kinematic"},
    "kinematic-reference": {"physics": "kinematic", "wall_contact": "reference", "routing": "sequential"},
    "paper": {"physics": "kinematic", "wall_contact": "reference-overlap", "routing": "sequential"},
}
#: Env overrides of a fidelity mode for one controller arm only, applied after the mode's own overrides: where
#: the reference treats arms differently (its network-driven robots act one step late and have motor noise).
FIDELITY_ARM_OVERRIDES: dict[str, dict[str, dict[str, Any]]] = {
    "paper": {"odneat": {"actuation_delay_steps": 1, "motor_noise_sd": 0.05}},
}
FIDELITY_NOTES: dict[str, str] = {
    "default": "ours: pymunk contacts (robots slide along walls), routes propagate one hop per step",
    "reference": "the reference's wall contact (translation undone) and its sequential in-place routing pass",
    "reference-walls": "the reference's wall contact only; our one-hop-per-step routing",
    "kinematic": "compiled kinematics (no pymunk; robots slide along walls), our one-hop-per-step routing",
    "kinematic-reference": "the reference's model: compiled kinematics, its wall contact and its sequential routing",
    "paper": ("the profile closest to the reference as measured (swarm-relay reproduce's default): compiled "
              "kinematics, the reference's wall rule where a robot would overlap a wall, its sequential routing, "
              "for every arm; odNEAT's robots act one step late with 5 % motor noise, as the reference's "
              "network-driven robots"),
}

#: The controllers of the paper's protocol that exist without training: random walk and pre-programmed.
DEFAULT_CONTROLLERS: tuple[str, ...] = ("random-walk", "home-route")


class SweepError(RuntimeError):
    """A sweep that could not run or whose runs failed (the message says which and why)."""


def default_workers() -> int:
    """All cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - macOS / Windows
        return max(1, os.cpu_count() or 1)


#: The most worker processes a sweep starts: a multiple of the cores (each run is single-threaded, so more only
#: adds memory), with a floor so that small machines can still oversubscribe a little.
def max_workers() -> int:
    """The largest ``workers`` a sweep accepts: 4 x the cores this process may use, at least 8."""
    return max(8, 4 * default_workers())


def check_workers(workers: Any) -> None:
    """ValueError unless ``workers`` is None or an integer in [1, :func:`max_workers`]."""
    if workers is None:
        return
    top = max_workers()
    if isinstance(workers, bool) or not isinstance(workers, int) or not 1 <= workers <= top:
        raise ValueError(f"workers must be an integer from 1 to {top} (4 x the {default_workers()} cores here, "
                         f"at least 8), got {workers!r}")


def fidelity_overrides(name: str, controller: str | None = None) -> dict[str, Any]:
    """The env overrides of a fidelity mode (for ``controller``'s arm: with the mode's overrides of that arm);
    unknown names raise with the allowed ones."""
    if name not in FIDELITY_MODES:
        raise ValueError(f"fidelity mode {name!r} is unknown: allowed values are {', '.join(map(repr, FIDELITY_MODES))}")
    out = dict(FIDELITY_MODES[name])
    if controller is not None:
        out.update(FIDELITY_ARM_OVERRIDES.get(name, {}).get(controller, {}))
    return out


def arm_overrides_of(fidelity: str, arm_overrides: Mapping[str, Mapping[str, Any]] | None,
                     controller: str) -> dict[str, Any]:
    """The env overrides that only ``controller``'s arm gets: the fidelity mode's, then the sweep's own."""
    return {**FIDELITY_ARM_OVERRIDES.get(fidelity, {}).get(controller, {}),
            **dict((arm_overrides or {}).get(controller, {}))}


def scenario_arena(scenario: str) -> str:
    """The arena name (``RelayConfig.arena_name``) of a scenario: the one arena its cells can have."""
    return scenario_config(scenario).arena_name


def build_config(arena: str, n_robots: int, *, fidelity: str = "default",
                 overrides: Mapping[str, Any] | None = None, controller: str | None = None,
                 arm_overrides: Mapping[str, Mapping[str, Any]] | None = None,
                 scenario: str | None = None) -> RelayConfig:
    """The env config of one cell: the paper preset (or the ``scenario``'s config, whose arena ``arena`` must
    name), then the fidelity mode, then explicit overrides, then (with ``controller``) the overrides of that
    controller's arm (the fidelity mode's, then ``arm_overrides``)."""
    if scenario is not None:
        own = scenario_arena(scenario)
        if arena != own:
            raise ValueError(f"scenario {scenario!r} has the arena {own!r}, not {arena!r} (leave the arenas out "
                             "with a scenario)")
    elif arena not in ARENAS:
        raise ValueError(f"arena {arena!r} is unknown: allowed values are {', '.join(map(repr, ARENAS))}")
    if isinstance(n_robots, bool) or not isinstance(n_robots, int) or n_robots < 1:
        raise ValueError(f"the number of robots must be an integer >= 1, got {n_robots!r}")
    merged = {**fidelity_overrides(fidelity), **dict(overrides or {})}
    if controller is not None:
        merged.update(arm_overrides_of(fidelity, arm_overrides, controller))
    for k in ("arena_width_m", "arena_height_m", "n_robots"):
        if k in merged:
            raise ValueError(f"{k} cannot be overridden in a sweep: use the arena and robots settings")
    if scenario is not None:
        return scenario_config(scenario, n_robots=n_robots, **merged)
    return make_config(arena=arena, n_robots=n_robots, **merged)


def _as_tuple(value: Any, name: str, kind: type) -> tuple[Any, ...]:
    if isinstance(value, (str, int)) and not isinstance(value, bool):
        value = (value,)
    try:
        items = tuple(value)
    except TypeError:
        raise TypeError(f"SweepSpec.{name} must be a list of {kind.__name__}, got {value!r}") from None
    if not items:
        raise ValueError(f"SweepSpec.{name} must not be empty")
    for v in items:
        if not isinstance(v, kind) or isinstance(v, bool):
            raise TypeError(f"SweepSpec.{name} must hold {kind.__name__} values, got {v!r}")
    if len(set(items)) != len(items):
        raise ValueError(f"SweepSpec.{name} has duplicates: {list(items)}")
    return items


#: the most runs one sweep may hold (every run is a task in one list, and a line of the results file)
MAX_SWEEP_RUNS = 1_000_000


@dataclass(frozen=True, kw_only=True)
class SweepSpec:
    """The grid of one sweep. Default: the paper's protocol for random walk and pre-programmed."""

    controllers: tuple[str, ...] = DEFAULT_CONTROLLERS
    """Registered controller names (``swarm-relay run --help`` lists them)."""
    arenas: tuple[str, ...] = None  # type: ignore[assignment]
    """Arena presets (default 2x5, 4x4); with a ``scenario``, its arena (the default; no other is allowed)."""
    robots: tuple[int, ...] = None  # type: ignore[assignment]
    """Group sizes (default 10, 15, 20; with a ``scenario``, its own group size)."""
    scenario: str | None = None
    """A scenario name (``swarm_relay_env.scenarios``): every cell starts from its config instead of the paper
    preset (the fidelity mode and overrides go on top)."""
    runs: int = REFERENCE_RUNS
    """Runs per cell; run r uses seed r + 2."""
    first_run: int = 0
    """Index of the first run (so runs first_run .. first_run + runs - 1, seeds first_run + 2 ...)."""
    fidelity: str = "default"
    """A name in :data:`FIDELITY_MODES`."""
    overrides: Mapping[str, Any] = field(default_factory=dict)
    """Env config overrides applied after the fidelity mode (e.g. ``{"max_cycles": 2000}``)."""
    controller_options: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    """Keyword arguments per controller name, passed to its factory."""
    arm_overrides: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    """Env config overrides per controller name, for that arm only (after ``overrides`` and the fidelity mode's
    own arm overrides), e.g. ``{"odneat": {"actuation_delay_steps": 1, "motor_noise_sd": 0.05}}``."""

    def __post_init__(self) -> None:
        from baselines import controller_names

        if self.scenario is not None:
            get_scenario(self.scenario)  # an unknown name raises with the known ones
            if self.arenas is None:
                object.__setattr__(self, "arenas", (scenario_arena(self.scenario),))
            if self.robots is None:
                object.__setattr__(self, "robots", (scenario_config(self.scenario).n_robots,))
        if self.arenas is None:
            object.__setattr__(self, "arenas", ("2x5", "4x4"))
        if self.robots is None:
            object.__setattr__(self, "robots", PAPER_ROBOT_COUNTS)
        object.__setattr__(self, "controllers", _as_tuple(self.controllers, "controllers", str))
        object.__setattr__(self, "arenas", _as_tuple(self.arenas, "arenas", str))
        object.__setattr__(self, "robots", _as_tuple(self.robots, "robots", int))
        known = controller_names()
        for c in self.controllers:
            if c not in known:
                raise ValueError(f"unknown controller {c!r}: known controllers are {', '.join(known)}")
        for a in self.arenas:
            if self.scenario is not None:
                if a != scenario_arena(self.scenario):
                    raise ValueError(f"scenario {self.scenario!r} has the arena "
                                     f"{scenario_arena(self.scenario)!r}, not {a!r}: leave the arenas out")
            elif a not in ARENAS:
                raise ValueError(f"arena {a!r} is unknown: allowed values are {', '.join(map(repr, ARENAS))}")
        for n in self.robots:
            if n < 1:
                raise ValueError(f"the number of robots must be >= 1, got {n}")
        for name in ("runs", "first_run"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < (1 if name == "runs" else 0):
                raise ValueError(f"SweepSpec.{name} must be an integer >= {1 if name == 'runs' else 0}, got {v!r}")
        total = len(self.controllers) * len(self.arenas) * len(self.robots) * self.runs
        if total > MAX_SWEEP_RUNS:  # the grid's tasks are built as one list: 10**22 runs hung the process
            raise ValueError(f"the sweep has {total} runs ({len(self.controllers)} controllers x {len(self.arenas)} "
                             f"arenas x {len(self.robots)} group sizes x {self.runs} runs): at most "
                             f"{MAX_SWEEP_RUNS} are allowed; split it into sweeps with first_run")
        fidelity_overrides(self.fidelity)
        object.__setattr__(self, "overrides", dict(self.overrides))
        unknown = sorted(set(self.controller_options) - set(self.controllers))
        if unknown:
            raise ValueError(f"controller options given for {unknown}, which are not in the sweep's controllers")
        object.__setattr__(self, "controller_options", {k: dict(v) for k, v in self.controller_options.items()})
        unknown = sorted(set(self.arm_overrides) - set(self.controllers))
        if unknown:
            raise ValueError(f"arm overrides given for {unknown}, which are not in the sweep's controllers")
        for k, v in self.arm_overrides.items():
            if not isinstance(v, Mapping):
                raise TypeError(f"SweepSpec.arm_overrides[{k!r}] must be a mapping of RelayConfig fields, got {v!r}")
        object.__setattr__(self, "arm_overrides", {k: dict(v) for k, v in self.arm_overrides.items()})
        for a in self.arenas:  # validate the overrides once, with the arenas and group sizes of the sweep
            for n in self.robots:
                for c in self.controllers:
                    build_config(a, n, fidelity=self.fidelity, overrides=self.overrides, controller=c,
                                 arm_overrides=self.arm_overrides, scenario=self.scenario)

    @property
    def n_runs(self) -> int:
        return len(self.controllers) * len(self.arenas) * len(self.robots) * self.runs

    def describe(self) -> str:
        return ((f"scenario {self.scenario!r}: " if self.scenario else "") + f"{', '.join(self.controllers)} x arenas {', '.join(self.arenas)} x robots "
                f"{', '.join(map(str, self.robots))} x {self.runs} runs (seeds {seed_of_run(self.first_run)}.."
                f"{seed_of_run(self.first_run + self.runs - 1)}), fidelity {self.fidelity!r}"
                + (f", overrides {dict(self.overrides)}" if self.overrides else "")
                + (f", arm overrides {dict(self.arm_overrides)}" if self.arm_overrides else ""))

    def arm_table(self) -> dict[str, dict[str, Any]]:
        """Every arm's own env overrides (the fidelity mode's and the sweep's), for the arms that have any."""
        table = {c: arm_overrides_of(self.fidelity, self.arm_overrides, c) for c in self.controllers}
        return {c: v for c, v in table.items() if v}


@dataclass(frozen=True)
class Task:
    """One run of a sweep (picklable: sent to worker processes)."""

    controller: str
    arena: str
    n_robots: int
    run: int
    seed: int
    fidelity: str
    overrides: tuple[tuple[str, Any], ...]
    controller_options: tuple[tuple[str, Any], ...]
    code_version: str
    env_version: str
    arm_overrides: tuple[tuple[str, Any], ...] = ()
    """This arm's own env overrides (applied after ``overrides``)."""
    scenario: str | None = None
    """The scenario the cell starts from (None: the paper preset of ``arena``)."""

    @property
    def key(self) -> RunKey:
        return RunKey(self.controller, self.arena, self.n_robots, self.seed, self.code_version)

    def label(self) -> str:
        return f"{self.controller} {self.arena} N={self.n_robots} seed={self.seed}"


def make_tasks(spec: SweepSpec) -> list[Task]:
    """Every run of the grid, in grid order (controller, arena, robots, run)."""
    tasks = []
    overrides = tuple(sorted(spec.overrides.items()))
    arms = spec.arm_table()
    for c in spec.controllers:
        opts = dict(spec.controller_options.get(c, {}))
        ident = controller_identity(c, **opts)  # e.g. the PPO arm's policy file: part of the run key
        arm = tuple(sorted(arms.get(c, {}).items()))
        for a in spec.arenas:
            for n in spec.robots:
                cfg = build_config(a, n, fidelity=spec.fidelity, overrides=spec.overrides, controller=c,
                                   arm_overrides=spec.arm_overrides, scenario=spec.scenario)
                version = code_version(cfg, fidelity=spec.fidelity, controller_options={**opts, **ident})
                # the arms of one sweep share an env version (what the report compares across controllers):
                # the config before any arm's own overrides, and those overrides of every arm
                base = build_config(a, n, fidelity=spec.fidelity, overrides=spec.overrides, scenario=spec.scenario)
                env_v = env_version(base, fidelity=spec.fidelity, arms=arms)
                for r in range(spec.first_run, spec.first_run + spec.runs):
                    tasks.append(Task(c, a, n, r, seed_of_run(r), spec.fidelity, overrides,
                                      tuple(sorted(opts.items())), version, env_v, arm, spec.scenario))
    return tasks


def _expected_cost(task: Task) -> float:
    """A rough relative cost: expected steps (reference median, else half the budget) x per-step cost."""
    if task.scenario is not None:  # a scenario's episodes may run their full length (the maintenance task)
        cfg = _task_config(task)
        return (cfg.max_cycles if not cfg.terminate_on_connection else cfg.max_cycles / 2) * (task.n_robots + 10)
    cfg_max = dict(task.overrides).get("max_cycles", 10_000)
    ref = reference_cell(task.arena, task.n_robots, task.controller)
    steps = min(cfg_max, ref.median if ref is not None else cfg_max / 2)
    return steps * (task.n_robots + 10)


def run_task(task: Task) -> dict[str, Any]:
    """Run one task and return its results record (executed in a worker)."""
    from baselines import make_controller
    from baselines.evaluate import run_episode

    cfg = _task_config(task)
    controller = make_controller(task.controller, **dict(task.controller_options))
    return _record(task, cfg, run_episode(controller, cfg, task.seed))


def run_tasks(tasks: Sequence[Task]) -> list[dict[str, Any]]:
    """Run tasks of one cell (same controller, config and options; see :func:`_batches`) together on one batched
    env (``evaluate.run_episodes_batched``) and return their records, in order; the same records as
    :func:`run_task` gives one by one (but ``wall_time_s`` and ``finished``). A controller without
    ``act_arrays`` runs its tasks one by one."""
    from baselines import make_controller
    from baselines.evaluate import run_episodes_batched

    if len(tasks) == 1 or not make_controller(tasks[0].controller, **dict(tasks[0].controller_options)
                                              ).supports_arrays:
        return [run_task(t) for t in tasks]
    cfg = _task_config(tasks[0])
    opts = dict(tasks[0].controller_options)
    results = run_episodes_batched(lambda: make_controller(tasks[0].controller, **opts), cfg,
                                   [t.seed for t in tasks], num_envs=len(tasks))
    return [_record(t, cfg, r) for t, r in zip(tasks, results)]


def _task_config(task: Task) -> RelayConfig:
    return build_config(task.arena, task.n_robots, fidelity=task.fidelity,
                        overrides={**dict(task.overrides), **dict(task.arm_overrides)}, scenario=task.scenario)


def _record(task: Task, cfg: RelayConfig, res: Any) -> dict[str, Any]:
    arm = {"arm_overrides": dict(task.arm_overrides)} if task.arm_overrides else {}
    # fields only some runs have (absent otherwise: the records of plain runs are as they always were)
    if task.scenario is not None:
        arm["scenario"] = task.scenario
    if res.maintenance is not None:
        arm["maintenance"] = maintenance_record(res.maintenance)
    return {
        "controller": task.controller,
        "arena": task.arena,
        "n_robots": task.n_robots,
        "run": task.run,
        "seed": task.seed,
        "code_version": task.code_version,
        "env_version": task.env_version,
        "fidelity": task.fidelity,
        "overrides": dict(task.overrides),
        **arm,
        "controller_options": dict(task.controller_options),
        "connected": res.connected,
        "time_to_connectivity": res.time_to_connectivity,
        "max_cycles": cfg.max_cycles,
        "steps": res.steps,
        "distance_m": res.distance_m,
        "collisions": res.collisions,
        "wall_time_s": round(res.wall_time_s, 4),
        "extra": res.extra,
        "finished": _dt.datetime.now(_dt.timezone.utc).replace(microsecond=0).isoformat(),
    }


#: the maintenance metrics a results record keeps (the scalars of ``env.maintenance``; not its samples)
MAINTENANCE_RECORD_KEYS = (
    "first_connection_step", "connected_fraction", "disconnections", "mean_disconnection_steps",
    "disconnected_at_end", "failures", "breaking_failures", "mean_repair_steps", "min_relays",
    "relays_in_use_mean", "relays_over_min_mean", "fiedler_mean", "fiedler_min", "cut_vertices_mean",
)


def maintenance_record(m: Mapping[str, Any]) -> dict[str, Any]:
    """The scalars of an episode's maintenance metrics for a results record (the repair count too)."""
    out = {k: m[k] for k in MAINTENANCE_RECORD_KEYS}
    out["unrepaired_failures"] = sum(r is None for r in m["repair_steps"])
    return out


#: runs of one cell a worker steps together on one batched env (``run_tasks``): the batch amortises the
#: per-step Python work of env and controllers (benchmarks/bench_vector.py); small, so that an interrupted sweep
#: loses few runs and the workers stay balanced. A batch whose worker dies is run again run by run. Only
#: ``physics='kinematic'`` cells are batched: with pymunk a batch is not faster (its C step is most of the time)
#: and odNEAT on a pymunk batch took 1.65x as long as its runs one by one (8 runs of 4x4/20, same process).
SWEEP_BATCH = 8


def _batches(tasks: Sequence[Task], size: int) -> list[list[Task]]:
    """``tasks`` in groups of at most ``size`` (1 for pymunk cells) of the same cell (controller, config,
    options), in the order of their first task."""
    groups: dict[tuple[Any, ...], list[list[Task]]] = {}
    sizes: dict[tuple[Any, ...], int] = {}
    order: list[list[Task]] = []
    for t in tasks:
        key = (t.controller, t.arena, t.n_robots, t.fidelity, t.overrides, t.arm_overrides, t.controller_options,
               t.code_version, t.scenario)
        if key not in sizes:
            cfg = _task_config(t)
            sizes[key] = size if cfg.physics == "kinematic" else 1
        chunks = groups.setdefault(key, [])
        if not chunks or len(chunks[-1]) >= sizes[key]:
            chunks.append([])
            order.append(chunks[-1])
        chunks[-1].append(t)
    return order


def check_controllers(spec: SweepSpec, controllers: Iterable[str] | None = None) -> None:
    """Build each controller of the sweep once with its options (before any run starts), so that a bad option is
    one error now, not a failure of every run. SweepError naming the controller, its options and the problem."""
    from baselines import make_controller

    for name in spec.controllers if controllers is None else controllers:
        opts = dict(spec.controller_options.get(name, {}))
        try:
            make_controller(name, **opts)
        except Exception as exc:  # noqa: BLE001 - any failure to build is reported the same way
            given = f" with options {opts}" if opts else ""
            raise SweepError(f"controller {name!r} cannot be built{given}: {type(exc).__name__}: {exc}") from None


def _safe_run(task: Task) -> tuple[Task, dict[str, Any] | None, str | None]:
    try:
        return task, run_task(task), None
    except Exception:  # noqa: BLE001 - reported by the parent with the task's label; the sweep goes on
        return task, None, traceback.format_exc(limit=8)


def _safe_run_batch(tasks: list[Task]) -> list[tuple[Task, dict[str, Any] | None, str | None]]:
    """:func:`run_tasks`; if the batch fails, its runs one by one, so that only the failing ones fail."""
    if len(tasks) > 1:
        try:
            return [(t, r, None) for t, r in zip(tasks, run_tasks(tasks))]
        except Exception:  # noqa: BLE001, S110 - retried one by one below, which reports the failing runs
            pass
    return [_safe_run(t) for t in tasks]


def _worker_init() -> None:
    # Ctrl-C goes to the parent, which stops the pool; workers must not die with their own tracebacks first.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    import swarm_relay_env  # noqa: F401  (warm the imports and numba's cache before the first task)


def _worker_main(conn: Any) -> None:
    """A worker process: (index, batch of tasks) in, (index, their results) out, until the parent sends None or
    goes away."""
    _worker_init()
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            return
        if msg is None:
            return
        index, tasks = msg
        conn.send((index, _safe_run_batch(tasks)))


@dataclass
class SweepOutcome:
    """What a sweep did."""

    results_path: Path
    total: int
    skipped: int
    completed: int = 0
    failed: list[tuple[str, str]] = field(default_factory=list)
    wall_time_s: float = 0.0
    interrupted: bool = False
    retried: int = 0
    """Runs started again because the worker process running them died (each retry counted)."""

    def describe(self) -> str:
        s = (f"{self.completed} runs done, {self.skipped} already in {self.results_path}, {len(self.failed)} failed, "
             f"{self.total} in the sweep; {self.wall_time_s:.1f} s")
        if self.retried:
            s += f"; {self.retried} runs retried after their worker process died"
        if self.interrupted:
            s += " (interrupted: rerun the same command to resume)"
        return s


Result = tuple[Task, "dict[str, Any] | None", "str | None"]


def _iter_serial(batches: Sequence[list[Task]]) -> Iterator[Result]:
    for b in batches:
        yield from _safe_run_batch(b)


def _death(exitcode: int | None) -> str:
    if exitcode is not None and exitcode < 0:
        try:
            name = signal.Signals(-exitcode).name
        except ValueError:
            name = f"signal {-exitcode}"
        hint = " (as the out-of-memory killer does)" if -exitcode == signal.SIGKILL else ""
        return f"was killed by {name}{hint}"
    return f"exited with status {exitcode}"


class _Worker:
    """One worker process and the parent's end of its pipe; ``index`` is the task it runs (None: idle)."""

    def __init__(self, ctx: Any) -> None:
        self.conn, child = ctx.Pipe(duplex=True)
        self.proc = ctx.Process(target=_worker_main, args=(child,), daemon=True, name="swarm-relay-sweep-worker")
        self.proc.start()
        child.close()
        self.index: int | None = None
        self.done = 0  # runs it finished

    def send(self, index: int, task: list[Task]) -> bool:
        """Hand a task to an idle worker; False if the worker is gone (the caller replaces it)."""
        if not self.proc.is_alive():
            return False
        try:
            self.conn.send((index, task))
        except (BrokenPipeError, ConnectionError, EOFError, OSError):
            return False
        self.index = index
        return True

    def stop(self) -> None:
        if self.proc.is_alive():
            self.proc.kill()  # an interrupt or the end: in-flight runs are redone on resume
        self.proc.join()
        self.conn.close()


#: Deaths in a row of worker processes that never finished a run after which a sweep stops (see _iter_pool).
_MAX_BARREN_DEATHS = 5


def _iter_pool(batches: Sequence[list[Task]], workers: int, start_method: str, *, retries: int = 1,
               on_retry: Callable[[Task, str], None] | None = None) -> Iterator[Result]:
    """Results of the runs of ``batches`` (each a list of tasks one worker runs together, :func:`run_tasks`) from
    ``workers`` processes, in finishing order. A worker that dies costs only the run it was running: a new worker
    takes its place and that run is tried again, at most ``retries`` more times (a batch whose worker dies is
    split, its runs tried again one by one, each with that death counted). :data:`_MAX_BARREN_DEATHS` deaths in a
    row of workers that never finished a run (an environment where workers cannot start, or memory too short for
    any run) stop the sweep with a SweepError."""
    import multiprocessing as mp
    from multiprocessing.connection import wait

    from .warmup import warm_up

    # compile every kernel once, here, so the spawned workers load them from numba's disk cache
    warm_up([t for batch in batches for t in batch], run_task, workers=workers, start_method=start_method)
    ctx = mp.get_context(start_method)
    tasks = [list(b) for b in batches]  # grows when a batch is split
    todo = collections.deque(range(len(tasks)))
    deaths = [0] * len(tasks)
    pool: list[_Worker] = []
    left = len(tasks)
    barren = 0  # deaths in a row of workers that had not finished a run
    try:
        while left:
            for w in [w for w in pool if w.index is None and not w.proc.is_alive()]:  # died while idle
                pool.remove(w)
                w.stop()
            while todo and sum(w.index is not None for w in pool) < workers:
                i = todo.popleft()
                idle = next((w for w in pool if w.index is None), None)
                if idle is None or not idle.send(i, tasks[i]):
                    if idle is not None:
                        pool.remove(idle)
                        idle.stop()
                    fresh = _Worker(ctx)
                    pool.append(fresh)
                    if not fresh.send(i, tasks[i]):  # pragma: no cover - a worker dead at birth: counted below
                        fresh.index = i
            busy = [w for w in pool if w.index is not None]
            ready = set(wait([w.conn for w in busy] + [w.proc.sentinel for w in busy]))
            for w in busy:
                if w.conn not in ready and w.proc.sentinel not in ready:
                    continue
                i = w.index
                assert i is not None
                if w.conn in ready:
                    try:
                        _, result = w.conn.recv()
                    except (EOFError, OSError):
                        pass  # the worker died before it could answer: below
                    else:
                        w.index = None
                        w.done += 1
                        barren = 0
                        left -= 1
                        yield from result
                        continue
                pool.remove(w)
                w.stop()
                deaths[i] += 1
                why = f"its worker process {_death(w.proc.exitcode)}"
                barren = barren + 1 if w.done == 0 else 0
                if barren >= _MAX_BARREN_DEATHS:
                    raise SweepError(f"{barren} worker processes in a row died before finishing any run (the last "
                                     f"{_death(w.proc.exitcode)}, running {tasks[i][0].label()}): stopping the "
                                     "sweep; the runs finished so far are stored")
                if len(tasks[i]) > 1:  # a batch: its runs again one by one, so that only a killing run fails
                    left -= 1
                    for t in reversed(tasks[i]):
                        if on_retry is not None:
                            on_retry(t, why)
                        tasks.append([t])
                        deaths.append(deaths[i])
                        todo.appendleft(len(tasks) - 1)
                        left += 1
                elif deaths[i] <= retries:
                    if on_retry is not None:
                        on_retry(tasks[i][0], why)
                    todo.appendleft(i)
                else:
                    left -= 1
                    times = "once" if deaths[i] == 1 else f"{deaths[i]} times"
                    yield tasks[i][0], None, f"{why}: the run was lost (it died {times}, no retries left)\n"
    finally:
        for w in pool:
            w.stop()


def _iter_ray(batches: Sequence[list[Task]], workers: int | None, address: str | None) -> Iterator[Result]:
    try:
        import ray
    except ImportError:
        raise SweepError('--backend ray needs Ray: pip install "swarm-relay[ray]" (or pip install ray)') from None
    started = not ray.is_initialized()
    if started:
        kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False}
        if address is None:
            kwargs["num_cpus"] = workers
        ray.init(address=address, **kwargs)
    remote = ray.remote(num_cpus=1)(_safe_run_batch)
    try:
        refs = {remote.remote(b): b for b in batches}
        pending = list(refs)
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            try:
                results = ray.get(done[0])
            except Exception as exc:  # noqa: BLE001 - a worker that died (Ray gave up retrying): these runs failed
                results = [(t, None, f"{type(exc).__name__}: {exc}\n") for t in refs[done[0]]]
            yield from results
    finally:
        if started:
            ray.shutdown()


def run_sweep(
    spec: SweepSpec,
    results_path: str | os.PathLike[str],
    *,
    workers: int | None = None,
    backend: str = "process",
    address: str | None = None,
    progress: bool = True,
    start_method: str = "spawn",
    on_record: Callable[[dict[str, Any]], None] | None = None,
    retries: int = 1,
    batch: int = SWEEP_BATCH,
) -> SweepOutcome:
    """Run every run of ``spec`` that ``results_path`` does not hold yet; append each as it finishes.

    Args:
        workers: worker processes (default: all cores); 1 runs in this process. With Ray: CPUs of a local instance.
        backend: 'process' (a multiprocessing pool) or 'ray' (``address`` of a cluster; None starts a local one).
        progress: show a tqdm progress bar with an ETA (on stderr).
        on_record: called with each new record after it is stored.
        retries: how many times a run whose worker process died (out of memory, killed) is started again before
            it counts as failed (process backend; the sweep goes on either way).
        batch: runs of one cell a worker steps together on one batched env (the same records; 1: one by one).

    Raises:
        SweepError: some runs failed (the others are stored) or the backend is unavailable.
        KeyboardInterrupt: after the stored runs are safe (the outcome is lost; rerun to resume).
    """
    if backend not in ("process", "ray"):
        raise ValueError(f"backend {backend!r} is unknown: allowed values are 'process', 'ray'")
    check_workers(workers)
    if isinstance(retries, bool) or not isinstance(retries, int) or not 0 <= retries <= 10:
        raise ValueError(f"retries must be an integer from 0 to 10, got {retries!r}")
    if address is not None and backend != "ray":
        raise ValueError("an address is only used with backend='ray'")
    if isinstance(batch, bool) or not isinstance(batch, int) or batch < 1:
        raise ValueError(f"batch must be an integer >= 1, got {batch!r}")
    tasks = make_tasks(spec)
    t0 = time.perf_counter()
    with ResultsStore(results_path) as store:
        pending = [t for t in tasks if t.key not in store]
        outcome = SweepOutcome(Path(results_path), total=len(tasks), skipped=len(tasks) - len(pending))
        pending.sort(key=_expected_cost, reverse=True)
        check_controllers(spec, sorted({t.controller for t in pending}))
        n_workers = workers if workers is not None else default_workers()
        # a batch per worker at least: with few runs per cell, smaller batches keep every worker busy
        size = max(1, min(batch, -(-len(pending) // max(1, n_workers if backend != "ray" else 1))))
        batches = _batches(pending, size)
        if not pending:
            results: Iterable[Result] = ()
        elif backend == "ray":
            results = _iter_ray(batches, workers, address)
        elif n_workers == 1 or len(batches) == 1:
            results = _iter_serial(batches)
        else:
            def on_retry(task: Task, why: str) -> None:
                outcome.retried += 1
                if bar is not None:
                    bar.set_postfix_str(f"{outcome.retried} retried", refresh=False)

            results = _iter_pool(batches, min(n_workers, len(batches)), start_method, retries=retries,
                                 on_retry=on_retry)
        bar = _progress_bar(len(pending), outcome.skipped, enabled=progress and bool(pending))
        try:
            for task, record, error in results:
                if record is None:
                    outcome.failed.append((task.label(), error or "unknown error"))
                else:
                    store.append(record)
                    outcome.completed += 1
                    if on_record is not None:
                        on_record(record)
                if bar is not None:
                    bar.update(1)
                    if outcome.failed:
                        bar.set_postfix_str(f"{len(outcome.failed)} failed", refresh=False)
        except KeyboardInterrupt:
            outcome.interrupted = True
            raise
        finally:
            if bar is not None:
                bar.close()
            close = getattr(results, "close", None)
            if close is not None:
                close()  # stops the pool / Ray at once on an interrupt
            outcome.wall_time_s = time.perf_counter() - t0
    if outcome.failed:
        first_label, first_error = outcome.failed[0]
        raise SweepError(
            f"{len(outcome.failed)} of {len(pending)} runs failed ({outcome.completed} stored in {results_path}); "
            f"first failure, {first_label}:\n{first_error}"
        )
    return outcome


def _progress_bar(total: int, skipped: int, *, enabled: bool):
    if not enabled:
        return None
    try:
        from tqdm.auto import tqdm
    except ImportError:  # pragma: no cover - tqdm is in the experiments extra
        return None
    return tqdm(total=total, unit="run", desc="sweep", dynamic_ncols=True, smoothing=0.05,
                postfix=f"{skipped} already done" if skipped else None)


# ---------------------------------------------------------------------------------------------------- TOML files
_TOML_KEYS = {"controllers", "arenas", "robots", "runs", "first_run", "fidelity", "env", "arm_env", "controller",
              "workers", "results", "backend", "address", "scenario"}


def load_sweep_toml(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read a sweep file; returns SweepSpec keyword arguments plus 'workers', 'results', 'backend', 'address'.

    Example::

        controllers = ["home-route"]
        arenas = ["2x5"]
        robots = [10, 20]
        runs = 5
        fidelity = "reference"
        [env]                   # RelayConfig overrides
        max_cycles = 5000
        [controller.home-route] # options of one controller
        pick_interval_steps = 100
        [arm_env.odneat]        # RelayConfig overrides for one controller's arm only
        actuation_delay_steps = 1

    ``scenario = "maintenance-4x4"`` starts every cell from that scenario (``swarm-relay scenarios``).
    """
    try:
        import tomllib
    except ModuleNotFoundError:  # pragma: no cover - Python 3.10
        try:
            import tomli as tomllib  # type: ignore[no-redef]
        except ModuleNotFoundError:
            raise SweepError("reading TOML on Python 3.10 needs tomli: pip install tomli") from None
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))  # TOML is UTF-8, whatever the locale
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{p}: not valid TOML: {exc}") from None
    except UnicodeDecodeError:
        raise ValueError(f"{p}: not valid TOML: not UTF-8 text") from None
    except RecursionError:  # the parser recurses per nesting level; a sweep file is 2 levels deep
        raise ValueError(f"{p}: not valid TOML: nested too deeply") from None
    unknown = sorted(set(data) - _TOML_KEYS)
    if unknown:
        raise ValueError(f"{p}: unknown key(s) {', '.join(unknown)}: allowed are {', '.join(sorted(_TOML_KEYS))}")
    out: dict[str, Any] = {k: data[k] for k in ("controllers", "arenas", "robots", "runs", "first_run", "fidelity",
                                                 "workers", "results", "backend", "address", "scenario")
                           if k in data}
    if "env" in data:
        if not isinstance(data["env"], dict):
            raise ValueError(f"{p}: [env] must be a table of RelayConfig fields")
        out["overrides"] = dict(data["env"])
    if "arm_env" in data:
        if not isinstance(data["arm_env"], dict) or not all(isinstance(v, dict) for v in data["arm_env"].values()):
            raise ValueError(f"{p}: [arm_env.NAME] must be tables of RelayConfig fields")
        out["arm_overrides"] = dict(data["arm_env"])
    if "controller" in data:
        if not isinstance(data["controller"], dict) or not all(isinstance(v, dict) for v in data["controller"].values()):
            raise ValueError(f"{p}: [controller.NAME] must be tables of controller options")
        out["controller_options"] = dict(data["controller"])
    return out
