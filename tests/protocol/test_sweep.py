"""Sweeps: the grid, resume after an interruption (in-process and a killed process pool), failures, TOML, Ray."""

from __future__ import annotations

import importlib.util
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import swarm_relay.sweep as sweep_mod
from swarm_relay.results import RunKey, read_results
from swarm_relay.sweep import SweepError, SweepSpec, load_sweep_toml, make_tasks, run_sweep

REPO = Path(__file__).resolve().parents[2]


def _comparable(records: list[dict]) -> dict[RunKey, tuple]:
    return {RunKey.of(r): (r["time_to_connectivity"], r["distance_m"], r["collisions"], r["steps"]) for r in records}


def test_default_spec_is_the_papers_protocol_for_the_heuristics() -> None:
    spec = SweepSpec()
    tasks = make_tasks(spec)
    assert spec.n_runs == len(tasks) == 2 * 2 * 3 * 30
    assert {t.controller for t in tasks} == {"random-walk", "home-route"}
    assert {(t.arena, t.n_robots) for t in tasks} == {(a, n) for a in ("2x5", "4x4") for n in (10, 15, 20)}
    assert sorted({t.seed for t in tasks}) == list(range(2, 32))  # run r uses seed r + 2
    assert len({t.key for t in tasks}) == len(tasks)
    assert len({t.code_version for t in tasks}) == 1


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"controllers": ("nope",)}, "unknown controller 'nope'"),
    ({"arenas": ("3x3",)}, "arena '3x3' is unknown"),
    ({"robots": (0,)}, "must be >= 1"),
    ({"runs": 0}, "runs must be an integer >= 1"),
    ({"fidelity": "exactish"}, "fidelity mode 'exactish' is unknown"),
    ({"overrides": {"n_robots": 3}}, "n_robots cannot be overridden"),
    ({"overrides": {"max_cycle": 3}}, "did you mean 'max_cycles'"),
    ({"controller_options": {"odneat": {}}}, "not in the sweep's controllers"),
])
def test_bad_specs_raise_clearly(kwargs: dict, message: str) -> None:
    with pytest.raises((ValueError, TypeError), match=message):
        SweepSpec(**kwargs)


def test_serial_sweep_then_rerun_skips_everything(tmp_path: Path, tiny_overrides: dict) -> None:
    spec = SweepSpec(arenas=("2x5",), robots=(5, 8), runs=2, overrides=tiny_overrides)
    out = tmp_path / "r.jsonl"
    first = run_sweep(spec, out, workers=1, progress=False)
    assert (first.completed, first.skipped) == (8, 0)
    again = run_sweep(spec, out, workers=1, progress=False)
    assert (again.completed, again.skipped) == (0, 8)
    recs = read_results(out).records
    assert len(recs) == 8 and all(r["max_cycles"] == 40 for r in recs)
    bigger = run_sweep(SweepSpec(arenas=("2x5",), robots=(5, 8), runs=3, overrides=tiny_overrides), out, workers=1,
                       progress=False)
    assert (bigger.completed, bigger.skipped) == (4, 8)


