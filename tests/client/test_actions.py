"""One decision as commands (``client.actions``): DHEAD or RVEL, then VEL; both loops use it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hsoc.bench.episode import run_episode
from hsoc.client.actions import action_commands
from hsoc.controller.base import Action, Observation, observation_from
from hsoc.protocol import Cmd, Command
from hsoc.server.sim import Simulator, load_world

DEG = math.pi / 180


def test_a_heading_decision_is_dhead_then_vel_and_vel_is_left_out_when_it_stands() -> None:
    act = Action(dhead=0.1, vel=0.3)
    assert action_commands(act) == [(Cmd.DHEAD, 0.1), (Cmd.VEL, 0.3)]
    assert action_commands(act, last_vel=0.3) == [(Cmd.DHEAD, 0.1)]
    assert action_commands(act, last_vel=0.2) == [(Cmd.DHEAD, 0.1), (Cmd.VEL, 0.3)]


def test_a_velocity_decision_sends_rvel_in_place_of_dhead() -> None:
    act = Action(dhead=0.02, vel=0.25, rvel=-0.2)
    assert action_commands(act) == [(Cmd.RVEL, -0.2), (Cmd.VEL, 0.25)]
    assert action_commands(Action(dhead=0.0, vel=0.0, rvel=0.0)) == [
        (Cmd.RVEL, 0.0),
        (Cmd.VEL, 0.0),
    ]


def _drive(sim: Simulator, act: Action, cycles: int) -> tuple[float, float]:
    """Send ``act`` for ``cycles`` cycles; return the last SIP's (th, w)."""
    sip = sim.observe().sip
    for _ in range(cycles):
        sip = sim.step([Command(c, a) for c, a in action_commands(act)]).sip
    return sip.th, sip.w


@pytest.mark.parametrize("model", ["ideal", "realistic"])
def test_rvel_turns_at_the_rate_and_a_dhead_decision_after_it_holds_the_heading(
    model: str,
) -> None:
    sim = Simulator(load_world("open"), ranger="laser", model=model, seed=3)
    sim.reset(3)
    _, w = _drive(sim, Action(dhead=0.0, vel=0.0, rvel=30 * DEG), 10)
    assert w == pytest.approx(30 * DEG, rel=0.05)  # reached within the rotational accel (1.5 s^-1)
    _drive(sim, Action(dhead=0.0, vel=0.0), 15)  # DHEAD 0: hold the heading, rotation replaced
    th1, w1 = _drive(sim, Action(dhead=0.0, vel=0.0), 5)
    th2, w2 = _drive(sim, Action(dhead=0.0, vel=0.0), 5)
    assert w1 == pytest.approx(0.0, abs=1e-3) and w2 == pytest.approx(0.0, abs=1e-3)
    assert th2 == pytest.approx(th1, abs=1e-3)


def test_observation_from_carries_the_measured_velocities() -> None:
    angles = np.zeros(1, dtype=np.float32)
    o = observation_from((0.0, 0.0, 0.0), None, angles, angles, 5.0, vel=0.2, rvel=-0.1)
    assert (o.vel, o.rvel) == (0.2, -0.1)
    assert observation_from((0.0, 0.0, 0.0), None, angles, angles, 5.0).vel is None


class _Recorder:
    """A real controller that turns at a fixed rate and records what it is told it does."""

    name = "recorder"

    def __init__(self) -> None:
        self.seen: list[tuple[float | None, float | None]] = []

    def reset(self) -> None:
        self.seen.clear()

    def step(self, obs: Observation) -> Action:
        self.seen.append((obs.vel, obs.rvel))
        return Action(dhead=0.01, vel=0.2, rvel=0.1)

    def learn(self, event: str, obs: Observation | None = None) -> None:
        pass

    def introspect(self) -> dict[str, float]:
        return {}


def test_the_harness_sends_rvel_and_reports_the_sips_velocities() -> None:
    rec = _Recorder()
    run_episode("open", "laser", "ideal", rec, seed=0, steps_budget=4)
    assert rec.seen[0] == (0.0, 0.0)  # at rest before the first command
    for vel, rvel in rec.seen[1:]:  # the ideal drive: the commanded velocities at once
        assert vel == pytest.approx(0.2) and rvel == pytest.approx(0.1)
