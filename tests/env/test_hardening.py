"""Regression tests of the env-level hardening items: each input below once crashed the process or corrupted
results; now it works or is refused with a clear error. The crashing ones run in a subprocess, so that a
regression fails the test instead of killing pytest."""

from __future__ import annotations

import copy
import dataclasses
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from swarm_relay_env import make_config, swarm_relay_v0


def _run_isolated(code: str, timeout: float = 120.0, prelude: str = "") -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-c", prelude + textwrap.dedent(code)], capture_output=True, text=True,
                          timeout=timeout, check=False)


#: a prelude for _run_isolated: ``refused(venv, act)`` is 1 if ``venv.step_arrays(act)`` raises RuntimeError
_REFUSED = """
def refused(venv, act):
    try:
        venv.step_arrays(act)
    except RuntimeError:
        return 1
    raise AssertionError("not refused")
"""


@pytest.mark.parametrize("physics", ["kinematic", "pymunk"])
def test_reset_in_one_thread_while_another_steps_is_refused_not_a_crash(physics):
    out = _run_isolated(f"""
        import sys, threading, numpy as np
        from swarm_relay_env import swarm_relay_v0
        sys.setswitchinterval(1e-6)  # hand the GIL over as often as possible
        env = swarm_relay_v0.parallel_env(n_robots=20, physics={physics!r}, terminate_on_connection=False)
        env.reset_arrays(seed=0)
        refused = [0, 0]
        stop = False
        def resetter():
            k = 0
            while not stop:
                try:
                    env.reset(seed=k % 5, options={{"poses": None}} if k % 2 else None)
                except RuntimeError as exc:
                    assert "in use by another thread" in str(exc), exc
                    refused[0] += 1
                k += 1
        t = threading.Thread(target=resetter)
        t.start()
        a = np.zeros((20, 2), np.float32)
        for k in range(3000):
            try:
                env.step_arrays(a)
            except RuntimeError as exc:
                msg = str(exc)
                assert "in use by another thread" in msg or "episode is over" in msg or "reset" in msg, msg
                refused[1] += 1
        stop = True
        t.join()
        print("ok", refused)
    """)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.startswith("ok")


def test_pymunk_buffers_export_from_arrays_the_gc_cannot_clear():
    # CPython 3.11's GC clears a memoryview in an unreachable cycle even while cffi holds an export of it;
    # freeing it afterwards dereferences NULL (a segfault, seen once in the threaded test above: "Exception
    # ignored in tp_clear of: <class 'memoryview'>"). Every pymunk.batch buffer of a physics (which the GC frees:
    # its address table refers back to it) must export from an object the GC does not track (a numpy array).
    import gc

    env = swarm_relay_v0.parallel_env(n_robots=5, physics="pymunk")
    env.reset(seed=0)
    phys = env._core.physics[0]
    exporters = [o for buf in (phys._buf, phys._set_buf) for o in gc.get_referents(buf._float_buf)]
    assert len(exporters) == 2
    assert all(type(o) is np.ndarray and not gc.is_tracked(o) for o in exporters), exporters
    assert exporters[0].ctypes.data == phys._rec.ctypes.data and exporters[1].ctypes.data == phys._set_rec.ctypes.data


def test_config_is_fixed_for_the_env_life():
    env = swarm_relay_v0.parallel_env(n_robots=2, physics="kinematic")
    env.reset(seed=0)
    with pytest.raises(AttributeError, match="fixed for the env's life"):
        env.config = dataclasses.replace(env.config, n_robots=50)
    assert env.config.n_robots == 2
    env.step_arrays(np.zeros((2, 2)))