def test_interrupted_sweep_resumes_with_nothing_lost_or_duplicated(tmp_path: Path, tiny_overrides: dict,
                                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    spec = SweepSpec(arenas=("2x5", "4x4"), robots=(4,), runs=3, overrides=tiny_overrides)
    out = tmp_path / "r.jsonl"
    real = sweep_mod.run_task
    calls = {"n": 0}

    def flaky(task):
        calls["n"] += 1
        if calls["n"] == 6:
            raise KeyboardInterrupt  # Ctrl-C in the middle of the sixth run
        return real(task)

    monkeypatch.setattr(sweep_mod, "run_task", flaky)
    with pytest.raises(KeyboardInterrupt):
        run_sweep(spec, out, workers=1, progress=False, batch=1)  # run by run (a batch stores its runs at once)
    before = out.read_text().splitlines()
    assert len(before) == 1 + 5
    monkeypatch.setattr(sweep_mod, "run_task", real)
    outcome = run_sweep(spec, out, workers=1, progress=False)
    assert (outcome.completed, outcome.skipped) == (7, 5)
    after = out.read_text().splitlines()
    assert after[: len(before)] == before  # stored runs untouched
    keys = [RunKey.of(r) for r in read_results(out).records]
    assert len(keys) == len(set(keys)) == spec.n_runs
    assert set(keys) == {t.key for t in make_tasks(spec)}


def test_failed_runs_are_reported_and_the_rest_stored(tmp_path: Path, tiny_overrides: dict,
                                                      monkeypatch: pytest.MonkeyPatch) -> None:
    real = sweep_mod.run_task

    def broken(task):
        if task.seed == 3:
            raise ValueError("boom")
        return real(task)

    monkeypatch.setattr(sweep_mod, "run_task", broken)
    spec = SweepSpec(controllers=("home-route",), arenas=("2x5",), robots=(4,), runs=3, overrides=tiny_overrides)
    with pytest.raises(SweepError, match=r"(?s)1 of 3 runs failed .*home-route 2x5 N=4 seed=3.*ValueError: boom"):
        run_sweep(spec, tmp_path / "r.jsonl", workers=1, progress=False, batch=1)
    assert sorted(r["seed"] for r in read_results(tmp_path / "r.jsonl").records) == [2, 4]


def test_killed_process_pool_sweep_resumes_and_matches_a_serial_sweep(tmp_path: Path) -> None:
    """SIGKILL a real ``swarm-relay sweep`` with 2 workers mid-way, add a half-written line, resume, compare."""
    out = tmp_path / "pool.jsonl"
    args = ["--controllers", "home-route", "--arenas", "2x5", "--robots", "10", "--runs", "6",
            "--set", "max_cycles=800", "--no-progress"]
    cmd = [sys.executable, "-m", "swarm_relay.cli", "sweep", *args, "--workers", "2", "--results", str(out)]
    log = tmp_path / "sweep.log"
    with log.open("wb") as err:
        proc = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.DEVNULL, stderr=err, start_new_session=True)
        deadline = time.monotonic() + 60
        try:
            while time.monotonic() < deadline and proc.poll() is None:
                if out.exists() and len(out.read_bytes().splitlines()) >= 3:  # header + 2 runs
                    break
                time.sleep(0.05)
        finally:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)  # the parent and its workers, at once
            proc.wait(10)
    stored = read_results(out).records
    assert len(stored) >= 2, log.read_text()
    if len(stored) < 6:
        with out.open("ab") as fh:  # as if the kill had landed in the middle of a write
            fh.write(b'{"controller": "home-route", "arena": "2x5", "n_ro')
    spec = SweepSpec(controllers=("home-route",), arenas=("2x5",), robots=(10,), runs=6,
                     overrides={"max_cycles": 800})
    with pytest.warns() if len(stored) < 6 else _nullcontext():
        resumed = run_sweep(spec, out, workers=1, progress=False)
    assert resumed.completed + resumed.skipped == 6 and resumed.skipped == len(stored)
    pool = read_results(out).records
    assert len(pool) == 6 and len({RunKey.of(r) for r in pool}) == 6
    serial = tmp_path / "serial.jsonl"
    run_sweep(spec, serial, workers=1, progress=False)
    assert _comparable(pool) == _comparable(read_results(serial).records)



def test_a_dead_worker_costs_only_its_run_which_is_retried_then_reported(tmp_path: Path,
                                                                          monkeypatch: pytest.MonkeyPatch,
                                                                          warm_forkserver: str) -> None:
    """A worker process killed mid-run (the OOM killer) hung the sweep forever (hardening #1). Now its run is run
    again by a new worker (``retries`` times), then reported failed; every other run is stored once."""
    import dataclasses

    from relay_testing import KillsItsWorker

    spec = SweepSpec(controllers=("home-route",), arenas=("2x5",), robots=(4,), runs=6, overrides={"max_cycles": 40})
    real_tasks = make_tasks(spec)

    def doomed(tasks):
        out = []
        for t in tasks:
            if t.seed == 3:  # dies once, then runs
                t = dataclasses.replace(t, controller_options=(
                    ("stop_on_connection", KillsItsWorker(str(tmp_path / f"died-{t.seed}"), True)),))
            elif t.seed == 6:  # dies every time
                t = dataclasses.replace(t, controller_options=(("stop_on_connection", KillsItsWorker("", True)),))
            out.append(t)
        return out

    monkeypatch.setattr(sweep_mod, "make_tasks", lambda s: doomed(real_tasks))
    out = tmp_path / "r.jsonl"
    records = []
    with pytest.raises(SweepError, match=r"(?s)1 of 6 runs failed .*seed=6:\nits worker process was killed by SIGKILL"
                                         r".*died 2 times, no retries left"):
        run_sweep(spec, out, workers=2, progress=False, on_record=records.append, start_method=warm_forkserver)
    stored = read_results(out).records
    assert sorted(r["seed"] for r in stored) == [2, 3, 4, 5, 7]
    assert len(records) == 5 and (tmp_path / "died-3").exists()
    with pytest.raises(ValueError, match="retries must be an integer from 0 to 10"):
        run_sweep(spec, out, workers=2, progress=False, retries=-1)



