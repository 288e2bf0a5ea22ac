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


def _module_graph() -> dict[str, set[str]]:
    mods: dict[str, Path] = {}
    for pkg in PACKAGES:
        for f in (ROOT / pkg).rglob("*.py"):
            name = ".".join(f.relative_to(ROOT).with_suffix("").parts)
            mods[name.removesuffix(".__init__")] = f
    graph: dict[str, set[str]] = {m: set() for m in mods}
    for m, f in mods.items():
        pkg = m if f.name == "__init__.py" else m.rpartition(".")[0]
        tree = ast.parse(f.read_text())
        skip = set()  # imports under ``if TYPE_CHECKING:`` are for type checkers only
        for node in ast.walk(tree):
            if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
                skip.update(id(n) for n in ast.walk(node))
        for node in ast.walk(tree):
            if id(node) in skip:
                continue
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    base = pkg.split(".")[: len(pkg.split(".")) - node.level + 1]
                    target = ".".join(base + ([node.module] if node.module else []))
                else:
                    target = node.module or ""
                # ``from pkg import module`` imports the module; ``from module import name`` imports the module
                found = [f"{target}.{a.name}" for a in node.names if f"{target}.{a.name}" in mods]
                if not found and target in mods:
                    found = [target]
            elif isinstance(node, ast.Import):
                found = [a.name for a in node.names if a.name in mods]
            else:
                continue
            graph[m].update(t for t in found if t != m)
    return graph


def test_no_import_cycles() -> None:
    graph = _module_graph()
    cycles = []
    state: dict[str, int] = {}
    path: list[str] = []

    def visit(v: str) -> None:
        state[v] = 1
        path.append(v)
        for w in sorted(graph[v]):
            if state.get(w) == 1:
                cycles.append(" -> ".join([*path[path.index(w):], w]))
            elif w not in state:
                visit(w)
        path.pop()
        state[v] = 2

    for v in sorted(graph):
        if v not in state:
            visit(v)
    # a package's __init__ importing its submodules, and submodules importing the package for a public name,
    # is how Python packages work: only cycles between two submodules count
    cycles = [c for c in cycles if not any(part in PACKAGES for part in c.split(" -> "))]
    assert not cycles, "import cycles:\n" + "\n".join(cycles)
def test_no_private_names_across_packages() -> None:
    bad = []
    for pkg in PACKAGES:
        for f in (ROOT / pkg).rglob("*.py"):
            for node in ast.walk(ast.parse(f.read_text())):
                if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                    top = node.module.split(".")[0]
                    if top in PACKAGES and top != pkg:
                        parts = node.module.split(".")[1:] + [a.name for a in node.names]
                        if any(p.startswith("_") and not p.endswith("__") for p in parts):
                            bad.append(f"{f.relative_to(ROOT)}: from {node.module} import "
                                       f"{', '.join(a.name for a in node.names)}")
    assert not bad, "private names imported from another package:\n" + "\n".join(bad)
