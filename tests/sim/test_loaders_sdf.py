"""Gazebo SDF worlds: BARN's files as shipped (tests/data/barn), hand-written worlds for the pose
rules, and every kind of bad file refused with a WorldError naming the file and the reason."""

from __future__ import annotations

import gzip
import logging
import math
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from hsoc.server.sim import Simulator, WorldError, load_world
from hsoc.server.sim.geometry import disc_clearance2, signed_area
from hsoc.server.sim.sdf import CYLINDER_SIDES, load_sdf

BARN = Path(__file__).resolve().parent.parent / "data" / "barn"
#: BARN's protocol (its run.py, /work/shared/barn/README.md): start, heading +y, goal 10 m ahead.
BARN_TASK = {"start": (-2.0, 3.0, 90.0), "goal": (-2.0, 13.0), "goal_radius": 1.0}
#: BARN's cylinders: radius 0.075 m on a 0.15 m grid.
CELL = 0.15


def barn_cylinders(path: Path) -> dict[str, tuple[float, float]]:
    """Each unit cylinder's (x, y), read with a regex from the file's model list (not its
    state), independently of the loader."""
    text = gzip.decompress(path.read_bytes()).decode()
    models = text[: text.index("<state")]
    found = re.findall(
        r"<model name='(unit_cylinder_\d+)'>\s*<static>1</static>\s*<pose frame=''>(\S+) (\S+)",
        models,
    )
    return {name: (float(x), float(y)) for name, x, y in found}


def sdf(models: str, state: str = "") -> str:
    return f"<sdf version='1.6'><world name='t'>{models}{state}</world></sdf>"


def box_model(name: str, pose: str, size: str = "1 1 1", static: str = "1") -> str:
    return (
        f"<model name='{name}'><static>{static}</static><pose>{pose}</pose>"
        "<link name='link'><collision name='c'><geometry>"
        f"<box><size>{size}</size></box></geometry></collision></link></model>"
    )


def write(tmp_path: Path, text: str, name: str = "t.world") -> Path:
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


def area(world: object) -> float:
    return sum(signed_area(np.asarray(p)) for p in world.obstacles)  # type: ignore[attr-defined]


# ---------------------------------------------------------------- BARN as shipped


@pytest.mark.parametrize("n", [0, 6])
def test_barn_world_is_its_cylinders_exactly(n: int) -> None:
    path = BARN / f"world_{n}.world.gz"
    cyl = barn_cylinders(path)
    assert len(cyl) > 150  # ~209 in world 0: the field, its side walls and back wall
    w = load_world(path, **BARN_TASK)
    assert w.name == f"world_{n}"
    # every cylinder is its 0.15 m square: the area is the count's, to rounding
    assert area(w) == pytest.approx(len(cyl) * CELL * CELL, rel=1e-9)
    # merged: far fewer segments than one square per cylinder
    assert len(w.obstacle_segments) < len(cyl) * 4 / 2
    # every lattice cell of the field is blocked iff a cylinder stands on it
    xs = {round((x + 0.075) / CELL) for x, _ in cyl.values()}
    ys = {round((y - 0.075) / CELL) for _, y in cyl.values()}
    on = {(round((x + 0.075) / CELL), round((y - 0.075) / CELL)) for x, y in cyl.values()}
    cells = [(i, j) for i in range(min(xs) - 1, max(xs) + 2) for j in range(min(ys), max(ys) + 2)]
    centres = np.array([w.from_map(i * CELL - 0.075, j * CELL + 0.075) for i, j in cells])
    free = w.free(centres, 0.0)
    assert [not f for f in free] == [c in on for c in cells]
    # bounds: the obstacles, start and goal with a 1 m margin; the origin keeps BARN's frame
    pts = np.array(list(cyl.values()))
    assert w.origin == pytest.approx((pts[:, 0].min() - 0.075 - 1.0, pts[:, 1].min() - 0.075 - 1.0))
    assert w.to_map(w.size[0], w.size[1]) == pytest.approx((pts[:, 0].max() + 1.075, 14.0))
    assert w.to_map(*w.robot_start[:2]) == pytest.approx((-2.0, 3.0))
    assert w.robot_start[2] == pytest.approx(math.pi / 2)
    assert w.to_map(*w.targets[0]) == pytest.approx((-2.0, 13.0))
    assert w.target_radius == 1.0