def test_workers_that_keep_dying_before_any_run_stop_the_sweep(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                               warm_forkserver: str) -> None:
    """Not 2 x (number of runs) futile worker starts: barren deaths in a row (5; 2 here, to keep the test short)
    stop the sweep with one error."""
    import dataclasses

    from relay_testing import KillsItsWorker

    spec = SweepSpec(controllers=("home-route",), arenas=("2x5",), robots=(4,), runs=8, overrides={"max_cycles": 20})
    doomed = [dataclasses.replace(t, controller_options=(("stop_on_connection", KillsItsWorker("", True)),))
              for t in make_tasks(spec)]
    monkeypatch.setattr(sweep_mod, "make_tasks", lambda s: doomed)
    assert sweep_mod._MAX_BARREN_DEATHS == 5
    monkeypatch.setattr(sweep_mod, "_MAX_BARREN_DEATHS", 2)
    with pytest.raises(SweepError, match=r"2 worker processes in a row died before finishing any run \(the last was "
                                         r"killed by SIGKILL.*stopping the sweep"):
        run_sweep(spec, tmp_path / "r.jsonl", workers=2, progress=False, retries=10, start_method=warm_forkserver)
    assert read_results(tmp_path / "r.jsonl").records == []

def test_sweep_survives_workers_killed_at_random_points(tmp_path: Path, warm_forkserver: str) -> None:
    """Fault injection: SIGKILL a random worker process of a 2-worker sweep at 3 random moments. The sweep finishes;
    no record is lost, duplicated or damaged (the results equal a serial sweep's)."""
    import multiprocessing as mp
    import random

    rng = random.Random(15)
    spec = SweepSpec(controllers=("home-route",), arenas=("2x5",), robots=(4,), runs=8, overrides={"max_cycles": 100})
    kill_at = set(rng.sample(range(1, 7), 3))  # after these many records
    killed: list[int] = []
    records: list[dict] = []

    def kill_one(record: dict) -> None:
        records.append(record)
        if len(records) in kill_at:
            workers = [p for p in mp.active_children() if p.name == "swarm-relay-sweep-worker"]
            if workers:
                victim = rng.choice(workers)
                os.kill(victim.pid, signal.SIGKILL)
                killed.append(victim.pid)

    out = tmp_path / "pool.jsonl"
    outcome = run_sweep(spec, out, workers=2, progress=False, on_record=kill_one, retries=3,  # retries >= kills
                        start_method=warm_forkserver)
    assert len(killed) == 3
    assert outcome.completed == 8 and not outcome.failed
    stored = read_results(out).records
    assert len(stored) == 8 and len({RunKey.of(r) for r in stored}) == 8
    serial = tmp_path / "serial.jsonl"
    run_sweep(spec, serial, workers=1, progress=False)
    assert _comparable(stored) == _comparable(read_results(serial).records)


def test_a_bad_controller_option_fails_the_sweep_before_any_run(tmp_path: Path) -> None:
    """A bad [controller.X] option used to be found only when each run failed, one by one (hardening #9)."""
    out = tmp_path / "r.jsonl"
    for opts, message in (({"pick_interval": 50}, "TypeError: .*unexpected keyword argument 'pick_interval'"),
                          ({"pick_interval_steps": -5}, "ValueError: .*pick_interval_steps")):
        spec = SweepSpec(controllers=("random-walk", "home-route"), arenas=("2x5",), robots=(4,), runs=2,
                         overrides={"max_cycles": 30}, controller_options={"home-route": opts})
        with pytest.raises(SweepError, match=rf"controller 'home-route' cannot be built with options .*{message}"):
            run_sweep(spec, out, workers=1, progress=False)
        assert not out.exists() or read_results(out).records == []  # not one run started


@pytest.mark.parametrize("workers", [0, -1, 10_000, 2.5, True])
def test_workers_are_capped(tmp_path: Path, workers: object) -> None:
    spec = SweepSpec(controllers=("home-route",), arenas=("2x5",), robots=(4,), runs=1, overrides={"max_cycles": 5})
    with pytest.raises(ValueError, match=rf"workers must be an integer from 1 to {sweep_mod.max_workers()}"):
        run_sweep(spec, tmp_path / "r.jsonl", workers=workers, progress=False)
    assert sweep_mod.max_workers() >= 8 and not (tmp_path / "r.jsonl").exists()

class _nullcontext:
    def __enter__(self) -> None:
        return None

    def __exit__(self, *exc: object) -> None:
        return None


