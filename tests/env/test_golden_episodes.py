"""Episodes of the single env hashed bit for bit, pinned to the digests the env gave before the batched step
(issue 14) replaced its four step variants: the one step path must reproduce them exactly, both physics, with
noise, broadcasts, the reference wall contact and every routing mode."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from swarm_relay_env import swarm_relay_v0

CASES = {
    "pymunk-default": ({"n_robots": 12}, "step"),
    "pymunk-noise-2x5": ({"arena": "2x5", "n_robots": 9, "motor_noise_sd": 0.05, "ir_noise_sd": 0.05,
                          "broadcast_loss": 0.3, "broadcast_range_m": 1.2, "wall_contact": "reference"}, "step"),
    "pymunk-arrays-exact": ({"n_robots": 10, "routing": "exact", "observation_mode": "ir"}, "arrays"),
    "kinematic-default": ({"physics": "kinematic", "n_robots": 20}, "step"),
    "kinematic-noise-seq": ({"physics": "kinematic", "n_robots": 8, "routing": "sequential", "motor_noise_sd": 0.1,
                             "ir_noise_sd": 0.02, "ir_detects_robots": True, "wall_contact": "reference",
                             "reward_time": 0.001}, "step"),
    "kinematic-arrays": ({"physics": "kinematic", "arena": "2x5", "n_robots": 15}, "arrays"),
    "kinematic-delay": ({'physics': 'kinematic', 'n_robots': 10, 'actuation_delay_steps': 2}, "arrays"),
    "pymunk-delay-noise": ({'n_robots': 8, 'actuation_delay_steps': 1, 'motor_noise_sd': 0.05}, "step"),
}


def episode_digest(kwargs: dict, mode: str, steps: int = 300) -> str:
    env = swarm_relay_v0.parallel_env(terminate_on_connection=False, max_cycles=steps, **kwargs)
    h = hashlib.sha256()
    rng = np.random.default_rng(11)
    for seed in (3, None):  # a seeded episode, then the next one of the same seed sequence
        if mode == "step":
            obs, infos = env.reset(seed=seed)
            h.update(repr(infos).encode())
        else:
            st = env.reset_arrays(seed=seed)
            h.update(st.observations.tobytes() + st.flags.tobytes())
        k = 0
        while env.agents:
            acts = rng.uniform(-1.2, 1.2, (len(env.agents), 2)).astype(np.float32 if k % 2 else np.float64)
            if k % 7 == 0:
                env.broadcast(env.agents[k % len(env.agents)], ("m", k))
            if mode == "step":
                obs, rew, term, trunc, infos = env.step(dict(zip(env.agents, acts)))
                for a in obs:
                    h.update(obs[a].tobytes() + np.float64(rew[a]).tobytes())
                h.update(repr((term, trunc, infos)).encode())
            else:
                st = env.step_arrays(acts)
                h.update(st.observations.tobytes() + st.rewards.tobytes() + st.flags.tobytes())
                h.update(repr((st.terminated, st.truncated, None if st.inboxes is None else list(st.inboxes))).encode())
            h.update(env.poses.tobytes() + env.ray_distances.tobytes() + repr(env.metrics).encode())
            k += 1
    return h.hexdigest()


GOLDEN: dict[str, str] = {
    "kinematic-arrays": "106872a1b919736222a295c6083ae9c238887906ed133063ac070175823959b5",
    "kinematic-default": "be14192fbc4d5ee3f23420dac23ddf7f4c89a372e17f47898bf82b0c6bc95761",
    "kinematic-noise-seq": "8a33341814179096dfa012c5ab3a96ed5e2a2a6dbe539d2e5c2c3234bc25b052",
    "pymunk-arrays-exact": "a75b83b53b50d4f372d5bae74899bc98042fb5fae77b842796453b2df71c99d0",
    "pymunk-default": "8c7422a16941818b13cc59ffa18002da4548863d8f602bfe63b49ac8e27ca0af",
    "pymunk-noise-2x5": "39eb36d400d312d98ad732bcf99b468b1dce5954eff74a3ef2bb331371828b99",
    "kinematic-delay": "3ad26346870058c70db936021f2d9741c7e0af58f72fb859be6cf6c941939bb3",
    "pymunk-delay-noise": "468237360d8b5d2636159ac9cd6660e5a99cfaa947ba5c9e4e42843c2c075174",
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_episode_matches_the_pinned_digest(name):
    kwargs, mode = CASES[name]
    assert episode_digest(kwargs, mode) == GOLDEN[name]
