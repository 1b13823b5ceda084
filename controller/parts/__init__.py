"""The coordination module's parts: each a named piece with its own parameters and its stage.

A ``CoordinationModule`` (``controller.cm``) is its learning rule, a handful of numbers, plus a
short list of parts, in ARIA's ArAction/ArResolver split: the behaviours (OA, the seeking
behaviour) propose with their own configuration, the output neuron resolves, and every part
below acts at one stage of a decision and owns what it needs there. A part left out is off:
the module then does what the seed paper's does at that stage. Four *slots* are always filled
(a slot left out gets its part's defaults): the output neuron (:class:`Switch` or
:class:`Weighted`), the credit at events (:class:`Credit`), the sensor fields (:class:`Fields`)
and the fuzzy neurons' form (:class:`Neurons`).

The stages of one decision (``CoordinationModule.step``), with the parts that act there:

1. **OA is built** with ``arc``, ``reversal``, ``memory`` and ``contact-turn`` (each an option of
   :class:`~controller.oa.ObstacleAvoidance`);
2. **propose**: OA and the seeking behaviour (TS on the target's bearing, or ``gap``'s open
   heading); ``hold`` stands OA's last turn in while OA proposes none, ``yield`` turns TS
   OA's way with the target behind;
3. **sense** (learning only): ``near-miss`` fires its event as the path closes;
4. **resolve**: the output slot weighs OA against the seeking behaviour from OD, TA and TD;
5. **override**: ``guard``, ``contact`` and ``reflex`` may give OA's turn instead;
6. **learn** (learning only): ``contact-learning`` teaches OD in every cycle of contact,
   ``monotony`` fires its event after quiet cycles; ``mirror`` makes OD learn every danger
   also mirrored;
7. **speed**: ``limiter`` caps the speed by OA's free distance.

Parts are configured by name and, in a spec or a state file, by dotted settings
(``"switch.distance": 0.6``); :func:`build` turns either into part objects. Why each part and
its defaults, with what it earns on the test worlds: docs/CONTROLLER.md.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

from .base import Part
from .behaviours import Arc, ContactTurn, Gap, Hold, Memory, OAOption, ProposalPart, Reversal, Yield
from .learning import (
    MONOTONY_EXTINCTIONS,
    NEAR_MISS_REARM,
    ContactLearning,
    Credit,
    Fields,
    Learner,
    Mirror,
    Monotony,
    NearMiss,
    Neurons,
)
from .resolver import (
    FORMS,
    REFLEX_SILENT,
    ContactReflex,
    Limiter,
    Output,
    Override,
    Reflex,
    Switch,
    TurnGuard,
    Weighted,
)

__all__ = [
    "CATALOGUE",
    "DEFAULT_PARTS",
    "FORMS",
    "MONOTONY_EXTINCTIONS",
    "NEAR_MISS_REARM",
    "REFLEX_SILENT",
    "SLOT_DEFAULTS",
    "Arc",
    "ContactLearning",
    "ContactReflex",
    "ContactTurn",
    "Credit",
    "Fields",
    "Gap",
    "Hold",
    "Learner",
    "Limiter",
    "Memory",
    "Mirror",
    "Monotony",
    "NearMiss",
    "Neurons",
    "OAOption",
    "Output",
    "Override",
    "Part",
    "PartSpec",
    "ProposalPart",
    "Reflex",
    "Reversal",
    "Switch",
    "TurnGuard",
    "Weighted",
    "Yield",
    "build",
    "droppable",
    "flat",
]

# ---------------------------------------------------------------- the catalogue

#: Every part, by name, in stage order (the order a parts list is kept in).
CATALOGUE: dict[str, type[Part]] = {
    cls.name: cls
    for cls in (
        Arc,
        Reversal,
        Memory,
        ContactTurn,
        Gap,
        Hold,
        Yield,
        NearMiss,
        Switch,
        Weighted,
        TurnGuard,
        ContactReflex,
        Reflex,
        ContactLearning,
        Monotony,
        Mirror,
        Limiter,
        Credit,
        Fields,
        Neurons,
    )
}
#: Each slot's part when a parts list leaves the slot out.
SLOT_DEFAULTS: dict[str, type[Part]] = {
    "output": Weighted,
    "credit": Credit,
    "fields": Fields,
    "neurons": Neurons,
}
#: Today's ``cm``: every part chosen on the train worlds (docs/CONTROLLER.md), slots included.
DEFAULT_PARTS: tuple[str, ...] = (
    "arc",
    "reversal",
    "memory",
    "contact-turn",
    "gap",
    "hold",
    "yield",
    "switch",
    "guard",
    "contact",
    "contact-learning",
    "monotony",
    "mirror",
    "limiter",
    "credit",
    "fields",
    "neurons",
)

PartSpec = Part | str | Mapping[str, Mapping[str, Any]]


def _one(spec: PartSpec) -> Part:
    if isinstance(spec, Part):  # a fresh copy: a part's per-run state is its module's own
        return _make(spec.name, spec.params())
    if isinstance(spec, str):
        return _make(spec, {})
    if isinstance(spec, Mapping) and len(spec) == 1:
        ((name, kw),) = spec.items()
        if isinstance(kw, Mapping):
            return _make(str(name), dict(kw))
    raise ValueError(f"a part is a name, a Part or {{name: {{param: value}}}}, got {spec!r}")


def _make(name: str, kw: dict[str, Any]) -> Part:
    cls = CATALOGUE.get(name)
    if cls is None:
        raise ValueError(f"unknown part {name!r}; known: {', '.join(CATALOGUE)}")
    unknown = sorted(set(kw) - set(cls.PARAMS))
    if unknown:
        known = ", ".join(cls.PARAMS) or "none"
        raise ValueError(f"part {name!r} has no parameter {unknown[0]!r}; its parameters: {known}")
    return cls(**kw)


def _name(spec: PartSpec) -> str:
    if isinstance(spec, str):
        return spec
    if isinstance(spec, Part):
        return spec.name
    if isinstance(spec, Mapping) and len(spec) == 1:
        return str(next(iter(spec)))
    raise ValueError(f"a part is a name, a Part or {{name: {{param: ...}}}}, got {spec!r}")


def droppable(name: str) -> bool:
    """Whether ``without`` may leave the part ``name`` out: any optional part, and a slot's
    part other than the slot's default (the slot then takes its default: no switch, the
    weighted neuron)."""
    cls = CATALOGUE[name]
    return not cls.slot or SLOT_DEFAULTS[cls.slot] is not cls


def build(
    parts: Iterable[PartSpec] | str | None = None,
    without: Iterable[str] = (),
    settings: Mapping[str, Any] | None = None,
    plus: Iterable[PartSpec] = (),
) -> list[Part]:
    """The part objects of a parts list, in stage order, every slot filled.

    ``parts``: names, Part objects or ``{name: {param: value}}``, or one comma-separated string
    (a state file's form); None: :data:`DEFAULT_PARTS`. ``without``: names dropped from it.
    ``plus``: parts added to it, each replacing the part of its name or its slot
    (``plus=["weighted"]`` swaps the switch for the weighted output neuron; so does
    ``without=["switch"]``: an emptied slot gets its default part). ``settings``:
    ``"part.param": value`` for parts in the list (a state file's form, or a spec's
    ``"switch.distance": 0.6``). ValueError, naming what is wrong, for an unknown part or
    parameter, a part twice, two parts in one slot, or a slot in ``without``.
    """
    if parts is None:
        parts = DEFAULT_PARTS
    if isinstance(parts, str):
        parts = [p.strip() for p in parts.split(",") if p.strip()]
    given: dict[str, Any] = {}
    for spec in parts:
        name = _name(spec)
        if name in given:
            raise ValueError(f"part {name!r} is listed twice")
        given[name] = spec
    plus = list(plus)
    plus_names = [_name(spec) for spec in plus]
    twice = sorted({n for n in plus_names if plus_names.count(n) > 1})
    if twice:
        raise ValueError(f"part {twice[0]!r} is listed twice in plus")
    both = sorted(set(plus_names) & set(without))
    if both:
        raise ValueError(f"part {both[0]!r} is both in plus and in without")
    for spec in plus:
        name = _name(spec)
        if name not in CATALOGUE:
            raise ValueError(f"unknown part {name!r} in plus; known: {', '.join(CATALOGUE)}")
        slot = CATALOGUE[name].slot
        for other in [n for n in given if slot and n in CATALOGUE and CATALOGUE[n].slot == slot]:
            del given[other]
        given[name] = spec
    for name in without:
        if name not in CATALOGUE:
            raise ValueError(f"unknown part {name!r} in without; known: {', '.join(CATALOGUE)}")
        if not droppable(name):
            slot = CATALOGUE[name].slot
            raise ValueError(f"{name!r} fills the {slot} slot: set its parameters, do not drop it")
        given.pop(name, None)
    filled = {CATALOGUE[n].slot for n in given if n in CATALOGUE and CATALOGUE[n].slot}
    for slot, cls in SLOT_DEFAULTS.items():
        if slot not in filled:
            given[cls.name] = cls.name  # a slot left out (or emptied) gets its defaults
    per_part: dict[str, dict[str, Any]] = {}
    for key, value in (settings or {}).items():
        name, dot, param = key.partition(".")
        if not dot:
            raise ValueError(f"unknown parameter {key!r}")
        if name not in given:
            if name in CATALOGUE:
                raise ValueError(f"setting {key!r} for part {name!r}, which is not in the parts")
            known = ", ".join(CATALOGUE)
            raise ValueError(f"unknown part {name!r} in setting {key!r}; known: {known}")
        per_part.setdefault(name, {})[param] = value
    built: list[Part] = []
    for name, spec in given.items():
        if name in per_part:
            base = _one(spec).params()
            built.append(_make(name, {**base, **per_part[name]}))
        else:
            built.append(_one(spec))
    slots: dict[str, str] = {}
    for part in built:
        if part.slot:
            if part.slot in slots:
                raise ValueError(
                    f"parts {slots[part.slot]!r} and {part.name!r} both fill the {part.slot} slot"
                )
            slots[part.slot] = part.name
    order = list(CATALOGUE)
    built.sort(key=lambda p: order.index(p.name))
    return built


def flat(parts: Iterable[Part]) -> dict[str, Any]:
    """A parts list as a state file holds it: ``parts`` (comma-separated names) and every
    part's ``"name.param"`` settings."""
    parts = list(parts)
    out: dict[str, Any] = {"parts": ",".join(p.name for p in parts)}
    for p in parts:
        for k, v in p.params().items():
            out[f"{p.name}.{k}"] = v
    return out
