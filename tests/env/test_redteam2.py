"""Red-team regressions of the env: each input below once crashed the process, corrupted an env's state or gave a
wrong result silently; now it works or is refused with a clear error. The crashing ones run in a subprocess, so
that a regression fails the test instead of killing pytest."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import numpy as np
import pytest

from swarm_relay_env import swarm_relay_v0


def _run_isolated(code: str, timeout: float = 120.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True,
                          timeout=timeout, check=False)


def test_num_envs_is_fixed_for_the_env_life():
    """``venv.num_envs = 1`` on a 2-arena env made the next reset reset arena 0 only and return a (1,) reset mask
    with (2, N, D) observations, silently; ``= 50`` made reset fail half done (an IndexError after two arenas)."""
    venv = swarm_relay_v0.vector_env(num_envs=2, n_robots=3, physics="kinematic")
    venv.reset(seed=0)
    for value in (1, 50, 2):
        with pytest.raises(AttributeError, match="num_envs is fixed for the env's life"):
            venv.num_envs = value
    assert venv.num_envs == 2
    st = venv.step_arrays(np.zeros((2, 3, 2), np.float32))
    assert st.observations.shape[0] == 2 and st.reset.shape == (2,)
