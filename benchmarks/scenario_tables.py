"""docs/scenarios.md: every named scenario with a rendered picture and the results of every built-in controller.

Usage: python benchmarks/scenario_tables.py [--runs 10] [--workers 2] [--results results/scenarios.jsonl]
                                            [--doc docs/scenarios.md] [--scenarios a,b] [--controllers a,b]

Runs ``swarm-relay sweep --scenario NAME`` for each scenario (runs 0..runs-1, seeds 2.., the controllers that can
be built here), all into one resumable results file, renders one frame of a ``home-route`` episode (seed 2) per
scenario into ``docs/img/scenario_<name>.png``, and writes the page from the records. Rerunning it resumes the
sweeps and rewrites the page; with ``--scenarios`` only those sections are rewritten (the others are kept).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def picture(name: str, path: Path) -> str:
    """A frame of home-route on the scenario, from the first of seeds 2..11 whose run connects (else seed 2): for
    a scenario that ends at the first connection that step; with faults 200 steps after the (first) failure, so
    the failed robots show; with a moving Sink half way through the episode; else the last step. Returns a caption."""
    import imageio.v3 as iio

    from baselines import make_controller
    from baselines.evaluate import run_episode
    from swarm_relay_env import SwarmRelayEnv, scenario_config

    cfg = scenario_config(name)
    delay = cfg.fault_after_connection_steps or 0
    for seed in range(2, 12):
        env = SwarmRelayEnv(cfg, render_mode="rgb_array")
        frame: list[tuple[int, np.ndarray, int]] = []

        def on_step(e: SwarmRelayEnv, frame: list = frame) -> None:
            first = e.metrics["first_connection_step"]
            at = None if first is None or cfg.fault_kind == "none" else first + delay + 200
            if cfg.sink_motion != "fixed":  # a moving Sink: half way through, away from its corner
                at = cfg.max_cycles // 2
            if (at is not None and e.step_count == at) or (not e.agents and not frame):
                failed = int(np.count_nonzero(e.faults)) if cfg.fault_kind != "none" else 0
                frame.append((e.step_count, e.render(), failed))

        r = run_episode(make_controller("home-route"), cfg, seed, env=env, on_step=on_step)
        if r.connected:
            break
    path.parent.mkdir(parents=True, exist_ok=True)
    step, img, failed = frame[0]
    iio.imwrite(path, img)
    what = "the first connected step" if cfg.terminate_on_connection and r.connected else "half the episode" if (
        cfg.sink_motion != "fixed") else (
        "the last step" if step == r.steps else f"200 steps after the first failure, {failed} robots failed by then")
    first = f"first connection at step {r.time_to_connectivity}" if r.connected else "never connected"
    return f"home-route, seed {seed}, at {what} (step {step}; {first})"


#: the page's section on interior walls and map files (this script writes the whole page)
MAP_SECTION = [
    "## Obstacles and map files",
    "",
    ("Interior walls are `RelayConfig.obstacles`: segments `(x0, y0, x1, y1)` in arena coordinates (metres, origin "
     "at the arena's centre), all `obstacle_thickness_m` thick (default 0.04 m; a wall is every point within half "
     "of it from its segment); `swarm_relay_env.obstacles.rectangle(x0, y0, x1, y1)` gives a rectangle's four "
     "sides. Every end point must lie inside the arena; an empty tuple (the default) is the paper's empty arena and "
     "costs nothing. The IR rays hit a wall where they enter it, as they hit the arena's walls; "
     "`physics='kinematic'` pushes a robot out of a wall along its normal (with `wall_contact='reference'` / "
     "`'reference-overlap'` the step's translation is undone first), `physics='pymunk'` has each wall as a static "
     "segment (friction and elasticity 0, as the arena's walls); touching a wall is a wall contact; the placement "
     "draws robots that land on a wall again (an error says so when the walls leave no room); the renderer draws "
     "them. `radio_blocked_by_walls=True` cuts every radio link (robot-robot, or robot to Home / Sink) whose "
     "straight line crosses a wall's centre line (line of sight)."),
    "",
    ("A **map file** describes an arena in a few lines (`swarm_relay_env.maps`; "
     "`parallel_env(map=NAME_OR_PATH)`, `make_config(map=...)`; field overrides go on top). One statement per "
     "line, `#` starts a comment, numbers in metres, coordinates measured from the Home corner (x to the right, "
     "y up; Home is (0, 0), Sink the opposite corner (W, H), as in every arena of the env):"),
    "",
    "| statement | meaning |",
    "|---|---|",
    "| `arena W H` | the arena's size (once, before any wall) |",
    "| `wall X0 Y0 X1 Y1` | an interior wall from (X0, Y0) to (X1, Y1) |",
    "| `rect X0 Y0 X1 Y1` | the four sides of the rectangle with those corners |",
    "| `thickness T` | the walls' thickness (`obstacle_thickness_m`) |",
    "| `placement OFFSET SPAN` | the robots' starting square (`placement_offset_m`, `placement_span_m`) |",
    "",
    ("An error names the file and the line (`MapError`, a `ValueError`), e.g. `maze.map, line 4: 'wall' takes 4 "
     "numbers, got 3`. Shipped maps (`swarm_relay_env/maps/`): `corridor-1x10`, `l-corridor`, `room-door`, `maze` "
     "(the scenarios of the same names). The maze, for example:"),
    "",
    "```",
    *(ROOT / "swarm_relay_env" / "maps" / "maze.map").read_text().rstrip().splitlines(),
    "```",
    "",
]


def _q(xs: list[float]) -> str:
    if not xs:
        return "-"
    q1, m, q3 = np.percentile(np.array(xs, dtype=float), [25, 50, 75])
    return f"{m:.0f} [{q1:.0f}, {q3:.0f}]"


def _mean(xs: list) -> str:
    xs = [x for x in xs if x is not None]
    return "-" if not xs else f"{float(np.mean(xs)):.{2 if max(map(abs, xs)) < 1 else 1}f}"


def table(records: list[dict], tracked: bool) -> list[str]:
    from swarm_relay.report import _controller_sort_key, _label

    by: dict[str, list[dict]] = {}
    for r in records:
        by.setdefault(r["controller"], []).append(r)
    head = "| controller | runs | connected | first connection, steps: median [Q1, Q3] |"
    rule = "|---|---|---|---|"
    if tracked:
        head += (" connected after first (%) | breaks | mean break (steps) | fault events (broke chain) | "
                 "mean repair (steps) | unrepaired | relays in use | Fiedler mean | cut vertices |")
        rule += "---|---|---|---|---|---|---|---|---|"
    out = [head, rule]
    for c in sorted(by, key=_controller_sort_key):
        rs = by[c]
        ok = [r for r in rs if r["connected"]]
        row = f"| {_label(c)} | {len(rs)} | {len(ok)} | {_q([r['time_to_connectivity'] for r in ok])} |"
        if tracked:
            ms = [r["maintenance"] for r in ok]
            frac = [100 * m["connected_fraction"] for m in ms]
            row += (f" {_mean(frac)} | {_mean([m['disconnections'] for m in ms])} | "
                    f"{_mean([m['mean_disconnection_steps'] for m in ms])} | "
                    f"{sum(m['failures'] for m in ms)} ({sum(m['breaking_failures'] for m in ms)}) | "
                    f"{_mean([m['mean_repair_steps'] for m in ms])} | {sum(m['unrepaired_failures'] for m in ms)} | "
                    f"{_mean([m['relays_in_use_mean'] for m in ms])} | {_mean([m['fiedler_mean'] for m in ms])} | "
                    f"{_mean([m['cut_vertices_mean'] for m in ms])} |")
        out.append(row)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=10)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--results", type=Path, default=ROOT / "results" / "scenarios.jsonl")
    ap.add_argument("--doc", type=Path, default=ROOT / "docs" / "scenarios.md")
    ap.add_argument("--scenarios", default=None, help="comma-separated (default: all)")
    ap.add_argument("--controllers", default=None, help="comma-separated (default: every one buildable here)")
    args = ap.parse_args(argv)

    from swarm_relay.cli import reproduce_controllers
    from swarm_relay.results import read_results
    from swarm_relay.sweep import SweepSpec, make_tasks, run_sweep
    from swarm_relay_env import SCENARIOS, scenario_config

    names = args.scenarios.split(",") if args.scenarios else list(SCENARIOS)
    controllers = tuple(args.controllers.split(",")) if args.controllers else tuple(reproduce_controllers())
    versions: dict[str, set[str]] = {}
    for name in names:
        spec = SweepSpec(scenario=name, controllers=controllers, runs=args.runs)
        print(f"{name}: {spec.describe()}", file=sys.stderr)
        run_sweep(spec, args.results, workers=args.workers, progress=False)
        versions[name] = {t.code_version for t in make_tasks(spec)}
    records = read_results(args.results).records
    lines = [
        "# Scenarios",
        "",
        ("Named scenarios (`swarm_relay_env.scenarios`; `swarm-relay scenarios` lists them): each is a set of "
        "`RelayConfig` overrides. Use one with `swarm_relay_v0.parallel_env(scenario=NAME)`, "
        "`vector_env(B, scenario=NAME)`, `swarm-relay run --scenario NAME` or `swarm-relay sweep --scenario NAME`; "
        "field overrides go on top (`parallel_env(scenario=NAME, n_robots=10)`)."),
        "",
        ("The maintenance scenarios run a fixed number of steps (`terminate_on_connection=False`) and report the "
        "maintenance metrics (`track_maintenance=True`; definitions and sampling in `swarm_relay_env.maintenance`, "
        "faults in `swarm_relay_env.faults`, the radio model and message loss in `swarm_relay_env.radio`, the "
        "moving Sink in `swarm_relay_env.sink`). The tables below are means over the runs that connected at least once; "
        "*breaks* counts the times the chain broke after its first connection, *fault events* the steps at which "
        "robots failed, *relays in use* the robots on a shortest Home-Sink path (at least the minimum k*), the Fiedler "
        "value the algebraic connectivity of the chain (0 while disconnected), *cut vertices* the robots whose loss "
        "would disconnect Home from Sink."),
        "",
        (f"Each table: {args.runs} runs per controller (run r has seed r + 2), as defined (no fidelity mode; "
        f"`physics='pymunk'`), produced by `python benchmarks/scenario_tables.py --runs {args.runs}` on a shared "
        "2-core machine. Ten runs give a rough picture, not a claim: rerun with more for one."),
        "",
        *MAP_SECTION,
    ]
    # with --scenarios, the other scenarios' sections of the existing page are kept as they are
    kept: dict[str, list[str]] = {}
    if args.scenarios and args.doc.exists():
        cur = None
        for line in args.doc.read_text().splitlines():
            if line.startswith("## `"):
                cur = line[4:line.index("`", 4)]
                kept[cur] = []
            elif line.startswith("## "):
                cur = None
            if cur is not None:
                kept[cur].append(line)
    sections: dict[str, list[str]] = {}
    for name in names:
        sections[name] = section = []
        sc = SCENARIOS[name]
        cfg = scenario_config(name)
        img = args.doc.parent / "img" / f"scenario_{name}.png"
        caption = picture(name, img)
        rs = [r for r in records if r.get("scenario") == name and r["code_version"] in versions[name]]
        k_min, floor = cfg.min_relays, cfg.kinematic_floor_steps
        over = ", ".join(f"`{k}={v!r}`" if k != "obstacles" else f"`obstacles=` {len(v)} walls"
                         for k, v in sc.overrides.items())
        section += [
            f"## `{name}`", "", sc.description, "", f"Overrides: {over}.", "",
            f"![{name}](img/{img.name})", "", f"*{caption}.*", "",
            (f"Bounds: at least k* = {k_min} relays (ceil(D / r) - 1 for D = {cfg.chain_length_m:.2f} m, "
             f"r = {cfg.comm_range_m:g} m); kinematic floor {floor} steps to the first connection (the farthest "
             "relay covers D - r at 0.2 m/s)."
             + (" The walls block the radio here: D is the shortest Home-Sink path that crosses no wall "
                "(`RelayConfig.chain_length_m`), which a chain of line-of-sight links cannot beat."
                if cfg.obstacles and cfg.radio_blocked_by_walls else "")
             + (f" Episode length {cfg.max_cycles} steps." if not cfg.terminate_on_connection else
                f" Step budget {cfg.max_cycles}; a run that never connects is counted as not connected.")),
            "",
        ]
        section += table(rs, cfg.track_maintenance)
        section.append("")
    for name in SCENARIOS:
        if name in sections:
            lines += sections[name]
        elif name in kept:
            lines += [*kept[name], ""] if kept[name][-1] else kept[name]
    args.doc.write_text("\n".join(lines).rstrip() + "\n")
    print(f"wrote {args.doc}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
