"""SIM_CONFIGURE: the model and the ranger change per run, as if the simulator had been started
with them; a bad argument changes nothing."""

from __future__ import annotations

import pytest

from hsoc.protocol import Cmd, Command, EventKind
from hsoc.server.sim import SimCommandError, Simulator, load_world


def _run(sim: Simulator, n: int = 40) -> list[tuple[float, float, float]]:
    poses = []
    for _ in range(n):
        out = sim.step([Command(Cmd.VEL, 0.4), Command(Cmd.DHEAD, 0.05)])
        poses.append((out.sip.x, out.sip.y, out.sip.th))
    return poses


def test_configure_equals_a_simulator_started_with_that_model_and_ranger() -> None:
    fresh = Simulator(load_world("table1"), ranger="sonar", model="realistic", seed=7)
    changed = Simulator(load_world("table1"), ranger="laser", model="ideal", seed=7)
    _run(changed, 10)  # some history that the reset must forget
    changed.apply(Command(Cmd.SIM_CONFIGURE, "model=realistic;ranger=sonar"))
    out = changed.observe()
    assert [e.kind for e in out.events][:1] == [EventKind.RESET]
    assert out.scans[0].device == "sonar" and out.sip.seq == 0
    info = changed.info("r1")
    assert info.model == "realistic" and info.sensors == fresh.info("r1").sensors
    fresh.observe()
    assert _run(changed) == _run(fresh)  # same drive, same noise streams, same path


def test_one_key_alone_keeps_the_other() -> None:
    sim = Simulator(load_world("open"), ranger="sonar", model="realistic")
    sim.apply(Command(Cmd.SIM_CONFIGURE, "ranger=laser"))
    assert (sim.model, sim.ranger.device) == ("realistic", "laser")
    sim.apply(Command(Cmd.SIM_CONFIGURE, " model = ideal ; "))
    assert (sim.model, sim.ranger.device) == ("ideal", "laser")


@pytest.mark.parametrize(
    ("arg", "words"),
    [
        ("model=cartoon", "model must be one of ideal, realistic, got 'cartoon'"),
        ("ranger=radar;model=ideal", "ranger must be one of laser, sonar, ideal"),
        ("colour=red", "'colour=red' is not key=value"),
        ("realistic", "'realistic' is not key=value"),
    ],
)
def test_a_bad_argument_is_refused_and_changes_nothing(arg: str, words: str) -> None:
    sim = Simulator(load_world("open"), ranger="laser", model="ideal")
    _run(sim, 5)
    before = (sim.model, sim.ranger.device, sim.seq, sim.pose)
    with pytest.raises(SimCommandError, match=words):
        sim.apply(Command(Cmd.SIM_CONFIGURE, arg))
    assert (sim.model, sim.ranger.device, sim.seq, sim.pose) == before
