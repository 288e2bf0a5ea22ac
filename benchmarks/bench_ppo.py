"""PPO training throughput: the batched env (``baselines/ppo/`` now) against the sub-process vector env it
replaced (``VecRelay``, read from git), in the same run, on the same env code.

The old path is ``baselines/ppo.py`` of ``--base`` (default: the parent of the commit that removed ``VecRelay``),
run from a temporary copy of this tree's ``baselines/`` with that one file swapped in, so both paths step the same
env (this tree's ``swarm_relay_env``). Each training runs in its own process (the old one spawns its workers), the
paths alternate for ``--rounds`` rounds, and the learning curves (every ``progress.csv`` column but the timings)
are compared: with ``torch_threads=1`` they must be identical. ``--new-at REV`` also times the new path of REV's
``baselines/`` (read from git, on this tree's env code): a before/after of a learner change in the same run, its
curve checked with the others. ``--new-tree DIR`` times the new path of another checkout (its ``baselines/`` and its
env code, e.g. a ``git worktree`` of the commit before a change to both), its curve checked too.

Reported per run: wall time of ``train()`` (after imports), steady-state throughput (env steps of updates 2..n over
their rollout + update time, so the first update's JIT-cache load and worker start-up are left out) and the
rollout part alone. Before the timed rounds each path trains one untimed update (``--no-warmup``: not), so numba's
cache of the old tree's copy is compiled outside the timings.

``--default-recipe REV`` instead times ``swarm-relay train-ppo`` with its defaults (the shipped policy's run:
cloning, 49 PPO updates, 6 periodic evaluations) on this tree against the tree of ``REV`` (its ``baselines/`` read
from git, the same env code), alternating, and checks that both give the same curve, the same final weights and
an exported policy with the weights of ``baselines/data/ppo_policy.pt``.

    python benchmarks/bench_ppo.py [--total-steps 30720] [--rounds 2] [--threads 1 2]
                                   [--variant num_envs=24,num_steps=32] [--new-at REV] [--new-tree DIR]
                                   [--json out.json]
    python benchmarks/bench_ppo.py --default-recipe 46aaa31 [--rounds 2]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TIMING = ("wall_time_s", "steps_per_s", "rollout_s", "update_s")

RUNNER = r"""
import dataclasses, json, sys, time
from baselines import ppo
kw = json.loads(sys.argv[1])
# this tree's recipe defaults changed after VecRelay went: both paths train the recipe of its time
kw = {**getattr(ppo, "LEGACY_RECIPE", {}), **kw}
if __name__ == "__main__":
    t = time.perf_counter()
    r = ppo.train(ppo.PPOConfig(**kw))
    wall = time.perf_counter() - t
    print("RESULT " + json.dumps({"wall_s": wall, "global_step": r.global_step, "curve": r.curve,
                                  "module": ppo.__file__}))
"""


def _git(*args: str) -> str:
    return subprocess.run(["git", *args], cwd=ROOT, check=True, capture_output=True, text=True).stdout.strip()


def default_base() -> str:
    """The parent of the commit that removed ``class VecRelay`` from baselines/ppo.py."""
    commits = _git("log", "--format=%H", "-S", "class VecRelay", "--", "baselines/ppo.py").split()
    if not commits:
        raise SystemExit("no commit in this history removed VecRelay: pass --base REV")
    return commits[0] + "^"


def old_tree(base: str, where: Path) -> Path:
    """A copy of this tree's baselines/ with ppo.py as of ``base``; returns the directory to put on PYTHONPATH."""
    pkg = where / "baselines"
    shutil.copytree(ROOT / "baselines", pkg, ignore=shutil.ignore_patterns("__pycache__", "data"))
    src = _git("show", f"{base}:baselines/ppo.py")
    if "class VecRelay" not in src:
        raise SystemExit(f"baselines/ppo.py of {base} has no VecRelay: pass the commit before it was removed")
    shutil.rmtree(pkg / "ppo", ignore_errors=True)  # the package this tree has instead: it would shadow ppo.py
    (pkg / "ppo.py").write_text(src)
    return where


