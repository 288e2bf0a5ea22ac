"""Property-based fuzzing of the env API (Hypothesis): random valid configs, hostile actions (dtypes, shapes,
NaN / inf, None, strings), resets with odd seeds and options, copies, broadcasts, writes into returned arrays,
step / step_arrays interleavings, and the batched env. Every call must either work or raise a clear Python error;
nothing may crash the process.

The property runs in a subprocess (``test_fuzz_runs_without_crashing_the_process``), so that a segfault fails
that test instead of killing pytest; ``SWARM_RELAY_FUZZ_INNER=1`` runs it in-process.
"""

from __future__ import annotations

import copy
import os
import subprocess
import sys
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from swarm_relay_env import swarm_relay_v0

INNER = os.environ.get("SWARM_RELAY_FUZZ_INNER") == "1"
#: what a refused call may raise: clear Python errors, never a crash or a numba TypingError
REFUSALS = (ValueError, TypeError, KeyError, RuntimeError, AttributeError, IndexError)

configs = st.fixed_dictionaries({
    "physics": st.sampled_from(["kinematic", "pymunk"]),
    "n_robots": st.integers(1, 10) | st.sampled_from([np.int64(4), np.int32(2)]),
    "arena": st.sampled_from(["2x5", "4x4"]),
    "routing": st.sampled_from(["propagate", "sequential", "exact"]),
    "observation_mode": st.sampled_from(["ir", "ir+comm"]),
    "wall_contact": st.sampled_from(["slide", "reference", "reference-overlap"]),
    "motor_noise_sd": st.sampled_from([0.0, 0.05]),
    "ir_noise_sd": st.sampled_from([0.0, 0.03]),
    "actuation_delay_steps": st.integers(0, 3),
    "max_cycles": st.integers(1, 25),
    "terminate_on_connection": st.booleans(),
    "broadcast_loss": st.sampled_from([0.0, 0.5]),
    "broadcast_range_m": st.sampled_from([None, 0.5]),
    "ir_detects_robots": st.booleans(),
    "comm_range_m": st.sampled_from([1.0, 2.5]),
    "track_maintenance": st.booleans(),
    "faults": st.sampled_from(["none", "scheduled", "after-connection", "hazard"]),
    "fault_kind": st.sampled_from(["robot", "radio", "wheel"]),
    "fault_targets": st.sampled_from(["any", "chain"]),
    "fault_count": st.integers(1, 10),
    "fault_at": st.integers(1, 20),
    # interior walls that fit both arenas and miss the placement square
    "obstacles": st.sampled_from([(), ((-0.9, 0.0, 0.3, 0.0),), ((-0.9, 0.0, 0.3, 0.0), (0.5, 0.5, 0.5, 1.5),
                                                                (0.5, 1.5, -0.5, 1.5))]),
    "radio_blocked_by_walls": st.booleans(),
    "radio_model": st.sampled_from(["disc", "log-distance"]),
    "radio_shadowing_sd_db": st.sampled_from([0.0, 4.0]),
    "radio_shadowing_corr": st.sampled_from([0.0, 0.9, 1.0]),
    "route_loss": st.sampled_from([0.0, 0.3, 1.0]),
    "sink_motion": st.sampled_from(["fixed", "path", "random-waypoint"]),
    "sink_path_mode": st.sampled_from(["loop", "ping-pong"]),
    "sink_range_m": st.sampled_from([None, 1.5]),
}).map(lambda c: _valid(c))


def _valid(c):
    """The drawn dictionary as valid config fields (combinations the config refuses are mapped to valid ones)."""
    c = dict(c)
    if c["physics"] == "pymunk" and c["wall_contact"] == "reference-overlap":
        c["wall_contact"] = "reference"  # 'reference-overlap' is a kinematic mode
    faults, kind, targets = c.pop("faults"), c.pop("fault_kind"), c.pop("fault_targets")
    count, at = min(c.pop("fault_count"), int(c["n_robots"])), c.pop("fault_at")
    if faults == "scheduled":
        c.update(fault_kind=kind, fault_targets=targets, fault_count=count, fault_at_step=at,
                 fault_interval_steps=at % 3)
    elif faults == "after-connection":
        c.update(fault_kind=kind, fault_targets=targets, fault_count=count, fault_after_connection_steps=at)
    elif faults == "hazard":
        c.update(fault_kind=kind, fault_targets=targets, fault_hazard=0.2)
    if c["radio_model"] == "disc":  # the shadowing fields belong to the log-distance model
        del c["radio_shadowing_sd_db"], c["radio_shadowing_corr"]
    else:
        c["sink_range_m"] = None  # a disc-model range
    if c["routing"] == "exact":
        c["route_loss"] = 0.0  # no messages to lose
    mode = c.pop("sink_path_mode")
    if c["sink_motion"] == "path":
        hw, hh = (1.0, 2.5) if c["arena"] == "2x5" else (2.0, 2.0)
        c.update(sink_path=((hw, hh), (-hw, 0.0), (0.0, -hh)), sink_path_mode=mode, sink_speed_mps=0.5)
    elif c["sink_motion"] == "random-waypoint":
        c["sink_speed_mps"] = 0.5
    return c

