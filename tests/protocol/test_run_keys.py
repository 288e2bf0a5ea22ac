"""Run keys name what decides a run: a resumed sweep never reuses the runs of another PPO policy file."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from baselines import controller_identity, register_controller
from baselines.controllers import CONTROLLERS
from swarm_relay.sweep import SweepSpec, make_tasks

SHIPPED = Path(__file__).resolve().parents[2] / "baselines" / "data" / "ppo_policy.pt"


def _versions(controller: str, **options) -> set[str]:
    spec = SweepSpec(controllers=(controller,), arenas=("4x4",), robots=(10,), runs=1,
                     controller_options={controller: options} if options else {})
    return {t.code_version for t in make_tasks(spec)}


def test_the_ppo_arm_is_keyed_by_its_policy_file(tmp_path: Path) -> None:
    if not SHIPPED.is_file():
        pytest.skip("no shipped policy in this installation")
    copy = tmp_path / "same.pt"
    shutil.copyfile(SHIPPED, copy)
    other = tmp_path / "other.pt"
    other.write_bytes(SHIPPED.read_bytes() + b"\0")  # any other content
    assert "policy_sha256" in controller_identity("ppo")
    assert controller_identity("ppo") == controller_identity("ppo", checkpoint=str(copy))
    assert controller_identity("ppo") != controller_identity("ppo", checkpoint=str(other))
    default, other_v = _versions("ppo"), _versions("ppo", checkpoint=str(other))
    assert default.isdisjoint(other_v)


def test_controllers_without_an_identity_keep_their_keys() -> None:
    assert controller_identity("home-route") == {} and controller_identity("random-walk") == {}
    saved = dict(CONTROLLERS)
    try:
        register_controller("keyed-test", CONTROLLERS["random-walk"], identity=lambda **o: {"weights": o.get("w")})
        assert controller_identity("keyed-test", w=3) == {"weights": 3}
        register_controller("keyed-test", CONTROLLERS["random-walk"])  # re-registered without: no identity left
        assert controller_identity("keyed-test", w=3) == {}
    finally:
        CONTROLLERS.clear()
        CONTROLLERS.update(saved)