def test_barn_world_drives_and_its_laser_sees_the_cylinders() -> None:
    w = load_world(BARN / "world_0.world.gz", **BARN_TASK)
    sim = Simulator(w, ranger="laser", model="ideal")
    out = sim.reset()
    for _ in range(5):
        out = sim.step([])
    scan = out.scans[0]
    assert (scan.ranges < scan.max_range).all()  # in a closed world every beam ends somewhere
    x, y, th = sim.pose
    r = scan.ranges.astype(float)
    a = scan.angles.astype(float) + th
    hits = np.column_stack([x + r * np.cos(a), y + r * np.sin(a)])
    d = np.sqrt(disc_clearance2(hits, w.segments))  # (beams, segments)
    assert d.min(axis=1).max() < 1e-3  # every hit is on an outline (float32 ranges)
    on_cylinder = w.owner[d.argmin(axis=1)] >= 0
    assert on_cylinder.mean() > 0.5  # most of the fan ends on BARN's cylinders, not our walls


def test_barn_without_a_task_is_refused_saying_how_to_give_one() -> None:
    with pytest.raises(WorldError) as e:
        load_world(BARN / "world_0.world.gz")
    msg = str(e.value)
    assert msg.startswith("world_0.world.gz: has no start and no goal")
    assert "world_0.task.toml" in msg and "--start X,Y,DEG --goal X,Y" in msg


def test_a_sidecar_gives_the_task_and_keywords_override_it(tmp_path: Path) -> None:
    path = tmp_path / "world_0.world.gz"
    shutil.copy(BARN / "world_0.world.gz", path)
    (tmp_path / "world_0.task.toml").write_text(
        "start = [-2.0, 3.0, 90.0]\ngoal = [-2.0, 13.0]\ngoal_radius = 1.0\nrobot_radius = 0.2\n"
    )
    w = load_world(path)
    assert w.to_map(*w.targets[0]) == pytest.approx((-2.0, 13.0))
    assert (w.robot_radius, w.target_radius) == (0.2, 1.0)
    w2 = load_world(path, goal=(-1.0, 12.0), robot_radius=0.25)
    assert w2.to_map(*w2.targets[0]) == pytest.approx((-1.0, 12.0))
    assert (w2.robot_radius, w2.target_radius) == (0.25, 1.0)  # the sidecar's radius stays


def test_a_start_on_a_cylinder_names_the_model() -> None:
    cyl = barn_cylinders(BARN / "world_0.world.gz")
    name, (x, y) = next(iter(cyl.items()))
    where = rf"model '{name}' at \[{x:g}, {y:g}\] \(merged with its neighbours"
    with pytest.raises(
        WorldError, match=r"world_0.world.gz: start: the robot .* overlaps " + where
    ):
        load_world(BARN / "world_0.world.gz", start=(x, y, 0.0), goal=(-2.0, 13.0))
    with pytest.raises(WorldError, match=rf"goal: \[{x:g}, {y:g}\] is inside " + where):
        load_world(BARN / "world_0.world.gz", start=(-2.0, 3.0, 90.0), goal=(x, y))


# ---------------------------------------------------------------- poses and shapes


def test_model_link_and_collision_poses_compose_in_yaw(tmp_path: Path) -> None:
    text = sdf(
        "<model name='m'><static>true</static><pose>1 2 0 0 0 1.5707963267948966</pose>"
        "<link name='l'><pose>1 0 0 0 0 0</pose>"
        "<collision name='c'><pose>0 0.5 0 0 0 0</pose>"
        "<geometry><box><size>1 0.2 1</size></box></geometry></collision></link></model>"
    )
    geom = load_sdf(write(tmp_path, text), "t.world")
    (poly,) = geom.obstacles
    arr = np.asarray(poly)
    # model (1, 2, 90 deg) + link (1, 0) -> (1, 3) facing +y; + collision (0, 0.5) -> (0.5, 3)
    assert arr.min(axis=0) == pytest.approx((0.4, 2.5))
    assert arr.max(axis=0) == pytest.approx((0.6, 3.5))


