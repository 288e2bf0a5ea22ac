"""Presets match docs/task.md; documented defaults equal the code's."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from swarm_relay_env import ARENAS, RelayConfig, paper_preset, swarm_relay_v0

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("arena,dist", [("2x5", 5.385), ("4x4", 5.657)])
@pytest.mark.parametrize("n", [10, 15, 20])
def test_paper_presets(arena, dist, n):
    env = swarm_relay_v0.parallel_env(arena=arena, n_robots=n)
    cfg = env.config
    assert cfg == paper_preset(arena, n)
    assert (cfg.arena_width_m, cfg.arena_height_m) == ARENAS[arena]
    assert cfg.home_sink_distance_m == pytest.approx(dist, abs=1e-3)
    assert cfg.home_xy == (-cfg.arena_width_m / 2, -cfg.arena_height_m / 2)
    assert cfg.min_relays == 5
    assert 220 <= cfg.kinematic_floor_steps <= 260
    assert len(env.possible_agents) == n and env.possible_agents[-1] == f"thymio_{n - 1}"
    assert not cfg.ir_detects_robots  # the paper senses walls only


def test_defaults_are_the_papers():
    cfg = RelayConfig()
    assert (cfg.arena_width_m, cfg.arena_height_m, cfg.n_robots) == (4.0, 4.0, 20)
    assert (cfg.max_cycles, cfg.dt_s, cfg.comm_range_m, cfg.optimal_range_m) == (10_000, 0.1, 1.0, 0.7)
    assert (cfg.robot_radius_m, cfg.wheel_axle_m, cfg.max_wheel_speed_mps) == (0.08, 0.10, 0.2)
    assert (cfg.ir_range_m, cfg.ir_rays_per_sensor, cfg.ir_ray_spacing_deg, cfg.ir_top_k) == (0.18, 7, 15.0, 4)
    assert cfg.placement_offset_m == 0.6 and cfg.placement_span_m == pytest.approx(0.6364)
    assert cfg.terminate_on_connection


def test_readme_config_table_matches_code():
    """Every row of the README's configuration table names a real field with its real default."""
    import dataclasses

    text = (ROOT / "README.md").read_text()
    rows = [line for line in text.splitlines() if line.startswith("| `") and "` |" in line]
    fields = {f.name: f.default for f in dataclasses.fields(RelayConfig)}
    checked = 0
    for line in rows:
        cells = [c.strip() for c in line.strip("|").split("|")]
        name = cells[0].strip("`")
        if name not in fields:
            continue
        default = cells[1].strip("`")
        assert default == repr(fields[name]), (name, default, fields[name])
        checked += 1
    assert checked == len(fields), f"README documents {checked} of {len(fields)} config fields"


def test_initial_placement_follows_spec():
    env = swarm_relay_v0.parallel_env(n_robots=20)
    env.reset(seed=5)
    p = env.poses
    lo, hi = -2.0 + 0.6, -2.0 + 0.6 + 0.6364
    # overlap resolution may push a few robots slightly out of the square; the bulk stays inside it
    inside = ((p[:, :2] >= lo - 0.1) & (p[:, :2] <= hi + 0.1)).all(axis=1)
    assert inside.mean() >= 0.9
    d = [math.dist(p[i, :2], p[j, :2]) for i in range(20) for j in range(i + 1, 20)]
    assert min(d) >= 0.16 - 1e-6  # no initial overlap (ours)
