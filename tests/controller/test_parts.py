"""The CM's parts: a short list of named parts, each owning its parameters (controller.parts)."""

from __future__ import annotations

import inspect
import math
from pathlib import Path

import numpy as np
import pytest

from hsoc.bench.specs import make_controller, parse_spec, spec_label
from hsoc.controller import Observation
from hsoc.controller.cm import OWN_PARAMS, CoordinationModule
from hsoc.controller.cm_flat import FLAT_DEFAULTS, from_flat, hint, to_flat
from hsoc.controller.parts import (
    DEFAULT_PARTS,
    SLOT_DEFAULTS,
    Hold,
    Switch,
    Weighted,
    build,
)
from hsoc.controller.state import load_controller

LASER = np.linspace(-math.pi / 2, math.pi / 2, 361).astype(np.float32)
SONAR = np.radians([-90.0, -30.0, -15.0, 0.0, 15.0, 30.0, 90.0]).astype(np.float32)

#: Each optional part of today's cm and the flat parameters (formats 1-12) that left it out.
FLAT_OFF: dict[str, dict[str, object]] = {
    "arc": {"oa_arc_sides": False},
    "reversal": {"oa_reversal": False},
    "memory": {"oa_memory": 0},
    "gap": {"seek": "target"},
    "hold": {"oa_hold": 0},
    "yield": {"behind_yield_cycles": 0},
    "guard": {"turn_guard_cycles": 0},
    "contact": {"contact_reflex": False},
    "contact-learning": {"contact_learning": False},
    "monotony": {"monotony_steps": 0},
    "mirror": {"od_mirror": False},
    "limiter": {"limiter": False},
    "switch": {"output": "gated_ts"},
}


def observations(n: int, seed: int) -> list[Observation]:
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        angles = LASER if i % 2 else SONAR
        out.append(
            Observation(
                ranges=rng.uniform(0.2, 3.0, angles.size).astype(np.float32),
                angles=angles,
                max_range=5.0,
                target_bearing=float(rng.uniform(-3.0, 3.0)),
                target_distance=float(rng.uniform(0.2, 9.0)),
                pose=(0.03 * i, 0.01 * i, 0.2 * math.sin(i)),
                stall=i % 17 == 16,
            )
        )
    return out


def decisions(cm: CoordinationModule, seed: int = 3) -> list[tuple[float, float]]:
    """What ``cm`` decides over 80 random laser and sonar observations, learning at events."""
    out = []
    for i, o in enumerate(observations(80, seed)):
        act = cm.step(o)
        out.append((act.dhead, act.vel))
        if i % 9 == 8:
            cm.learn("collision")
        if i % 13 == 12:
            cm.learn("capture")
    return out


def test_the_module_owns_at_most_twelve_parameters_and_a_list_of_parts() -> None:
    """Everything else belongs to a named part; the constructor takes the own parameters, the
    parts list (``parts``, ``without``, ``plus``) and ``"part.param"`` settings."""
    assert len(OWN_PARAMS) <= 12
    sig = inspect.signature(CoordinationModule)
    named = [p.name for p in sig.parameters.values() if p.kind is not p.VAR_KEYWORD]
    assert set(named) == {*OWN_PARAMS, "parts", "without", "plus"}
    cm = CoordinationModule()
    assert [p.name for p in cm.parts] == list(DEFAULT_PARTS)
    owned = {k for k in cm.params() if "." in k}
    assert owned == {f"{p.name}.{k}" for p in cm.parts for k in p.PARAMS}
    assert len(FLAT_DEFAULTS) == 54  # what format 12 had instead


