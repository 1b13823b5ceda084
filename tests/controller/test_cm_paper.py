"""``cm-paper``: the paper's events only, the additive output neuron, no hsoc addition, its state.

The closed-loop checks drive the real harness (``hsoc.bench.episode.run_episode``) through a
thin recorder that hands every call on to the real controller and notes what each call changed.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from hsoc.bench.episode import run_episode
from hsoc.controller import MAX_TURN, Action, Observation, registry
from hsoc.controller.cm import CoordinationModule
from hsoc.controller.cm_paper import ADDITIONS_OFF, PAPER_EVENTS, PAPER_PARAM_NAMES, PaperCM
from hsoc.controller.oa import ObstacleAvoidance
from hsoc.controller.proposal import Proposal, resolve
from hsoc.controller.state import StateError, load_controller

MAX_RANGE = 5.0
LASER = np.linspace(-math.pi / 2, math.pi / 2, 361).astype(np.float32)
#: A short run with both paper events twice (measured: collisions at steps 58 and 196,
#: captures at 105 and 681 of cluttered, ideal laser, seed 0).
RUN = ("cluttered", "laser", "ideal", 0, 700)
#: The introspection counters of the additions that have one.
ADDITION_COUNTERS = (
    "monotonies",
    "contacts",
    "near_misses",
    "turn_guards",
    "oa_reversals_kept",
    "oa_memory_folded",
)


def wall_ahead(x: float) -> np.ndarray:
    """Laser ranges (361,) to an infinite wall at ``x`` m straight ahead."""
    c = np.cos(LASER.astype(np.float64))
    return np.where(c > 1e-9, x / np.maximum(c, 1e-9), MAX_RANGE).clip(0.0, MAX_RANGE)


def obs(ranges: np.ndarray, bearing: float = -0.2, distance: float = 3.0) -> Observation:
    return Observation(
        ranges=ranges.astype(np.float32),
        angles=LASER,
        max_range=MAX_RANGE,
        target_bearing=bearing,
        target_distance=distance,
    )


def snapshot(ctl: CoordinationModule) -> dict[str, list[np.ndarray]]:
    return {net.name: list(net.state()) for net in (ctl.od, ctl.ta, ctl.td)}


def changed(before: dict[str, list[np.ndarray]], ctl: CoordinationModule) -> set[str]:
    """The networks whose neurons differ from ``before`` (an empty network is empty whatever
    its input width: the first field only fixes the width)."""
    after = snapshot(ctl)
    return {
        k
        for k in before
        if any(
            a.size + b.size and (a.shape != b.shape or not np.array_equal(a, b))
            for a, b in zip(before[k], after[k], strict=True)
        )
    }


class Recorder:
    """Hands every call on to ``ctl``; notes which networks each call changed, and checks each
    decision against the paper's output neuron and a plain innate OA fed the same scans."""

    name = "recorder"

    def __init__(self, ctl: PaperCM) -> None:
        self.ctl = ctl
        self.plain_oa = ObstacleAvoidance(
            arc_sides=False, memory_cycles=0, reversal=False, contact_turn=False
        )
        self.learned: list[tuple[str, set[str]]] = []
        self.stepped: list[set[str]] = []
        self.decisions = 0
        self.contact = 0

    def reset(self) -> None:
        self.ctl.reset()
        self.plain_oa.reset()

    def learn(self, event: str, obs: Observation | None = None) -> None:
        before = snapshot(self.ctl)
        self.ctl.learn(event, obs)
        self.learned.append((event, changed(before, self.ctl)))

    def step(self, obs: Observation) -> Action:
        before = snapshot(self.ctl)
        act = self.ctl.step(obs)
        self.stepped.append(changed(before, self.ctl))
        self.decisions += 1
        self.contact += obs.stall
        info, b = act.info, self.ctl.params()["bias"]
        # OA is the innate module as first built: the same proposal as a plain one
        p_oa = self.plain_oa.propose(obs)
        assert info["dhead_oa"] == p_oa.dhead
        # the additive output neuron: w_OA = b + y_OD, w_TS = b + y_TA y_TD, times strengths
        p_ts = Proposal(info["dhead_ts"], 0.0 if obs.target_bearing is None else 1.0)
        w_oa, w_ts = b + info["y_OD"], b + info["y_TA"] * info["y_TD"]
        assert info["w_OA"] == pytest.approx(w_oa * p_oa.strength, abs=1e-12)
        assert info["w_TS"] == pytest.approx(w_ts * p_ts.strength, abs=1e-12)
        assert act.dhead == pytest.approx(resolve((p_oa, p_ts), (w_oa, w_ts)), abs=1e-12)
        return act

    def introspect(self) -> dict[str, float]:
        return self.ctl.introspect()


