"""Every example runs (tiny budgets)."""

from __future__ import annotations

import pytest


def test_quickstart(load_example):
    m = load_example("quickstart").main(["--steps", "50", "--robots", "5"])
    assert m["step"] == 50


def test_custom_controller(load_example):
    r = load_example("custom_controller").main(["--steps", "300", "--robots", "10"])
    assert r.steps <= 300 and r.distance_m > 0


def test_record_gif(tmp_path, load_example):
    pytest.importorskip("imageio")
    out = tmp_path / "ep.gif"
    r = load_example("record_gif").main(["--steps", "60", "--robots", "5", "--every", "20", "--out", str(out)])
    assert out.stat().st_size > 1000 and r.steps == 60
