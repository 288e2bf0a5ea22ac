"""Write your own decentralised controller in a few lines and evaluate it on the paper's metric.

A RobotController sees only its own observation and its own infos entry (neighbours, routes, inbox). This one
drives away from Home until it is in optimal range on the longest home route, then stops.

    python examples/custom_controller.py [--arena 2x5] [--robots 20] [--seed 2] [--steps 10000]
"""

from __future__ import annotations

import argparse

import numpy as np

from baselines.base import PerRobot, RobotController
from baselines.evaluate import run_episode
from swarm_relay_env import paper_preset
from swarm_relay_env.observations import IR_NAMES


class StopWhenSpaced(RobotController):
    def reset(self, robot_index, rng, env_config):
        self.rng = rng
        self.turn = 0

    def act(self, observation, info):
        if info["on_longest_home_route"] and info["in_optimal_range"]:
            return np.zeros(2, np.float32)  # hold the relay position
        front = observation[: len(IR_NAMES) - 2]
        if front.max() > 0.2 or self.turn > 0:  # a wall ahead: turn for a while
            self.turn = self.turn - 1 if self.turn > 0 else int(self.rng.integers(5, 20))
            return np.array([1.0, -1.0], np.float32)
        return np.array([1.0, 0.9], np.float32)


def main(argv: list[str] | None = None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--arena", default="2x5", choices=["2x5", "4x4"])
    ap.add_argument("--robots", type=int, default=20)
    ap.add_argument("--seed", type=int, default=2)
    ap.add_argument("--steps", type=int, default=10_000)
    args = ap.parse_args(argv)
    import dataclasses

    cfg = dataclasses.replace(paper_preset(args.arena, args.robots), max_cycles=args.steps)
    result = run_episode(PerRobot(StopWhenSpaced, name="stop-when-spaced"), cfg, seed=args.seed)
    print(f"connected: {result.connected}, time to connectivity: {result.time_to_connectivity} steps, "
          f"distance: {result.distance_m:.1f} m, collisions: {result.collisions}")
    return result


if __name__ == "__main__":
    main()
