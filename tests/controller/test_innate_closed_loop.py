"""The paper's Tables I and II, closed loop in process against the simulator.

Table I: OA alone explores the Table I room for 5,000 steps without a single collision, with the
laser and the sonars, in the ideal (RS) and realistic (SS) models. Table II: TS alone captures
its targets in open space, but with an obstacle between robot and target it collides and never
captures. The simulator is stepped directly (no zenoh), as the client daemon would drive it.
"""

from __future__ import annotations

from dataclasses import dataclass

import pytest

sim_mod = pytest.importorskip("hsoc.server.sim")

from hsoc.controller import (  # noqa: E402
    Controller,
    FixedBlend,
    ObstacleAvoidance,
    TargetSeeking,
    observation_from,
)
from hsoc.protocol import Cmd, Command, EventKind  # noqa: E402

#: Table I's run length (steps of 0.1 s): 150 m of travel at the default speed.
TABLE1_STEPS = 5000
#: Coverage grid (m): OA must wander, not circle on the spot.
CELL = 0.5


@dataclass
class Run:
    collisions: int
    captures: int
    steps: int
    stalled: int  # cycles spent pressed against something
    cells: int  # CELL x CELL squares the robot centre visited


def drive(
    ctl: Controller,
    world: str,
    ranger: str,
    model: str,
    seed: int = 0,
    steps: int = TABLE1_STEPS,
    until_done: bool = False,
) -> Run:
    """Run ``ctl`` for ``steps`` cycles (or until the target sequence is done, if asked)."""
    sim = sim_mod.Simulator(sim_mod.load_world(world), ranger=ranger, model=model, seed=seed)
    out = sim.reset()
    ctl.reset()
    collision = capture = False
    stalled = 0
    cells: set[tuple[int, int]] = set()
    for _ in range(steps):
        sip, scan = out.sip, out.scans[0]
        obs = observation_from(
            (sip.x, sip.y, sip.th),
            sip.target,
            scan.ranges,
            scan.angles,
            scan.max_range,
            collision=collision,
            capture=capture,
            stall=sip.stall,
        )
        act = ctl.step(obs)
        out = sim.step([Command(Cmd.DHEAD, act.dhead), Command(Cmd.VEL, act.vel)])
        kinds = {e.kind for e in out.events}
        collision, capture = EventKind.COLLISION in kinds, EventKind.CAPTURE in kinds
        if collision:
            ctl.learn("collision", obs)
        if capture:
            ctl.learn("capture", obs)
        stalled += out.sip.stall
        x, y, _ = sim.pose
        cells.add((int(x / CELL), int(y / CELL)))
        if until_done and out.done:
            break
    return Run(out.sip.collisions, out.sip.captures, out.sip.seq, stalled, len(cells))


# Table I: 4 configurations, a few seeds where the model is noisy; plus the paper's 50 ideal beams
TABLE1 = [
    ("laser", "ideal", 0),
    ("sonar", "ideal", 0),
    ("ideal", "ideal", 0),
    *[("laser", "realistic", s) for s in (0, 1, 2)],
    *[("sonar", "realistic", s) for s in (0, 1, 2)],
]


@pytest.mark.parametrize(("ranger", "model", "seed"), TABLE1)
def test_table1_oa_alone_never_collides(ranger: str, model: str, seed: int) -> None:
    run = drive(ObstacleAvoidance(), "table1", ranger, model, seed)
    assert run.steps == TABLE1_STEPS
    assert run.collisions == 0, run
    assert run.stalled == 0, run
    assert run.cells >= 20, run  # it wanders (>= 5 m2 of a 10 x 10 m room), not on the spot


@pytest.mark.parametrize("model", ["ideal", "realistic"])
def test_ts_alone_captures_in_open_space(model: str) -> None:
    run = drive(TargetSeeking(), "open", "laser", model, steps=3000, until_done=True)
    assert run.captures == len(sim_mod.load_world("open").targets), run
    assert run.collisions == 0, run


@pytest.mark.parametrize("ranger", ["laser", "sonar"])
@pytest.mark.parametrize("model", ["ideal", "realistic"])
def test_table2_ts_alone_collides_and_never_captures(ranger: str, model: str) -> None:
    run = drive(TargetSeeking(), "table2", ranger, model, steps=1500)
    assert run.captures == 0, run
    assert run.collisions >= 1, run
    # the simulator stops a blocked translation: TS stays pressed against the obstacle
    assert run.stalled > run.steps // 2, run


def test_oa_alone_in_table2_avoids_the_wall() -> None:
    run = drive(ObstacleAvoidance(), "table2", "sonar", "realistic", steps=1500)
    assert run.collisions == 0, run


def test_fixed_blend_captures_in_open_space() -> None:
    run = drive(FixedBlend(), "open", "sonar", "realistic", steps=3000, until_done=True)
    assert run.captures == len(sim_mod.load_world("open").targets), run
    assert run.collisions == 0, run