@pytest.mark.parametrize("physics", ["kinematic", "pymunk"])
def test_writing_into_network_arrays_cannot_reach_the_kernels(physics):
    out = _run_isolated(f"""
        import numpy as np
        from swarm_relay_env import swarm_relay_v0
        env = swarm_relay_v0.parallel_env(n_robots=20, physics={physics!r}, terminate_on_connection=False,
                                          comm_range_m=1.3)
        env.reset(seed=0)
        refused = 0
        for _ in range(30):
            env.step({{a: np.zeros(2) for a in env.agents}})
            net = env.network
            for name, value in (("length", 10**7), ("route", 10**9)):
                try:
                    getattr(net, name)[...] = value
                except ValueError as exc:
                    assert "read-only" in str(exc)
                    refused += 1
            mine = net.length.copy()  # a copy is the caller's own: writing into it changes nothing
            mine[...] = 10**7
        print("ok", refused, int(env.network.length.max()) < 20)
    """)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.split() == ["ok", "60", "True"]


def test_infos_metrics_are_a_copy_per_step():
    env = swarm_relay_v0.parallel_env(n_robots=4, physics="kinematic", terminate_on_connection=False)
    env.reset(seed=3)
    kept = []
    for _ in range(3):
        _, _, _, _, infos = env.step({a: np.ones(2) for a in env.agents})
        kept.append(infos["thymio_0"]["metrics"])
        assert infos["thymio_0"]["metrics"] is infos["thymio_3"]["metrics"]  # one dict per step, shared
    assert [m["step"] for m in kept] == [1, 2, 3]
    before = env.metrics["collisions"]
    kept[-1]["collisions"] = 10**6
    assert env.metrics["collisions"] == before


def test_step_none_and_odd_dtypes():
    env = swarm_relay_v0.parallel_env(n_robots=3, physics="kinematic")
    env.reset(seed=0)
    with pytest.raises(TypeError, match="got None"):
        env.step(None)
    with pytest.raises(TypeError, match="got None"):
        env.step_arrays(None)
    ref = swarm_relay_v0.parallel_env(n_robots=3, physics="kinematic")
    ref.reset(seed=0)
    act = np.array([[0.5, -0.25], [1.0, 0.75], [-1.0, 0.125]])  # exact in float16
    for dtype in (np.float16, ">f4", ">f8", "<f2", np.int8, ">i4"):
        got = env.step_arrays(act.astype(dtype) if np.dtype(dtype).kind == "f" else (act * 2).astype(dtype))
        want = ref.step_arrays(act if np.dtype(dtype).kind == "f" else (act * 2).astype(np.int64))
        assert got.observations.tobytes() == want.observations.tobytes(), dtype
    d16 = {a: np.array([0.5, 0.5], np.float16) for a in env.agents}
    env.step(d16)
    with pytest.raises(TypeError, match="real numbers"):
        env.step_arrays(np.array([["a", "b"]] * 3))


def test_editing_agents_is_refused_before_the_step_is_applied():
    env = swarm_relay_v0.parallel_env(n_robots=3, physics="kinematic")
    env.reset(seed=0)
    poses = env.poses
    env.agents.remove("thymio_1")
    with pytest.raises(RuntimeError, match="env.agents was edited"):
        env.step({a: np.ones(2) for a in env.agents})
    with pytest.raises(RuntimeError, match="env.agents was edited"):
        env.step_arrays(np.ones((3, 2)))
    assert env.step_count == 0
    np.testing.assert_array_equal(env.poses, poses)
    env.reset(seed=0)
    env.step({a: np.ones(2) for a in env.agents})


def test_copy_copy_is_an_independent_deep_copy_and_pymunk_refuses():
    env = swarm_relay_v0.parallel_env(n_robots=4, physics="kinematic", terminate_on_connection=False)
    env.reset(seed=2)
    twin = copy.copy(env)
    before = twin.poses
    for _ in range(10):
        env.step_arrays(np.ones((4, 2)))
    np.testing.assert_array_equal(twin.poses, before)  # not shared
    assert twin.step_count == 0 and env.step_count == 10
    pym = swarm_relay_v0.parallel_env(n_robots=4)
    copy.copy(pym)  # nothing to share before reset
    pym.reset(seed=0)
    for how in (copy.copy, copy.deepcopy):
        with pytest.raises(TypeError, match="pymunk"):
            how(pym)


