"""One seed reproduces an episode exactly (10,000 steps, across processes); other seeds differ; obs in space."""

from __future__ import annotations

import hashlib
import subprocess
import sys
import textwrap

import numpy as np

from swarm_relay_env import swarm_relay_v0

ROLLOUT = textwrap.dedent(
    """
    import hashlib, sys
    import numpy as np
    from swarm_relay_env import swarm_relay_v0
    seed, steps, n = int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3])
    env = swarm_relay_v0.parallel_env(n_robots=n, terminate_on_connection=False, max_cycles=steps,
                                      motor_noise_sd=0.05, ir_noise_sd=0.05, broadcast_loss=0.3)
    obs, infos = env.reset(seed=seed)
    act_rng = np.random.default_rng(seed + 1000)
    h = hashlib.sha256()
    while env.agents:
        acts = {a: act_rng.uniform(-1, 1, 2).astype(np.float32) for a in env.agents}
        if env.step_count % 10 == 0:
            env.broadcast(env.agents[0], env.step_count)
        obs, rew, term, trunc, infos = env.step(acts)
        for a in sorted(obs):
            h.update(obs[a].tobytes())
            h.update(np.float64(rew[a]).tobytes())
            h.update(repr(infos[a]["inbox"]).encode())
        h.update(env.poses.tobytes())
    print(h.hexdigest(), env.metrics["distance_m"])
    """
)


def rollout(seed: int, steps: int = 10_000, n: int = 20) -> str:
    out = subprocess.run([sys.executable, "-c", ROLLOUT, str(seed), str(steps), str(n)], capture_output=True,
                         text=True, check=True)
    return out.stdout.strip()


def test_bit_identical_10000_steps_in_two_processes():
    a = rollout(7)
    b = rollout(7)
    assert a == b
    assert rollout(8, steps=200) != rollout(7, steps=200)


def test_same_seed_same_episode_in_process_and_reset_without_seed_continues():
    def run(env, seed):
        env.reset(seed=seed)
        h = hashlib.sha256(env.poses.tobytes())
        for k in range(300):
            acts = {a: np.array([np.sin(k * 0.1 + i), np.cos(k * 0.07 + i)], np.float32)
                    for i, a in enumerate(env.agents)}
            env.step(acts)
            h.update(env.poses.tobytes())
        return h.hexdigest()

    e1, e2 = swarm_relay_v0.parallel_env(n_robots=10), swarm_relay_v0.parallel_env(n_robots=10)
    assert run(e1, 3) == run(e2, 3)
    assert run(e1, 3) != run(e1, 4)
    # reset() without a seed after a seeded reset draws a new, reproducible episode
    e1.reset(seed=3)
    p1 = e1.reset()[0]
    e2.reset(seed=3)
    p2 = e2.reset()[0]
    assert all(np.array_equal(p1[a], p2[a]) for a in p1)


def test_observations_in_space_every_step():
    for kwargs in ({}, {"observation_mode": "ir", "arena": "2x5", "n_robots": 10, "ir_detects_robots": True}):
        env = swarm_relay_v0.parallel_env(terminate_on_connection=False, **kwargs)
        obs, _ = env.reset(seed=1)
        rng = np.random.default_rng(0)
        space = env.observation_space(env.agents[0])
        for _ in range(1500):
            for a, o in obs.items():
                assert space.contains(o), (a, o)
            assert env.state_space.contains(env.state())
            obs, *_ = env.step({a: rng.uniform(-1.5, 1.5, 2).astype(np.float32) for a in env.agents})
