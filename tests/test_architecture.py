"""The import graph of occpos: domain packages import downward only, no cycles, and no over-long functions.

Layers (issue 13): camera <- pose <- estimate <- track <- fuse, with sources, viz, evaluate and simulate beside
them; ``app`` (the jobs) and ``commands`` (the CLI) on top. Every import counts, module-level or inside a function.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "occpos"

BASE = {"atomic", "csvio", "errors", "jsonable", "jsonio", "progress", "yamlio", "config", "__init__"}
DOMAIN = ["camera", "pose", "estimate", "track", "fuse"]          # each may import those before it
BESIDE = {                                                       # what the side packages may import
    "sources": set(),
    "viz": {"camera", "pose", "estimate", "track", "zones"},       # zones: occpos zones show (issue 14)
    "evaluate": {"camera", "pose", "estimate", "track", "zones"},  # zones: evaluate --zones (issue 14)
    "simulate": {"camera", "pose"},                               # never the estimator (issue 12)
    "zones": {"camera", "pose", "estimate", "track"},              # safety zones (issue 14): never fuse or app
}
TOP = {"app": set(DOMAIN) | set(BESIDE), "commands": set(DOMAIN) | set(BESIDE) | {"app"}, "cli": {"commands"}}
MAX_FUNCTION_LINES = 80


def allowed(pkg: str) -> set[str]:
    """The occpos subpackages / top modules that ``pkg`` may import (besides itself)."""
    if pkg == "__init__":
        return {"camera"}                                        # the lazily imported public API
    if pkg in BASE:
        return BASE
    if pkg in DOMAIN:
        return BASE | set(DOMAIN[:DOMAIN.index(pkg)])
    if pkg in BESIDE:
        return BASE | BESIDE[pkg]
    return BASE | TOP[pkg]


def package_of(path: Path) -> str:
    rel = path.relative_to(SRC).parts
    return rel[0] if len(rel) > 1 else rel[0][:-3]


def imports() -> dict[str, set[tuple[str, str]]]:
    """pkg -> {(imported occpos subpackage, 'file:line')}, every import statement in the tree."""
    out: dict[str, set[tuple[str, str]]] = {}
    for path in sorted(SRC.rglob("*.py")):
        pkg = package_of(path)
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module] if isinstance(node, ast.ImportFrom) and node.module and node.level == 0
                     else [])
            for name in names:
                parts = name.split(".")
                if parts[0] == "occpos" and len(parts) > 1 and parts[1] != pkg:
                    out.setdefault(pkg, set()).add((parts[1], f"{path.relative_to(SRC)}:{node.lineno}"))
    return out


def test_every_package_is_placed_in_a_layer():
    known = BASE | set(DOMAIN) | set(BESIDE) | set(TOP)
    assert {package_of(p) for p in SRC.rglob("*.py")} <= known


def test_domain_packages_import_downward_only():
    bad = sorted(f"{where}: {pkg} imports {dep}" for pkg, deps in imports().items()
                 for dep, where in deps if dep not in allowed(pkg))
    assert not bad, "\n".join(bad)


def test_no_import_cycle_between_packages():
    graph = {pkg: {d for d, _ in deps} for pkg, deps in imports().items()}

    def reach(start: str) -> set[str]:
        seen, todo = set(), [start]
        while todo:
            for nxt in graph.get(todo.pop(), ()):
                if nxt not in seen:
                    seen.add(nxt)
                    todo.append(nxt)
        return seen
    cycles = sorted(p for p in graph if p in reach(p) and p != "__init__")
    assert not cycles, f"packages on an import cycle: {cycles}"


def test_the_rules_catch_an_upward_import(tmp_path):
    """The check itself: a domain module importing the application layer is reported."""
    assert "app" not in allowed("track") and "fuse" not in allowed("estimate") and "viz" not in allowed("track")
    assert "track" in allowed("fuse") and "app" in allowed("commands")


@pytest.mark.parametrize("path", sorted(SRC.rglob("*.py")), ids=lambda p: str(p.relative_to(SRC)))
def test_no_function_longer_than_80_lines(path):
    long = [f"{node.name} ({node.end_lineno - node.lineno + 1} lines, line {node.lineno})"
            for node in ast.walk(ast.parse(path.read_text(encoding="utf-8")))
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef))
            and node.end_lineno - node.lineno + 1 > MAX_FUNCTION_LINES]
    assert not long, f"{path.relative_to(SRC)}: {', '.join(long)}"
