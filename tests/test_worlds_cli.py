"""``hsoc worlds``: generate writes a world load_world loads and check passes; an impassable world
is reported by check with exit 1 and the reason; list names the shipped worlds and families."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from hsoc.server.sim import load_world

ROOT = Path(__file__).resolve().parent.parent

WALLED = """
size = [6.0, 6.0]
[robot]
start = [3.0, 1.0, 90.0]
[[obstacle]]
center = [3.0, 3.0]
size = [6.0, 0.2]
[targets]
sequence = [[3.0, 5.0]]
"""


def hsoc(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "hsoc", "worlds", *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )


def test_generate_writes_a_world_that_loads_and_passes_check(tmp_path: Path) -> None:
    out = tmp_path / "rooms-3.toml"
    gen = hsoc("generate", "--family", "rooms", "--seed", "3", "--out", str(out))
    assert gen.returncode == 0, gen.stderr
    assert f"{out}: rooms-3 (train)" in gen.stdout and "tortuosity" in gen.stdout
    world = load_world(out)
    assert world.name == "rooms-3" and world.targets
    check = hsoc("check", str(out), "--json")
    assert check.returncode == 0, check.stderr
    doc = json.loads(check.stdout)
    assert doc["passable"] is True and doc["reason"] == "" and doc["name"] == "rooms-3"
    assert doc["difficulty"]["path_length"] > 0
    assert doc["targets"] == len(world.targets) and doc["radius"] == world.robot_radius


def test_check_reports_an_impassable_world_with_exit_1(tmp_path: Path) -> None:
    path = tmp_path / "walled.toml"
    path.write_text(WALLED, encoding="utf-8")
    check = hsoc("check", str(path))
    assert check.returncode == 1
    assert check.stdout.startswith(
        f"{path}: impassable: target 0 (3.00, 5.00) is unreachable from the start (3.00, 1.00)"
    )
    big = hsoc("check", "table2", "--radius", "3", "--json")  # a shipped world, too big a disc
    assert big.returncode == 1
    doc = json.loads(big.stdout)
    assert doc["passable"] is False and doc["reason"].startswith("the start")


def test_bad_input_is_exit_2_with_the_reason(tmp_path: Path) -> None:
    missing = hsoc("check", str(tmp_path / "nope.toml"))
    assert missing.returncode == 2 and "no such world file" in missing.stderr
    out = tmp_path / "x.toml"
    bad = hsoc("generate", "--family", "maze", "--seed", "1", "--out", str(out))
    assert bad.returncode == 2 and "unknown world family 'maze'" in bad.stderr
    assert not out.exists()


def test_list_names_shipped_worlds_and_families() -> None:
    lst = hsoc("list", "--json")
    assert lst.returncode == 0, lst.stderr
    doc = json.loads(lst.stdout)
    assert {"table1", "trap"} <= set(doc["shipped"])
    assert set(doc["families"]) == {"barn", "rooms", "clutter", "barrier"}
