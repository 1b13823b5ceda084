"""ROS map_server / Nav2 maps: YAML + PGM (binary and ascii, made with Pillow and by hand) and PNG,
Nav2's three modes, and every bad YAML, image or threshold refused naming the file and line."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pytest

from hsoc.server.sim import Simulator, WorldError, load_world
from hsoc.server.sim.flatyaml import parse_flat_yaml
from hsoc.server.sim.geometry import signed_area
from hsoc.server.sim.mapserver import load_mapserver, obstacle_cells

FREE, OCC, UNKNOWN = 254, 0, 205  # what map_saver writes for free, occupied and unknown cells
RES = 0.1
ORIGIN = (-2.0, -1.0)

YAML = """\
image: {image}
resolution: {res}
origin: [{ox}, {oy}, 0.0]
negate: 0
occupied_thresh: 0.65
free_thresh: 0.196
"""


def room() -> np.ndarray:
    """A 30 x 40 px room: a wall along the top row, a 4 x 6 px block, a 2 x 2 px unknown patch."""
    img = np.full((30, 40), FREE, dtype=np.uint8)
    img[0, :] = OCC
    img[10:14, 20:26] = OCC
    img[25:27, 3:5] = UNKNOWN
    return img


def p5(img: np.ndarray) -> bytes:
    h, w = img.shape
    return b"P5\n# CREATOR: map_saver.cpp 0.100 m/pix\n%d %d\n255\n" % (w, h) + img.tobytes()


def p2(img: np.ndarray) -> bytes:
    h, w = img.shape
    rows = "\n".join(" ".join(str(v) for v in row) for row in img)
    return f"P2\n# ascii\n{w} {h}\n255\n{rows}\n".encode()


def write_map(
    tmp_path: Path, image: bytes, name: str = "room.pgm", yaml: str | None = None
) -> Path:
    (tmp_path / name).write_bytes(image)
    y = tmp_path / "room.yaml"
    y.write_text(yaml or YAML.format(image=name, res=RES, ox=ORIGIN[0], oy=ORIGIN[1]))
    return y


def area(w: object) -> float:
    return sum(signed_area(np.asarray(p)) for p in w.obstacles)  # type: ignore[attr-defined]


TASK = {"start": (0.0, 0.0, 0.0), "goal": (1.5, 0.5)}


def check_room(path: Path) -> None:
    w = load_world(path, **TASK)
    assert w.name == "room"
    assert w.origin == ORIGIN and w.size == pytest.approx((4.0, 3.0))  # the image's extent
    # the wall (40 px), the block (24 px) and the unknown patch (4 px), merged into 3 rectangles
    assert len(w.obstacles) == 3
    assert area(w) == pytest.approx((40 + 24 + 4) * RES * RES)
    # the block, rows 10-13 from the top and columns 20-25, is at these map coordinates
    top = ORIGIN[1] + 30 * RES
    inside = w.from_map(ORIGIN[0] + 22.5 * RES, top - 11.5 * RES)
    beside = w.from_map(ORIGIN[0] + 27.5 * RES, top - 11.5 * RES)
    assert w.free(np.array([inside, beside]), 0.0).tolist() == [False, True]
    unknown = w.from_map(ORIGIN[0] + 4.0 * RES, top - 26.0 * RES)
    assert not w.free(np.array([unknown]), 0.0)[0]  # unknown cells are obstacles


def test_binary_pgm_made_with_pillow(tmp_path: Path) -> None:
    image = pytest.importorskip("PIL.Image")
    image.fromarray(room()).save(tmp_path / "room.pgm")
    assert (tmp_path / "room.pgm").read_bytes()[:2] == b"P5"
    check_room(write_map(tmp_path, (tmp_path / "room.pgm").read_bytes()))


def test_binary_and_ascii_pgm_written_by_hand(tmp_path: Path) -> None:
    check_room(write_map(tmp_path, p5(room())))
    check_room(write_map(tmp_path, p2(room())))


def test_png_with_pillow(tmp_path: Path) -> None:
    image = pytest.importorskip("PIL.Image")
    image.fromarray(room()).save(tmp_path / "room.png")
    check_room(write_map(tmp_path, (tmp_path / "room.png").read_bytes(), "room.png"))
    rgb = np.repeat(room()[:, :, None], 3, axis=2)
    image.fromarray(rgb).save(tmp_path / "rgb.png")
    check_room(write_map(tmp_path, (tmp_path / "rgb.png").read_bytes(), "rgb.png"))


def test_a_map_world_drives_and_its_laser_sees_the_block(tmp_path: Path) -> None:
    w = load_world(write_map(tmp_path, p5(room())), start=(-0.2, 0.2, 0.0), goal=(1.5, 0.5))
    sim = Simulator(w, ranger="laser", model="ideal")
    out = sim.reset()
    for _ in range(3):
        out = sim.step([])
    scan = out.scans[0]
    # straight ahead (+x) at y = 0.2 the block (x from 0 to 0.6, y from 0.6 to 1.0) is missed
    # and the wall at x = 2 is hit; 45 deg left the block's lower face y = 0.6 is met at x = 0.2
    ahead = int(np.argmin(np.abs(scan.angles)))
    assert scan.ranges[ahead] == pytest.approx(2.2, abs=1e-4)
    left = int(np.argmin(np.abs(scan.angles - np.radians(45))))
    assert scan.ranges[left] == pytest.approx(0.4 * np.sqrt(2), abs=1e-4)


def test_the_three_modes_as_nav2_classifies(tmp_path: Path) -> None:
    shade = np.array([[0.0, 0.3, 0.6, 0.9, 1.0]])
    # occ = 1 - shade = 1.0, 0.7, 0.4, 0.1, 0.0 against 0.65 / 0.196: occ, occ, unknown, free
    tri = obstacle_cells(shade, None, "trinary", False, 0.65, 0.196)
    assert tri.tolist() == [[True, True, True, False, False]]
    neg = obstacle_cells(shade, None, "trinary", True, 0.65, 0.196)
    assert neg.tolist() == [[False, True, True, True, True]]  # occ = shade: free only when dark
    # scale: between the thresholds is a cost below lethal (free); transparent is unknown
    alpha = np.array([[1.0, 1.0, 1.0, 1.0, 0.0]])
    sc = obstacle_cells(shade, alpha, "scale", False, 0.65, 0.196)
    assert sc.tolist() == [[True, True, False, False, True]]
    # raw: the pixel is the value: 100 occupied, above 100 unknown, below free
    raw = obstacle_cells(np.array([[0, 99, 100, 101, 255]]) / 255.0, None, "raw", False, 0.65, 0.2)
    assert raw.tolist() == [[False, False, True, True, True]]
    # trinary with alpha averages the opacity in (Nav2): opaque white stays free
    tri_a = obstacle_cells(
        np.array([[1.0, 1.0]]), np.array([[1.0, 0.0]]), "trinary", False, 0.65, 0.196
    )
    assert tri_a.tolist() == [[False, True]]


def test_unknown_keys_are_warned_about(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    yaml = YAML.format(image="room.pgm", res=RES, ox=0, oy=0) + "mode: trinary\nfoo: 1\n"
    path = write_map(tmp_path, p5(room()), yaml=yaml)
    geom = load_mapserver(path, "room.yaml")
    assert geom.warnings == ("ignored key 'foo' (line 8): not a map_server key",)
    with caplog.at_level(logging.WARNING):
        load_world(path, start=(1.0, 1.0, 0), goal=(3.0, 1.0))
    assert "room.yaml: ignored key 'foo'" in caplog.text


def test_an_all_free_map_is_a_room_with_walls(tmp_path: Path) -> None:
    path = write_map(tmp_path, p5(np.full((10, 20), FREE, np.uint8)))
    w = load_world(path, start=(-1.0, -0.5, 0.0), goal=(-0.5, -0.5))
    assert w.obstacles == () and w.size == pytest.approx((2.0, 1.0))


# ---------------------------------------------------------------- the YAML reader


def test_flat_yaml_types_comments_and_quotes() -> None:
    text = (
        "---\n# a map\nimage: 'my map.pgm'  # quoted\nresolution: 0.050000\n"
        'origin: [-10, -10.5, 0.0]\nnegate: false\nmode: "trinary"\ncount: 3\nname: a#b\n'
    )
    e = parse_flat_yaml(text, "m.yaml")
    assert {k: v.value for k, v in e.items()} == {
        "image": "my map.pgm",
        "resolution": 0.05,
        "origin": [-10, -10.5, 0.0],
        "negate": False,
        "mode": "trinary",
        "count": 3,
        "name": "a#b",
    }
    assert e["resolution"].line == 4


@pytest.mark.parametrize(
    ("text", "pattern"),
    [
        ("image: a.pgm\n  nested: 1\n", "line 2: nested or indented"),
        ("image: a.pgm\nimage: b.pgm\n", "line 2: image: repeated .first on line 1"),
        ("origin:\n  - 1\n", "line 1: origin: has no value"),
        ("just text\n", "line 1: expected key: value"),
        ("origin: [1, 2\n", "line 1: an unclosed flow list"),
        ("origin: [1, [2]]\n", "line 1: a flow list of plain values"),
        ("image: &a x\n", "line 1: YAML feature not supported"),
        ("image: 'open\n", "line 1: an unclosed quoted string"),
        ("- a\n", "line 1: a list item"),
    ],
)
def test_bad_yaml_names_the_line(text: str, pattern: str) -> None:
    with pytest.raises(WorldError, match="m.yaml: " + pattern):
        parse_flat_yaml(text, "m.yaml")


# ---------------------------------------------------------------- bad maps


def yaml_with(**changes: object) -> str:
    keys = {
        "image": "room.pgm",
        "resolution": RES,
        "origin": "[0.0, 0.0, 0.0]",
        "negate": 0,
        "occupied_thresh": 0.65,
        "free_thresh": 0.196,
    }
    keys.update(changes)
    return "".join(f"{k}: {v}\n" for k, v in keys.items() if v is not None)


@pytest.mark.parametrize(
    ("changes", "pattern"),
    [
        ({"resolution": None}, "room.yaml: resolution: is missing"),
        ({"image": None}, "room.yaml: image: is missing"),
        ({"resolution": -0.1}, r"room.yaml: resolution \(line 2\): must be positive"),
        ({"resolution": "fine"}, r"resolution \(line 2\): must be a number, got 'fine'"),
        ({"origin": "[0, 0]"}, r"origin \(line 3\): must be a list of 3 numbers"),
        ({"origin": "[0, 0, 0.5]"}, r"origin \(line 3\): yaw 0.5 rad: rotated maps are not"),
        ({"negate": 2}, r"negate \(line 4\): must be 0 or 1"),
        ({"occupied_thresh": 1.5}, r"occupied_thresh \(line 5\): must be in \[0, 1\], got 1.5"),
        ({"free_thresh": -0.1}, r"free_thresh \(line 6\): must be in \[0, 1\]"),
        ({"free_thresh": 0.9}, r"free_thresh \(line 6\): 0.9 is above occupied_thresh 0.65"),
        ({"mode": "fancy"}, r"mode \(line 7\): must be one of trinary, scale, raw"),
        ({"image": "gone.pgm"}, r"image \(line 1\): .*gone.pgm: no such image file"),
    ],
)
def test_bad_yaml_values_name_the_key_and_line(
    tmp_path: Path, changes: dict[str, object], pattern: str
) -> None:
    path = write_map(tmp_path, p5(room()), yaml=yaml_with(**changes))
    with pytest.raises(WorldError, match=pattern):
        load_world(path, **TASK)


@pytest.mark.parametrize(
    ("image", "pattern"),
    [
        (
            b"P5\n40 30\n255\n" + bytes(40 * 29),
            r"PGM size mismatch: .* 40 x 30 = 1200 pixels, .* 1160",
        ),
        (b"P5\n40 30\n255\n" + bytes(40 * 30 + 1), r"PGM size mismatch: .* 1201 bytes"),
        (
            b"P2\n2 2\n255\n1 2 3\n",
            r"PGM size mismatch: .* 2 x 2 = 4 pixels, the file has 3 values",
        ),
        (b"P2\n2 1\n100\n1 200\n", "a pixel value 200 exceeds maxval 100"),
        (b"P2\n2 1\n255\n1 x\n", "P2 pixel b'x' is not a number"),
        (b"P5\n40 30\n65535\n" + bytes(2400), "PGM header: maxval 65535 is not 1..255 .only 8-bit"),
        (b"P5\n40\n", "PGM header: expected the height"),
        (b"P5\n0 30\n255\n", r"PGM header: the image is 0 x 30 pixels"),
    ],
)
def test_bad_pgms_are_refused(tmp_path: Path, image: bytes, pattern: str) -> None:
    path = write_map(tmp_path, image, yaml=yaml_with())
    with pytest.raises(WorldError, match="room.pgm: " + pattern):
        load_world(path, **TASK)


def test_not_an_image_is_refused(tmp_path: Path) -> None:
    path = write_map(tmp_path, b"GIF? no: just text", "room.png", yaml=yaml_with(image="room.png"))
    with pytest.raises(WorldError, match=r"room.png: not"):
        load_world(path, **TASK)


def test_start_and_goal_outside_or_blocked_are_refused(tmp_path: Path) -> None:
    path = write_map(tmp_path, p5(room()))
    with pytest.raises(WorldError, match=r"room.yaml: start: the robot .* is not inside the map"):
        load_world(path, start=(5.0, 0.0, 0.0), goal=(1.5, 0.5))
    with pytest.raises(WorldError, match=r"room.yaml: goal: \[9, 9\] is outside the map"):
        load_world(path, start=(0.0, 0.0, 0.0), goal=(9.0, 9.0))
    with pytest.raises(WorldError, match=r"start: .* overlaps occupied/unknown pixels rows 10-13"):
        load_world(path, start=(0.25, 0.8, 0.0), goal=(1.5, 0.5))


def test_free_space_is_exact_in_a_map_of_many_rectangles(tmp_path: Path) -> None:
    """Thousands of merged rectangles: World.free (inside tests counted per polygon) agrees with
    the pixels themselves."""
    rng = np.random.default_rng(5)
    img = np.where(rng.random((120, 160)) < 0.3, OCC, FREE).astype(np.uint8)
    img[55:65, 75:85] = FREE  # room for the start
    path = write_map(tmp_path, p5(img), yaml=YAML.format(image="room.pgm", res=RES, ox=0, oy=0))
    w = load_world(path, start=(8.0, 6.0, 0.0), goal=(8.2, 6.2))
    assert len(w.obstacles) > 2000
    pts = rng.uniform((0.01, 0.01), (15.99, 11.99), (3000, 2))
    cols = np.floor(pts[:, 0] / RES).astype(int)
    rows = 119 - np.floor(pts[:, 1] / RES).astype(int)  # image row 0 is the top
    keep = np.abs(pts / RES - np.rint(pts / RES)).min(axis=1) > 1e-6  # not on a pixel edge
    expected = img[rows, cols] == FREE
    assert np.array_equal(w.free(pts, 0.0)[keep], expected[keep])