def test_numpy_integers_and_floats_are_accepted_in_configs():
    cfg = make_config(n_robots=np.int64(5), max_cycles=np.int32(100), comm_range_m=np.float64(1.5),
                      ir_detects_robots=np.bool_(True))
    assert cfg.n_robots == 5 and type(cfg.n_robots) is int and type(cfg.max_cycles) is int
    assert type(cfg.ir_detects_robots) is bool
    assert cfg == make_config(n_robots=5, max_cycles=100, comm_range_m=1.5, ir_detects_robots=True)
    env = swarm_relay_v0.parallel_env(n_robots=np.int64(5))
    assert len(env.possible_agents) == 5
    with pytest.raises(TypeError, match="n_robots must be an int"):
        make_config(n_robots=np.float64(5.0))


def test_pymunk_addresses_cannot_be_forged_written_or_replaced():
    """The compiled pymunk step calls C through addresses: none of them can come from an array or attribute a
    caller changed (each attempt is refused with an error, the process survives, and the env still steps)."""
    out = _run_isolated("""
        import numpy as np
        import pymunk
        from swarm_relay_env import swarm_relay_v0
        from swarm_relay_env import fused as f
        from swarm_relay_env.physics import PymunkAddressTable, pb

        def refused(fn, exc):
            try:
                fn()
            except exc:
                return 1
            raise AssertionError(f"not refused: {fn}")

        venv = swarm_relay_v0.vector_env(num_envs=2, n_robots=4, physics="pymunk")
        other = swarm_relay_v0.vector_env(num_envs=2, n_robots=4, physics="pymunk")
        venv.reset(seed=0)
        other.reset(seed=1)
        core = venv._core
        act = np.zeros((2, 4, 2), dtype=np.float32)
        venv.step_arrays(act)
        table = core._table
        n = 0

        def write():
            table.array[0, 0] = 1

        def unlock():
            table.array.flags.writeable = True

        def set_attr():
            table.array = np.full((2, 9), 8, dtype=np.uint64)

        n += refused(write, ValueError)
        n += refused(unlock, ValueError)
        n += refused(set_attr, AttributeError)
        for forged in (np.full((2, 9), 8, dtype=np.uint64), other._core._table, None,
                       PymunkAddressTable([core.physics[1], core.physics[0]])):
            core._table = forged
            n += refused(lambda: venv.step_arrays(act), RuntimeError)
        core._table = table
        phys0 = core.physics[0]
        core.physics[0] = other._core.physics[0]
        n += refused(lambda: venv.step_arrays(act), RuntimeError)
        core.physics[0] = phys0
        nset = int(core.isc[0, f.IS_NSET])
        core.isc[0, f.IS_NSET] = 10**9
        n += refused(lambda: venv.step_arrays(act), RuntimeError)
        core.isc[0, f.IS_NSET] = nset
        body = pymunk.Body(1.0, 1.0)
        phys0.space.add(body, pymunk.Circle(body, 0.05))  # pymunk would grow records it does not own
        n += refused(lambda: venv.step_arrays(act), RuntimeError)
        phys0.space.remove(body, *body.shapes)
        venv.step_arrays(act)  # everything restored: it steps again

        # a table is derived from the cffi objects themselves, type-checked
        env = swarm_relay_v0.parallel_env(n_robots=4, physics="pymunk")
        env.reset(seed=0)
        phys = env._core.physics[0]
        saved = phys._calls._set_data
        phys._calls._set_data = pb.ffi.new("pmBatchedData *")
        n += refused(lambda: PymunkAddressTable([phys]), TypeError)
        phys._calls._set_data = 12345
        n += refused(lambda: PymunkAddressTable([phys]), TypeError)
        phys._calls._set_data = saved
        n += refused(lambda: PymunkAddressTable([object()]), TypeError)
        # the single physics' own step: its table and kernel arguments are checked too
        wheels = np.zeros((4, 2))
        phys.step(wheels)
        saved_table, saved_args = phys._table, phys.kernel_args
        phys._table = other._core._table
        n += refused(lambda: phys.step(wheels), RuntimeError)
        phys._table = saved_table
        phys.kernel_args = saved_args[:7] + (np.zeros((1, 3)),) + saved_args[8:]
        n += refused(lambda: phys.step(wheels), RuntimeError)
        phys.kernel_args = saved_args
        n += refused(lambda: phys.step(np.zeros((3, 2))), ValueError)
        n += refused(lambda: phys._iparams.__setitem__(0, 10**6), ValueError)
        phys.step(wheels)
        env.step_arrays(np.zeros((4, 2)))
        print("ok", n)
    """)
    assert out.returncode == 0, out.stderr[-3000:]
    assert out.stdout.split() == ["ok", "17"]


