"""World files: every shipped world loads and makes sense; every kind of bad file is refused
with a WorldError naming the file, the key and the reason."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from hsoc.server.sim import World, WorldError, load_world, world_names
from hsoc.server.sim.geometry import signed_area

GOOD = """
name = "tiny"
size = [6.0, 4.0]
[robot]
start = [1.0, 1.0, 90.0]
[[obstacle]]
center = [3.0, 2.0]
size = [1.0, 1.0]
[targets]
radius = 0.3
sequence = [[5.0, 3.0]]
"""


def write(tmp_path: Path, text: str, name: str = "bad.toml") -> Path:
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


# ---------------------------------------------------------------- shipped worlds


def test_shipped_world_names() -> None:
    assert {"open", "table1", "table2", "clutter30"} <= set(world_names())


@pytest.mark.parametrize("name", world_names())
def test_every_shipped_world_loads_and_is_consistent(name: str) -> None:
    w = load_world(name)
    assert w.name == name
    assert w.segments.shape == (sum(len(p) for p in w.obstacles) + 4, 4)
    for poly in w.obstacles:
        assert signed_area(np.asarray(poly)) > 0  # stored counter-clockwise
    x, y, _ = w.robot_start
    assert w.free(np.array([[x, y]]), w.robot_radius)[0]
    assert len(w.targets) >= 1
    assert np.all(w.free(np.array(w.targets), 0.0))


def test_shipped_worlds_match_their_purpose() -> None:
    open_ = load_world("open")
    assert open_.obstacles == () and 4 <= len(open_.targets) <= 6
    t1 = load_world("table1")
    assert len(t1.obstacles) >= 8
    # some rectangles are rotated: not every edge is axis-aligned
    e = t1.segments[:, 2:] - t1.segments[:, :2]
    assert np.any((np.abs(e[:, 0]) > 1e-9) & (np.abs(e[:, 1]) > 1e-9))
    c30 = load_world("clutter30")
    assert len(c30.obstacles) == 30 and len(c30.targets) == 15
    assert any(len(p) != 4 for p in c30.obstacles)  # polygons as well as rectangles
    assert 110 <= len(c30.segments) <= 160


def test_table2_obstacle_lies_between_start_and_target() -> None:
    w = load_world("table2")
    assert len(w.targets) == 1
    (sx, sy, _), (tx, ty) = w.robot_start, w.targets[0]
    f = np.linspace(0, 1, 200)[:, None]
    line = np.hstack([sx + f * (tx - sx), sy + f * (ty - sy)])
    assert not np.all(w.free(line, 0.0))  # the straight path is blocked


def test_load_by_path_and_unknown_name(tmp_path: Path) -> None:
    w = load_world(write(tmp_path, GOOD, "tiny.toml"))
    assert w.name == "tiny" and w.size == (6.0, 4.0)
    assert w.robot_start == (1.0, 1.0, pytest.approx(math.pi / 2))
    assert w.robot_radius == 0.25  # the default
    with pytest.raises(WorldError, match=r"nowhere.*no such world.*table1"):
        load_world("nowhere")


def test_name_defaults_to_file_stem(tmp_path: Path) -> None:
    w = load_world(write(tmp_path, GOOD.replace('name = "tiny"', ""), "room7.toml"))
    assert w.name == "room7"


def test_clockwise_polygon_is_stored_counter_clockwise(tmp_path: Path) -> None:
    text = GOOD.replace(
        "center = [3.0, 2.0]\nsize = [1.0, 1.0]", "polygon = [[3, 2], [3, 3], [4, 3], [4, 2]]"
    )
    w = load_world(write(tmp_path, text, "cw.toml"))
    assert signed_area(np.asarray(w.obstacles[0])) == pytest.approx(1.0)


def test_random_targets_are_deterministic_and_clear(tmp_path: Path) -> None:
    text = GOOD.replace(
        "sequence = [[5.0, 3.0]]", "random = {count = 12, seed = 4, clearance = 0.5}"
    )
    a = load_world(write(tmp_path, text, "r1.toml"))
    b = load_world(write(tmp_path, text, "r2.toml"))
    assert a.targets == b.targets and len(a.targets) == 12
    assert np.all(a.free(np.array(a.targets), 0.5))
    c = load_world(write(tmp_path, text.replace("seed = 4", "seed = 5"), "r3.toml"))
    assert c.targets != a.targets


def test_world_built_in_python_is_normalised() -> None:
    w = World("py", (5.0, 5.0), (1, 1, 0), 0.25, (((2, 2), (2, 3), (3, 3)),), ((4, 4),), 0.3)
    assert signed_area(np.asarray(w.obstacles[0])) > 0
    assert w.owner.tolist() == [0, 0, 0, -1, -1, -1, -1]


# ---------------------------------------------------------------- bad files


BAD = [
    # (replace this, with this, expected message fragment)
    (
        "size = [1.0, 1.0]\n[targets]",
        "size = [1, -2]\n[targets]",
        "obstacle[0].size: must be two positive numbers, got [1, -2]",
    ),
    ('name = "tiny"', 'name = "tiny"\ncolour = "red"', "colour: unknown key"),
    ("[robot]\n", "[robot]\nspeed = 3\n", "robot.speed: unknown key"),
    ("center = [3.0, 2.0]", "centre = [3.0, 2.0]", "obstacle[0].centre: unknown key"),
    ("size = [6.0, 4.0]", "size = [6.0]", "size: must be two positive numbers, got [6.0]"),
    ("size = [6.0, 4.0]", "", "size: is missing"),
    (
        "start = [1.0, 1.0, 90.0]",
        "start = [3.0, 2.0, 0.0]",
        "robot.start: the robot (radius 0.25) at [3, 2] overlaps obstacle[0]",
    ),
    (
        "start = [1.0, 1.0, 90.0]",
        "start = [0.1, 1.0, 0.0]",
        "robot.start: the robot (radius 0.25) at [0.1, 1] is not inside",
    ),
    ("start = [1.0, 1.0, 90.0]", "start = [1.0, 1.0]", "robot.start: must be three numbers"),
    ("[robot]\n", "[robot]\nradius = 0\n", "robot.radius: must be > 0.0, got 0"),
    (
        "sequence = [[5.0, 3.0]]",
        "sequence = [[5.0, 3.0], [3.2, 2.1]]",
        "targets.sequence[1]: [3.2, 2.1] is inside obstacle[0]",
    ),
    (
        "sequence = [[5.0, 3.0]]",
        "sequence = [[7.0, 3.0]]",
        "targets.sequence[0]: [7, 3] is outside the world",
    ),
    (
        "sequence = [[5.0, 3.0]]",
        "sequence = [[5.0, 3.0, 1.0]]",
        "targets.sequence[0]: must be two numbers",
    ),
    ("sequence = [[5.0, 3.0]]", "sequence = []", "targets.sequence: must be a non-empty list"),
    (
        "sequence = [[5.0, 3.0]]",
        "sequence = [[5.0, 3.0]]\nrandom = {count = 1, seed = 1}",
        "targets: needs exactly one of sequence or random",
    ),
    (
        "sequence = [[5.0, 3.0]]",
        "random = {count = 0, seed = 1}",
        "targets.random.count: must be an integer between 1 and",
    ),
    ("sequence = [[5.0, 3.0]]", "random = {count = 3}", "targets.random.seed: is missing"),
    (
        "sequence = [[5.0, 3.0]]",
        "random = {count = 3, seed = 1, clearance = 2.5}",
        "targets.random.clearance: 2.5 leaves no room",
    ),
    (
        "sequence = [[5.0, 3.0]]",
        "random = {count = 3, seed = 1, clearance = 1.9}",
        "targets.random: found only",
    ),
    (
        "center = [3.0, 2.0]\nsize = [1.0, 1.0]",
        "polygon = [[1, 1], [2, 2]]",
        "obstacle[0].polygon: must be a list of at least 3",
    ),
    (
        "center = [3.0, 2.0]\nsize = [1.0, 1.0]",
        "polygon = [[3, 2], [4, 3], [4, 2], [3, 3]]",
        "obstacle[0].polygon: is not simple",
    ),
    (
        "center = [3.0, 2.0]\nsize = [1.0, 1.0]",
        "polygon = [[3, 2], [4, 2], [5, 2]]",
        "obstacle[0].polygon: has zero area",
    ),
    (
        "center = [3.0, 2.0]\nsize = [1.0, 1.0]",
        "polygon = [[3, 2], [4, 2], [true, 3]]",
        "obstacle[0].polygon[2]: must be two numbers",
    ),
    (
        "size = [1.0, 1.0]\n[targets]",
        "size = [1.0, 1.0]\npolygon = [[3, 2], [4, 2], [4, 3]]\n[targets]",
        "obstacle[0].center: does not apply to a polygon",
    ),
    (
        "center = [3.0, 2.0]\nsize = [1.0, 1.0]",
        "size = [1.0, 1.0]",
        "obstacle[0].center: is missing",
    ),
    (
        "center = [3.0, 2.0]\nsize = [1.0, 1.0]",
        "angle = 3.0",
        "obstacle[0]: needs either center + size",
    ),
    (
        "center = [3.0, 2.0]",
        "center = [30.0, 20.0]",
        "obstacle[0]: lies entirely outside the world",
    ),
    (
        "size = [1.0, 1.0]\n[targets]",
        'size = [1.0, 1.0]\nangle = "steep"\n[targets]',
        "obstacle[0].angle: must be a number",
    ),
    ("[targets]\nradius = 0.3\nsequence = [[5.0, 3.0]]", "", "targets: is missing"),
    ('name = "tiny"', 'name = ""', "name: must be a non-empty string"),
]


@pytest.mark.parametrize(("old", "new", "message"), BAD)
def test_bad_world_is_refused_naming_file_key_and_reason(
    tmp_path: Path, old: str, new: str, message: str
) -> None:
    assert old in GOOD
    path = write(tmp_path, GOOD.replace(old, new, 1), "table9.toml")
    with pytest.raises(WorldError) as info:
        load_world(path)
    assert str(info.value).startswith("table9.toml: ")
    assert message in str(info.value)


def test_toml_syntax_error_names_the_line(tmp_path: Path) -> None:
    path = write(tmp_path, GOOD.replace("size = [6.0, 4.0]", "size = [6.0, 4.0"), "broken.toml")
    with pytest.raises(WorldError, match=r"^broken\.toml: TOML syntax error: .*line \d+"):
        load_world(path)


def test_unreadable_file(tmp_path: Path) -> None:
    path = tmp_path / "binary.toml"
    path.write_bytes(b"\xff\xfe\x00 not utf-8")
    with pytest.raises(WorldError, match=r"^binary\.toml: cannot read"):
        load_world(path)
