"""Scenarios and maintenance metrics through the protocol tooling: ``swarm-relay scenarios``, ``run/sweep
--scenario``, the results records, the report, and the version hash of default runs (unchanged)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from swarm_relay.cli import main
from swarm_relay.results import env_version, read_results
from swarm_relay.sweep import SweepSpec, build_config, make_tasks
from swarm_relay_env.scenarios import SCENARIOS

TINY_MAINT = ["--robots", "4", "--set", "max_cycles=30", "--set", "physics=kinematic"]


def _run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


def test_scenarios_lists_one_line_each_name_first(capsys: pytest.CaptureFixture[str]) -> None:
    rc, out, _ = _run(capsys, "scenarios")
    lines = out.strip().splitlines()
    assert rc == 0 and len(lines) == len(SCENARIOS)
    for line, (name, sc) in zip(lines, SCENARIOS.items()):
        assert line.split()[0] == name and line.endswith(sc.summary)


def test_run_a_scenario_with_maintenance_metrics(capsys: pytest.CaptureFixture[str]) -> None:
    rc, out, err = _run(capsys, "run", "--scenario", "maintenance-4x4", *TINY_MAINT, "--json")
    assert rc == 0, err
    assert "scenario maintenance-4x4 (4x4) with 4 robots" in out and "maintenance:" in out
    data = json.loads(out.strip().splitlines()[-1])
    assert data["scenario"] == "maintenance-4x4" and data["steps"] == 30
    m = data["maintenance"]
    assert m["steps"] == 30 and m["min_relays"] == 5 and isinstance(m["samples"], list)
    rc, out, _ = _run(capsys, "run", "--scenario", "paper-2x5", "--robots", "3", "--set", "max_cycles=5", "--json")
    data = json.loads(out.strip().splitlines()[-1])
    assert rc == 0 and data["arena"] == "2x5" and "maintenance" not in data


@pytest.mark.parametrize(("argv", "message"), [
    (["run", "--scenario", "paper-4x5"], "scenario='paper-4x5' is unknown (did you mean 'paper-4x4'?)"),
    (["run", "--scenario", "paper-2x5", "--arena", "4x4"], "scenario 'paper-2x5' has its own arena (2x5)"),
    (["sweep", "--scenario", "nope"], "scenario='nope' is unknown"),
    (["sweep", "--scenario", "paper-2x5", "--arenas", "4x4"], "scenario 'paper-2x5' has the arena '2x5', not '4x4'"),
])
def test_scenario_errors_are_one_line(capsys: pytest.CaptureFixture[str], argv: list[str], message: str) -> None:
    rc, _, err = _run(capsys, *argv)
    assert rc == 2 and message in err and "Traceback" not in err


def test_sweep_a_scenario_then_report(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    results = tmp_path / "m.jsonl"
    argv = ["sweep", "--scenario", "maintenance-4x4", "--controllers", "home-route", "--runs", "2", *TINY_MAINT,
            "--workers", "1", "--no-progress", "--results", str(results)]
    rc, _, err = _run(capsys, *argv)
    assert rc == 0 and "2 runs done" in err, err
    recs = read_results(results).records
    assert {r["scenario"] for r in recs} == {"maintenance-4x4"} and {r["arena"] for r in recs} == {"4x4"}
    m = recs[0]["maintenance"]
    assert "samples" not in m and m["min_relays"] == 5 and m["unrepaired_failures"] == 0
    rc, out, _ = _run(capsys, "report", str(results), "--out", str(tmp_path / "rep"), "--no-plots")
    assert rc == 0 and "(scenario maintenance-4x4)" in out and "Maintenance (means over the runs" in out
    assert "| pre-programmed | 0/2 | - |" in out  # 30 steps: neither run connected


def test_report_maintenance_table_numbers() -> None:
    from relay_testing import record

    from swarm_relay.report import render_markdown

    def maint(first, frac, disc, brk, fail, broke, rep, unrep, relays, lam, lam_min, cuts):
        return {"first_connection_step": first, "connected_fraction": frac, "disconnections": disc,
                "mean_disconnection_steps": brk, "disconnected_at_end": False, "failures": fail,
                "breaking_failures": broke, "mean_repair_steps": rep, "min_relays": 5, "relays_in_use_mean": relays,
                "fiedler_mean": lam, "fiedler_min": lam_min, "cut_vertices_mean": cuts, "unrepaired_failures": unrep}

    recs = [record("home-route", "4x4", 20, 2, 700), record("home-route", "4x4", 20, 3, 900),
            record("home-route", "4x4", 20, 4, 10_000, connected=False)]
    recs[0]["maintenance"] = maint(700, 1.0, 0, None, 2, 1, 30.0, 0, 9.0, 0.07, 0.05, 8.0)
    recs[1]["maintenance"] = maint(900, 0.5, 2, 40.0, 3, 2, 50.0, 1, 7.0, 0.03, 0.0, 6.0)
    recs[2]["maintenance"] = maint(None, None, 0, None, 0, 0, None, 0, None, None, None, None)
    text = render_markdown(recs)
    assert ("| pre-programmed | 2/3 | 75.0 | 1.0 | 40.0 | 5 (3) | 40.0 | 1 | 8.0 (5) | 0.0500 | 0.0250 | 7.0 |"
            in text)


def test_default_runs_keep_their_version_and_records() -> None:
    """The new fields are left out of the version hash at their defaults: the hashes of the paper's cells are the
    ones runs had before scenarios existed (pinned), and default records carry no new field."""
    assert env_version(build_config("4x4", 20), fidelity="default").endswith("+ef8fc4a6")
    assert env_version(build_config("2x5", 20, fidelity="paper"), fidelity="paper").endswith("+34a129c5")
    # the paper's scenarios are the paper presets: the same keys
    spec = SweepSpec(scenario="paper-4x4", controllers=("home-route",), runs=1)
    plain = SweepSpec(arenas=("4x4",), robots=(20,), controllers=("home-route",), runs=1)
    assert spec.arenas == ("4x4",) and spec.robots == (20,)
    assert [t.key for t in make_tasks(spec)] == [t.key for t in make_tasks(plain)]
    assert SweepSpec().arenas == ("2x5", "4x4")


def test_a_sweep_file_can_name_a_scenario(tmp_path: Path) -> None:
    from swarm_relay.sweep import load_sweep_toml

    toml = tmp_path / "s.toml"
    toml.write_text('scenario = "failures-4x4"\ncontrollers = ["home-route"]\nruns = 1\n')
    spec = SweepSpec(**load_sweep_toml(toml))
    assert spec.scenario == "failures-4x4" and spec.arenas == ("4x4",) and spec.robots == (20,)
    (task,) = make_tasks(spec)
    assert task.scenario == "failures-4x4"
    assert build_config("4x4", 20, scenario="failures-4x4").fault_count == 6