def test_the_state_section_overrides_model_and_link_poses(tmp_path: Path) -> None:
    models = (
        box_model("a", "0 0 0 0 0 0")
        + box_model("b", "0 0 0 0 0 0")
        + box_model("c", "9 9 0 0 0 0")
    )
    state = (
        "<state world_name='t'>"
        "<model name='a'><pose>5 5 0 0 0 0</pose></model>"  # the model moved
        "<model name='b'><pose>0 0 0 0 0 0</pose>"  # the model stayed, its link moved
        "<link name='link'><pose>-5 5 0 0 0 0</pose></link></model>"
        "</state>"
    )
    geom = load_sdf(write(tmp_path, sdf(models, state)), "t.world")
    centres = sorted(tuple(np.asarray(p).mean(axis=0).round(6)) for p in geom.obstacles)
    assert centres == [(-5.0, 5.0), (5.0, 5.0), (9.0, 9.0)]  # c has no state: its own pose


def test_cylinders_small_are_squares_large_are_polygons(tmp_path: Path) -> None:
    def cyl(name: str, x: float, r: float) -> str:
        return (
            f"<model name='{name}'><static>1</static><pose>{x} 0 0 0 0 0</pose>"
            f"<link name='l'><collision name='c'><geometry><cylinder><radius>{r}</radius>"
            "<length>1</length></cylinder></geometry></collision></link></model>"
        )

    geom = load_sdf(write(tmp_path, sdf(cyl("s", 0, 0.05) + cyl("big", 5, 1.0))), "t.world")
    by_label = dict(zip(geom.labels, geom.obstacles, strict=True))
    small = np.asarray(by_label["model 's'"])
    assert len(small) == 4 and signed_area(small) == pytest.approx(0.01)
    big = np.asarray(by_label["model 'big'"])
    n = CYLINDER_SIDES
    assert len(big) == n
    assert abs(signed_area(big)) == pytest.approx(n * math.tan(math.pi / n))  # circumscribed
    assert np.hypot(big[:, 0] - 5, big[:, 1]).min() > 1.0  # outside the circle everywhere


