"""The coordination module on synthetic observations: contract, output neuron, learning, freeze."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hsoc.controller import MAX_TURN, Controller, FixedBlend, Observation, registry
from hsoc.controller.cm import CoordinationModule, SectorPool
from hsoc.controller.fields import decode_bearing
from hsoc.controller.parts import FORMS, REFLEX_SILENT, Reflex, Switch
from hsoc.controller.proposal import Proposal, ts_yield_behind

MAX_RANGE = 5.0
LASER = np.linspace(-math.pi / 2, math.pi / 2, 361).astype(np.float32)
SONAR = np.radians([-90.0, -30.0, -15.0, 0.0, 15.0, 30.0, 90.0]).astype(np.float32)


def wall_ahead(angles: np.ndarray, x: float) -> np.ndarray:
    """Ranges (N,) to an infinite wall at distance ``x`` straight ahead."""
    c = np.cos(angles.astype(np.float64))
    return np.where(c > 1e-9, x / np.maximum(c, 1e-9), MAX_RANGE).clip(0.0, MAX_RANGE)


def obs(
    ranges: np.ndarray | None = None,
    bearing: float | None = 0.3,
    distance: float | None = 3.0,
    angles: np.ndarray = LASER,
    stall: bool = False,
) -> Observation:
    r = np.full(angles.shape, MAX_RANGE) if ranges is None else ranges
    return Observation(
        ranges=r.astype(np.float32),
        angles=angles,
        max_range=MAX_RANGE,
        target_bearing=bearing,
        target_distance=None if bearing is None else distance,
        stall=stall,
    )


#: The weighted output neuron and what worked with it (cm's defaults of versions 4-11): the
#: parts these tests exercise (tie-break, yield, reflex, hold, ...) act on its weighted mean.
WEIGHTED: dict[str, object] = {
    "output": "gated_ts",
    "seek": "target",
    "limiter": False,
    "oa_reflex": 0.75,
}


def quiet(**kw: object) -> CoordinationModule:
    """A CM without its own monotony and near-miss events, so only the test's events teach it;
    with the weighted output neuron unless the test says otherwise. Configured, as most tests
    here, by the flat parameters of state formats 1-12 (``CoordinationModule.from_flat``),
    which name each part's setting as the tests' docstrings do; tests/controller/test_parts.py
    covers the parts themselves."""
    kw.setdefault("near_miss", 0.0)
    for k, v in WEIGHTED.items():
        kw.setdefault(k, v)
    return CoordinationModule.from_flat(monotony_steps=0, **kw)


def snapshot(cm: CoordinationModule) -> list[np.ndarray]:
    return [a for net in (cm.od, cm.ta, cm.td) for a in net.state()]


def test_it_is_a_controller_and_is_registered() -> None:
    cm = registry.make("cm")
    assert isinstance(cm, CoordinationModule) and isinstance(cm, Controller)
    assert cm.name == "CM"
    act = cm.step(obs(wall_ahead(LASER, 0.8)))
    assert abs(act.dhead) <= MAX_TURN and 0.0 < act.vel < cm.speed  # the limiter: a wall ahead
    for key in ("y_OD", "y_TA", "y_TD", "w_OA", "w_TS", "n_OD", "n_TA", "n_TD"):
        assert isinstance(act.info[key], float)
    intro = cm.introspect()
    assert {"n_OD", "n_TA", "n_TD", "y_OD", "w_OA", "w_TS", "collisions_learned"} <= set(intro)
    assert all(isinstance(v, float) for v in intro.values())


def test_in_open_space_it_is_target_seeking() -> None:
    act = quiet().step(obs(bearing=0.1))
    assert act.dhead == pytest.approx(0.1)
    assert act.info["w_OA"] == 0.0  # nothing in range: w_OA = 0


def test_untrained_it_cannot_balance_equal_weights_like_the_fixed_blend() -> None:
    o = obs(wall_ahead(LASER, 0.9), bearing=0.2)
    act = quiet().step(o)
    assert act.info["w_OA"] == pytest.approx(act.info["w_TS"])
    assert act.dhead == pytest.approx(FixedBlend().step(o).dhead)


def test_on_a_tie_opposite_turns_go_to_oa_not_straight_on() -> None:
    """Untrained (equal weights), OA turning from a wall one way and TS to a target the other:
    the mean of +-15 deg is straight into the wall; ``tie_break="oa"`` takes OA's turn, the
    paper's mean (``"mean"``) and the fixed blend go straight on. Once the weights differ, or
    when both turn the same way, the weighted mean stands."""
    o = obs(wall_ahead(LASER, 0.9), bearing=-1.0)  # target to the right, sharply
    oa_turn = CoordinationModule().oa.propose(o).dhead
    assert oa_turn > 0.0  # the tie in front of the wall goes left
    tied = quiet().step(o)
    assert tied.info["w_OA"] == tied.info["w_TS"] and tied.dhead == pytest.approx(oa_turn)
    mean = quiet(tie_break="mean").step(o).dhead
    assert abs(mean) < 0.1 * MAX_TURN and mean == pytest.approx(FixedBlend().step(o).dhead)
    assert FixedBlend(tie_break="oa").step(o).dhead == pytest.approx(oa_turn)
    same_way = obs(wall_ahead(LASER, 0.9), bearing=0.5)
    assert quiet().step(same_way).dhead == pytest.approx(
        quiet(tie_break="mean").step(same_way).dhead
    )
    learned = quiet()
    learned.step(o)
    learned.learn("capture")  # TA/TD now know this target: the weights differ
    act = learned.step(o)
    assert act.info["w_TS"] > act.info["w_OA"] and act.dhead < 0.0  # TS leads, as learned


def test_with_the_target_behind_ts_yields_its_side_to_oa() -> None:
    """The next target straight behind (166 deg, right of the tail), a wall ahead that OA turns
    left from: TS's right turn is as good as a left one, so with ``behind_yield`` 150 it turns
    left too and the module turns away at the full 15 deg; with 180 (versions 1-4) the learned
    weights' mean of the opposite turns is a feeble turn toward the wall's middle. A target
    only 115 deg off keeps its side."""
    wall = wall_ahead(LASER, 0.9)
    behind = obs(wall, bearing=-math.radians(166.0))

    def trained(**kw: object) -> CoordinationModule:
        cm = quiet(**kw)
        cm.step(behind)
        cm.learn("capture")  # TA/TD know this target: w_TS > w_OA, no tie rule applies
        return cm

    yielded, meaned = trained().step(behind), trained(behind_yield=180.0).step(behind)
    assert yielded.info["w_TS"] > yielded.info["w_OA"] > 0.0
    assert yielded.dhead == pytest.approx(MAX_TURN)  # both left, at the full turn
    assert yielded.info["dhead_ts"] == pytest.approx(MAX_TURN)  # what the output neuron got
    assert meaned.dhead < 0.5 * MAX_TURN  # the mean of opposite turns
    aside = obs(wall, bearing=-math.radians(115.0))
    assert trained().step(aside).dhead == pytest.approx(
        trained(behind_yield=180.0).step(aside).dhead
    )
    for bad in (89.0, 181.0):
        with pytest.raises(ValueError, match="behind_yield"):
            CoordinationModule.from_flat(behind_yield=bad)


def test_ts_yields_for_a_few_cycles_per_target_only() -> None:
    """``behind_yield_cycles``: TS yields on at most that many cycles per target (a turnaround,
    not a way of life: yielding for good lets OA's side circle a frozen robot in a pocket); a
    capture (a new target) gives the yields back."""
    wall = wall_ahead(LASER, 0.9)
    behind = obs(wall, bearing=-math.radians(166.0))
    cm = quiet(behind_yield_cycles=3)
    assert cm.step(behind).dhead == pytest.approx(MAX_TURN)  # yield 1 of 3
    cm.learn("capture")  # TA/TD learn: the weights differ from here on
    turns = [cm.step(behind).dhead for _ in range(4)]
    assert turns[:2] == pytest.approx([MAX_TURN, MAX_TURN])  # yields 2 and 3
    assert turns[2] < 0.5 * MAX_TURN and turns[3] == pytest.approx(turns[2])  # spent
    captured = obs(wall, bearing=-math.radians(166.0))
    captured.capture = True
    assert cm.step(captured).dhead == pytest.approx(MAX_TURN)  # a new target: yields again
    cm.reset()
    assert cm.step(behind).dhead == pytest.approx(MAX_TURN)  # and a new run
    with pytest.raises(ValueError, match="behind_yield_cycles must be >= 0"):
        CoordinationModule.from_flat(behind_yield_cycles=-1)


def wall_right(angles: np.ndarray, lateral: float) -> np.ndarray:
    """Ranges (N,) to an infinite wall parallel to the heading, ``lateral`` m to the right."""
    s = -np.sin(angles.astype(np.float64))
    return np.where(s > 1e-9, lateral / np.maximum(s, 1e-9), MAX_RANGE).clip(0.0, MAX_RANGE)


def seeking(**kw: object) -> tuple[CoordinationModule, Observation]:
    """A module that has learned to seek a target 60 deg to the right, and the observation of
    it with a wall running along the robot's right side, 0.6 m off (inside the right turning
    disk: OA proposes no turn toward it, TS a full turn)."""
    angles = kw.pop("angles", SONAR)
    assert isinstance(angles, np.ndarray)
    o = obs(wall_right(angles, 0.6), bearing=-math.radians(60.0), angles=angles)
    cm = quiet(**kw)
    cm.step(o)
    cm.learn("capture")  # TA/TD know this target: TS's weight leads
    cm.reset()
    return cm, o


def test_with_the_sonars_the_turn_guard_keeps_ts_from_turning_into_a_side_reading() -> None:
    """The situation of table3's sonar collisions (docs/notes/controller-history.md §6.13): a side
    sonar sees a
    bar the front sonars miss, TS turns toward it, and the weighted mean leaks part of TS's turn
    every cycle. With the guard the output turns no further that way than OA (here: not at
    all); without it (version 5) it turns right. With the laser, which sees the whole turning
    disk, the guard stays out of the way."""
    cm, o = seeking()
    act = cm.step(o)
    assert act.info["w_TS"] > act.info["w_OA"] > 0.0 and act.info["dhead_ts"] == -MAX_TURN
    assert act.info["dhead_oa"] >= 0.0  # OA: nothing in the corridor, the wall pushes left
    assert act.dhead == pytest.approx(act.info["dhead_oa"])  # guarded: OA's turn
    assert cm.turn_guards == 1
    v5, o5 = seeking(turn_guard_cycles=0)
    assert v5.step(o5).dhead < -0.3 * MAX_TURN and v5.turn_guards == 0  # TS's turn leaks
    laser, ol = seeking(angles=LASER)
    unguarded, ou = seeking(angles=LASER, turn_guard_cycles=0)
    assert laser.step(ol).dhead == unguarded.step(ou).dhead < 0.0
    assert laser.turn_guards == 0
    every, oe = seeking(angles=LASER, turn_guard_gap=0.0)  # guard every ranger
    assert every.step(oe).dhead >= 0.0 and every.turn_guards == 1
    free = obs(bearing=-math.radians(60.0), angles=SONAR)  # nothing in reach: no guard
    assert cm.step(free).dhead == pytest.approx(-MAX_TURN, rel=1e-4) and cm.turn_guards == 1


def test_the_turn_guard_acts_on_a_few_cycles_per_target_only() -> None:
    """``turn_guard_cycles``: the guard changes the output on at most that many cycles per
    target -- a target beside a wall is not refused for good -- and a capture (a new target) or
    ``reset`` gives them back."""
    cm, o = seeking(turn_guard_cycles=2)
    turns = [cm.step(o).dhead for _ in range(3)]
    assert turns[0] >= 0.0 and turns[1] >= 0.0 and turns[2] < 0.0
    assert cm.turn_guards == 2
    captured = obs(o.ranges, bearing=o.target_bearing, angles=SONAR)
    captured.capture = True
    assert cm.step(captured).dhead >= 0.0  # a new target: guarded again
    cm.reset()
    assert cm.turn_guards == 0 and cm.step(o).dhead >= 0.0  # and a new run
    for bad in ({"turn_guard_cycles": -1}, {"turn_guard_gap": -1.0}, {"turn_guard_gap": 181.0}):
        with pytest.raises(ValueError, match="turn_guard"):
            CoordinationModule.from_flat(**bad)  # type: ignore[arg-type]


def test_ts_yield_behind_needs_a_target_behind_and_two_opinions_opposite() -> None:
    left, right, silent = Proposal(0.2, 1.0), Proposal(-0.2, 1.0), Proposal(0.0, 0.0)
    back = math.radians(170.0)
    assert ts_yield_behind(left, right, back, 150.0) == Proposal(0.2, 1.0)
    assert ts_yield_behind(left, right, math.radians(140.0), 150.0) == right
    assert ts_yield_behind(left, right, None, 150.0) == right  # no target
    assert ts_yield_behind(silent, right, back, 150.0) == right  # OA has no opinion
    assert ts_yield_behind(right, right, back, 150.0) == right  # already the same way
    assert ts_yield_behind(left, right, back, 180.0) == right  # never


@pytest.mark.parametrize("output", FORMS)
def test_output_neuron_forms(output: str) -> None:
    cm = quiet(output=output, bias=0.2, contrast=1.0)
    w_oa, w_ts = cm.weigh(0.5, 0.8, 0.5)  # s = y_TA y_TD = 0.4
    expected = {
        "additive": (0.7, 0.6),
        "gated_oa": (0.2 + 0.5 * 0.6, 0.6),
        "gated_ts": (0.7, 0.2 + 0.4 * 0.5),
    }[output]
    assert (w_oa, w_ts) == pytest.approx(expected)
    sharp = quiet(output=output, bias=0.2, contrast=3.0).weigh(0.5, 0.8, 0.5)
    assert sharp == pytest.approx((expected[0] ** 3, expected[1] ** 3))


def test_the_switch_lets_oa_alone_steer_inside_a_zone_that_learned_danger_widens() -> None:
    """The "switch" output neuron: OA alone while the nearest reading ahead is nearer than
    ``switch_distance + switch_span y_OD``, the seeking behaviour alone beyond; a collision
    teaches OD the landscape, and the zone then reaches farther."""
    cm = quiet(output="switch", seek="gap", switch_distance=0.45, switch_span=0.5)
    near = obs(wall_ahead(LASER, 0.4), bearing=0.2)
    act = cm.step(near)
    assert (act.info["w_OA"], act.info["w_TS"]) == (1.0, 0.0)
    assert act.dhead == pytest.approx(act.info["dhead_oa"])
    mid = obs(wall_ahead(LASER, 0.7), bearing=0.2)
    act = cm.step(mid)
    assert (act.info["w_OA"], act.info["w_TS"]) == (0.0, 1.0)  # untrained: y_OD = 0
    assert act.dhead == pytest.approx(act.info["dhead_ts"])
    for _ in range(3):
        cm.step(mid)
        cm.learn("collision")
    act = cm.step(mid)
    assert act.info["y_OD"] > 0.5
    assert (act.info["w_OA"], act.info["w_TS"]) == (1.0, 0.0)  # 0.7 m is inside the zone now
    stalled = obs(None, bearing=0.2, stall=True)
    switch = cm.part("switch")
    assert isinstance(switch, Switch)
    assert switch.weights(stalled, 0.0, 0.0, 0.0) == (1.0, 0.0)  # in contact: OA alone


def test_risk_makes_oa_lead_and_seeking_makes_ts_lead() -> None:
    cm = quiet()
    w_oa, w_ts = cm.weigh(1.0, 0.0, 0.0)
    assert w_oa > 10 * w_ts
    w_oa, w_ts = cm.weigh(0.0, 1.0, 1.0)
    assert w_ts > 10 * w_oa


def test_it_learns_only_at_events() -> None:
    cm = quiet()
    empty = snapshot(cm)
    for d in np.linspace(1.4, 0.4, 30):
        cm.step(obs(wall_ahead(LASER, float(d))))
    assert all(a.size == b.size for a, b in zip(snapshot(cm), empty, strict=True))
    assert cm.od.size == cm.ta.size == cm.td.size == 0
    cm.learn("collision", obs(wall_ahead(LASER, 0.25)))
    assert cm.od.size >= 1 and cm.ta.size == 0 and cm.collisions == 1
    cm.learn("capture", obs(bearing=2.0))
    assert cm.ta.size >= 1 and cm.td.size >= 1 and cm.captures == 1


def test_learning_uses_the_decisions_before_the_event_not_the_next_target() -> None:
    """The sync loop calls learn("capture", obs) with the observation *after* the capture, which
    already shows the next target; TA must learn the bearing it was approaching with."""
    cm = quiet(capture_history=1, ta_spread=0.0)
    cm.step(obs(bearing=0.05, distance=0.31))
    cm.learn("capture", obs(bearing=-2.5, distance=6.0))  # the next target, behind
    assert cm.ta.size == 1
    assert decode_bearing(cm.ta.prototypes[0]) == pytest.approx(0.05)


def test_a_collision_teaches_od_that_the_approach_is_dangerous() -> None:
    cm = quiet()
    approach = [obs(wall_ahead(LASER, d)) for d in (0.6, 0.5, 0.4, 0.3)]
    before = [cm.step(o).info["y_OD"] for o in approach]
    cm.learn("collision", obs(wall_ahead(LASER, 0.25)))
    after = [cm.step(o).info["y_OD"] for o in approach]
    assert before == [0.0] * 4
    assert all(a > 0.3 for a in after)
    assert after[-1] > after[0]  # closer is riskier


def corner(angles: np.ndarray, side: float, d: float = 0.5) -> np.ndarray:
    """Ranges (N,) with an obstacle at ``d`` m seen only by the beams 20-60 deg to ``side``
    (+1 left, -1 right), nothing elsewhere."""
    a = side * angles.astype(np.float64)
    return np.where((a > math.radians(20)) & (a < math.radians(60)), d, MAX_RANGE)


@pytest.mark.parametrize("angles", [LASER, SONAR], ids=["laser", "sonar"])
def test_a_collision_on_one_side_teaches_od_the_mirrored_side_too(angles: np.ndarray) -> None:
    """``od_mirror``: the robot is symmetric, so a corner that was dangerous on the left is
    learned as dangerous on the right as well; without it, the right side is still unknown."""
    left = obs(corner(angles, +1.0), angles=angles)
    right = obs(corner(angles, -1.0), angles=angles)
    for mirror in (True, False):
        cm = quiet(od_mirror=mirror)
        assert cm.step(right).info["y_OD"] == 0.0
        cm.reset()
        cm.step(left)
        cm.learn("collision")
        assert cm.step(left).info["y_OD"] > 0.3
        y_right = cm.step(right).info["y_OD"]
        if mirror:
            assert y_right == pytest.approx(cm.step(left).info["y_OD"])
        else:
            assert y_right == 0.0
    # contact learning mirrors too; a capture's extinction does not (only danger is mirrored)
    pressed = quiet()
    pressed.step(obs(corner(angles, +1.0, 0.26), angles=angles, stall=True))
    assert pressed.step(right).info["y_OD"] > 0.3


def test_raw_beams_are_mirrored_only_when_their_angles_are_symmetric() -> None:
    lopsided = np.radians([-90.0, -40.0, 0.0, 20.0, 35.0, 50.0, 90.0]).astype(np.float32)
    for angles, mirrored in ((LASER, True), (lopsided, False)):
        cm = quiet(od_sensors=0)
        cm.step(obs(corner(angles, +1.0), angles=angles))
        cm.learn("collision")
        assert cm.od.size == (2 if mirrored else 1)


def test_a_near_miss_teaches_od_once_per_approach_before_any_collision() -> None:
    """The virtual bumper: the path closing to within ``near_miss`` of the body (radius 0.25 m)
    teaches OD the approach as a collision would -- once, until the path opens again -- and
    leaves TA/TD, the collision counter and the monotony clock alone."""
    cm = CoordinationModule.from_flat(near_miss=0.15, monotony_steps=0)
    cm.learn("capture", obs(bearing=0.3))  # TA/TD know something, to see they are left alone
    ta, td = cm.ta.state(), cm.td.state()
    approach = [obs(wall_ahead(LASER, d)) for d in (1.0, 0.8, 0.6, 0.45)]
    before = [cm.step(o).info["y_OD"] for o in approach]
    assert before == [0.0] * 4 and cm.near_misses == 0  # gap 0.2 m: not yet
    cm.step(obs(wall_ahead(LASER, 0.38)))  # gap 0.13 m < 0.15 m
    assert cm.near_misses == 1 and cm.collisions == 0 and cm.od.size >= 1
    assert all(np.array_equal(x, y) for x, y in zip(cm.ta.state(), ta, strict=True))
    assert all(np.array_equal(x, y) for x, y in zip(cm.td.state(), td, strict=True))
    assert cm.introspect()["near_misses"] == 1.0
    assert cm.step(approach[3]).info["y_OD"] > 0.3  # OA will lead here now (gap 0.2 m)
    cm.step(obs(wall_ahead(LASER, 0.36)))
    assert cm.near_misses == 1  # the same approach: once
    cm.step(obs(wall_ahead(LASER, 0.5)))  # gap 0.25 m < 2 x 0.15: not re-armed
    cm.step(obs(wall_ahead(LASER, 0.37)))
    assert cm.near_misses == 1
    cm.step(obs(wall_ahead(LASER, 0.6)))  # gap 0.35 m: re-armed
    cm.step(obs(wall_ahead(LASER, 0.37)))
    assert cm.near_misses == 2


def test_near_misses_keep_the_monotony_clock_and_never_fire_frozen_or_off() -> None:
    cm = CoordinationModule.from_flat(near_miss=0.15, monotony_steps=4)
    for d in (0.6, 0.38, 0.38, 0.38):  # a near miss on the 2nd decision, monotony on the 4th
        cm.step(obs(wall_ahead(LASER, d)))
    assert cm.near_misses == 1 and cm.monotonies == 1
    frozen = CoordinationModule.from_flat(near_miss=0.15)
    frozen.learning = False
    off = quiet()
    for c in (frozen, off):
        for d in (0.6, 0.38, 0.3):
            c.step(obs(wall_ahead(LASER, d)))
        assert c.near_misses == 0 and c.od.size == 0
    pressed = CoordinationModule.from_flat(near_miss=0.15, contact_learning=False)
    pressed.step(obs(wall_ahead(LASER, 0.26), stall=True))  # contact is a collision's business
    assert pressed.near_misses == 0 and pressed.od.size == 0


def test_in_contact_oa_alone_steers_whatever_the_weights() -> None:
    """``contact_reflex``: pressed against something (the SIP's stall flag), OA turns away even
    where the learned weights let TS lead; without it (versions 1-3) the weighted mean stands,
    and a frozen module whose weights are nearly equal there stays pressed for good."""
    free = obs(bearing=-1.0)
    pressed = obs(wall_ahead(LASER, 0.26), bearing=-1.0, stall=True)
    for reflex in (True, False):
        cm = quiet(contact_learning=False, contact_reflex=reflex, oa_reflex=0.0)
        cm.step(free)
        cm.learn("capture")  # seeking toward -1 rad paid off: TS leads where OD knows nothing
        cm.learning = False
        act = cm.step(pressed)
        assert act.info["w_TS"] > act.info["w_OA"] > 0.0
        oa_turn = cm.oa.last_dhead
        assert oa_turn > 0.0 > act.info["dhead_ts"]
        if reflex:
            assert act.dhead == pytest.approx(oa_turn)
        else:
            assert act.dhead < 0.0  # TS wins the mean, into the wall's corner


def test_where_od_is_silent_oa_steers_once_the_path_closes() -> None:
    """``oa_reflex``: with the path blocked nearer than 0.75 m and nothing OD learned matching
    (y_OD < REFLEX_SILENT), OA's turn is the output even where TA/TD's learned weight lets TS
    lead; farther off, or once OD has learned the landscape, the output neuron decides again,
    exactly as without the reflex (0: versions 1-8)."""
    free = obs(bearing=-1.0)
    near, far = obs(wall_ahead(LASER, 0.6), bearing=-1.0), obs(wall_ahead(LASER, 1.2), bearing=-1.0)

    def trained(**kw: object) -> CoordinationModule:
        cm = quiet(**kw)
        cm.step(free)
        cm.learn("capture")  # seeking toward -1 rad paid off: TS leads where OD knows nothing
        cm.learning = False
        return cm

    with_reflex, without = trained(), trained(oa_reflex=0.0)
    reflex = with_reflex.part("reflex")
    assert isinstance(reflex, Reflex) and reflex.distance == 0.75 and REFLEX_SILENT == 0.1
    act, plain = with_reflex.step(near), without.step(near)
    assert act.info["y_OD"] < REFLEX_SILENT and act.info["w_TS"] > act.info["w_OA"]
    oa_turn = with_reflex.oa.last_dhead
    assert oa_turn > 0.0 > act.info["dhead_ts"] and with_reflex.oa.last_free < 0.75
    assert act.dhead == oa_turn
    assert plain.dhead < 0.0  # the mean follows TS, toward the wall
    # farther than 0.75 m the reflex waits: the same output as without it
    assert with_reflex.step(far).dhead == without.step(far).dhead < 0.0
    # once OD has learned the landscape as dangerous it speaks, and the output neuron decides
    taught, taught_plain = trained(), trained(oa_reflex=0.0)
    for cm in (taught, taught_plain):
        cm.learning = True
        cm.step(near)
        cm.learn("collision")
        cm.learning = False
    act, plain = taught.step(near), taught_plain.step(near)
    assert act.info["y_OD"] >= REFLEX_SILENT
    assert act == plain


def test_contact_teaches_od_every_cycle_while_stalled() -> None:
    cm = quiet(od_mirror=False)
    cm.step(obs(wall_ahead(LASER, 0.26), stall=True))
    assert cm.od.size == 1 and cm.contacts == 1
    mirrored = quiet()  # the landscape and its mirror image (an OR neuron's self-match is < 0.9)
    mirrored.step(obs(wall_ahead(LASER, 0.26), stall=True))
    assert mirrored.od.size == 2 and mirrored.contacts == 1
    off = quiet(contact_learning=False)
    off.step(obs(wall_ahead(LASER, 0.26), stall=True))
    assert off.od.size == 0 and off.contacts == 0


def test_monotony_fires_after_a_quiet_spell() -> None:
    cm = CoordinationModule.from_flat(monotony_steps=5)
    for _ in range(4):
        cm.step(obs(bearing=1.0))
    assert cm.monotonies == 0
    cm.step(obs(bearing=1.0))
    assert cm.monotonies == 1 and cm.ta.size == 1
    cm.learn("capture")  # any event restarts the count
    for _ in range(4):
        cm.step(obs(bearing=1.0))
    assert cm.monotonies == 1


def test_frozen_it_acts_but_never_learns() -> None:
    cm = quiet()
    cm.step(obs(wall_ahead(LASER, 0.3)))
    cm.learn("collision")
    cm.learning = False
    before = snapshot(cm)
    counters = (cm.collisions, cm.captures, cm.contacts)
    for _ in range(3):
        cm.step(obs(wall_ahead(LASER, 0.26), stall=True))
        cm.learn("collision")
        cm.learn("capture")
    frozen_monotony = CoordinationModule.from_flat(monotony_steps=2)
    frozen_monotony.learning = False
    for _ in range(5):
        frozen_monotony.step(obs())
    assert frozen_monotony.monotonies == 0
    for a, b in zip(snapshot(cm), before, strict=True):
        np.testing.assert_array_equal(a, b)
    assert (cm.collisions, cm.captures, cm.contacts) == counters
    assert cm.step(obs(wall_ahead(LASER, 0.4))).info["y_OD"] > 0.0  # it still uses what it knows


def test_it_is_deterministic() -> None:
    rng = np.random.default_rng(3)
    seq = [
        obs(rng.uniform(0.2, 3.0, 361), bearing=float(rng.uniform(-3, 3)), stall=bool(i % 17 == 0))
        for i in range(120)
    ]
    runs = []
    for _ in range(2):
        cm = CoordinationModule.from_flat(monotony_steps=25)
        acts = []
        for i, o in enumerate(seq):
            if i % 30 == 29:
                cm.learn("collision", o)
            if i % 45 == 44:
                cm.learn("capture", o)
            acts.append(cm.step(o).dhead)
        runs.append((acts, snapshot(cm)))
    assert runs[0][0] == runs[1][0]
    for a, b in zip(runs[0][1], runs[1][1], strict=True):
        np.testing.assert_array_equal(a, b)


def test_reset_forgets_the_run_not_the_experience() -> None:
    cm = quiet()
    cm.step(obs(wall_ahead(LASER, 0.3)))
    cm.learn("collision")
    n = cm.od.size
    cm.reset()
    assert cm.od.size == n
    cm.learn("collision", obs(wall_ahead(LASER, 0.9)))  # empty ring: falls back on obs
    assert cm.collisions == 2


def test_sonar_and_laser_feed_the_same_fifty_sensor_od() -> None:
    cm = quiet()
    cm.step(obs(wall_ahead(SONAR, 0.5), angles=SONAR))
    cm.step(obs(wall_ahead(LASER, 0.5)))
    assert cm.od.n_inputs == 50
    pool = SectorPool(50)
    sectors = pool(wall_ahead(SONAR, 0.5), SONAR)
    assert sectors.shape == (50,)
    assert np.isinf(sectors[8])  # the gap between the side sonar and the front fan is blind
    assert sectors[25] == pytest.approx(0.5)


def test_unknown_events_and_bad_parameters_are_refused() -> None:
    with pytest.raises(ValueError, match="unknown event"):
        quiet().learn("bump")
    for kw in (
        {"output": "max"},
        {"history": 0},
        {"credit_decay": 1.5},
        {"contrast": 0.0},
        {"bias": -1.0},
        {"monotony_steps": -1},
        {"oa_hold": -1},
        {"near_miss": -0.1},
        {"near_miss": math.inf},
        {"monotony_extinction": "all"},
        {"tie_break": "ts"},
        {"decay": 1.0},
        {"similarity": "cosine"},
    ):
        with pytest.raises(ValueError):
            CoordinationModule.from_flat(**kw)  # type: ignore[arg-type]


def test_params_are_the_constructor_arguments() -> None:
    cm = CoordinationModule(vigilance=0.8, **{"credit.history": 7})
    p = cm.params()
    assert p["vigilance"] == 0.8 and p["credit.history"] == 7
    assert CoordinationModule(**p).params() == p
    flat = CoordinationModule.from_flat(vigilance=0.8, history=7)
    assert flat.params() == p  # the flat names of formats 1-12 describe the same module


def test_oa_hold_keeps_the_last_turn_while_oa_proposes_none() -> None:
    """A sparse ranger sees a corner every other cycle: OA's last turn stands in for ``oa_hold``
    cycles while OA proposes no turn, then TS alone steers again; ``oa_hold=0`` is the innate OA
    as is; ``reset`` forgets the held turn."""
    seen = obs(wall_ahead(SONAR, 0.8), bearing=0.2, angles=SONAR)
    dark = obs(None, bearing=0.2, angles=SONAR)
    for hold in (0, 3):
        cm = quiet(oa_hold=hold)
        turn = cm.step(seen).info["dhead_oa"]
        assert turn != 0.0
        for k in range(1, 6):
            act = cm.step(dark)
            if k <= hold:
                assert act.info["dhead_oa"] == turn and act.info["w_OA"] > 0.0
                assert act.dhead == pytest.approx((turn + 0.2) / 2)  # untrained: equal weights
            else:
                assert act.info["w_OA"] == 0.0 and act.dhead == pytest.approx(0.2)  # TS alone
        cm.step(seen)
        cm.reset()
        assert cm.step(dark).dhead == pytest.approx(0.2)


def test_introspection_keys_are_stable() -> None:
    """The dashboard reads these names (issue 3): the same before and after a decision."""
    keys = {
        "y_OD", "y_TA", "y_TD", "w_OA", "w_TS", "dhead", "dhead_oa", "dhead_ts",
        "n_OD", "n_TA", "n_TD",
        "collisions_learned", "captures_learned", "monotonies", "contacts", "near_misses",
        "learning",
    }  # fmt: skip
    cm = quiet()
    assert set(cm.introspect()) == keys
    cm.step(obs(wall_ahead(LASER, 0.8)))
    assert set(cm.introspect()) == keys
