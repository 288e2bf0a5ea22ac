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


def test_num_envs_and_autoreset_mode_are_fixed_for_the_env_life():
    """``venv.num_envs = 1`` on a 2-arena env made the next reset reset arena 0 only and return a (1,) reset mask
    with (2, N, D) observations, silently; ``= 50`` made reset fail half done (an IndexError after two arenas)."""
    venv = swarm_relay_v0.vector_env(num_envs=2, n_robots=3, physics="kinematic")
    venv.reset(seed=0)
    for value in (1, 50, 2):
        with pytest.raises(AttributeError, match="num_envs is fixed for the env's life"):
            venv.num_envs = value
    assert venv.num_envs == 2
    # "bogus" (or "disabled") behaved as "disabled" while metadata, which Gymnasium's wrappers read, said next_step
    with pytest.raises(AttributeError, match="autoreset_mode is fixed for the env's life"):
        venv.autoreset_mode = "bogus"
    assert venv.autoreset_mode == "next_step"
    st = venv.step_arrays(np.zeros((2, 3, 2), np.float32))
    assert st.observations.shape[0] == 2 and st.reset.shape == (2,)


def test_editing_possible_agents_cannot_remap_robots():
    """``env.possible_agents`` was the env's own list: permuting it made reset hand robot 0's observation to
    thymio_2 and step drive robot 0 with thymio_2's action (silently); appending or removing an agent made every
    later step fail with "the batched step's buffers are inconsistent (an internal error)"."""
    env = swarm_relay_v0.parallel_env(n_robots=3, physics="kinematic", terminate_on_connection=False)
    ref = swarm_relay_v0.parallel_env(n_robots=3, physics="kinematic", terminate_on_connection=False)
    env.possible_agents.reverse()
    env.possible_agents.append("thymio_3")
    assert env.possible_agents == ["thymio_0", "thymio_1", "thymio_2"]
    with pytest.raises(AttributeError, match="possible_agents is fixed for the env's life"):
        env.possible_agents = ["thymio_2", "thymio_1", "thymio_0"]
    obs, _ = env.reset(seed=0)
    want, _ = ref.reset(seed=0)
    assert list(obs) == list(want) and all(obs[a].tobytes() == want[a].tobytes() for a in want)
    act = {"thymio_0": np.array([1.0, 0.5]), "thymio_1": np.zeros(2), "thymio_2": np.array([-1.0, 1.0])}
    got, want = env.step(act)[0], ref.step(act)[0]
    assert all(got[a].tobytes() == want[a].tobytes() for a in want)


def test_agents_replaced_by_an_array_is_refused_with_the_edited_agents_error():
    env = swarm_relay_v0.parallel_env(n_robots=3, physics="kinematic")
    env.reset(seed=0)
    env.agents = np.array(env.agents)  # was: "The truth value of an array ... is ambiguous"
    for step in (lambda: env.step_arrays(np.zeros((3, 2))), lambda: env.step(dict.fromkeys(env.possible_agents,
                                                                                            np.zeros(2)))):
        with pytest.raises(RuntimeError, match="env.agents was edited"):
            step()


def test_an_int_too_large_for_a_float_is_a_config_error_not_an_overflow():
    """``dt_s=10**400`` (``swarm-relay run --set dt_s=1000...0``: valid JSON) raised OverflowError from the config's
    check, which neither the env's callers nor the CLI word as a configuration error (a traceback); the same for
    every float field, an obstacle's or a Sink waypoint's coordinate."""
    import dataclasses

    from swarm_relay_env import RelayConfig, make_config

    big = 10**400
    floats = [f.name for f in dataclasses.fields(RelayConfig) if f.type in ("float", "float | None")]
    assert len(floats) > 20
    for name in floats:
        for v in (big, -big):
            with pytest.raises(ValueError, match=f"RelayConfig.{name}="):
                make_config(**{name: v})
    with pytest.raises(ValueError, match=r"obstacles\[0\] is invalid: the coordinates must be finite"):
        make_config(obstacles=[[0, 0, big, 1]])
    with pytest.raises(ValueError, match="sink_path="):
        make_config(sink_motion="path", sink_path=[[0, 0], [big, 1]])
    with pytest.raises(TypeError, match=r"obstacles\[0\] must be 4 numbers"):
        make_config(obstacles=["0011"])  # was the wall (0, 0, 1, 1), from the string's characters



