"""The import direction: the pure core never imports LCM, plotting, the web, the bus or the nodes."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "mazebot"
CORE = ["geometry.py", "grid.py", "errors.py", "robot.py", "metrics.py", "clock.py",
        "sim", "odometry", "control", "slam", "planning", "exploration"]
FORBIDDEN = ("lcm", "matplotlib", "starlette", "uvicorn", "websockets", "mazebot.bus", "mazebot.nodes",
             "mazebot.msgs", "mazebot.viewer", "mazebot.render", "mazebot.cli", "mazebot.commands",
             "mazebot.runner", "mazebot.io.lcmlog", "mazebot.report")


def _core_files() -> list[Path]:
    out: list[Path] = []
    for name in CORE:
        p = SRC / name
        out.extend(sorted(p.rglob("*.py")) if p.is_dir() else [p] if p.exists() else [])
    return out


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    pkg = ["mazebot", *path.relative_to(SRC).parent.parts]
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg[: len(pkg) - node.level + 1]
                mod = ".".join([*base, node.module] if node.module else base)
            else:
                mod = node.module or ""
            names.add(mod)
            names.update(f"{mod}.{a.name}" for a in node.names)
    return names


@pytest.mark.parametrize("path", _core_files(), ids=lambda p: str(p.relative_to(SRC)))
def test_core_module_imports_no_edge(path: Path) -> None:
    bad = sorted(n for n in _imports(path) for f in FORBIDDEN if n == f or n.startswith(f + "."))
    assert not bad, f"{path.relative_to(SRC)} imports edge modules: {bad}"
