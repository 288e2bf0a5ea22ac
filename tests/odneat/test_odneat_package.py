"""Package hygiene: public names resolve; importing odneat pulls in nothing outside numpy/numba/stdlib."""

from __future__ import annotations

import subprocess
import sys

import odneat


def test_public_names_resolve() -> None:
    for name in odneat.__all__:
        assert getattr(odneat, name) is not None, name


def test_import_is_self_contained() -> None:
    code = (
        "import sys, odneat; bad = sorted({m.split('.')[0] for m in sys.modules} & "
        "{'swarm_relay_env', 'baselines', 'matplotlib', 'graphviz', 'torch', 'pymunk'}); print(bad)"
    )
    out = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        check=True,
        cwd=str(__import__("pathlib").Path(odneat.__file__).parents[1]),
    )
    assert out.stdout.strip() == "[]"
