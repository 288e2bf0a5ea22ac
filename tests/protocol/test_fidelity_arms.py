"""Env overrides per controller arm (sweeps, TOML, CLI) and the fidelity modes that use them (``paper``)."""

from __future__ import annotations

from pathlib import Path

import pytest

from swarm_relay.cli import CLIError, main, parse_arm_set
from swarm_relay.results import read_results
from swarm_relay.sweep import (
    FIDELITY_ARM_OVERRIDES,
    FIDELITY_MODES,
    FIDELITY_NOTES,
    SweepSpec,
    build_config,
    load_sweep_toml,
    make_tasks,
    run_sweep,
)

DELAY = {"actuation_delay_steps": 1, "motor_noise_sd": 0.05}


def test_arm_overrides_reach_only_their_arm() -> None:
    spec = SweepSpec(controllers=("random-walk", "odneat"), arenas=("2x5",), robots=(10,), runs=2,
                     arm_overrides={"odneat": DELAY})
    tasks = make_tasks(spec)
    by = {c: [t for t in tasks if t.controller == c] for c in ("random-walk", "odneat")}
    assert all(t.arm_overrides == () for t in by["random-walk"])
    assert all(dict(t.arm_overrides) == DELAY for t in by["odneat"])
    # the arms' keys differ (their envs differ), but they share one env version: the report compares them
    assert by["random-walk"][0].code_version != by["odneat"][0].code_version
    assert len({t.env_version for t in tasks}) == 1
    # and that env version is not the one of a sweep without arm overrides
    plain = make_tasks(SweepSpec(controllers=("random-walk", "odneat"), arenas=("2x5",), robots=(10,), runs=2))
    assert plain[0].env_version != tasks[0].env_version
    assert {t.code_version for t in plain if t.controller == "random-walk"} == {by["random-walk"][0].code_version}


def test_arm_overrides_are_validated() -> None:
    with pytest.raises(ValueError, match="not in the sweep's controllers"):
        SweepSpec(controllers=("random-walk",), arm_overrides={"odneat": DELAY})
    with pytest.raises(ValueError, match="actuation_delay_steps"):
        SweepSpec(controllers=("odneat",), arm_overrides={"odneat": {"actuation_delay_steps": -2}})
    with pytest.raises(TypeError, match="mapping"):
        SweepSpec(controllers=("odneat",), arm_overrides={"odneat": 3})


def test_sweep_records_carry_the_arm_and_run_its_config(tmp_path: Path) -> None:
    spec = SweepSpec(controllers=("random-walk", "home-route"), arenas=("2x5",), robots=(10,), runs=1,
                     overrides={"max_cycles": 30, "terminate_on_connection": False},
                     arm_overrides={"home-route": {"actuation_delay_steps": 30}})
    run_sweep(spec, tmp_path / "r.jsonl", workers=1, progress=False)
    recs = {r["controller"]: r for r in read_results(tmp_path / "r.jsonl").records}
    assert recs["home-route"]["arm_overrides"] == {"actuation_delay_steps": 30}
    assert "arm_overrides" not in recs["random-walk"]
    # 30 steps of delay in a 30-step episode: the robots never move
    assert recs["home-route"]["distance_m"] == 0.0 and recs["random-walk"]["distance_m"] > 0.0


def test_toml_arm_env_table(tmp_path: Path) -> None:
    p = tmp_path / "s.toml"
    p.write_text('controllers = ["odneat"]\n[arm_env.odneat]\nactuation_delay_steps = 1\nmotor_noise_sd = 0.05\n')
    assert load_sweep_toml(p)["arm_overrides"] == {"odneat": DELAY}
    p.write_text('[arm_env]\nodneat = 3\n')
    with pytest.raises(ValueError, match=r"\[arm_env.NAME\]"):
        load_sweep_toml(p)


def test_cli_arm_set() -> None:
    assert parse_arm_set(["odneat:actuation_delay_steps=1", "odneat:motor_noise_sd=0.05"]) == {"odneat": DELAY}
    with pytest.raises(CLIError, match="CONTROLLER:KEY=VALUE"):
        parse_arm_set(["actuation_delay_steps=1"])


def test_cli_sweep_with_arm_set(tmp_path: Path, capsys) -> None:
    rc = main(["sweep", "--controllers", "home-route", "--arenas", "2x5", "--robots", "10", "--runs", "1",
               "--set", "max_cycles=20", "--arm-set", "home-route:actuation_delay_steps=2",
               "--results", str(tmp_path / "r.jsonl"), "--workers", "1", "--no-progress"])
    assert rc == 0
    (rec,) = read_results(tmp_path / "r.jsonl").records
    assert rec["arm_overrides"] == {"actuation_delay_steps": 2}
    rc = main(["sweep", "--controllers", "home-route", "--arm-set", "odneat:actuation_delay_steps=2",
               "--results", str(tmp_path / "s.jsonl"), "--workers", "1", "--no-progress"])
    assert rc == 2 and "not in the sweep's controllers" in capsys.readouterr().err


def test_every_fidelity_mode_is_documented_and_builds() -> None:
    assert set(FIDELITY_NOTES) == set(FIDELITY_MODES)
    assert set(FIDELITY_ARM_OVERRIDES) <= set(FIDELITY_MODES)
    for mode in FIDELITY_MODES:
        for c in ("random-walk", "home-route", "odneat"):
            build_config("4x4", 20, fidelity=mode, controller=c)
