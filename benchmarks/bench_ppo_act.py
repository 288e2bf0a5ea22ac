"""What acting costs the PPO arm per env step, next to the env step it drives.

Usage: python benchmarks/bench_ppo_act.py [--policy PATH] [--steps 2000] [--repeats 3]

For each paper cell (fidelity ``paper``, the protocol ``swarm-relay reproduce`` runs the arm with): one episode's
first ``--steps`` steps (``terminate_on_connection=False``) are replayed four ways, alternately, best of
``--repeats``:

* ``env``: ``env.step_arrays`` alone, with the actions the policy chose (recorded once);
* ``act``: ``PPOController.act_arrays`` alone on the recorded observations (a numpy forward pass per decision,
  the decision held for ``action_repeat`` steps in between): the arm's acting cost per env step;
* ``act every step``: the same forward pass at every step (``action_repeat`` 1): the cost of one decision;
* ``torch every step``: the actor's torch forward pass under ``torch.inference_mode`` at every step, as the
  controller did before (clamped and converted to numpy), with ``--torch-threads`` threads (default 1: with
  torch's default of one thread per core, on a loaded 2-core machine, each call waits for the other thread).

Numbers vary with machine load: compare as ratios within one run.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

CELLS = ("2x5:10", "2x5:15", "2x5:20", "4x4:10", "4x4:15", "4x4:20")


def _best(fn, reps: int) -> float:
    return min(fn() for _ in range(reps))


def bench(policy: str | None, cell: str, steps: int, repeats: int) -> dict[str, float]:
    import torch

    from baselines.ppo import PPOController
    from baselines.ppo.envs import fidelity_overrides
    from swarm_relay_env import SwarmRelayEnv, paper_preset

    arena, n = cell.split(":")
    cfg = dataclasses.replace(paper_preset(arena, int(n)), **fidelity_overrides("paper"),
                              terminate_on_connection=False, max_cycles=steps + 1)
    env = SwarmRelayEnv(cfg)
    ctrl = PPOController(policy)
    st = env.reset_arrays(seed=2)
    ctrl.reset(list(env.agents), 2, cfg)
    obs, flags, actions = [st.observations], [st.flags], []
    for _ in range(steps):
        a = ctrl.act_arrays(obs[-1], flags[-1], None)
        actions.append(a)
        o, _r, _t, _u, f, _i = env.step_arrays(a)
        obs.append(o)
        flags.append(f)

    def run_env() -> float:
        env.reset_arrays(seed=2)
        t = time.perf_counter()
        for a in actions:
            env.step_arrays(a)
        return (time.perf_counter() - t) / steps * 1e6

    def run_act(repeat: int) -> float:
        ctrl.action_repeat = repeat
        ctrl.reset(list(env.agents), 2, cfg)
        t = time.perf_counter()
        for k in range(steps):
            ctrl.act_arrays(obs[k], flags[k], None)
        return (time.perf_counter() - t) / steps * 1e6

    from baselines.ppo import Actor, load_checkpoint
    from baselines.ppo.controller import DEFAULT_POLICY

    repeat = ctrl.action_repeat
    ck = load_checkpoint(policy or DEFAULT_POLICY)
    actor = Actor(len(ctrl.input_names), ck["arch"]["actor_hidden"], 0.0, torch.Generator().manual_seed(0))
    actor.load_state_dict(ck["actor"])
    actor.eval()
    extra = ctrl.extra_inputs

    def run_torch() -> float:
        from baselines.ppo.envs import COLLIDED_ROW, actor_inputs

        prev = np.zeros((int(n), 2), dtype=np.float32)
        t = time.perf_counter()
        for k in range(steps):
            x = actor_inputs(obs[k], flags[k][COLLIDED_ROW], prev, extra) if extra else obs[k]
            with torch.inference_mode():
                prev = actor(torch.from_numpy(x)).clamp(-1.0, 1.0).numpy()
        return (time.perf_counter() - t) / steps * 1e6

    out = {"env": [], "act": [], "act every step": [], "torch every step": []}
    for _ in range(repeats):
        out["env"].append(run_env())
        out["act"].append(run_act(repeat))
        out["act every step"].append(run_act(1))
        out["torch every step"].append(run_torch())
    return {k: min(v) for k, v in out.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--policy", default=None, help="policy file (default: the shipped policy)")
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--torch-threads", type=int, default=1)
    args = ap.parse_args()
    import torch

    torch.set_num_threads(args.torch_threads)
    print(f"{'cell':8} {'env us/step':>12} {'act us/step':>12} {'act every step':>15} {'torch every step':>17}")
    for cell in CELLS:
        r = bench(args.policy, cell, args.steps, args.repeats)
        print(f"{cell:8} {r['env']:12.1f} {r['act']:12.1f} {r['act every step']:15.1f} {r['torch every step']:17.1f}",
              flush=True)


if __name__ == "__main__":
    main()