def run(kw: dict, pythonpath: str, out_dir: Path) -> dict:
    kw = {**kw, "out_dir": str(out_dir)}
    env = {**os.environ, "PYTHONPATH": pythonpath}
    p = subprocess.run([sys.executable, "-c", RUNNER, json.dumps(kw)], check=False, cwd=out_dir.parent, env=env,
                       capture_output=True, text=True)
    if p.returncode != 0:
        raise SystemExit(f"training failed ({pythonpath}):\n{p.stderr[-3000:]}")
    line = next(x for x in p.stdout.splitlines() if x.startswith("RESULT "))
    res = json.loads(line[7:])
    steady = res["curve"][1:] or res["curve"]
    per_update = res["curve"][0]["global_step"]
    t_steady = sum(r["rollout_s"] + r["update_s"] for r in steady)
    res["steady_steps_per_s"] = per_update * len(steady) / t_steady
    res["rollout_steps_per_s"] = per_update * len(steady) / sum(r["rollout_s"] for r in steady)
    res["update_s"] = statistics.median(r["update_s"] for r in steady)
    res["steps_per_s"] = res["global_step"] / res["wall_s"]
    return res


def _curve(res: dict) -> list[dict]:
    return [{k: v for k, v in r.items() if k not in TIMING} for r in res["curve"]]


DEFAULT_RUNNER = r"""
import csv, hashlib, json, subprocess, sys, time
from pathlib import Path
import torch
out = Path(sys.argv[1])
t = time.perf_counter()
subprocess.run([sys.executable, "-m", "swarm_relay.cli", "train-ppo", "--out-dir", str(out), "--export",
                str(out / "policy.pt"), "--no-progress"], check=True, capture_output=True)
wall = time.perf_counter() - t
rows = list(csv.DictReader(open(out / "progress.csv")))
evals = list(csv.DictReader(open(out / "eval.csv")))
timing = ("wall_time_s", "steps_per_s", "rollout_s", "update_s")

def digest(path, key):
    d = torch.load(path, weights_only=True)[key]
    return hashlib.sha256(b"".join(d[k].numpy().tobytes() for k in sorted(d))).hexdigest()

print("RESULT " + json.dumps({
    "wall_s": wall, "rollout_s": sum(float(r["rollout_s"]) for r in rows),
    "update_s": sum(float(r["update_s"]) for r in rows), "eval_s": sum(float(r["wall_time_s"]) for r in evals),
    "curve": [{k: v for k, v in r.items() if k not in timing} for r in rows],
    "evals": [{k: v for k, v in r.items() if k != "wall_time_s"} for r in evals],
    "final": digest(out / "final.pt", "actor") + digest(out / "final.pt", "critic"),
    "policy": digest(out / "policy.pt", "actor"), "shipped": digest(ROOT_POLICY, "actor")}))
"""