def test_a_parts_list_is_kept_in_stage_order_with_every_slot_filled() -> None:
    parts = build(["limiter", "hold", "arc"])
    assert [p.name for p in parts] == [
        "arc",
        "hold",
        "weighted",
        "limiter",
        "credit",
        "fields",
        "neurons",
    ]
    assert {p.slot for p in parts if p.slot} == set(SLOT_DEFAULTS)
    assert build("arc, hold") == build(["hold", "arc"])  # a state file's comma-separated form
    swapped = build(None, plus=[{"weighted": {"form": "additive"}}])
    assert "switch" not in {p.name for p in swapped}
    assert next(p for p in swapped if p.slot == "output") == Weighted(form="additive")
    tuned = build(None, settings={"switch.distance": 0.6, "hold.cycles": 3})
    assert Switch(distance=0.6) in tuned and Hold(cycles=3) in tuned
    assert build(None, without=["switch"]) == build(None, plus=["weighted"])


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"parts": ["wings"]}, "unknown part 'wings'"),
        ({"parts": ["hold", "hold"]}, "listed twice"),
        ({"parts": ["switch", "weighted"]}, "both fill the output slot"),
        ({"parts": [{"hold": {"turns": 3}}]}, "part 'hold' has no parameter 'turns'"),
        ({"without": ["credit"]}, "fills the credit slot: set its parameters"),
        ({"without": ["wings"]}, "unknown part 'wings' in without"),
        ({"plus": ["wings"]}, "unknown part 'wings' in plus"),
        ({"settings": {"reflex.distance": 0.5}}, "not in the parts"),
        ({"settings": {"wings.span": 1.0}}, "unknown part 'wings'"),
        ({"settings": {"hold.cycles": 0}}, r"hold.cycles must be a whole number in \[1, "),
        ({"settings": {"switch.distance": -1.0}}, "switch.distance must be >= 0"),
        ({"settings": {"weighted.form": "max"}, "plus": ["weighted"]}, "weighted.form"),
        ({"settings": {"yield.behind": 180.0}}, r"yield.behind must be in \[90, 180\)"),
        ({"settings": {"arc.short": 200.0}}, "arc.short"),
        ({"settings": {"monotony.extinction": "all"}}, "monotony.extinction"),
        ({"settings": {"credit.decay": 1.5}}, "credit.decay"),
        ({"parts": [3]}, "a part is a name"),
    ],
)
def test_a_bad_parts_list_is_refused_naming_what_is_wrong(kw: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        build(kw.get("parts"), kw.get("without", ()), kw.get("settings"), kw.get("plus", ()))


def test_a_flat_name_is_refused_with_where_it_went() -> None:
    with pytest.raises(TypeError, match=r"'oa_hold' is now 'hold.cycles'"):
        CoordinationModule(oa_hold=3)
    with pytest.raises(TypeError, match="has no parameter 'wings'"):
        CoordinationModule(wings=1)
    assert "from_flat" in hint("output")
    with pytest.raises(ValueError, match="extinction"):
        CoordinationModule(extinction=2.0)
    with pytest.raises(ValueError, match="similarity"):
        CoordinationModule(**{"neurons.similarity": "cosine"})  # FuzzyNetwork's own check


@pytest.mark.parametrize("part", sorted(FLAT_OFF))
def test_each_part_left_out_is_the_flat_flag_that_switched_it_off(part: str) -> None:
    """The parts are the old flags, one by one: ``without=[part]`` builds the module the flat
    parameter at its "off" value built, and it decides the same, step for step."""
    mine = CoordinationModule(without=[part])
    flat = CoordinationModule.from_flat(**FLAT_OFF[part])  # type: ignore[arg-type]
    assert mine.params() == flat.params()
    assert decisions(mine) == decisions(flat)


def test_params_round_trip_through_the_constructor_and_the_flat_names() -> None:
    for kw in (
        {},
        {"without": ["switch", "gap"], "plus": [{"reflex": {"distance": 0.6}}, "near-miss"]},
        {"parts": ["hold"], "vigilance": 0.7},
        {"plus": [{"monotony": {"steps": 7, "extinction": "match"}}], "credit.history": 4},
    ):
        cm = CoordinationModule(**kw)  # type: ignore[arg-type]
        p = cm.params()
        assert CoordinationModule(**p).params() == p
    for kw in (
        {},
        {"without": ["switch", "gap"], "plus": [{"reflex": {"distance": 0.6}}, "near-miss"]},
        {"plus": [{"weighted": {"form": "additive", "tie": "mean"}}], "without": ["arc"]},
    ):
        p = CoordinationModule(**kw).params()  # type: ignore[arg-type]
        assert CoordinationModule(**from_flat(to_flat(p))).params() == p
    with pytest.raises(ValueError, match="contact-turn"):
        to_flat(CoordinationModule(without=["contact-turn"]).params())
    with pytest.raises(ValueError, match="unknown flat parameter"):
        from_flat({"wings": 1})


def test_events_are_the_clients_and_those_of_its_parts() -> None:
    cm = CoordinationModule()
    assert cm.events == ("collision", "capture", "monotony")
    assert "near_miss" in CoordinationModule(plus=["near-miss"]).events
    with pytest.raises(ValueError, match="unknown event 'near_miss'"):
        cm.learn("near_miss")
    with pytest.raises(ValueError, match="unknown event 'monotony'"):
        CoordinationModule(without=["monotony"]).learn("monotony")


def test_a_state_file_records_the_parts_and_restores_the_module(tmp_path: Path) -> None:
    cm = CoordinationModule(
        without=["switch", "limiter"],
        plus=[{"reflex": {"distance": 0.6}}, {"near-miss": {"distance": 0.2}}],
        **{"hold.cycles": 4},
    )
    decisions(cm)
    path = tmp_path / "parts.state"
    cm.save(path)
    back = load_controller(path)
    assert back.params() == cm.params() and [p.name for p in back.parts] == [
        p.name for p in cm.parts
    ]
    cm.reset()
    assert decisions(back, seed=5) == decisions(cm, seed=5)


def test_a_spec_configures_the_parts() -> None:
    spec = parse_spec('cm:{"without": ["hold"], "plus": ["reflex"], "switch.distance": 0.6}')
    ctl = make_controller(spec)
    assert isinstance(ctl, CoordinationModule)
    names = {p.name for p in ctl.parts}
    assert "hold" not in names and "reflex" in names
    assert ctl.part("switch") == Switch(distance=0.6)
    assert spec_label(spec) == "cm[plus=reflex,switch.distance=0.6,without=hold]"


def test_a_part_object_is_copied_so_two_modules_never_share_its_state() -> None:
    hold = Hold(cycles=3)
    a, b = CoordinationModule(plus=[hold]), CoordinationModule(plus=[hold])
    assert a.part("hold") == b.part("hold") == hold
    assert a.part("hold") is not hold and a.part("hold") is not b.part("hold")


def test_gap_seeking_takes_its_settings_from_its_part() -> None:
    cm = CoordinationModule(**{"gap.lookahead": 2.0, "gap.step": 5.0})
    assert cm.gap is not None and cm.gap.lookahead == 2.0 and cm.gap.step_deg == 5.0
    assert cm.gap.speed == cm.speed
    with pytest.raises(ValueError, match="lookahead"):
        CoordinationModule(**{"gap.lookahead": 0.0})
    with pytest.raises(ValueError, match="GapSeeking's defaults"):
        to_flat(cm.params())


def test_contradictions_and_absurd_counts_are_refused() -> None:
    with pytest.raises(ValueError, match="both in plus and in without"):
        CoordinationModule(plus=["gap"], without=["gap"])
    with pytest.raises(ValueError, match="listed twice in plus"):
        CoordinationModule(plus=["reflex", {"reflex": {"distance": 0.5}}])
    for key, bad in (("hold.cycles", math.inf), ("credit.history", 1e9), ("hold.cycles", 2.5)):
        with pytest.raises(ValueError, match=key):
            CoordinationModule(**{key: bad})
    with pytest.raises(ValueError, match="capacity"):
        CoordinationModule(capacity=math.inf)  # type: ignore[arg-type]
    # format 12 took int() of its counts: half a cycle of hold was no hold
    assert CoordinationModule.from_flat(oa_hold=0.5).part("hold") is None
    assert CoordinationModule.from_flat(oa_reflex=math.inf).part("reflex") is not None
