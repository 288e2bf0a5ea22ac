"""Benchmark: one 10,000-step odNEAT episode with 20 robots, split into the env part and the controller part.

    python benchmarks/bench_odneat_episode.py                      # 2x5, 20 robots, 3 repeats
    python benchmarks/bench_odneat_episode.py --arena 4x4 --robots 10 --repeats 5 --steps 10000
    python benchmarks/bench_odneat_episode.py --compare dicts          # same-run ratio of the dict loop
    python benchmarks/bench_odneat_episode.py --set physics=kinematic  # an env override for every episode
    python benchmarks/bench_odneat_episode.py --compare kinematic      # pymunk and kinematic physics, alternating

The loop is :func:`baselines.evaluate.run_episode`'s (``act_arrays``, broadcast ``outgoing()``,
``env.step_arrays``; ``--dicts``: ``act`` and ``env.step`` with the per-agent dicts, the same episode; odNEAT in
:class:`odneat.OdneatSwarm`) with
``terminate_on_connection=False``, so every episode runs the full length, as the reference's timing
(docs/task.md §7: odNEAT with 20 robots 9.7 s, 1,030 steps/s; 10 robots 5.1 s). "env" is the env step
(physics, IR, routes, observations, message delivery, and with ``--dicts`` the infos); "controller" is the act
call + ``outgoing`` + ``env.broadcast`` (odNEAT, the energy rule, the override, building actions). A warm-up
episode first loads the numba caches.

Each repeat prints wall time and CPU time (``time.process_time``: what this process itself used, so less
sensitive to other processes on a shared machine). The summary takes the median over repeats; the controller
share is a ratio within each run, so it survives a busy machine better than absolute times. The split needs five
clock reads per step (about 1 us); every repeat therefore also runs the same episode once through
:func:`baselines.evaluate.run_episode` itself, untimed inside, and ``plain`` is that episode's wall time: the
number to compare with the target (<= 0.5 s for 20 robots).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time

#: ``--compare`` variants: (per-agent dict loop, env overrides on top of --set)
VARIANTS = {"arrays": (False, {}), "dicts": (True, {}), "kinematic": (False, {"physics": "kinematic"}),
            "pymunk": (False, {"physics": "pymunk"})}


def plain_episode(arena: str, n_robots: int, steps: int, seed: int, overrides: dict) -> float:
    """Wall time of the same episode through run_episode (no per-step clocks)."""
    from baselines.evaluate import run_episode
    from baselines.odneat_controller import OdneatController
    from swarm_relay_env import make_config

    cfg = make_config(arena=arena, n_robots=n_robots, max_cycles=steps, terminate_on_connection=False, **overrides)
    return run_episode(OdneatController(), cfg, seed).wall_time_s


def episode(arena: str, n_robots: int, steps: int, seed: int, dicts: bool = False,
            overrides: dict | None = None) -> dict[str, float]:
    """One full-length episode; returns the wall/CPU split (seconds) and step counts."""
    from baselines.odneat_controller import OdneatController
    from swarm_relay_env import SwarmRelayEnv, make_config

    cfg = make_config(arena=arena, n_robots=n_robots, max_cycles=steps, terminate_on_connection=False,
                      **(overrides or {}))
    env = SwarmRelayEnv(cfg)
    ctrl = OdneatController()
    clock = time.perf_counter
    wall0, cpu0 = clock(), time.process_time()
    if dicts:
        inputs = env.reset(seed=seed)
        act = ctrl.act

        def advance(actions):
            obs, _r, _te, _tr, infos = env.step(actions)
            return obs, infos
    else:
        start = env.reset_arrays(seed=seed)
        inputs = (start.observations, start.flags, start.inboxes)
        act = ctrl.act_arrays

        def advance(actions):
            obs, _r, _te, _tr, flags, inboxes = env.step_arrays(actions)
            return obs, flags, inboxes
    ctrl.reset(list(env.agents), seed, env.config)
    t_ctrl = t_env = 0.0
    cpu_ctrl = 0.0
    n = 0
    while env.agents:
        t0, c0 = clock(), time.process_time()
        actions = act(*inputs)
        for agent, payload in ctrl.outgoing().items():
            env.broadcast(agent, payload)
        t1, c1 = clock(), time.process_time()
        inputs = advance(actions)
        t2 = clock()
        t_ctrl += t1 - t0
        cpu_ctrl += c1 - c0
        t_env += t2 - t1
        n += 1
    ctrl.on_episode_end()
    extra = ctrl.summary()
    wall, cpu = clock() - wall0, time.process_time() - cpu0
    return {
        "steps": n, "wall_s": wall, "cpu_s": cpu, "env_s": t_env, "controller_s": t_ctrl,
        "controller_cpu_s": cpu_ctrl, "controller_share": t_ctrl / (t_ctrl + t_env),
        "controllers_generated": extra["controllers_generated"], "genomes_received": extra["genomes_received"],
        "hidden_nodes_end": extra["hidden_nodes_end"],
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--arena", default="2x5", choices=["2x5", "4x4"])
    p.add_argument("--robots", type=int, default=20)
    p.add_argument("--steps", type=int, default=10_000)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--seed", type=int, default=2)
    p.add_argument("--dicts", action="store_true", help="drive act/env.step with the per-agent dicts instead")
    p.add_argument("--compare", default="",
                   help="comma-separated variants also run in every repeat, alternating with the main one, for "
                        "same-run CPU-time ratios: dicts (the per-agent dict loop), "
                        "kinematic / pymunk (that physics)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="a RelayConfig override for every episode, e.g. --set physics_substeps=2 (repeatable)")
    p.add_argument("--json", action="store_true", help="also print the summary as one JSON line")
    args = p.parse_args(argv)

    from swarm_relay.cli import CLIError, parse_set

    try:
        overrides = parse_set(args.set)  # the CLI's own parser: JSON values, else strings
    except CLIError as exc:
        p.error(str(exc))
    compare = [v for v in args.compare.split(",") if v]
    for v in compare:
        if v not in VARIANTS or v == "arrays":
            p.error(f"--compare: unknown variant {v!r} (allowed: {', '.join(k for k in VARIANTS if k != 'arrays')})")
    t0 = time.perf_counter()
    # warm-up: imports and numba caches, past the first replacements (maturation: 500 cycles) and receptions
    for dicts, extra in [(args.dicts, {})] + [VARIANTS[v] for v in compare]:
        episode(args.arena, args.robots, min(args.steps, 1200), args.seed, dicts, {**overrides, **extra})
    print(f"warm-up (imports, numba cache load): {time.perf_counter() - t0:.2f} s")
    rows = []
    ratios: dict[str, list[float]] = {v: [] for v in compare}
    for r in range(args.repeats):
        row = episode(args.arena, args.robots, args.steps, args.seed + r, args.dicts, overrides)
        if not args.dicts:
            row["plain_s"] = plain_episode(args.arena, args.robots, args.steps, args.seed + r, overrides)
        rows.append(row)
        for v in compare:
            dicts, extra = VARIANTS[v]
            other = episode(args.arena, args.robots, args.steps, args.seed + r, dicts, {**overrides, **extra})
            ratios[v].append(other["cpu_s"] / row["cpu_s"])
            print(f"repeat {r}: variant {v}: cpu {other['cpu_s']:.3f} s, env {other['env_s']:.3f} s, controller "
                  f"{other['controller_s']:.3f} s: {ratios[v][-1]:.2f} x the main run")
        plain = f"plain {row['plain_s']:.3f} s, " if "plain_s" in row else ""
        print(f"repeat {r}: {row['steps']} steps, {plain}wall {row['wall_s']:.3f} s (cpu {row['cpu_s']:.3f} s), "
              f"env {row['env_s']:.3f} s, controller {row['controller_s']:.3f} s "
              f"({100 * row['controller_share']:.1f} %), {row['steps'] / row['wall_s']:.0f} steps/s, "
              f"{row['controllers_generated']} controllers, {row['genomes_received']} genomes received")

    def med(key: str) -> float:
        return statistics.median(row[key] for row in rows)

    summary = {
        "arena": args.arena, "n_robots": args.robots, "steps": args.steps, "repeats": args.repeats,
        "loop": "dicts" if args.dicts else "arrays", "overrides": overrides,
        "wall_s": round(med("wall_s"), 3), "cpu_s": round(med("cpu_s"), 3), "env_s": round(med("env_s"), 3),
        "controller_s": round(med("controller_s"), 3), "controller_share": round(med("controller_share"), 3),
        "env_us_per_step": round(med("env_s") / args.steps * 1e6, 1),
        "controller_us_per_step": round(med("controller_s") / args.steps * 1e6, 1),
        "steps_per_s": round(args.steps / med("wall_s")),
        "plain_s": round(med("plain_s"), 3) if not args.dicts else None,
        "plain_s_min": round(min(row["plain_s"] for row in rows), 3) if not args.dicts else None,
        "load_average_1min": round(os.getloadavg()[0], 2),
    }
    if summary["plain_s"] is not None:
        print(f"median of {args.repeats}: plain episode (run_episode) {summary['plain_s']} s "
              f"(fastest {summary['plain_s_min']} s)")
    print(f"median of {args.repeats}: wall {summary['wall_s']} s (cpu {summary['cpu_s']} s), "
          f"{summary['steps_per_s']} steps/s; env {summary['env_us_per_step']} us/step, controller "
          f"{summary['controller_us_per_step']} us/step ({100 * summary['controller_share']:.1f} % of the loop); "
          f"load average {summary['load_average_1min']}")
    for v, vals in ratios.items():
        summary[f"{v}_cpu_ratio"] = round(statistics.median(vals), 3)
        print(f"variant {v} / main run (CPU time, median over repeats): {summary[f'{v}_cpu_ratio']}")
    print("reference (docs/task.md §7): odNEAT 20 robots 9.7 s (1,030 steps/s), 10 robots 5.1 s")
    if args.json:
        print(json.dumps(summary, sort_keys=True))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
