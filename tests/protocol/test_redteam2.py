"""Red-team regressions of the CLI: inputs that hung the process or ended in a traceback now get a clean error."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from relay_testing import record, write_results

from swarm_relay.cli import main
from swarm_relay.sweep import MAX_SWEEP_RUNS, SweepSpec

REPO = Path(__file__).resolve().parents[2]


def test_a_sweep_too_large_to_build_is_refused_not_hung(tmp_path):
    """``runs = 10000000000000000000000`` in a sweep file (or ``--runs 100000000000``) built the grid's tasks as
    one list: the process hung (and would have run out of memory)."""
    (tmp_path / "big.toml").write_text("runs = 10000000000000000000000\n", encoding="utf-8")
    results = ["--results", str(tmp_path / "r.jsonl"), "--no-progress"]
    for args in (["sweep", "--config", str(tmp_path / "big.toml"), *results], ["sweep", "--runs", "100000000000",
                 *results], ["reproduce", "--runs", "100000000000", "--out", str(tmp_path / "rep"), "--no-progress"]):
        out = subprocess.run([sys.executable, "-m", "swarm_relay", *args], capture_output=True, text=True,
                             timeout=120, check=False, cwd=REPO)
        assert out.returncode == 2, out.stderr[-2000:]
        assert f"at most {MAX_SWEEP_RUNS} are allowed" in out.stderr and "Traceback" not in out.stderr
    assert not (tmp_path / "r.jsonl").exists()
    with pytest.raises(ValueError, match="the sweep has 1000002 runs"):
        SweepSpec(controllers=("random-walk", "home-route"), arenas=("2x5",), robots=(10,), runs=500_001)
    SweepSpec(controllers=("random-walk",), arenas=("2x5",), robots=(10,), runs=MAX_SWEEP_RUNS)


@pytest.mark.parametrize(("text", "match"), [
    ("runs = " + "[" * 100_000 + "]" * 100_000 + "\n", "nested too deeply"),
    ("runs = 1\nx = {" + "a={" * 5000 + "}" * 5001 + "\n", "nested too deeply"),
    (b"\xff\xfe runs = 1\n", "not UTF-8 text"),
])
def test_a_sweep_file_nested_too_deeply_or_not_utf8_is_a_clean_error(tmp_path, capsys, text, match):
    """A deeply nested sweep file ended in a RecursionError traceback from tomllib; a non-UTF-8 one in a bare
    "'utf-8' codec can't decode" without the file's name."""
    path = tmp_path / "sweep.toml"
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text, encoding="utf-8")
    assert main(["sweep", "--config", str(path), "--results", str(tmp_path / "r.jsonl"), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert f"{path}: not valid TOML: {match}" in err and "Traceback" not in err


@pytest.mark.parametrize(("field", "value"), [
    ("time_to_connectivity", 10**400), ("distance_m", 10**400), ("collisions", 10**400), ("max_cycles", 10**400),
    ("distance_m", float("nan")), ("distance_m", 1e308), ("distance_m", -1.0), ("time_to_connectivity", -1),
    ("collisions", -1),
])
def test_a_damaged_number_in_a_results_file_is_a_clean_error(tmp_path, capsys, field, value):
    """``"collisions": 1000...0`` (401 digits, valid JSON) ended the report in an OverflowError traceback; a NaN
    distance entered the medians silently; 1e308 failed in the plots ("arange: cannot compute length")."""
    recs = [record("random-walk", "2x5", 10, s, 100 + s) for s in range(2, 6)]
    recs[1][field] = value
    path = write_results(tmp_path / "r.jsonl", recs)
    assert main(["report", str(path), "--quiet", "--no-plots", "--out", str(tmp_path / "rep")]) == 2
    err = capsys.readouterr().err
    assert f"line 3: field {field!r} must be in [0, 2**53]" in err and "Traceback" not in err


def test_cli_run_with_a_huge_int_setting_is_a_clean_error():
    out = subprocess.run([sys.executable, "-m", "swarm_relay", "run", "--robots", "2", "--set", f"dt_s={10**400}"],
                         capture_output=True, text=True, timeout=120, check=False, cwd=REPO)
    assert out.returncode == 2 and "swarm-relay: error: RelayConfig.dt_s=" in out.stderr, out.stderr[-2000:]
    assert "Traceback" not in out.stderr