def test_scenario_option_arrays_are_checked_against_the_config():
    """The compiled step's option arrays (``Core._options``) must agree with the config it was built for: a missing,
    extra or wrongly sized array is refused before anything is stepped (the process survives, the env steps once
    they are restored). The wrong arrays have the right ones' numba types (dtype, dimensions, layout, read-only
    flag), so the variant every env with options runs checks them, and no other variant is compiled for them."""
    out = _run_isolated("""
        import numpy as np
        from swarm_relay_env import swarm_relay_v0

        act = np.zeros((2, 4, 2), dtype=np.float32)
        plain = swarm_relay_v0.vector_env(num_envs=2, n_robots=4, physics="kinematic")
        lossy = swarm_relay_v0.vector_env(num_envs=2, n_robots=4, physics="kinematic", radio_model="log-distance",
                                          route_loss=0.2)
        plain.reset(seed=0)
        lossy.reset(seed=0)
        good = lossy._core._options
        n = 0
        plain._core._options = good  # the defaults' config has no options
        plain._core._cells = plain._core._routes = True  # (the options' variant, as lossy's: no extra compile)
        n += refused(plain, act)
        plain._core._options = None
        plain._core._cells = plain._core._routes = None
        lossy._core._options = None  # options on, none passed
        n += refused(lossy, act)
        segs, walls, radio, shadow, lost, fault, sink = good
        def like(a, ref):  # a wrongly sized array of ref's numba type: the same compiled variant checks it
            a = np.array(a)  # a C-contiguous, writable copy
            a.flags.writeable = ref.flags.writeable
            return a
        for bad in ((like(np.zeros((1, 5)), segs), walls, radio, shadow, lost, fault, sink),
                    (segs, walls, radio[:2], shadow, lost, fault, sink),
                    (segs, walls, radio, like(shadow[:, :3], shadow), lost, fault, sink),
                    (segs, walls, radio, shadow[:1], lost, fault, sink),
                    (segs, walls, radio, shadow, like(lost[:, :2, :2], lost), fault, sink),
                    (segs, walls, radio, shadow, lost, like(fault[:, :2], fault), sink)):
            lossy._core._options = bad
            n += refused(lossy, act)
        lossy._core._options = good
        lossy.step_arrays(act)
        plain.step_arrays(act)
        print("refused", n)
    """, timeout=600.0, prelude=_REFUSED)  # on a cold cache it compiles the kinematic step's two variants
    assert out.returncode == 0, out.stderr[-2000:]
    assert "refused 8" in out.stdout


