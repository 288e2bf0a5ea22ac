"""Red-team regressions of the controllers: inputs that gave a wrong result silently now get a clear error."""

from __future__ import annotations

import numpy as np
import pytest

from baselines.controllers import make_controller
from swarm_relay_env import FLAG_NAMES, swarm_relay_v0


@pytest.mark.parametrize("name", ["random-walk", "home-route"])
def test_walkers_refuse_flags_that_are_not_bool(name):
    """Integer 0/1 flags were used as robot numbers, not as masks: ``acts[hold] = 0`` stopped robots 0 and 1
    instead of the flagged ones, silently (a 1000 raised a bare IndexError)."""
    env = swarm_relay_v0.parallel_env(n_robots=5, physics="kinematic")
    st = env.reset_arrays(seed=0)
    c = make_controller(name)
    c.reset(env.possible_agents, 0, env.config)
    flags = np.zeros((len(FLAG_NAMES), 5), dtype=np.bool_)
    flags[:, 4] = True  # robot 4 holds both routes (and, for home-route, the longest route in optimal range)
    for bad in (flags.astype(np.int8), flags.astype(np.int64) * 1000, flags.astype(np.float32), flags.tolist()):
        with pytest.raises(TypeError, match="flags must be a bool array"):
            c.act_arrays(st.observations, bad, None)
    acts = c.act_arrays(st.observations, flags, None)
    assert acts[4].tolist() == [0.0, 0.0] and np.abs(acts[:4]).sum(axis=1).all()
