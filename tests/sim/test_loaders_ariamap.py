"""ARIA / MobileSim .map files: a map written by hand to ArMap's format (AriaCoda src/ArMap.cpp,
"Map File Format") with LINES, DATA and cairns; and bad maps refused naming the file and line."""

from __future__ import annotations

import logging
import math
from pathlib import Path

import numpy as np
import pytest

from hsoc.protocol import Cmd, Command, EventKind
from hsoc.server.sim import SimCommandError, Simulator, WorldError, load_world
from hsoc.server.sim.ariamap import LINE_THICKNESS, load_ariamap
from hsoc.server.sim.geometry import signed_area

#: An 8 x 6 m room (mm): four walls and an interior wall from (4, 0) to (4, 3) m as LINES,
#: a few laser points as DATA, a home, two goals, and cairns that are not obstacles.
LAB = """\
2D-Map
MinPos: 0 0
MaxPos: 8000 6000
NumPoints: 6
LineMinPos: 0 0
LineMaxPos: 8000 6000
NumLines: 5
Resolution: 100
MapInfo: GoalType Name=Charger "Label=Charging spot"
Cairn: RobotHome 1000 1000 90 "" ICON "home"
Cairn: Goal 7000 5000 0.0 "" ICON "far corner"
Cairn: ForbiddenLine 0 0 0 "" ICON "" 2000 2000 3000 2000
Cairn: GoalWithHeading 7000 1000 180 "" ICON "near corner"
Cairn: Charger 6500 3000 0 "" ICON "charger"
LINES
0 0 8000 0
8000 0 8000 6000
8000 6000 0 6000
0 6000 0 0
4000 0 4000 3000
DATA
2000 4000
2050 4000
2100 4000
2150 4000
2000 4100
6000 4500
"""

LINE_LENGTHS_M = [8.0, 6.0, 8.0, 6.0, 3.0]
DATA_CELLS = 4  # (20, 40) twice, (21, 40) twice, (20, 41), (60, 45) in 0.1 m cells


def write(tmp_path: Path, text: str, name: str = "lab.map") -> Path:
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


def test_lines_data_and_cairns(tmp_path: Path) -> None:
    w = load_world(write(tmp_path, LAB))
    assert w.name == "lab"
    # RobotHome is the start, the goals (and the MapInfo-defined goal type) the targets in order
    assert w.to_map(*w.robot_start[:2]) == pytest.approx((1.0, 1.0))
    assert w.robot_start[2] == pytest.approx(math.pi / 2)
    assert [w.to_map(*t) for t in w.targets] == [
        pytest.approx((7.0, 5.0)),
        pytest.approx((7.0, 1.0)),
        pytest.approx((6.5, 3.0)),
    ]
    # five thin walls (half a thickness longer at each end) and the DATA cells, merged to three
    assert len(w.obstacles) == 5 + 3
    walls = sum((length + LINE_THICKNESS) * LINE_THICKNESS for length in LINE_LENGTHS_M)
    area = sum(signed_area(np.asarray(p)) for p in w.obstacles)
    assert area == pytest.approx(walls + DATA_CELLS * 0.01)
    # the DATA cells are where the points are (a point on a cell's lower edge is in that cell)
    probes = [(2.05, 4.05), (2.15, 4.05), (2.05, 4.15), (2.15, 4.15), (6.05, 4.55), (3.0, 3.0)]
    free = w.free(np.array([w.from_map(x, y) for x, y in probes]), 0.0)
    assert free.tolist() == [False, False, False, True, False, True]
    # bounds: MinPos/MaxPos and the walls' thickness, plus the 1 m margin
    assert w.to_map(0.0, 0.0) == pytest.approx((-1.0 - LINE_THICKNESS / 2,) * 2)


def test_the_laser_sees_the_interior_wall(tmp_path: Path) -> None:
    w = load_world(write(tmp_path, LAB))
    sim = Simulator(w, ranger="laser", model="ideal")
    out = sim.reset()
    out = sim.step([])
    scan = out.scans[0]
    right = int(np.argmin(np.abs(scan.angles + np.pi / 2)))  # facing +y, the right is +x
    assert scan.ranges[right] == pytest.approx(3.0 - LINE_THICKNESS / 2, abs=1e-4)
    ahead = int(np.argmin(np.abs(scan.angles)))
    assert scan.ranges[ahead] == pytest.approx(5.0 - LINE_THICKNESS / 2, abs=1e-4)