def test_compile_time_variants_cannot_be_forged():
    """``Core._cells`` / ``Core._routes`` choose which of ``batch_step``'s compiled variants runs (None: the
    all-pairs paths for at most ``physics.SMALL_MAX`` robots and no scenario option; the bit-mask routes for the
    'propagate' and 'sequential' routings too). Set to None on an env they do not fit (more robots; the 'exact'
    routing), the step is refused, not run on the wrong paths; restored, the env steps. The forged pairs reuse the defaults' variant."""
    out = _run_isolated("""
        import numpy as np
        from swarm_relay_env import swarm_relay_v0
        from swarm_relay_env.physics import SMALL_MAX

        n = 0
        small = swarm_relay_v0.vector_env(num_envs=1, n_robots=4, physics="kinematic")
        big = swarm_relay_v0.vector_env(num_envs=1, n_robots=SMALL_MAX + 8, physics="kinematic")
        seq = swarm_relay_v0.vector_env(num_envs=1, n_robots=4, physics="kinematic", routing="sequential")
        exact = swarm_relay_v0.vector_env(num_envs=1, n_robots=4, physics="kinematic", routing="exact")
        assert small._core._cells is None and small._core._routes is None
        assert seq._core._cells is None and seq._core._routes is None  # the bit-mask routes, in place
        assert big._core._cells is True and big._core._routes is True
        assert exact._core._cells is None and exact._core._routes is True  # all pairs, every route kernel
        for venv in (big, exact):
            venv.reset(seed=0)
            act = np.zeros((1, venv._core.n, 2), dtype=np.float32)
            cells, routes = venv._core._cells, venv._core._routes
            venv._core._cells = venv._core._routes = None
            n += refused(venv, act)
            venv._core._cells, venv._core._routes = cells, routes
            venv.step_arrays(act)
        print("refused", n)
    """, timeout=600.0, prelude=_REFUSED)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "refused 2" in out.stdout


def test_a_forged_int_buffer_length_is_refused_before_any_arena_moves():
    """``CI[CI_IBUF]`` sizes each arena's infos buffer: one smaller than ``int_buffer_size(N)`` would let the
    infos' lists run past it. The batched step refuses it (RuntimeError, nothing stepped), as every other
    inconsistent buffer; restored, the env steps."""
    out = _run_isolated("""
        import numpy as np
        from swarm_relay_env import swarm_relay_v0, fused

        venv = swarm_relay_v0.vector_env(num_envs=2, n_robots=5, physics="kinematic")
        venv.reset(seed=0)
        core = venv._core
        act = np.full((2, 5, 2), 0.5, dtype=np.float32)
        poses = core.poses.copy()
        good = int(core.CI[fused.CI_IBUF])
        assert good == fused.int_buffer_size(5)
        core.CI.flags.writeable = True
        core.CI[fused.CI_IBUF] = good - 1
        n = refused(venv, act)
        same = bool(np.array_equal(core.poses, poses))
        core.CI[fused.CI_IBUF] = good
        venv.step_arrays(act)
        print("refused", n, "unmoved", same, "moved after", not np.array_equal(core.poses, poses))
    """, timeout=600.0, prelude=_REFUSED)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "refused 1 unmoved True moved after True" in out.stdout


@pytest.mark.parametrize("kwargs", [
    {},
    {"physics": "kinematic", "observation_mode": "ir", "ir_noise_sd": 0.05},
    {"scenario": "failures-4x4", "physics": "kinematic"},
    {"scenario": "lossy-radio-4x4", "physics": "kinematic"},
    {"scenario": "room-door", "physics": "kinematic", "radio_blocked_by_walls": True},
], ids=["default", "ir-noisy", "failures", "lossy-radio", "walls"])
def test_state_holds_the_observations_the_step_returned_whatever_the_caller_writes_into_them(kwargs):
    # state() used to concatenate the array the step had returned, so a caller normalising its observations in
    # place changed the critic's state; it is now built again from the env's own state, bit for bit the same
    env = swarm_relay_v0.parallel_env(**kwargs)
    obs, _ = env.reset(seed=4)
    rng = np.random.default_rng(0)
    for t in range(40):
        n = len(env.possible_agents)
        pose_part = n * 4
        expected = np.concatenate([np.asarray(env.state()[:pose_part]),
                                   np.stack([obs[a] for a in env.possible_agents]).reshape(-1)]).astype(np.float32)
        for a in env.possible_agents:
            obs[a] *= -3.0  # the caller's in-place edit
            obs[a] += 0.5
        got = env.state()
        assert got.tobytes() == expected.tobytes(), f"step {t}"
        obs, *_ = env.step({a: rng.uniform(-1, 1, 2).astype(np.float32) for a in env.agents})
