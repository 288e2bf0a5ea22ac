"""Every example runs (tiny budgets)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def load(name):
    spec = importlib.util.spec_from_file_location(f"example_{name}", EXAMPLES / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_quickstart():
    m = load("quickstart").main(["--steps", "50", "--robots", "5"])
    assert m["step"] == 50


def test_custom_controller():
    r = load("custom_controller").main(["--steps", "300", "--robots", "10"])
    assert r.steps <= 300 and r.distance_m > 0


def test_record_gif(tmp_path):
    pytest.importorskip("imageio")
    out = tmp_path / "ep.gif"
    r = load("record_gif").main(["--steps", "60", "--robots", "5", "--every", "20", "--out", str(out)])
    assert out.stat().st_size > 1000 and r.steps == 60
