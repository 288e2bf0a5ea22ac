"""The ``swarm-relay`` command line: run one episode, sweep the paper's protocol, report, reproduce, train PPO.

::

    swarm-relay run --controller home-route --arena 4x4 --robots 20 --seed 3 [--render human | --video out.gif]
    swarm-relay sweep [--controllers random-walk,home-route] [--arenas 2x5,4x4] [--robots 10,15,20] [--runs 30]
                      [--config sweep.toml] [--results results.jsonl] [--workers N] [--backend ray --address A]
    swarm-relay report RESULTS [RESULTS ...] [--out DIR]
    swarm-relay scenarios                              (the named scenarios; run/sweep --scenario NAME)
    swarm-relay reproduce [--out DIR] [--runs N | --full]
    swarm-relay train-ppo ...

Every command accepts ``--fidelity MODE`` (a named set of env overrides; see ``swarm_relay.sweep.FIDELITY_MODES``)
and ``--set key=value`` (any :class:`~swarm_relay_env.RelayConfig` field; values are parsed as JSON, else kept as
text). Bad input, and files that cannot be written (a read-only directory, a full disk, a file where a directory
should be), give a one-line error and exit status 2; ``SWARM_RELAY_DEBUG=1`` shows tracebacks instead.
"""

from __future__ import annotations

import argparse
import errno
import importlib
import importlib.util
import json
import os
import sys
import time
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

__all__ = ["CLIError", "main", "parse_set"]

DEFAULT_RESULTS = "results/results.jsonl"
DEFAULT_REPRODUCE_DIR = "swarm-relay-results"
#: Runs per cell of ``swarm-relay reproduce`` without ``--full``: 10 keeps it to about a minute on 2 cores.
REPRODUCE_RUNS = 10
#: The fidelity mode of ``swarm-relay reproduce`` ("reproduce the paper"): the profile closest to the reference.
#: Other commands, and ``parallel_env()``, default to the env as shipped ('default').
REPRODUCE_FIDELITY = "paper"


class CLIError(Exception):
    """Bad command-line input: printed as one line, exit status 2."""


# ---------------------------------------------------------------------------------------------------- parsing
def parse_set(items: Sequence[str] | None) -> dict[str, Any]:
    """``["max_cycles=500", "wall_contact=reference"]`` -> ``{"max_cycles": 500, "wall_contact": "reference"}``."""
    out: dict[str, Any] = {}
    for item in items or ():
        key, sep, raw = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise CLIError(f"--set expects key=value (a RelayConfig field), got {item!r}")
        raw = raw.strip()
        if raw in ("True", "False", "None"):
            raw = {"True": "true", "False": "false", "None": "null"}[raw]
        try:
            value = json.loads(raw)
        except (json.JSONDecodeError, RecursionError):
            value = raw
        out[key] = value
    return out


def parse_arm_set(items: Sequence[str] | None) -> dict[str, dict[str, Any]]:
    """``["odneat:actuation_delay_steps=1"]`` -> ``{"odneat": {"actuation_delay_steps": 1}}``."""
    out: dict[str, dict[str, Any]] = {}
    for item in items or ():
        name, sep, rest = item.partition(":")
        name = name.strip()
        if not sep or not name or "=" not in rest:
            raise CLIError(f"--arm-set expects CONTROLLER:KEY=VALUE (a RelayConfig field for one arm), got {item!r}")
        out.setdefault(name, {}).update(parse_set([rest]))
    return out


def _csv(kind: type, name: str):
    def parse(text: str) -> tuple[Any, ...]:
        parts = [p.strip() for p in text.split(",") if p.strip()]
        if not parts:
            raise argparse.ArgumentTypeError(f"{name}: give a comma-separated list")
        try:
            return tuple(kind(p) for p in parts)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name}: {text!r} is not a comma-separated list of {kind.__name__}") from None
    return parse


def _int_at_least(name: str, lowest: int):
    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be an integer, got {text!r}") from None
        if v < lowest:
            raise argparse.ArgumentTypeError(f"{name} must be >= {lowest}, got {v}")
        return v
    return parse


def _positive_int(name: str):
    return _int_at_least(name, 1)