def test_ir_readings_checks_poses_and_the_geometry_it_indexes():
    """``ir_readings`` handed poses and a SensorGeometry's arrays to its kernel unchecked: (N, 2) poses read past
    the array (the heading of the last robot), a ``geom.mount_cs`` with more rows than the readings' columns wrote
    past ``out`` (a segfault), ``top_k`` above the rays per sensor averaged uninitialised memory."""
    out = _run_isolated("""
        import numpy as np
        from swarm_relay_env import make_config
        from swarm_relay_env.sensors import SensorGeometry, ir_readings

        cfg = make_config(n_robots=3, ir_detects_robots=True)
        poses = np.array([[0.0, 0, 0], [0.3, 0, 1], [1.0, 1.0, 2.0]])
        want = ir_readings(poses, SensorGeometry(cfg))
        n = 0
        for p in (poses[:, :2].copy(), poses[0], poses[:, :, None]):
            try:
                ir_readings(p, SensorGeometry(cfg))
            except ValueError as exc:
                assert "poses must have shape (N, 3)" in str(exc), exc
                n += 1
        for name, value in (("mount_cs", np.ones((5000, 2))), ("mount_cs", np.ones((7, 1))),
                            ("ray_cs", np.ones((7, 7, 1))), ("ray_cs", np.ones((7, 5000, 2))), ("top_k", 10**6),
                            ("top_k", 0), ("segs", np.ones((3, 2)))):
            geom = SensorGeometry(cfg)
            setattr(geom, name, value)
            try:
                ir_readings(poses, geom)
            except ValueError as exc:
                assert "geom's arrays are inconsistent" in str(exc), exc
                n += 1
        print("ok", n, ir_readings(poses.tolist(), SensorGeometry(cfg)).tobytes() == want.tobytes())
    """)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.split() == ["ok", "10", "True"]


def test_compute_network_checks_what_its_kernel_indexes():
    """``compute_network`` checked ``previous``'s shapes but not its route lengths: a ``previous.length`` of 10**6
    made the 'sequential' pass copy 10**6 route entries per robot (a segfault); (N, 1) positions and one-number
    station points were read past their arrays (routes from memory beyond them, silently), as were (N, 1)
    positions by ``neighbour_distances``."""
    out = _run_isolated("""
        import dataclasses
        import numpy as np
        from swarm_relay_env.comms import NetworkState, compute_network

        pos = np.array([[0.0, 0.0], [0.5, 0.0], [1.0, 0.0]])
        home, sink = (-0.5, 0.0), (1.5, 0.0)
        prev = compute_network(pos, home, sink, routing="exact")
        n = 0
        for value in (10**6, 4, -2):
            mine = NetworkState(**{f.name: np.array(getattr(prev, f.name)) if isinstance(getattr(prev, f.name),
                                   np.ndarray) else getattr(prev, f.name) for f in dataclasses.fields(prev)})
            mine.length[0, 0] = value
            for routing in ("sequential", "propagate"):
                try:
                    compute_network(pos, home, sink, routing=routing, previous=mine)
                except ValueError as exc:
                    assert "previous.length must be in [-1, 3]" in str(exc), exc
                    n += 1
        from swarm_relay_env.comms import neighbour_distances
        try:
            neighbour_distances(pos[:, :1].copy(), np.ones((3, 3), np.bool_))  # column 1 was read past the array
        except ValueError as exc:
            assert "pos must have shape (N, >= 2)" in str(exc), exc
            n += 1
        for args in ((pos[:, :1].copy(), home, sink), (pos[0], home, sink), (pos, (0.0,), (1.0,)),
                     (pos, (0.0, 0.0, 0.0), sink)):
            try:
                compute_network(*args)
            except ValueError as exc:
                assert "positions must have shape (N, 2)" in str(exc) or "must be (x, y) points" in str(exc), exc
                n += 1
        seq = compute_network(pos, home, sink, routing="sequential", previous=prev)
        print("ok", n, seq.length.tolist())
    """)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.split() == ["ok", "11", "[[0,", "0,", "1],", "[1,", "0,", "0]]"]


def test_writing_into_returned_observations_does_not_come_back_in_finished_arenas():
    """The vector env kept the observations it returned and copied a finished (``autoreset_mode="disabled"``) or
    not reset arena's rows from them into later results: a caller's in-place change (a normalisation) came back
    as that arena's observation, silently."""
    venv = swarm_relay_v0.vector_env(num_envs=2, n_robots=3, physics="kinematic", max_cycles=3,
                                     autoreset_mode="disabled")
    venv.reset(seed=0)
    a = np.zeros((2, 3, 2))
    for _ in range(3):
        st = venv.step_arrays(a)
    assert st.truncated.all()
    final = st.observations.copy()
    st.observations[:] = 99.0
    after = venv.step_arrays(a)
    assert after.observations.tobytes() == final.tobytes()
    after.observations[:] = 7.0
    obs, _ = venv.reset(seed=1, options={"reset_mask": np.array([True, False])})
    assert obs[1].tobytes() == final[1].tobytes()
