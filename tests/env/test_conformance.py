"""PettingZoo's conformance suite, on the default config and on small ones."""

from __future__ import annotations

import warnings

import pytest

with warnings.catch_warnings():  # pettingzoo.test imports its own deprecated classic envs
    warnings.simplefilter("ignore", DeprecationWarning)
    from pettingzoo.test import (
        api_test,
        max_cycles_test,
        parallel_api_test,
        parallel_seed_test,
        render_test,
        seed_test,
        state_test,
    )
from pettingzoo.utils.conversions import parallel_to_aec

from swarm_relay_env import swarm_relay_v0

# In mode "ir" a robot far from every wall sees all zeros, which api_test reports as a warning: expected there.
_IR_ZEROS = pytest.mark.filterwarnings("ignore:Observation numpy array is all zeros")
SMALL = [
    {"n_robots": 3},
    pytest.param({"arena": "2x5", "n_robots": 10, "observation_mode": "ir"}, marks=_IR_ZEROS),
    {"routing": "exact", "n_robots": 6},
]


def test_parallel_api_default():
    parallel_api_test(swarm_relay_v0.parallel_env(), num_cycles=300)


@pytest.mark.parametrize("kwargs", SMALL)
def test_parallel_api_small(kwargs):
    parallel_api_test(swarm_relay_v0.parallel_env(**kwargs), num_cycles=300)


@pytest.mark.parametrize("kwargs", [{}] + SMALL)
def test_aec_api(kwargs):
    api_test(parallel_to_aec(swarm_relay_v0.parallel_env(**kwargs)), num_cycles=30)
    api_test(swarm_relay_v0.env(**kwargs), num_cycles=30)


@pytest.mark.parametrize("kwargs", [{}, {"n_robots": 4, "motor_noise_sd": 0.05, "ir_noise_sd": 0.05}])
def test_seed(kwargs):
    seed_test(lambda: swarm_relay_v0.env(**kwargs), num_cycles=40)
    parallel_seed_test(lambda: swarm_relay_v0.parallel_env(**kwargs), num_cycles=40)


def test_max_cycles():
    max_cycles_test(swarm_relay_v0)


def test_render_headless():
    render_test(lambda render_mode=None: swarm_relay_v0.env(render_mode=render_mode, n_robots=5))


@pytest.mark.parametrize("kwargs", [{}, pytest.param({"n_robots": 4, "observation_mode": "ir"}, marks=_IR_ZEROS)])
def test_state(kwargs):
    state_test(swarm_relay_v0.env(**kwargs), swarm_relay_v0.parallel_env(**kwargs))


def test_registry():
    import pettingzoo

    import swarm_relay_env

    par = pettingzoo.make("parallel", swarm_relay_env.PARALLEL_ID, n_robots=4)
    assert isinstance(par, swarm_relay_v0.SwarmRelayEnv)
    assert par.config.n_robots == 4
    aec = pettingzoo.make("aec", swarm_relay_env.PARALLEL_ID, n_robots=4)
    aec.reset(seed=1)
    assert aec.possible_agents == [f"thymio_{i}" for i in range(4)]
    swarm_relay_env.register_envs()  # idempotent: no "overriding" warning (warnings are errors)