@pytest.fixture(scope="module")
def recorded() -> tuple[Recorder, dict[str, object]]:
    world, ranger, model, seed, budget = RUN
    rec = Recorder(PaperCM())
    r = run_episode(world, ranger, model, rec, seed, budget)
    return rec, r


def test_it_is_registered_and_has_every_addition_off() -> None:
    ctl = registry.make("cm-paper")
    assert isinstance(ctl, PaperCM) and isinstance(ctl, CoordinationModule)
    assert ctl.name == "CM-paper"
    assert list(ctl.params()) == list(PAPER_PARAM_NAMES)
    assert not set(ADDITIONS_OFF) & set(PAPER_PARAM_NAMES)  # none can be switched back on
    assert ADDITIONS_OFF and not {p.name for p in ctl.parts} & set(ADDITIONS_OFF)
    assert sorted(p.slot for p in ctl.parts) == ["credit", "fields", "neurons", "output"]
    mine = ctl.params()
    assert mine["history"] == mine["capture_history"] == 1 and mine["od_sensors"] == 0
    assert ctl.extinction == ctl.decay == 0.0 and ctl.oa.contact_turn is False
    oa = ctl.oa
    assert not (oa.arc_sides or oa.reversal or oa.contact_turn) and oa.memory.cycles == 0
    with pytest.raises(TypeError):
        PaperCM(monotony_steps=40)  # type: ignore[call-arg]


def test_the_output_is_the_additive_neuron_on_a_hand_worked_case() -> None:
    """Wall 0.9 m ahead, target 0.2 rad to the right. OD: one neuron, prototype all ones,
    value 0.5 -- an OR neuron's match is then the nearest proximity, 1 - 0.9/1.5 = 0.4, so
    y_OD = 0.2; TA and TD: one neuron each on exactly this target, values 0.8 and 0.5, so
    y_TA y_TD = 0.4. w_OA = 0.05 + 0.2, w_TS = 0.05 + 0.4; OA turns left 15 deg (the wall is
    inside its full-turn distance, a tie goes left), TS -0.2 rad:
    dhead = (0.25 * 15 deg - 0.45 * 0.2) / 0.7."""
    ctl = PaperCM()
    o = obs(wall_ahead(0.9))
    f_od, f_ta, f_td = ctl.fields(o)
    ctl.od.load(np.ones((1, f_od.size)), np.array([0.5]), np.ones(1, dtype=np.int64))
    for net, field, v in ((ctl.ta, f_ta, 0.8), (ctl.td, f_td, 0.5)):
        net.load(net.prepare(field)[None, :], np.array([v]), np.ones(1, dtype=np.int64))
    act = ctl.step(o)
    assert act.info["y_OD"] == pytest.approx(0.5 * (1.0 - 0.9 / 1.5), abs=1e-6)
    assert act.info["y_TA"] == pytest.approx(0.8) and act.info["y_TD"] == pytest.approx(0.5)
    assert act.info["dhead_oa"] == pytest.approx(MAX_TURN)
    assert act.info["w_OA"] == pytest.approx(0.25, abs=1e-6)
    assert act.info["w_TS"] == pytest.approx(0.45)
    expected = (0.25 * math.radians(15.0) - 0.45 * 0.2) / 0.7
    assert act.dhead == pytest.approx(expected, abs=1e-6)
    # the CM's own output neuron (gated, contrast 4) with the same networks turns elsewhere
    cm = CoordinationModule(plus=["weighted"], without=["monotony"], **{"fields.od_sensors": 0})
    for mine, theirs in ((ctl.od, cm.od), (ctl.ta, cm.ta), (ctl.td, cm.td)):
        theirs.load(*mine.state())
    assert abs(cm.step(o).dhead - expected) > 0.01


