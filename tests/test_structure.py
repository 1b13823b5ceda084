"""The code's shape: everything imports under the one ``hsoc`` namespace, and no floor imports a
higher one (protocol < controller, server < client < web < the ``hsoc`` command's modules)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
#: each package's floor; a module may import from its own floor and those below
FLOORS = {"protocol": 0, "controller": 1, "server": 1, "client": 2, "web": 3}
TOP = 4  # hsoc/*.py: the command line, benches, router
PACKAGES = set(FLOORS)


def _modules() -> list[tuple[Path, int]]:
    found = [(p, FLOORS[d]) for d in FLOORS for p in sorted((ROOT / d).rglob("*.py"))]
    found += [(p, TOP) for p in sorted((ROOT / "hsoc").glob("*.py"))]
    for sub in ("commands", "bench"):
        found += [(p, TOP) for p in sorted((ROOT / "hsoc" / sub).glob("*.py"))]
    return found


def _imports(path: Path) -> list[tuple[int, str]]:
    out = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.append((node.lineno, node.module))
        elif isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
    return out


def _floor(module: str) -> int | None:
    parts = module.split(".")
    if parts[0] != "hsoc":
        return None
    if len(parts) > 1 and parts[1] in FLOORS:
        return FLOORS[parts[1]]
    return TOP


@pytest.mark.parametrize("tree", ["code", "tests"])
def test_nothing_imports_a_bare_top_level_package(tree: str) -> None:
    paths = [p for p, _ in _modules()] if tree == "code" else sorted((ROOT / "tests").rglob("*.py"))
    bad = [
        f"{p.relative_to(ROOT)}:{line}: {m}"
        for p in paths
        for line, m in _imports(p)
        if m.split(".")[0] in PACKAGES
    ]
    assert not bad, "import these as hsoc.<package>:\n" + "\n".join(bad)


def test_no_floor_imports_a_higher_one() -> None:
    bad = []
    for path, floor in _modules():
        for line, module in _imports(path):
            got = _floor(module)
            if got is not None and got > floor:
                bad.append(f"{path.relative_to(ROOT)}:{line}: {module}")
    assert not bad, "imports from a higher floor:\n" + "\n".join(bad)