def default_recipe(rev: str, rounds: int, as_json: str | None) -> dict:
    """Time ``swarm-relay train-ppo`` (defaults) on this tree against the tree of ``rev``; see the module doc."""
    rows: dict[str, list[dict]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        tmp_p = Path(tmp)
        (tmp_p / "before").mkdir()
        tar = subprocess.run(["git", "archive", rev, "baselines"], cwd=ROOT, check=True,
                             capture_output=True).stdout
        subprocess.run(["tar", "-x", "-C", str(tmp_p / "before")], input=tar, check=True)
        runner = DEFAULT_RUNNER.replace("ROOT_POLICY", repr(str(ROOT / "baselines" / "data" / "ppo_policy.pt")))
        paths = [("before", f"{tmp_p / 'before'}{os.pathsep}{ROOT}"), ("after", str(ROOT))]
        for rnd in range(rounds):
            for name, pp in paths:
                out = tmp_p / f"{name}_{rnd}"
                p = subprocess.run([sys.executable, "-c", runner, str(out)], check=False, cwd=tmp_p,
                                   env={**os.environ, "PYTHONPATH": pp}, capture_output=True, text=True)
                if p.returncode != 0:
                    raise SystemExit(f"training failed ({name}):\n{p.stderr[-3000:]}")
                res = json.loads(next(x for x in p.stdout.splitlines() if x.startswith("RESULT "))[7:])
                rows.setdefault(name, []).append(res)
                print(f"round {rnd} {name:6s} wall {res['wall_s']:6.1f} s  rollout {res['rollout_s']:5.1f} s  "
                      f"update {res['update_s']:5.1f} s  evaluation {res['eval_s']:4.1f} s", flush=True)
    every = rows["before"] + rows["after"]
    same = {k: all(r[k] == every[0][k] for r in every) for k in ("curve", "evals", "final", "policy")}
    same["policy_is_shipped"] = all(r["policy"] == r["shipped"] for r in every)
    med = {name: {k: statistics.median(r[k] for r in rs) for k in ("wall_s", "rollout_s", "update_s", "eval_s")}
           for name, rs in rows.items()}
    summary = {"rev": _git("rev-parse", "--short", rev), "rounds": rounds, "identical": same, "paths": med}
    print(f"\ntrain-ppo defaults, {_git('rev-parse', '--short', rev)} (before) vs this tree (after), median of "
          f"{rounds} rounds; identical: {same}\n")
    print("| tree | wall s | rollout s | update s | evaluation s | ratio (wall) |")
    print("|---|---|---|---|---|---|")
    for name, m in med.items():
        print(f"| {name} | {m['wall_s']:.1f} | {m['rollout_s']:.1f} | {m['update_s']:.1f} | {m['eval_s']:.1f} | "
              f"{med['before']['wall_s'] / m['wall_s']:.2f} |")
    if as_json:
        Path(as_json).write_text(json.dumps(summary, indent=1))
    return summary


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--total-steps", type=int, default=30_720, help="env steps per training (3,072 per update)")
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--base", default=None, help="git revision whose baselines/ppo.py has VecRelay")
    ap.add_argument("--old-workers", type=int, default=2, help="the old path's num_workers (its default: 2)")
    ap.add_argument("--threads", type=int, nargs="+", default=[1],
                    help="torch_threads of the new path (1: the recipe's; 2 uses both cores for the learner)")
    ap.add_argument("--variant", action="append", default=[], metavar="K=V,K=V",
                    help="also time the new path with these PPOConfig overrides (e.g. num_envs=24,num_steps=32: "
                         "the same batch per update from four arenas per scenario; a different recipe)")
    ap.add_argument("--new-at", action="append", default=[], metavar="REV",
                    help="also time the new path of REV's baselines/ (read from git; this tree's env code), e.g. "
                         "the commit before a change to baselines/ppo")
    ap.add_argument("--new-tree", action="append", default=[], metavar="DIR",
                    help="also time the new path of the checkout DIR (its baselines/ and swarm_relay_env), e.g. a "
                         "git worktree of the commit before a change to the env and the learner")
    ap.add_argument("--no-warmup", action="store_true", help="time from the first round (no untimed update)")
    ap.add_argument("--default-recipe", default=None, metavar="REV",
                    help="time `swarm-relay train-ppo` (defaults) on this tree against the tree of REV instead")
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    if args.default_recipe:
        return default_recipe(args.default_recipe, args.rounds, args.json)

    base = args.base or default_base()
    kw = {"total_steps": args.total_steps, "eval_interval": 0, "checkpoint_interval": 1000}
    rows: dict[str, list[dict]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        tmp_p = Path(tmp)
        old_pp = f"{old_tree(base, tmp_p / 'old')}{os.pathsep}{ROOT}"
        new_pp = str(ROOT)
        runs = [("old", old_pp, {**kw, "num_workers": args.old_workers})]
        runs += [(f"new t{t}", new_pp, {**kw, "torch_threads": t}) for t in args.threads]
        for rev in args.new_at:
            where = tmp_p / f"at_{rev}"
            where.mkdir()
            tar = subprocess.run(["git", "archive", rev, "baselines"], cwd=ROOT, check=True,
                                 capture_output=True).stdout
            subprocess.run(["tar", "-x", "-C", str(where)], input=tar, check=True)
            runs.append((f"new at {rev}", f"{where}{os.pathsep}{ROOT}", {**kw, "torch_threads": 1}))
        for d in args.new_tree:
            tree = Path(d).resolve()
            if not (tree / "baselines" / "ppo").is_dir() or not (tree / "swarm_relay_env").is_dir():
                raise SystemExit(f"{tree} is no checkout with baselines/ppo/ and swarm_relay_env/")
            runs.append((f"new tree {tree.name}", str(tree), {**kw, "torch_threads": 1}))
        for v in args.variant:
            over = {k: json.loads(x) for k, x in (item.split("=", 1) for item in v.split(","))}
            runs.append((f"new {v}", new_pp, {**kw, **over}))
        if not args.no_warmup:  # one update per path, untimed: numba's cache of the old tree's copy
            for name, pp, k in runs:
                run({**k, "total_steps": 1}, pp, tmp_p / f"warmup_{name.replace(' ', '_')}")
        for rnd in range(args.rounds):
            for name, pp, k in runs:
                res = run(k, pp, tmp_p / f"{name.replace(' ', '_')}_{rnd}")
                rows.setdefault(name, []).append(res)
                print(f"round {rnd} {name:8s} wall {res['wall_s']:7.1f} s  {res['steps_per_s']:7.0f} steps/s  "
                      f"steady {res['steady_steps_per_s']:7.0f} steps/s  rollout {res['rollout_steps_per_s']:7.0f} "
                      f"steps/s  update {res['update_s']:.3f} s", flush=True)
    old, new = rows["old"][0], rows["new t1"][0]
    checked = [name for name in rows if name in ("old", "new t1") or name.startswith(("new at ", "new tree "))]
    same = _curve(old) == _curve(new) and all(_curve(r) == _curve(old) for name in checked for r in rows[name])
    summary = {"base": _git("rev-parse", "--short", base), "total_steps": args.total_steps, "rounds": args.rounds,
               "old_workers": args.old_workers, "curves_identical_threads_1": same, "paths": {}}
    print(f"\nbase {summary['base']}, {args.total_steps} env steps per training, median of {args.rounds} rounds; "
          f"curves identical (torch_threads=1): {same}\n")
    print("| path | wall s | env steps/s (wall) | steady env steps/s | rollout env steps/s | update s | ratio (wall) "
          "| ratio (steady) |")
    print("|---|---|---|---|---|---|---|---|")
    med = {name: {k: statistics.median(r[k] for r in rs) for k in
                  ("wall_s", "steps_per_s", "steady_steps_per_s", "rollout_steps_per_s", "update_s")}
           for name, rs in rows.items()}
    for name, m in med.items():
        ratio_w = m["steps_per_s"] / med["old"]["steps_per_s"]
        ratio_s = m["steady_steps_per_s"] / med["old"]["steady_steps_per_s"]
        summary["paths"][name] = {**m, "ratio_wall": ratio_w, "ratio_steady": ratio_s}
        print(f"| {name} | {m['wall_s']:.1f} | {m['steps_per_s']:.0f} | {m['steady_steps_per_s']:.0f} | "
              f"{m['rollout_steps_per_s']:.0f} | {m['update_s']:.3f} | {ratio_w:.2f} | {ratio_s:.2f} |")
    if args.json:
        Path(args.json).write_text(json.dumps(summary, indent=1))
    del old, new
    return summary


if __name__ == "__main__":
    main()
