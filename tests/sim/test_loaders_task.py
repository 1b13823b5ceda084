"""Start and goal for any map: the TOML sidecar, keyword overrides (also on TOML worlds), the
map-frame origin, and bad tasks refused naming the file, the key and the reason."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from hsoc.server.sim import WorldError, load_world
from hsoc.server.sim.task import load_task, map_stem, sidecar_path, task_from_args

ROOM = """\
image: room.pgm
resolution: 0.1
origin: [10.0, 20.0, 0.0]
negate: 0
occupied_thresh: 0.65
free_thresh: 0.196
"""


@pytest.fixture
def room(tmp_path: Path) -> Path:
    """A 4 x 3 m empty map_server room whose lower-left corner is at (10, 20) in its frame."""
    (tmp_path / "room.pgm").write_bytes(b"P5\n40 30\n255\n" + bytes([254]) * 1200)
    path = tmp_path / "room.yaml"
    path.write_text(ROOM)
    return path


def test_sidecar_names() -> None:
    assert map_stem("world_0.world.gz") == "world_0"
    assert map_stem("a.b.SDF") == "a.b"
    assert map_stem("lab.map") == "lab"
    assert map_stem("room.yaml") == "room"
    assert sidecar_path("/d/world_0.world.gz") == Path("/d/world_0.task.toml")


def test_the_sidecar_next_to_the_map_is_read(room: Path) -> None:
    (room.parent / "room.task.toml").write_text(
        "start = [11.0, 21.0, 45.0]\ntargets = [[13.0, 22.0], [11.5, 22.5]]\n"
        "goal_radius = 0.4\nrobot_radius = 0.3\n"
    )
    w = load_world(room)
    assert w.origin == (10.0, 20.0)
    assert w.robot_start == pytest.approx((1.0, 1.0, math.radians(45)))
    assert w.targets == ((3.0, 2.0), (1.5, 2.5))
    assert (w.target_radius, w.robot_radius) == (0.4, 0.3)
    assert w.to_map(1.0, 1.0) == (11.0, 21.0) and w.from_map(11.0, 21.0) == (1.0, 1.0)


def test_an_explicit_task_file_replaces_the_sidecar(room: Path, tmp_path: Path) -> None:
    (room.parent / "room.task.toml").write_text("start = [11, 21, 0]\ngoal = [13, 22]\n")
    other = tmp_path / "other.toml"
    other.write_text("start = [12, 21, 90]\ngoal = [11, 22]\n")
    w = load_world(room, task=other)
    assert w.to_map(*w.robot_start[:2]) == (12.0, 21.0)
    assert w.to_map(*w.targets[0]) == (11.0, 22.0)
    with pytest.raises(WorldError, match=r"gone.toml: no such task file"):
        load_world(room, task=tmp_path / "gone.toml")


def test_keywords_override_the_sidecar_field_by_field(room: Path) -> None:
    (room.parent / "room.task.toml").write_text(
        "start = [11, 21, 0]\ngoal = [13, 22]\ngoal_radius = 0.5\n"
    )
    w = load_world(room, targets=[(12, 22), (13, 21)], robot_radius=0.2)
    assert w.to_map(*w.robot_start[:2]) == (11.0, 21.0)
    assert [w.to_map(*t) for t in w.targets] == [(12.0, 22.0), (13.0, 21.0)]
    assert (w.target_radius, w.robot_radius) == (0.5, 0.2)


def test_keywords_on_a_toml_world_replace_its_own() -> None:
    base = load_world("table2")
    assert base.origin == (0.0, 0.0)
    w = load_world("table2", start=(2.0, 2.0, 0.0), goal=(8.0, 2.0), goal_radius=0.5)
    assert w.robot_start == pytest.approx((2.0, 2.0, 0.0))
    assert w.targets == ((8.0, 2.0),) and w.target_radius == 0.5
    assert w.obstacles == base.obstacles and w.size == base.size and w.name == "table2"
    # what was not overridden is the world's own
    only = load_world("table2", robot_radius=0.2)
    assert only.robot_start == pytest.approx(base.robot_start) and only.targets == base.targets
    blocked = base.obstacles[0]
    cx, cy = np.asarray(blocked).mean(axis=0)
    with pytest.raises(
        WorldError, match=r"table2.toml: start: the robot .* overlaps obstacle\[0\]"
    ):
        load_world("table2", start=(float(cx), float(cy), 0.0))


@pytest.mark.parametrize(
    ("text", "pattern"),
    [
        ("start = [1, 2]\n", r"t.toml: start: must be \[x, y, heading_deg\], got \[1, 2\]"),
        ('start = [1, 2, "n"]\n', r"t.toml: start: must be .* of finite numbers"),
        ("goal = 3\n", r"t.toml: goal: must be \[x, y\], got 3"),
        ("goal = [1, 2]\ntargets = [[1, 2]]\n", r"t.toml: goal: give goal or targets, not both"),
        ("targets = []\n", r"t.toml: targets: must be a non-empty list"),
        ("targets = [[1, 2], [3]]\n", r"t.toml: targets\[1\]: must be \[x, y\]"),
        ("goal_radius = 0\n", r"t.toml: goal_radius: must be a positive number"),
        ("robot_radius = true\n", r"t.toml: robot_radius: must be a positive number"),
        ("star = [1, 2, 3]\n", r"t.toml: star: unknown key .allowed: goal, goal_radius"),
        ("start = [1, 2, 3\n", r"t.toml: TOML syntax error"),
    ],
)
def test_bad_sidecars(tmp_path: Path, text: str, pattern: str) -> None:
    p = tmp_path / "t.toml"
    p.write_text(text)
    with pytest.raises(WorldError, match=pattern):
        load_task(p)


def test_bad_keywords_name_the_map(room: Path) -> None:
    with pytest.raises(WorldError, match=r"room.yaml: start: must be \[x, y, heading_deg\]"):
        load_world(room, start=(1.0, 2.0), goal=(11, 21))
    with pytest.raises(WorldError, match=r"room.yaml: goal: must be \[x, y\] of finite numbers"):
        load_world(room, start=(11, 21, 0), goal=(math.nan, 21))
    with pytest.raises(WorldError, match="arguments: goal: give goal or targets, not both"):
        task_from_args(goal=(1, 2), targets=[(1, 2)])


def test_a_task_outside_the_map_names_where_it_came_from(room: Path) -> None:
    (room.parent / "room.task.toml").write_text("start = [11, 21, 0]\ngoal = [1, 1]\n")
    with pytest.raises(
        WorldError, match=r"room.yaml: goal \(from room.task.toml\): \[1, 1\] is outside the map"
    ):
        load_world(room)