def test_it_learns_only_at_collisions_od_and_captures_ta_td(
    recorded: tuple[Recorder, dict[str, object]],
) -> None:
    rec, r = recorded
    ctl = rec.ctl
    events = [e for e, _ in rec.learned]
    assert events.count("collision") == r["collisions"] >= 2
    assert events.count("capture") == r["captures"] >= 2
    assert ctl.collisions == r["collisions"] and ctl.captures == r["captures"]
    assert not any(rec.stepped)  # a decision never changes a network
    for event, nets in rec.learned:
        assert nets <= ({"OD"} if event == "collision" else {"TA", "TD"}), (event, nets)
    assert any(nets == {"OD"} for e, nets in rec.learned if e == "collision")
    assert any(nets == {"TA", "TD"} for e, nets in rec.learned if e == "capture")
    # each event added at most one neuron (the one decision before it), and nothing else did
    assert ctl.od.size <= r["collisions"] and ctl.ta.size <= r["captures"]


def test_none_of_the_additions_fires(recorded: tuple[Recorder, dict[str, object]]) -> None:
    """Every decision of the run was the plain OA and the additive neuron (checked in the
    recorder), and the additions' counters stayed 0, though the run met contacts and long
    quiet spells that fire them in ``cm``."""
    rec, r = recorded
    assert rec.decisions == r["steps"]
    intro = rec.ctl.introspect()
    assert all(intro[k] == 0.0 for k in ADDITION_COUNTERS), intro
    world, ranger, model, seed, budget = RUN
    cm = CoordinationModule(plus=["near-miss"])  # today's cm with its virtual bumper on
    run_episode(world, ranger, model, cm, seed, budget)
    fired = cm.introspect()
    assert fired["monotonies"] > 0 and fired["near_misses"] > 0, fired


def test_it_refuses_the_cms_own_events() -> None:
    ctl = PaperCM()
    ctl.step(obs(wall_ahead(0.5)))
    for event in ("monotony", "near_miss", "bump"):
        with pytest.raises(ValueError, match="paper's events only"):
            ctl.learn(event)
    assert ctl.od.size == ctl.ta.size == ctl.td.size == 0
    for event in PAPER_EVENTS:
        ctl.learn(event)
    assert ctl.od.size == 1 and ctl.ta.size == ctl.td.size == 1


def test_its_state_saves_and_loads_bit_exactly(
    tmp_path: Path, recorded: tuple[Recorder, dict[str, object]]
) -> None:
    rec, _ = recorded
    ctl = rec.ctl
    path = tmp_path / "paper.state"
    ctl.save(path)
    back = PaperCM.load(path)
    assert type(back) is PaperCM and back.params() == ctl.params()
    for a, b in zip(snapshot(ctl).values(), snapshot(back).values(), strict=True):
        assert all(x.dtype == y.dtype and np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    assert (back.collisions, back.captures) == (ctl.collisions, ctl.captures)
    assert type(load_controller(path)) is PaperCM
    ctl.reset()
    for d in (1.2, 0.9, 0.6, 0.4):
        o = obs(wall_ahead(d), bearing=0.4)
        assert back.step(o).dhead == ctl.step(o).dhead
    # a CM file is not a cm-paper state, and the other way round
    cm_path = tmp_path / "cm.state"
    CoordinationModule().save(cm_path)
    with pytest.raises(StateError, match="not a PaperCM"):
        PaperCM.load(cm_path)
    assert type(CoordinationModule.load(path)) is PaperCM


def test_a_cm_paper_state_with_a_cm_parameter_is_refused(tmp_path: Path) -> None:
    from hsoc.controller.state import save_state

    ctl = PaperCM()
    path = tmp_path / "bad.state"
    save_state(path, ctl.name, {**ctl.params(), "monotony_steps": 40}, {}, {})
    with pytest.raises(StateError, match=r"unknown \['monotony_steps'\]"):
        load_controller(path)
