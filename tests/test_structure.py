"""The code's shape: everything imports under the one ``hsoc`` namespace, no floor imports a
higher one (protocol < controller, server < client < web < the ``hsoc`` command's modules), no
module is over 600 lines and no function in web/ or hsoc/ over 80."""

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
    top = ROOT / "hsoc"  # hsoc/<package> are links to the folders above, walked already
    found += [
        (p, TOP) for p in sorted(top.rglob("*.py")) if p.relative_to(top).parts[0] not in FLOORS
    ]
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


#: The limits: a module a reader takes in whole, an entry point's function a screen or so.
MAX_MODULE_LINES = 600
MAX_FUNCTION_LINES = 80


def test_no_module_is_over_600_lines() -> None:
    long = [
        f"{p.relative_to(ROOT)}: {n} lines"
        for p, _ in _modules()
        if (n := len(p.read_text().splitlines())) > MAX_MODULE_LINES
    ]
    assert not long, f"over {MAX_MODULE_LINES} lines; split by concept:\n" + "\n".join(long)


def test_no_function_in_web_or_hsoc_is_over_80_lines() -> None:
    long = []
    for path, floor in _modules():
        if floor < FLOORS["web"]:
            continue
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                n = (node.end_lineno or node.lineno) - node.lineno + 1
                if n > MAX_FUNCTION_LINES:
                    long.append(f"{path.relative_to(ROOT)}:{node.lineno}: {node.name}, {n} lines")
    assert not long, f"over {MAX_FUNCTION_LINES} lines; name the steps:\n" + "\n".join(long)


def test_the_limits_see_the_code() -> None:
    """The checks above walk every package (a new folder is not silently outside them)."""
    walked = {p.relative_to(ROOT).parts[0] for p, _ in _modules()}
    assert walked == {*FLOORS, "hsoc"}
    assert len(_modules()) > 150