def test_a_sidecar_overrides_the_cairns_field_by_field(tmp_path: Path) -> None:
    path = write(tmp_path, LAB)
    (tmp_path / "lab.task.toml").write_text("targets = [[3.0, 5.0]]\ngoal_radius = 0.5\n")
    w = load_world(path)
    assert w.to_map(*w.robot_start[:2]) == pytest.approx((1.0, 1.0))  # the map's RobotHome
    assert [w.to_map(*t) for t in w.targets] == [pytest.approx((3.0, 5.0))]
    assert w.target_radius == 0.5
    w2 = load_world(path, start=(2.0, 1.0, 0.0))
    assert w2.to_map(*w2.robot_start[:2]) == pytest.approx((2.0, 1.0))


def test_a_map_without_home_or_goal_asks_for_a_task(tmp_path: Path) -> None:
    text = "\n".join(
        ln for ln in LAB.splitlines() if not ln.startswith(("Cairn: RobotHome", "Cairn: Goal"))
    )
    path = write(tmp_path, text)
    with pytest.raises(WorldError, match=r"lab.map: has no start: give them .* lab.task.toml"):
        load_world(path)
    w = load_world(path, start=(1, 1, 0), goal=(7, 5))
    assert len(w.targets) == 1  # the goal given replaces the map's own (the Charger cairn)


def test_warnings_for_other_sensors_and_wrong_counts(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    text = LAB.replace("NumPoints: 6", "NumPoints: 9") + "Sonar_DATA\n100 100\n200 200\n"
    geom = load_ariamap(write(tmp_path, text.replace("2D-Map\n", "2D-Map-Ex2\n")), "lab.map")
    assert geom.warnings == (
        "skipped Sonar_DATA (2 entries): only the default sensor's LINES and DATA are read",
        "NumPoints (line 4) says 9, the file has 6: the file's count is used",
    )
    with caplog.at_level(logging.WARNING):
        load_world(write(tmp_path, text))
    assert "lab.map: skipped Sonar_DATA" in caplog.text


@pytest.mark.parametrize(
    ("text", "pattern"),
    [
        ("Some-Other-Map\nLINES\n0 0 1 1\n", r"line 1: not an ARIA map .expected 2D-Map"),
        ("", r"line 1: not an ARIA map"),
        ("2D-Map\nMinPos: 0\nLINES\n0 0 1000 0\n", r"line 2: MinPos: expected 2 numbers, got '0'"),
        ("2D-Map\nLINES\n0 0 1000 x\n", r"line 3: LINES: expected 4 numbers, got '0 0 1000 x'"),
        ("2D-Map\nDATA\n1 2 3\n", r"line 3: DATA: expected 2 numbers"),
        ("2D-Map\nthis is not metadata\nDATA\n", r"line 2: expected 'Key: values', LINES or DATA"),
        ('2D-Map\nCairn: Goal 1 2 0 "" ICON "open\nDATA\n1 1\n', r"line 2: Cairn: No closing"),
        ("2D-Map\nCairn: Goal 1 2\nDATA\n1 1\n", r"line 2: Cairn: expected Type X Y Theta"),
        ('2D-Map\nCairn: Goal 1 y 0 "" ICON ""\nDATA\n1 1\n', r"line 2: Cairn: Goal: expected 3"),
        ("2D-Map\nMinPos: 0 0\nDATA\n", r"no obstacles .no LINES or DATA"),
        ("2D-Map\nDATA\n0 0\n1000000 1000000\n", r"DATA points span .* more than"),
    ],
)
def test_bad_maps_name_the_line_and_reason(tmp_path: Path, text: str, pattern: str) -> None:
    with pytest.raises(WorldError, match="lab.map: " + pattern):
        load_world(write(tmp_path, text), start=(0.5, 0.5, 0), goal=(0.7, 0.7))


def test_a_start_on_a_wall_names_the_line(tmp_path: Path) -> None:
    with pytest.raises(WorldError, match=r"lab.map: start: .* overlaps LINES line 20"):
        load_world(write(tmp_path, LAB), start=(4.0, 1.0, 0.0))


def test_sim_load_world_takes_a_map_path(tmp_path: Path) -> None:
    """What the dashboard and the run service send: SIM_LOAD_WORLD with the map's path."""
    path = write(tmp_path, LAB)
    sim = Simulator("open", ranger="laser")
    out = sim.step([Command(Cmd.SIM_LOAD_WORLD, str(path))])
    assert sim.world.name == "lab" and sim.describe().name == "lab"
    assert len(sim.describe().obstacles) == 8
    assert any(e.kind == EventKind.RESET for e in out.events)
    with pytest.raises(SimCommandError, match=r"SIM_LOAD_WORLD: .*gone.map: no such map file"):
        sim.step([Command(Cmd.SIM_LOAD_WORLD, str(tmp_path / "gone.map"))])
