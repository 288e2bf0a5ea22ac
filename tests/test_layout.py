"""The README's layout section matches the tree, and the packages import each other in one direction only."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ["swarm_relay_env", "odneat", "baselines", "swarm_relay"]
# what each package may import (its own modules aside)
ALLOWED = {
    "swarm_relay_env": set(),
    "odneat": set(),
    "baselines": {"swarm_relay_env", "odneat"},
    "swarm_relay": {"swarm_relay_env", "odneat", "baselines"},
}


def _layout_block() -> str:
    text = (ROOT / "README.md").read_text()
    section = text.split("\n## Layout\n", 1)[1].split("\n## ", 1)[0]
    return section.split("```", 2)[1]


def _listed_modules() -> dict[str, set[str]]:
    listed: dict[str, set[str]] = {}
    current = None
    for line in _layout_block().splitlines():
        head = re.match(r"^([a-z_]+)/", line)
        if head:
            current = head.group(1)
        if current in PACKAGES:
            listed.setdefault(current, set()).update(re.findall(r"\b([a-z_0-9/]+\.py)\b", line))
    return listed


def _modules(pkg: str) -> set[str]:
    return {p.relative_to(ROOT / pkg).as_posix() for p in (ROOT / pkg).rglob("*.py")
            if p.name not in {"__init__.py", "__main__.py"}}


@pytest.mark.parametrize("pkg", PACKAGES)
def test_readme_layout_lists_every_module(pkg: str) -> None:
    listed = _listed_modules().get(pkg, set())
    actual = _modules(pkg)
    assert listed == actual, (f"README layout and {pkg}/ differ: missing from README {sorted(actual - listed)}, "
                              f"not in the tree {sorted(listed - actual)}")


def _imports(path: Path) -> set[str]:
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            out.add(node.module.split(".")[0])
        elif isinstance(node, ast.Import):
            out.update(a.name.split(".")[0] for a in node.names)
    return out


@pytest.mark.parametrize("pkg", PACKAGES)
def test_packages_import_in_one_direction(pkg: str) -> None:
    bad = {}
    for f in (ROOT / pkg).rglob("*.py"):
        wrong = (_imports(f) & set(PACKAGES)) - ALLOWED[pkg] - {pkg}
        if wrong:
            bad[f.relative_to(ROOT).as_posix()] = sorted(wrong)
    assert not bad, f"{pkg} may import only {sorted(ALLOWED[pkg])}: {bad}"