def test_toml_sweep_file(tmp_path: Path) -> None:
    path = tmp_path / "s.toml"
    path.write_text('controllers = ["home-route"]\narenas = ["2x5"]\nrobots = [10, 20]\nruns = 5\n'
                    'fidelity = "reference-walls"\nworkers = 2\n[env]\nmax_cycles = 5000\n'
                    '[controller.home-route]\npick_interval_steps = 50\n')
    kw = load_sweep_toml(path)
    assert kw.pop("workers") == 2
    spec = SweepSpec(**kw)
    assert spec.robots == (10, 20) and spec.overrides == {"max_cycles": 5000}
    assert spec.controller_options == {"home-route": {"pick_interval_steps": 50}}
    path.write_text("controlers = ['home-route']\n")
    with pytest.raises(ValueError, match=r"unknown key\(s\) controlers"):
        load_sweep_toml(path)
    path.write_text("runs = [\n")
    with pytest.raises(ValueError, match="not valid TOML"):
        load_sweep_toml(path)


@pytest.mark.skipif(importlib.util.find_spec("ray") is None, reason="ray is not installed (pip install ray)")
@pytest.mark.filterwarnings("ignore::DeprecationWarning", "ignore::FutureWarning", "ignore::ResourceWarning")
def test_ray_backend_on_a_local_instance(tmp_path: Path, tiny_overrides: dict) -> None:
    spec = SweepSpec(controllers=("random-walk",), arenas=("2x5",), robots=(4,), runs=2, overrides=tiny_overrides)
    out = tmp_path / "ray.jsonl"
    outcome = run_sweep(spec, out, backend="ray", workers=1, progress=False)
    assert outcome.completed == 2
    serial = tmp_path / "serial.jsonl"
    run_sweep(spec, serial, workers=1, progress=False)
    assert _comparable(read_results(out).records) == _comparable(read_results(serial).records)


def test_ray_backend_without_ray_says_how_to_install(tmp_path: Path, tiny_overrides: dict,
                                                      monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError
    spec = SweepSpec(controllers=("random-walk",), arenas=("2x5",), robots=(4,), runs=1, overrides=tiny_overrides)
    with pytest.raises(SweepError, match=r"pip install \"swarm-relay\[ray\]\""):
        run_sweep(spec, tmp_path / "r.jsonl", backend="ray", progress=False)


def test_batched_sweep_gives_the_records_of_the_one_by_one_sweep(tmp_path: Path, tiny_overrides: dict) -> None:
    """``run_sweep`` steps the runs of a kinematic cell together on one batched env (pymunk cells run by run: a
    batch is not faster there): the same records (but wall times), both physics, a channel-using controller
    included; and a pymunk batch run by ``run_tasks`` itself gives those records too."""
    for fidelity in ("default", "kinematic"):
        per_batch = 3 if fidelity == "kinematic" else 1
        spec = SweepSpec(controllers=("random-walk", "home-route", "odneat"), arenas=("2x5",), robots=(4, 6), runs=3,
                         overrides=tiny_overrides, fidelity=fidelity)
        one, batched = tmp_path / f"one-{fidelity}.jsonl", tmp_path / f"batch-{fidelity}.jsonl"
        run_sweep(spec, one, workers=1, progress=False, batch=1)
        calls = {"n": 0}
        real = sweep_mod.run_tasks

        def counting(tasks, real=real, calls=calls, per_batch=per_batch):
            calls["n"] += 1
            assert len(tasks) == per_batch  # a kinematic cell's three runs together
            return real(tasks)

        sweep_mod.run_tasks = counting
        try:
            run_sweep(spec, batched, workers=1, progress=False)
        finally:
            sweep_mod.run_tasks = real
        assert calls["n"] == (6 if fidelity == "kinematic" else 0)  # pymunk runs go through run_task
        if fidelity == "default":  # the batched pymunk path itself still gives the same records
            tasks = [t for t in make_tasks(spec) if (t.controller, t.n_robots) == ("odneat", 6)]
            recs = {RunKey.of(r): r for r in read_results(one).records}
            for t, r in zip(tasks, sweep_mod.run_tasks(tasks)):
                for k in ("time_to_connectivity", "distance_m", "collisions", "steps", "extra"):
                    assert r[k] == recs[t.key][k]

        def strip(path: Path) -> dict:
            return {RunKey.of(r): {k: v for k, v in r.items() if k not in ("wall_time_s", "finished")}
                    for r in read_results(path).records}

        assert strip(one) == strip(batched)


def test_a_failing_batch_is_rerun_run_by_run(tmp_path: Path, tiny_overrides: dict,
                                             monkeypatch: pytest.MonkeyPatch) -> None:
    import baselines.evaluate as evaluate_mod

    def broken(*args, **kwargs):
        raise RuntimeError("batch broke")

    monkeypatch.setattr(evaluate_mod, "run_episodes_batched", broken)
    spec = SweepSpec(controllers=("home-route",), arenas=("2x5",), robots=(4,), runs=3, overrides=tiny_overrides)
    outcome = run_sweep(spec, tmp_path / "r.jsonl", workers=1, progress=False)
    assert outcome.completed == 3