_DTYPES = ["f2", "f4", "f8", ">f4", ">f8", "i1", "i8", ">i4", "u1", "?", "c8", "O", "U3"]
_VALUES = st.sampled_from([0.0, 0.5, -1.0, 1.0, 7.5, -1e30, 1e300, np.nan, np.inf, -np.inf])


@st.composite
def actions(draw, n):
    kind = draw(st.sampled_from(["good", "good", "good", "dtype", "shape", "values", "junk"]))
    if kind == "junk":
        return draw(st.sampled_from([None, "go", 3, [1, 2], [[0, 0]] * n, {"x": 1}, object()]))
    shape = (n, 2)
    if kind == "shape":
        shape = draw(st.sampled_from([(n + 1, 2), (n, 3), (2,), (), (1, n, 2), (0, 2)]))
    arr = np.asarray(draw(st.lists(_VALUES if kind == "values" else st.floats(-2, 2), min_size=int(np.prod(shape)),
                                   max_size=int(np.prod(shape)))), dtype=np.float64).reshape(shape)
    dtype = draw(st.sampled_from(_DTYPES)) if kind in ("dtype", "values") else draw(st.sampled_from(["f4", "f8"]))
    try:
        with np.errstate(all="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return arr.astype(dtype)
    except (ValueError, TypeError, OverflowError):
        return arr


ops = st.lists(st.sampled_from(["step", "step", "step_arrays", "step_arrays", "reset", "copy", "broadcast",
                                "write", "edit", "config"]), min_size=1, max_size=12)


def _check_obs(env, obs):
    arr = np.stack(list(obs.values())) if isinstance(obs, dict) else obs
    assert arr.dtype == np.float32 and np.isfinite(arr).all()
    assert (arr >= 0.0).all() and (arr <= 1.0).all()
    assert arr.shape == (env.config.n_robots, env.layout.size)


def _call(fn, *args, **kwargs):
    try:
        return fn(*args, **kwargs)
    except REFUSALS:
        return None


@pytest.mark.skipif(not INNER, reason="run in a subprocess by test_fuzz_runs_without_crashing_the_process")
@settings(max_examples=70, deadline=None, suppress_health_check=list(HealthCheck), derandomize=True)
@given(cfg=configs, script=ops, data=st.data())
def test_env_api_never_crashes(cfg, script, data):
    env = swarm_relay_v0.parallel_env(**cfg)
    n = int(cfg["n_robots"])
    seed = data.draw(st.sampled_from([0, 1, 12345, None]))
    obs, _infos = env.reset(seed=seed)
    _check_obs(env, obs)
    for op in script:
        if op == "step":
            a = data.draw(actions(n))
            acts = a if not isinstance(a, np.ndarray) or a.shape != (n, 2) else dict(zip(env.possible_agents, a))
            out = _call(env.step, acts)
            if out is not None:
                _check_obs(env, out[0])
        elif op == "step_arrays":
            out = _call(env.step_arrays, data.draw(actions(n)))
            if out is not None:
                _check_obs(env, out.observations)
        elif op == "reset":
            s = data.draw(st.sampled_from([None, 3, -1, 2**70, 1.5, "x", np.int64(9), True]))
            opt = data.draw(st.sampled_from([None, {}, {"poses": None}, {"poses": np.zeros((n, 3))},
                                             {"poses": "bad"}, {"poses": np.full((n, 3), np.nan)}, "opts"]))
            out = _call(env.reset, seed=s, options=opt)
            if out is not None:
                _check_obs(env, out[0])
        elif op == "copy":
            twin = _call(copy.deepcopy, env)
            if twin is not None:
                env = twin
        elif op == "broadcast":
            _call(env.broadcast, data.draw(st.sampled_from(["thymio_0", f"thymio_{n}", "x", 0])), {"p": 1})
        elif op == "write":
            net = _call(getattr, env, "network")
            if net is not None:
                for name in ("route", "length", "adj", "dist"):
                    _call(getattr(net, name).__setitem__, Ellipsis, 10**9)
            ir = _call(getattr, env, "ir")
            if ir is not None:
                ir[...] = np.nan  # a copy: the env never reads it
        elif op == "edit":
            if env.agents:
                env.agents = env.agents[:-1]
                _call(env.step, {a: np.zeros(2) for a in env.agents})
                env.agents = list(env.possible_agents)
        elif op == "config":
            _call(setattr, env, "config", env.config)
    # the batched env with the same config: hostile actions and resets
    venv = swarm_relay_v0.vector_env(num_envs=2, **cfg)
    venv.reset(seed=data.draw(st.sampled_from([None, 4, [1, 2]])))
    for _ in range(3):
        a = data.draw(actions(n))
        _call(venv.step_arrays, np.stack([a, a]) if isinstance(a, np.ndarray) and a.dtype != object else a)


@pytest.mark.skipif(INNER, reason="the subprocess runs the property itself")
def test_fuzz_runs_without_crashing_the_process():
    env = dict(os.environ, SWARM_RELAY_FUZZ_INNER="1")
    out = subprocess.run([sys.executable, "-m", "pytest", "-o", "addopts=", "-q", "-p", "no:cacheprovider", "-x",
                          __file__],
                         capture_output=True, text=True, env=env, timeout=600, check=False)
    assert out.returncode == 0, (out.returncode, out.stdout[-4000:], out.stderr[-2000:])
    assert "1 passed" in out.stdout