def _nonneg_int(name: str):
    return _int_at_least(name, 0)


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # type: ignore[override]
        self.print_usage(sys.stderr)
        raise CLIError(message)


def _add_env_options(p: argparse.ArgumentParser, default_fidelity: str = "default") -> None:
    from .sweep import FIDELITY_MODES

    p.add_argument("--fidelity", default=None, metavar="MODE",
                   help=f"named env overrides: {', '.join(FIDELITY_MODES)} (default: {default_fidelity})")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a RelayConfig field, e.g. --set max_cycles=2000 (repeatable)")


def build_parser() -> argparse.ArgumentParser:
    from .sweep import DEFAULT_CONTROLLERS

    parser = _Parser(prog="swarm-relay", description="Self-organising Thymio relay swarms: episodes, sweeps, reports.")
    from swarm_relay_env import __version__

    parser.add_argument("--version", action="version", version=f"swarm-relay {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    p = sub.add_parser("run", help="run one episode and print its metrics")
    p.add_argument("--controller", default="home-route", help="controller name (default home-route)")
    p.add_argument("--arena", default=None, help="arena preset: 2x5 or 4x4 (default 4x4; a scenario's own arena)")
    p.add_argument("--robots", type=int, default=None, help="number of robots (default 20; a scenario's own)")
    p.add_argument("--scenario", default=None, metavar="NAME",
                   help="start from a named scenario (swarm-relay scenarios lists them)")
    p.add_argument("--seed", type=_nonneg_int("--seed"), default=2, help="episode seed (default 2 = the paper's run 0)")
    p.add_argument("--render", choices=["human"], default=None, help="show the episode in a window (real time)")
    p.add_argument("--video", type=Path, default=None, metavar="PATH",
                   help="save the episode as .gif (or .mp4 with imageio-ffmpeg), longest home route drawn")
    p.add_argument("--video-every", type=_positive_int("--video-every"), default=10, metavar="K",
                   help="one video frame every K steps (default 10: 1 s of simulated time per frame)")
    p.add_argument("--checkpoint", default=None, help="passed to the controller as checkpoint= (odneat, ppo)")
    p.add_argument("--save-networks", default=None, metavar="DIR",
                   help="passed to the controller as save_networks= (odneat)")
    p.add_argument("--json", action="store_true", help="print the result as one JSON object on the last line")
    _add_env_options(p)

    p = sub.add_parser("sweep", help="run a grid of episodes in parallel into a results file (resumable)")
    p.add_argument("--config", type=Path, default=None, metavar="TOML", help="sweep file (flags override it)")
    p.add_argument("--controllers", type=_csv(str, "--controllers"), default=None,
                   help=f"comma-separated (default {','.join(DEFAULT_CONTROLLERS)})")
    p.add_argument("--arenas", type=_csv(str, "--arenas"), default=None, help="comma-separated (default 2x5,4x4)")
    p.add_argument("--robots", type=_csv(int, "--robots"), default=None, help="comma-separated (default 10,15,20)")
    p.add_argument("--runs", type=_positive_int("--runs"), default=None, help="runs per cell (default 30)")
    p.add_argument("--first-run", type=_nonneg_int("--first-run"), default=None,
                   help="first run index (default 0; run r uses seed r + 2)")
    p.add_argument("--results", type=Path, default=None, help=f"results file (default {DEFAULT_RESULTS})")
    p.add_argument("--scenario", default=None, metavar="NAME",
                   help="every cell starts from this scenario (its arena and group size unless --robots)")
    _add_pool_options(p)
    _add_env_options(p)
    _add_arm_option(p)

    sub.add_parser("scenarios", help="list the named scenarios (name, then what it is)")

    p = sub.add_parser("report", help="tables, Welch t-tests and box plots of results files")
    p.add_argument("results", nargs="+", type=Path, help="results file(s) written by 'swarm-relay sweep'")
    p.add_argument("--out", type=Path, default=None, help="output directory (default: beside the first file)")
    p.add_argument("--no-plots", action="store_true", help="skip the box plots")
    p.add_argument("--quiet", action="store_true", help="do not print the report")

    p = sub.add_parser("reproduce", help="the paper's protocol for the controllers that exist, then the report")
    p.add_argument("--out", type=Path, default=Path(DEFAULT_REPRODUCE_DIR),
                   help=f"output directory (default {DEFAULT_REPRODUCE_DIR})")
    p.add_argument("--runs", type=_positive_int("--runs"), default=None,
                   help=f"runs per cell (default {REPRODUCE_RUNS}; the paper: 30; 100+ for medians that carry a "
                        "claim)")
    p.add_argument("--full", action="store_true", help="30 runs per cell, as the paper")
    p.add_argument("--controllers", type=_csv(str, "--controllers"), default=None,
                   help="default: random-walk, home-route, and odneat / ppo where they can be built")
    _add_pool_options(p)
    _add_env_options(p, REPRODUCE_FIDELITY)
    _add_arm_option(p)
    p.add_argument("--no-plots", action="store_true", help="skip the box plots")

    sub.add_parser("train-ppo", help="train the PPO baseline (swarm_relay.train_ppo)", add_help=False)
    return parser


def _add_arm_option(p: argparse.ArgumentParser) -> None:
    p.add_argument("--arm-set", action="append", default=[], metavar="CONTROLLER:KEY=VALUE",
                   help="override a RelayConfig field for one controller's arm only, e.g. "
                        "--arm-set odneat:actuation_delay_steps=1 (repeatable)")


def _add_pool_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--workers", type=_positive_int("--workers"), default=None, help="worker processes (default: all cores)")
    p.add_argument("--backend", choices=["process", "ray"], default=None, help="process pool (default) or ray")
    p.add_argument("--address", default=None, help="Ray cluster address (with --backend ray; default: start locally)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


# ---------------------------------------------------------------------------------------------------- commands
def _controller_kwargs(args: argparse.Namespace) -> dict[str, Any]:
    kw: dict[str, Any] = {}
    if getattr(args, "checkpoint", None) is not None:
        kw["checkpoint"] = args.checkpoint
    if getattr(args, "save_networks", None) is not None:
        kw["save_networks"] = args.save_networks
    return kw


def _make_controller(name: str, kwargs: dict[str, Any]):
    from baselines import controller_names, make_controller

    known = controller_names()
    if name not in known:
        raise CLIError(f"unknown controller {name!r}: known controllers are {', '.join(known)}")
    try:
        return make_controller(name, **kwargs)
    except TypeError as exc:
        for k in kwargs:
            if repr(k) in str(exc) or f"'{k}'" in str(exc):
                flag = "--" + k.replace("_", "-")
                raise CLIError(f"controller {name!r} does not accept {flag}") from None
        raise
    except ImportError as exc:
        raise CLIError(f"controller {name!r} cannot be built: {exc}") from None


def _check_cell(arena: str, robots: int) -> None:
    from swarm_relay_env import ARENAS

    if arena not in ARENAS:
        raise CLIError(f"unknown arena {arena!r}: allowed values are {', '.join(ARENAS)}")
    if robots < 1:
        raise CLIError(f"--robots must be >= 1, got {robots}")


def cmd_run(args: argparse.Namespace) -> int:
    from baselines.evaluate import run_episode
    from swarm_relay_env.numba_cache import project_compile_seconds

    from .results import code_version
    from .sweep import build_config

    if args.scenario is not None:
        from .sweep import scenario_arena

        _check_scenario(args.scenario)
        own = scenario_arena(args.scenario)
        if args.arena is not None and args.arena != own:
            raise CLIError(f"scenario {args.scenario!r} has its own arena ({own}): leave --arena out")
        args.arena = own
        if args.robots is None:
            from swarm_relay_env import scenario_config

            args.robots = scenario_config(args.scenario).n_robots
        if args.robots < 1:
            raise CLIError(f"--robots must be >= 1, got {args.robots}")
    else:
        args.arena = "4x4" if args.arena is None else args.arena
        args.robots = 20 if args.robots is None else args.robots
        _check_cell(args.arena, args.robots)
    if args.render and args.video:
        raise CLIError("--render human and --video cannot be combined: pick one")
    fidelity = args.fidelity or "default"
    cfg = build_config(args.arena, args.robots, fidelity=fidelity, overrides=parse_set(args.set),
                       controller=args.controller, scenario=args.scenario)
    controller = _make_controller(args.controller, _controller_kwargs(args))
    on_step = None
    render_mode = None
    video = None
    video_error: list[str] = []
    if args.video is not None:
        if args.video.suffix.lower() not in (".gif", ".mp4"):
            raise CLIError(f"--video must end in .gif or .mp4, got {args.video.name!r}")
        video = _open_video(args.video)  # before the episode: an unwritable path fails now, not after it
        render_mode = "rgb_array"
        every = args.video_every

        def on_step(env: Any) -> None:
            if video_error or not (env.step_count % every == 0 or not env.agents):
                return
            try:
                video.append(env.render())  # streamed: one frame in memory, not the episode's
            except Exception as exc:  # noqa: BLE001 - the episode goes on; the metrics are printed, then this
                video_error.append(_describe_error(exc))
    elif args.render == "human":
        render_mode = "human"
    compiled_before = project_compile_seconds()
    try:
        result = run_episode(controller, cfg, args.seed, render_mode=render_mode, on_step=on_step)
    except BaseException as exc:
        if video is not None:
            video.discard()
        if render_mode == "human" and type(exc).__name__ == "error":  # pygame.error: no display
            raise CLIError(f"cannot open a window ({exc}); use --video out.gif on a machine without a display") from None
        raise
    if video is not None:
        if video_error:
            video.discard()
        else:
            try:
                video.close()
            except Exception as exc:  # noqa: BLE001 - reported after the metrics
                video_error.append(_describe_error(exc))
                video.discard()
    out = result.to_dict()
    if out.get("maintenance") is None:
        out.pop("maintenance", None)  # only runs that track it have the field (as the results records)
    if args.scenario is not None:
        out["scenario"] = args.scenario
    out["fidelity"] = fidelity
    from baselines import controller_identity

    opts = _controller_kwargs(args)
    out["code_version"] = code_version(cfg, fidelity=fidelity,
                                       controller_options={**opts, **controller_identity(args.controller, **opts)})
    if args.video is not None and not video_error:
        out["video"] = str(args.video)
    status = "connected" if result.connected else f"never connected (censored at {cfg.max_cycles})"
    where = f"scenario {args.scenario} ({args.arena})" if args.scenario else args.arena
    print(f"{args.controller} on {where} with {args.robots} robots, seed {args.seed} ({fidelity} fidelity):")
    print(f"  time to connectivity: {result.time_to_connectivity} steps ({status})")
    print(f"  distance travelled:   {result.distance_m:.2f} m")
    print(f"  collisions:           {result.collisions} robot-steps")
    compiled = project_compile_seconds() - compiled_before
    note = (f" ({compiled:.2f} s of it compiling numba kernels: once, later runs load them)"
            if compiled >= 0.05 else "")
    print(f"  wall time:            {result.wall_time_s:.2f} s for {result.steps} steps{note}")
    if result.maintenance is not None:
        for line in _maintenance_lines(result.maintenance):
            print(line)
    if video is not None and not video_error:
        print(f"  video:                {args.video} ({video.frames} frames)")
    scalars = {k: v for k, v in result.extra.items() if isinstance(v, (int, float, str)) and not isinstance(v, bool)}
    if scalars:  # the controller's own summary (odNEAT: controllers generated, genomes received/accepted, ...)
        print(f"  {args.controller}:")
        width = max(len(k) for k in scalars) + 1
        for k, v in scalars.items():
            print(f"    {k + ':':<{width}} {v}")
    if args.json:
        print(json.dumps(out, sort_keys=True))
    if video_error:
        raise CLIError(f"the video {str(args.video)!r} could not be written ({video_error[0]}); "
                       "the episode's metrics above are complete")
    return 0


def _maintenance_lines(m: dict[str, Any]) -> list[str]:
    """The maintenance metrics of ``run`` as text lines."""
    def f(x: Any, digits: int = 2) -> str:
        return "-" if x is None else (f"{x:.{digits}f}" if isinstance(x, float) else str(x))

    out = ["  maintenance:"]
    if m["first_connection_step"] is None:
        return [*out, "    never connected"]
    out += [
        f"    connected after the first connection: {100 * m['connected_fraction']:.1f} % of steps",
        f"    disconnections:       {m['disconnections']} (mean {f(m['mean_disconnection_steps'], 1)} steps"
        + (", still disconnected at the end)" if m["disconnected_at_end"] else ")"),
        (f"    fault events:         {m['failures']} ({m['breaking_failures']} broke the chain; mean repair "
        f"{f(m['mean_repair_steps'], 1)} steps)"),
        (f"    relays in use:        {f(m['relays_in_use_mean'], 2)} (minimum {m['min_relays']}; above the minimum "
         f"at each sample: {f(m['relays_over_min_mean'], 2)})"),
        (f"    Fiedler value:        mean {f(m['fiedler_mean'], 4)}, min {f(m['fiedler_min'], 4)} "
        f"({len(m['samples'])} samples)"),
        f"    cut vertices:         mean {f(m['cut_vertices_mean'], 2)}",
    ]
    return out


def _check_scenario(name: str) -> None:
    from swarm_relay_env.scenarios import get_scenario

    try:
        get_scenario(name)
    except ValueError as exc:
        raise CLIError(str(exc)) from None


def cmd_scenarios(args: argparse.Namespace) -> int:
    """One line per scenario: its name, then what it is."""
    from swarm_relay_env.scenarios import SCENARIOS

    width = max(len(n) for n in SCENARIOS)
    for name, sc in SCENARIOS.items():
        print(f"{name:<{width}}  {sc.summary}")
    return 0


def _os_error_text(exc: OSError) -> str:
    """One line for an OS error: what, where, and what to do about the common ones."""
    what = exc.strerror or str(exc) or type(exc).__name__
    names = [os.fspath(n) for n in (exc.filename, exc.filename2) if n is not None]
    where = f": {' -> '.join(repr(n) for n in names)}" if names else ""
    hint = {
        errno.ENOSPC: "the disk is full: free some space or write elsewhere",
        errno.EDQUOT: "the disk quota is exhausted: free some space or write elsewhere",
        errno.EACCES: "no permission to write there: choose another path",
        errno.EPERM: "no permission to write there: choose another path",
        errno.EROFS: "the file system is read-only: choose another path",
        errno.ENOTDIR: "a file is in the way where a directory is needed",
        errno.EEXIST: "a file is in the way where a directory is needed",
        errno.EISDIR: "a directory is in the way where a file is needed",
    }.get(exc.errno or -1)
    return f"{what}{where}" + (f" ({hint})" if hint else "")


def _describe_error(exc: BaseException) -> str:
    if isinstance(exc, OSError):
        return _os_error_text(exc)
    return f"{type(exc).__name__}: {exc}"


def _open_video(path: Path) -> Any:
    from .video import VideoError, open_video

    try:
        return open_video(path, fps=10)
    except VideoError as exc:
        raise CLIError(str(exc)) from None
    except OSError as exc:
        raise CLIError(f"--video {str(path)!r} cannot be written: {_os_error_text(exc)}") from None


def _sweep_settings(args: argparse.Namespace) -> tuple[dict[str, Any], dict[str, Any]]:
    """(SweepSpec kwargs, run options) from a TOML file and flags; flags win."""
    from .sweep import load_sweep_toml

    spec: dict[str, Any] = {}
    opts: dict[str, Any] = {}
    if getattr(args, "config", None) is not None:
        if not args.config.is_file():
            raise CLIError(f"sweep file {str(args.config)!r} does not exist")
        data = load_sweep_toml(args.config)
        for k in ("workers", "results", "backend", "address"):
            if k in data:
                opts[k] = data.pop(k)
        spec.update(data)
    for name in ("controllers", "arenas", "robots", "runs", "first_run", "fidelity", "scenario"):
        v = getattr(args, name, None)
        if v is not None:
            spec[name] = v
    overrides = {**spec.get("overrides", {}), **parse_set(args.set)}
    if overrides:
        spec["overrides"] = overrides
    arms = {k: dict(v) for k, v in spec.get("arm_overrides", {}).items()}
    for name, fields in parse_arm_set(getattr(args, "arm_set", None)).items():
        arms.setdefault(name, {}).update(fields)
    if arms:
        spec["arm_overrides"] = arms
    for name in ("workers", "backend", "address"):
        v = getattr(args, name, None)
        if v is not None:
            opts[name] = v
    if getattr(args, "results", None) is not None:
        opts["results"] = args.results
    return spec, opts


def _run_sweep(spec_kwargs: dict[str, Any], opts: dict[str, Any], results: Path, *, progress: bool) -> Any:
    from baselines import controller_names
    from swarm_relay_env import ARENAS

    from .sweep import SweepSpec, run_sweep

    known = controller_names()
    for c in spec_kwargs.get("controllers", ()):
        if c not in known:
            raise CLIError(f"unknown controller {c!r}: known controllers are {', '.join(known)}")
    if spec_kwargs.get("scenario") is not None:
        _check_scenario(spec_kwargs["scenario"])
    for a in spec_kwargs.get("arenas", ()):
        if a not in ARENAS and spec_kwargs.get("scenario") is None:
            raise CLIError(f"unknown arena {a!r}: allowed values are {', '.join(ARENAS)}")
    for n in spec_kwargs.get("robots", ()):
        if isinstance(n, int) and n < 1:
            raise CLIError(f"--robots must be >= 1, got {n}")
    spec = SweepSpec(**spec_kwargs)
    print(f"sweep: {spec.describe()}: {spec.n_runs} runs -> {results}", file=sys.stderr)
    t0 = time.perf_counter()
    try:
        outcome = run_sweep(spec, results, workers=opts.get("workers"), backend=opts.get("backend", "process"),
                            address=opts.get("address"), progress=progress)
    except KeyboardInterrupt:
        print(f"\nsweep interrupted after {time.perf_counter() - t0:.0f} s: finished runs are saved in {results}; "
              "rerun the same command to resume", file=sys.stderr)
        raise SystemExit(130) from None
    print(f"sweep: {outcome.describe()}", file=sys.stderr)
    return outcome


def cmd_sweep(args: argparse.Namespace) -> int:
    spec, opts = _sweep_settings(args)
    results = Path(opts.get("results", DEFAULT_RESULTS))
    _run_sweep(spec, opts, results, progress=not args.no_progress)
    return 0


def _report_extras(command: str, plots: bool) -> bool:
    """Check the report's optional dependencies before any work: scipy (the t-tests) is needed, matplotlib only
    for the box plots (without it: one warning, the tables only). Returns whether to draw the plots."""
    if importlib.util.find_spec("scipy") is None:
        raise CLIError(f'{command} needs scipy for the Welch t-tests: pip install "swarm-relay[experiments]"')
    if plots and importlib.util.find_spec("matplotlib") is None:
        print('swarm-relay: warning: the box plots need matplotlib, which is not installed: writing the tables only '
              '(pip install "swarm-relay[experiments]" for the plots, or pass --no-plots)', file=sys.stderr)
        return False
    return plots


def cmd_report(args: argparse.Namespace) -> int:
    from .report import write_report

    for p in args.results:
        if not p.is_file():
            raise CLIError(f"results file {str(p)!r} does not exist")
    plots = _report_extras("report", not args.no_plots)
    out = args.out if args.out is not None else args.results[0].parent / "report"
    files = write_report(args.results, out, plots=plots)
    if not args.quiet:
        print(files.text)
    print(f"report: {files.markdown}, {files.summary_csv}, {files.welch_csv}, {len(files.figures)} figure files",
          file=sys.stderr)
    return 0


def reproduce_controllers() -> list[str]:
    """random-walk, home-route and wall-chain (the learned arm's teacher), plus odneat and ppo where
    ``make_controller`` can build them here."""
    from baselines import controller_names, make_controller

    names = [c for c in ("random-walk", "home-route", "wall-chain") if c in controller_names()]
    for extra in ("odneat", "ppo"):
        if extra in controller_names():
            try:
                make_controller(extra)
            except Exception:  # noqa: BLE001, S112 - not buildable here (missing extra or checkpoint): leave it out
                continue
            names.append(extra)
    return names


def cmd_reproduce(args: argparse.Namespace) -> int:
    from .report import write_report

    if args.full and args.runs is not None:
        raise CLIError("--full means 30 runs per cell: give --full or --runs, not both")
    runs = 30 if args.full else (args.runs or REPRODUCE_RUNS)
    plots = _report_extras("reproduce", not args.no_plots)  # before the sweep, not after it
    controllers = list(args.controllers) if args.controllers else reproduce_controllers()
    spec, opts = _sweep_settings(args)
    spec.setdefault("fidelity", REPRODUCE_FIDELITY)
    spec.update({"controllers": tuple(controllers), "runs": runs})
    out = Path(args.out)
    results = out / "results.jsonl"
    _run_sweep(spec, opts, results, progress=not args.no_progress)
    files = write_report([results], out, plots=plots)
    print(files.text)
    print(f"report: {files.markdown} ({len(files.figures)} figure files in {out})", file=sys.stderr)
    return 0


def cmd_train_ppo(argv: Sequence[str]) -> int:
    if importlib.util.find_spec("swarm_relay.train_ppo") is None:
        raise CLIError("train-ppo is not available: swarm_relay.train_ppo is not part of this installation")
    module = importlib.import_module("swarm_relay.train_ppo")
    rc = module.cli_main(list(argv))
    return int(rc or 0)


# ---------------------------------------------------------------------------------------------------- main
def _format_warning(message, category, filename, lineno, file=None, line=None) -> None:
    print(f"swarm-relay: warning: {message}", file=sys.stderr if file is None else file)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``swarm-relay`` console script; returns the exit status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = os.environ.get("SWARM_RELAY_DEBUG", "") not in ("", "0")
    from .results import ResultsFileError, ResultsWarning
    from .sweep import SweepError

    with warnings.catch_warnings():
        warnings.simplefilter("always", ResultsWarning)  # shown to the user as one line, never raised
        warnings.showwarning = _format_warning
        return _main(argv, debug, (CLIError, ResultsFileError, SweepError))


#: printed (to stderr) when a command starts compiling the project's numba kernels: on a cold cache a first run
#: spends most of its time there, silently otherwise
COMPILE_NOTICE = ("swarm-relay: compiling numba kernels for this machine (a first run after an install or an update: "
                  "about half a minute; they are cached, and later runs load them)")


def _announce_compiles() -> None:
    """Print :data:`COMPILE_NOTICE` once, when this process first compiles a kernel of the project (never when
    every kernel loads from numba's disk cache)."""
    from swarm_relay_env.numba_cache import on_first_compile

    on_first_compile(_print_compile_notice)  # (the same function each time: waiting once, printed once)


def _print_compile_notice() -> None:
    try:  # a sweep's progress bar may be on the line: tqdm prints above it (and without a bar, as print does)
        from tqdm import tqdm
    except ImportError:
        print(COMPILE_NOTICE, file=sys.stderr, flush=True)
    else:
        tqdm.write(COMPILE_NOTICE, file=sys.stderr)


def _main(argv: list[str], debug: bool, clean_errors: tuple[type[BaseException], ...]) -> int:
    try:
        if argv and argv[0] == "train-ppo":
            _announce_compiles()
            return cmd_train_ppo(argv[1:])
        parser = build_parser()
        args = parser.parse_args(argv)
        if args.command is None:
            parser.print_help()
            return 2
        if args.command in ("run", "sweep", "reproduce"):
            _announce_compiles()
        if getattr(args, "fidelity", None) is not None:
            from .sweep import FIDELITY_MODES

            if args.fidelity not in FIDELITY_MODES:
                raise CLIError(f"unknown fidelity mode {args.fidelity!r}: allowed values are {', '.join(FIDELITY_MODES)}")
        handler = {"run": cmd_run, "sweep": cmd_sweep, "report": cmd_report, "reproduce": cmd_reproduce,
                   "scenarios": cmd_scenarios}[args.command]
        return handler(args)
    except clean_errors as exc:
        if debug:
            raise
        print(f"swarm-relay: error: {exc}", file=sys.stderr)
        return 2
    except (ValueError, TypeError, KeyError) as exc:  # configuration errors raised at the library boundary
        if debug:
            raise
        msg = exc.args[0] if isinstance(exc, KeyError) and exc.args else exc
        print(f"swarm-relay: error: {msg}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # e.g. swarm-relay report ... | head: stop quietly, as a Unix filter does
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())  # so that the interpreter's final flush cannot fail again
        return 0
    except OSError as exc:  # a read-only directory, a full disk, a file where a directory should be, ...
        if debug:
            raise
        print(f"swarm-relay: error: {_os_error_text(exc)}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover - python -m swarm_relay.cli
    sys.exit(main())
