"""Render an episode of a built-in controller to a GIF (the longest home route is drawn in blue).

    python examples/record_gif.py --controller home-route --arena 2x5 --robots 20 --seed 2 --out episode.gif
"""

from __future__ import annotations

import argparse
import dataclasses

from baselines import make_controller
from baselines.evaluate import run_episode
from swarm_relay_env import paper_preset


def main(argv: list[str] | None = None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--controller", default="home-route")
    ap.add_argument("--arena", default="2x5", choices=["2x5", "4x4"])
    ap.add_argument("--robots", type=int, default=20)
    ap.add_argument("--seed", type=int, default=2)
    ap.add_argument("--steps", type=int, default=10_000)
    ap.add_argument("--every", type=int, default=20, help="keep one frame every this many steps")
    ap.add_argument("--out", default="episode.gif")
    args = ap.parse_args(argv)
    import imageio.v2 as imageio

    frames = []

    def grab(env):
        if env.step_count % args.every == 0 or not env.agents:
            frames.append(env.render())

    cfg = dataclasses.replace(paper_preset(args.arena, args.robots), max_cycles=args.steps)
    result = run_episode(make_controller(args.controller), cfg, seed=args.seed, on_step=grab,
                         render_mode="rgb_array")
    imageio.mimsave(args.out, frames, duration=0.08, loop=0)
    print(f"{len(frames)} frames -> {args.out}; time to connectivity {result.time_to_connectivity} steps")
    return result


if __name__ == "__main__":
    main()
