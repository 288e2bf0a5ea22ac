"""Smoke tests of every ``swarm-relay`` command with tiny budgets, and its error messages."""

from __future__ import annotations

import errno
import json
import sys
import types
from pathlib import Path

import pytest
from relay_testing import record, write_results

from swarm_relay import cli
from swarm_relay.cli import main, parse_set
from swarm_relay.results import read_results

TINY = ["--arena", "2x5", "--robots", "4", "--set", "max_cycles=30"]


def _run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


def test_run_prints_the_metrics_and_json_on_the_last_line(capsys: pytest.CaptureFixture[str]) -> None:
    rc, out, _ = _run(capsys, "run", "--controller", "home-route", "--seed", "3", *TINY, "--json")
    assert rc == 0
    assert "time to connectivity: 30 steps (never connected (censored at 30))" in out
    assert "distance travelled:" in out and "collisions:" in out
    data = json.loads(out.strip().splitlines()[-1])
    assert data["controller"] == "home-route" and data["seed"] == 3 and data["time_to_connectivity"] == 30
    assert data["fidelity"] == "default" and data["code_version"].startswith("0.")
    rc, out2, _ = _run(capsys, "run", "--controller", "home-route", "--seed", "3", *TINY, "--json")
    assert json.loads(out2.strip().splitlines()[-1])["distance_m"] == data["distance_m"]  # deterministic


def test_run_with_fidelity_and_set(capsys: pytest.CaptureFixture[str]) -> None:
    rc, out, _ = _run(capsys, "run", "--controller", "random-walk", *TINY, "--fidelity", "reference-walls",
                      "--set", "motor_noise_sd=0.05", "--json")
    assert rc == 0
    assert json.loads(out.strip().splitlines()[-1])["fidelity"] == "reference-walls"