def test_planes_and_visuals_are_skipped_others_counted_in_warnings(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    ground = (
        "<model name='ground_plane'><static>1</static><link name='link'><collision name='c'>"
        "<geometry><plane><normal>0 0 1</normal></plane></geometry></collision>"
        "<visual name='v'><geometry><box><size>9 9 9</size></box></geometry></visual>"
        "</link></model>"
    )
    mesh = (
        "<model name='statue'><static>1</static><link name='l'><collision name='c'><geometry>"
        "<mesh><uri>model://x</uri></mesh></geometry></collision></link></model>"
    )
    models = (
        ground
        + mesh
        + box_model("robot", "3 3 0 0 0 0", static="0")
        + box_model("cart", "4 3 0 0 0 0", static="false")
        + box_model("wall", "0 0 0 0 0 0", size="2 0.1 1")
        + "<include><uri>model://sun</uri></include>"
    )
    path = write(tmp_path, sdf(models))
    geom = load_sdf(path, "t.world")
    assert geom.labels == ("model 'wall'",)  # the visual box of the ground plane is no obstacle
    text = "\n".join(geom.warnings)
    assert "ignored 2 non-static model(s) ('robot', 'cart')" in text
    assert "ignored 1 <mesh> collision(s) ('statue')" in text
    assert "ignored 1 <include>(s)" in text
    with caplog.at_level(logging.WARNING):
        load_world(path, start=(1, 1, 0), goal=(-1, -0.5))
    assert "t.world: ignored 2 non-static model(s)" in caplog.text


def test_a_plain_sdf_and_a_gzip_one_read_the_same(tmp_path: Path) -> None:
    text = sdf(box_model("a", "1 1 0 0 0 0.3") + box_model("b", "3 1 0 0 0 0", size="0.5 2 1"))
    plain = load_sdf(write(tmp_path, text, "w.sdf"), "w.sdf")
    gz = tmp_path / "w.sdf.gz"
    gz.write_bytes(gzip.compress(text.encode()))
    zipped = load_sdf(gz, "w.sdf.gz")
    assert plain.obstacles == zipped.obstacles and plain.name == zipped.name == "w"


# ---------------------------------------------------------------- bad files


def refused(path: Path, *patterns: str) -> str:
    with pytest.raises(WorldError) as e:
        load_world(path, start=(0, 0, 0), goal=(1, 1))
    msg = str(e.value)
    for p in patterns:
        assert re.search(p, msg), (p, msg)
    return msg


def test_missing_and_unreadable_files(tmp_path: Path) -> None:
    refused(tmp_path / "nope.world", "nope.world: no such map file")
    (tmp_path / "dir.world").mkdir()
    refused(tmp_path / "dir.world", "dir.world: no such map file")


def test_bad_gzip_is_refused(tmp_path: Path) -> None:
    good = gzip.compress(sdf(box_model("a", "1 1 0 0 0 0")).encode())
    (tmp_path / "trunc.world.gz").write_bytes(good[: len(good) // 2])
    refused(tmp_path / "trunc.world.gz", "trunc.world.gz: bad gzip data")
    (tmp_path / "junk.world.gz").write_bytes(b"\x1f\x8b" + b"not gzip at all" * 10)
    refused(tmp_path / "junk.world.gz", "junk.world.gz: bad gzip data")


def test_a_gzip_bomb_is_refused_without_reading_it_all(tmp_path: Path) -> None:
    bomb = tmp_path / "bomb.world.gz"
    with gzip.open(bomb, "wb", compresslevel=1) as f:
        f.write(b"<sdf>")
        chunk = b" " * (1 << 20)
        for _ in range(65):
            f.write(chunk)
    assert bomb.stat().st_size < 1 << 20
    refused(bomb, r"bomb.world.gz: decompressed, is larger than 64 MiB")


def test_xml_errors_name_the_line(tmp_path: Path) -> None:
    refused(
        write(tmp_path, "<sdf>\n<world>\n<model name='a'>\n</world></sdf>"), r"XML syntax.*line 4"
    )
    refused(write(tmp_path, "<world/>"), "not an SDF file .*<world>")


@pytest.mark.parametrize(
    "prolog",
    [
        '<!DOCTYPE sdf [<!ENTITY a "aaaaaaaaaa">]>',
        '<!DOCTYPE sdf SYSTEM "file:///etc/passwd">',
    ],
)
def test_dtds_and_entities_are_refused(tmp_path: Path, prolog: str) -> None:
    refused(write(tmp_path, prolog + sdf(box_model("a", "1 1 0 0 0 0"))), "DTDs and entities")


def test_a_world_without_obstacles_is_refused(tmp_path: Path) -> None:
    path = write(tmp_path, sdf(box_model("robot", "1 1 0 0 0 0", static="0")))
    refused(path, "no obstacles", "non-static model.*'robot'")


@pytest.mark.parametrize(
    ("model", "pattern"),
    [
        (box_model("a", "1 1 0 0"), r"model 'a': pose: must be 6 numbers, got '1 1 0 0'"),
        (box_model("a", "1 x 0 0 0 0"), r"model 'a': pose: must be 6 numbers"),
        (box_model("a", "1 1 0 0 0 0", size="1 -1 1"), r"model 'a'.*box size: must be positive"),
        (box_model("a", "1 1 0 0 0 0", size="1 1"), r"model 'a'.*box size: must be 3 numbers"),
        (
            "<model name='c'><static>1</static><link name='l'><collision name='k'><geometry>"
            "<cylinder><length>1</length></cylinder></geometry></collision></link></model>",
            r"model 'c': link 'l': collision 'k': cylinder: has no <radius>",
        ),
        (
            "<model name='e'><static>1</static><link name='l'><collision name='k'>"
            "</collision></link></model>",
            r"model 'e'.*collision 'k': has no <geometry>",
        ),
        (
            "<model name='f'><static>1</static><pose relative_to='g'>0 0 0 0 0 0</pose></model>",
            r"model 'f': pose: relative_to='g' is not supported",
        ),
    ],
)
def test_bad_models_name_the_model_and_the_reason(tmp_path: Path, model: str, pattern: str) -> None:
    refused(write(tmp_path, sdf(model)), "t.world: " + pattern)


def test_utf16_and_deep_nesting_are_refused(tmp_path: Path) -> None:
    doc = '<!DOCTYPE sdf [<!ENTITY a "b">]>' + sdf(box_model("a", "1 1 0 0 0 0"))
    p = tmp_path / "u16.world"
    p.write_bytes(doc.encode("utf-16"))  # the DTD would hide from a byte search
    refused(p, "u16.world: has NUL bytes")
    deep = "<model name='m'><static>1</static>" * 40 + "</model>" * 40
    refused(write(tmp_path, sdf(deep)), r"model 'm(::m)+': models nest more than 32 deep")