def test_run_saves_a_gif(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    gif = tmp_path / "ep.gif"
    rc, out, _ = _run(capsys, "run", *TINY, "--video", str(gif), "--video-every", "10")
    assert rc == 0 and "4 frames" in out
    import imageio.v3 as iio

    frames = iio.imread(gif, index=None)
    assert frames.shape[0] == 4 and frames.shape[-1] in (3, 4)


def test_run_human_render_uses_the_window(capsys: pytest.CaptureFixture[str]) -> None:
    rc, _, _ = _run(capsys, "run", "--arena", "2x5", "--robots", "3", "--set", "max_cycles=2", "--render", "human")
    assert rc == 0  # SDL's dummy driver in tests


@pytest.mark.parametrize(("argv", "message"), [
    (["run", "--arena", "3x3"], "unknown arena '3x3': allowed values are 2x5, 4x4"),
    (["run", "--robots", "0"], "--robots must be >= 1, got 0"),
    (["run", "--controller", "nope"], "unknown controller 'nope': known controllers are"),
    (["run", "--checkpoint", "x.pt"], "controller 'home-route' does not accept --checkpoint"),
    (["run", "--save-networks", "d"], "controller 'home-route' does not accept --save-networks"),
    (["run", "--set", "max_cycle=3"], "did you mean 'max_cycles'"),
    (["run", "--set", "wall_contact=banana"], "wall_contact='banana' is invalid"),
    (["run", "--set", "oops"], "--set expects key=value"),
    (["run", "--fidelity", "nope"], "unknown fidelity mode 'nope'"),
    (["run", "--video", "x.avi"], "--video must end in .gif or .mp4"),
    (["run", "--seed", "-1"], "--seed must be >= 0"),
    (["sweep", "--robots", "10,x"], "--robots: '10,x' is not a comma-separated list of int"),
    (["sweep", "--arenas", "2x5,5x5"], "unknown arena '5x5'"),
    (["sweep", "--controllers", "home-route,nope"], "unknown controller 'nope'"),
    (["sweep", "--runs", "0"], "--runs must be >= 1"),
    (["sweep", "--config", "missing.toml"], "sweep file 'missing.toml' does not exist"),
    (["report", "missing.jsonl"], "results file 'missing.jsonl' does not exist"),
    (["reproduce", "--full", "--runs", "3"], "give --full or --runs, not both"),
    (["frobnicate"], "invalid choice: 'frobnicate'"),
])
def test_bad_input_is_one_clear_line_and_exit_2(capsys: pytest.CaptureFixture[str], argv: list[str],
                                                message: str) -> None:
    rc, _, err = _run(capsys, *argv)
    assert rc == 2
    assert message in err
    assert "Traceback" not in err


def test_sweep_workers_are_capped_with_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    results = tmp_path / "r.jsonl"
    rc, _, err = _run(capsys, "sweep", "--workers", "100000", "--results", str(results), "--no-progress")
    assert rc == 2 and "workers must be an integer from 1 to" in err and "Traceback" not in err
    assert not results.exists()


def test_sweep_then_report(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    results = tmp_path / "r.jsonl"
    argv = ["sweep", "--controllers", "random-walk,home-route", "--arenas", "2x5", "--robots", "4,6", "--runs", "2",
            "--set", "max_cycles=30", "--workers", "1", "--no-progress", "--results", str(results)]
    rc, _, err = _run(capsys, *argv)
    assert rc == 0 and "8 runs done, 0 already in" in err
    rc, _, err = _run(capsys, *argv)
    assert rc == 0 and "0 runs done, 8 already in" in err
    assert len(read_results(results).records) == 8
    rc, out, err = _run(capsys, "report", str(results), "--out", str(tmp_path / "rep"))
    assert rc == 0 and "# swarm-relay experiment report" in out and "### 2x5, 6 robots" in out
    assert (tmp_path / "rep" / "report.md").is_file() and (tmp_path / "rep" / "time_2x5.svg").is_file()


def test_sweep_from_a_toml_file_with_flags_winning(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    toml = tmp_path / "s.toml"
    toml.write_text(f'controllers = ["home-route"]\narenas = ["4x4"]\nrobots = [3]\nruns = 3\n'
                    f'results = "{tmp_path / "t.jsonl"}"\nworkers = 1\n[env]\nmax_cycles = 20\n')
    rc, _, err = _run(capsys, "sweep", "--config", str(toml), "--runs", "2", "--no-progress")
    assert rc == 0, err
    recs = read_results(tmp_path / "t.jsonl").records
    assert len(recs) == 2 and {r["max_cycles"] for r in recs} == {20} and {r["n_robots"] for r in recs} == {3}


def test_report_of_a_corrupt_or_foreign_file_names_file_and_line(tmp_path: Path,
                                                                  capsys: pytest.CaptureFixture[str]) -> None:
    bad = write_results(tmp_path / "bad.jsonl", [record("home-route", "2x5", 10, s, 100) for s in (2, 3, 4)])
    lines = bad.read_text().splitlines()
    lines[3] = "{not json"
    bad.write_text("\n".join(lines) + "\n")
    rc, _, err = _run(capsys, "report", str(bad))
    assert rc == 2 and f"{bad}: line 4 is not valid JSON" in err and "Traceback" not in err
    foreign = tmp_path / "data.csv"
    foreign.write_text("a,b\n1,2\n")
    rc, _, err = _run(capsys, "report", str(foreign))
    assert rc == 2 and "line 1 is not a swarm-relay results header" in err
    rc, _, err = _run(capsys, "sweep", "--results", str(foreign), "--runs", "1", "--no-progress")
    assert rc == 2 and "not a swarm-relay results header" in err
    assert foreign.read_text() == "a,b\n1,2\n"  # untouched


def test_report_warns_about_a_truncated_last_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = write_results(tmp_path / "r.jsonl", [record("home-route", "2x5", 10, 2, 100)])
    with path.open("a") as fh:
        fh.write('{"controller": "home-')
    rc, _, err = _run(capsys, "report", str(path), "--no-plots", "--quiet")
    assert rc == 0 and "swarm-relay: warning:" in err and "line 3 is a truncated record" in err


def test_reproduce_tiny(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out_dir = tmp_path / "repro"
    rc, out, err = _run(capsys, "reproduce", "--out", str(out_dir), "--runs", "1", "--controllers",
                        "random-walk,home-route", "--set", "max_cycles=25", "--workers", "1", "--no-progress",
                        "--no-plots")
    assert rc == 0, err
    assert len(read_results(out_dir / "results.jsonl").records) == 2 * 2 * 3
    assert "## Fidelity mode `paper`" in out and (out_dir / "report.md").is_file()  # reproduce's own default


def test_reproduce_picks_the_controllers_that_exist() -> None:
    names = cli.reproduce_controllers()
    assert names[:3] == ["random-walk", "home-route", "wall-chain"]
    assert set(names) <= {"random-walk", "home-route", "wall-chain", "odneat", "ppo"}


def test_train_ppo_delegates_or_explains(monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    seen: list[list[str]] = []
    fake = types.SimpleNamespace(cli_main=lambda argv: seen.append(argv) or 0)
    monkeypatch.setattr(cli.importlib.util, "find_spec", lambda name: object())
    monkeypatch.setattr(cli.importlib, "import_module", lambda name: fake)
    assert main(["train-ppo", "--updates", "1"]) == 0 and seen == [["--updates", "1"]]
    monkeypatch.setattr(cli.importlib.util, "find_spec", lambda name: None)
    rc, _, err = _run(capsys, "train-ppo")
    assert rc == 2 and "train-ppo is not available" in err


def test_parse_set_values() -> None:
    assert parse_set(["max_cycles=500", "ir_detects_robots=True", "wall_contact=reference", "x=0.5",
                      "broadcast_range_m=None"]) == {"max_cycles": 500, "ir_detects_robots": True,
                                                     "wall_contact": "reference", "x": 0.5,
                                                     "broadcast_range_m": None}


def test_version_and_help(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        main(["--version"])
    assert info.value.code == 0 and "swarm-relay" in capsys.readouterr().out
    rc, out, _ = _run(capsys)
    assert rc == 2 and "run" in out and "sweep" in out and "reproduce" in out


# ---------------------------------------------------------------------------------- OS errors (hardening #4)
def _one_line(rc: int, err: str, *fragments: str) -> None:
    assert rc == 2, err
    assert "Traceback" not in err
    lines = [ln for ln in err.splitlines() if ln.startswith("swarm-relay: error:")]
    assert len(lines) == 1, err
    for f in fragments:
        assert f in lines[0], err


def test_unwritable_results_file_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                             monkeypatch: pytest.MonkeyPatch) -> None:
    blocker = tmp_path / "a-file"
    blocker.write_text("x")
    sweep = ["sweep", "--controllers", "home-route", "--arenas", "2x5", "--robots", "4", "--runs", "1",
             "--set", "max_cycles=20", "--workers", "1", "--no-progress"]
    rc, _, err = _run(capsys, *sweep, "--results", str(blocker / "r.jsonl"))
    _one_line(rc, err, "a file is in the way")
    import swarm_relay.results as results_mod

    real_open = results_mod.os.open

    def read_only(path, *a, **k):  # as in a read-only directory (root, running these tests, may write anywhere)
        if str(path).endswith("ro.jsonl"):
            raise PermissionError(errno.EACCES, "Permission denied", str(path))
        return real_open(path, *a, **k)

    monkeypatch.setattr(results_mod.os, "open", read_only)
    rc, _, err = _run(capsys, *sweep, "--results", str(tmp_path / "ro.jsonl"))
    _one_line(rc, err, "Permission denied", "ro.jsonl", "choose another path")


def test_full_disk_during_a_sweep_is_one_line_and_keeps_the_stored_runs(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch) -> None:
    from swarm_relay.results import ResultsStore

    real_write = ResultsStore._write
    calls = []

    def fill_up(fd, obj):
        calls.append(obj)
        if len(calls) == 3:  # the header and one record fit
            raise OSError(errno.ENOSPC, "No space left on device")
        real_write(fd, obj)

    monkeypatch.setattr(ResultsStore, "_write", staticmethod(fill_up))
    results = tmp_path / "r.jsonl"
    rc, _, err = _run(capsys, "sweep", "--controllers", "home-route", "--arenas", "2x5", "--robots", "4",
                      "--runs", "3", "--set", "max_cycles=20", "--workers", "1", "--no-progress",
                      "--results", str(results))
    _one_line(rc, err, "cannot append to the results file (No space left on device)", "r.jsonl", "disk is full")
    assert len(read_results(results).records) == 1


def test_unwritable_report_directory_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    path = write_results(tmp_path / "r.jsonl", [record("home-route", "2x5", 10, 2, 100)])
    blocker = tmp_path / "not-a-dir"
    blocker.write_text("x")
    rc, _, err = _run(capsys, "report", str(path), "--out", str(blocker), "--no-plots", "--quiet")
    _one_line(rc, err, "not-a-dir")
    real = Path.write_text

    def full(self, *a, **k):
        if "rep" in self.parts:
            raise OSError(errno.ENOSPC, "No space left on device", str(self))
        return real(self, *a, **k)

    monkeypatch.setattr(Path, "write_text", full)
    rc, _, err = _run(capsys, "report", str(path), "--out", str(tmp_path / "rep"), "--no-plots", "--quiet")
    _one_line(rc, err, "No space left on device", "disk is full")


def test_save_networks_at_a_file_is_one_line_before_the_episode(tmp_path: Path,
                                                                capsys: pytest.CaptureFixture[str]) -> None:
    blocker = tmp_path / "nets"
    blocker.write_text("x")
    rc, out, err = _run(capsys, "run", "--controller", "odneat", *TINY, "--save-networks", str(blocker))
    _one_line(rc, err, "is a file: give a directory")
    assert "time to connectivity" not in out


def test_train_ppo_out_dir_at_a_file_is_refused_before_training(tmp_path: Path,
                                                                capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("torch", reason="the rl extra (torch) is not installed")
    blocker = tmp_path / "run"
    blocker.write_text("x")
    with pytest.raises(SystemExit) as info:
        main(["train-ppo", "--out-dir", str(blocker), "--total-steps", "64"])
    _, err = capsys.readouterr()
    assert info.value.code == 2 and "Traceback" not in err
    assert "--out-dir" in err and "is a file: give a directory" in err


def test_unwritable_video_fails_before_the_episode(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    blocker = tmp_path / "f"
    blocker.write_text("x")
    ran = []
    real = cli.importlib.import_module("baselines.evaluate").run_episode
    monkeypatch.setattr("baselines.evaluate.run_episode", lambda *a, **k: ran.append(1) or real(*a, **k))
    rc, out, err = _run(capsys, "run", *TINY, "--video", str(blocker / "ep.gif"))
    _one_line(rc, err, "--video", "cannot be written", "a file is in the way")
    assert not ran and "time to connectivity" not in out


def test_a_video_that_fails_mid_episode_still_prints_the_metrics(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    import swarm_relay.video as video_mod

    real_append = video_mod._GifWriter.append

    def fill_up(self, frame):
        if self.frames == 2:
            raise OSError(errno.ENOSPC, "No space left on device", str(self.path))
        real_append(self, frame)

    monkeypatch.setattr(video_mod._GifWriter, "append", fill_up)
    gif = tmp_path / "ep.gif"
    rc, out, err = _run(capsys, "run", *TINY, "--video", str(gif), "--json")
    _one_line(rc, err, "could not be written", "No space left on device", "metrics above are complete")
    assert "time to connectivity: 30 steps" in out and "video:" not in out
    assert json.loads(out.strip().splitlines()[-1])["time_to_connectivity"] == 30
    assert not gif.exists()  # the partial file is removed


def test_video_frames_are_streamed_not_accumulated(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """``run --video`` kept every frame until the episode ended (3.5 GB for 10,000 steps, hardening #5). The
    writer now gets each frame as it is drawn: peak traced memory stays at a few frames, not the episode's."""
    import tracemalloc

    import imageio.v3 as iio

    gif = tmp_path / "ep.gif"
    argv = ["run", "--arena", "2x5", "--robots", "3", "--set", "max_cycles=70", "--set",
            "terminate_on_connection=false", "--video", str(gif), "--video-every", "1"]
    warm = ["run", "--arena", "2x5", "--robots", "3", "--set", "max_cycles=3", "--video", str(tmp_path / "w.gif")]
    assert _run(capsys, *warm)[0] == 0  # imports, compiled kernels, fonts: loaded before memory is traced
    tracemalloc.start()
    try:
        rc, out, err = _run(capsys, *argv)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert rc == 0, err
    frames = iio.imread(gif, index=None)
    assert frames.shape[0] == 71 and f"{gif} (71 frames)" in out
    frame_bytes = frames[0].nbytes
    assert frame_bytes > 200_000  # the frames are big enough for the bound below to mean something
    assert peak < 30 * frame_bytes, (peak, frame_bytes)  # the old code held all 71 (and then a copy)



def _without(monkeypatch: pytest.MonkeyPatch, *modules: str) -> None:
    """As if ``modules`` were not installed (find_spec None, import fails)."""
    real = cli.importlib.util.find_spec
    monkeypatch.setattr(cli.importlib.util, "find_spec", lambda name, *a: None if name in modules else real(name, *a))
    for m in modules:
        monkeypatch.setitem(sys.modules, m, None)
        for sub in [k for k in sys.modules if k.startswith(m + ".")]:
            monkeypatch.setitem(sys.modules, sub, None)


def test_reproduce_without_matplotlib_writes_the_tables_and_says_which_extra(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch) -> None:
    """``reproduce`` without the plotting extra ran the whole sweep, then died with ModuleNotFoundError (#10)."""
    _without(monkeypatch, "matplotlib")
    out_dir = tmp_path / "repro"
    rc, out, err = _run(capsys, "reproduce", "--out", str(out_dir), "--runs", "1", "--controllers", "home-route",
                        "--set", "max_cycles=15", "--workers", "1", "--no-progress")
    assert rc == 0, err
    assert 'box plots need matplotlib, which is not installed: writing the tables only' in err
    assert "swarm-relay[experiments]" in err and "Traceback" not in err
    assert err.index("box plots need matplotlib") < err.index("sweep:")  # said before the sweep starts
    assert (out_dir / "report.md").is_file() and (out_dir / "summary.csv").is_file()
    assert not list(out_dir.glob("*.png")) and "## Fidelity mode `paper`" in out


def test_reproduce_without_scipy_stops_before_the_sweep(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                        monkeypatch: pytest.MonkeyPatch) -> None:
    _without(monkeypatch, "scipy")
    out_dir = tmp_path / "repro"
    rc, _, err = _run(capsys, "reproduce", "--out", str(out_dir), "--runs", "1", "--controllers", "home-route",
                      "--set", "max_cycles=15", "--workers", "1", "--no-progress")
    _one_line(rc, err, "reproduce needs scipy", "swarm-relay[experiments]")
    assert not (out_dir / "results.jsonl").exists()
    path = write_results(tmp_path / "r.jsonl", [record("home-route", "2x5", 10, 2, 100)])
    rc, _, err = _run(capsys, "report", str(path))
    _one_line(rc, err, "report needs scipy")
