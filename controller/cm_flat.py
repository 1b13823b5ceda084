"""The flat parameters of state formats 1-12, and the parts they describe.

Until state format 13 a ``CoordinationModule`` took 54 flat parameters, one flag per idea
(``oa_hold``, ``behind_yield``, ``output``, ...). A file saved then records them; :func:`from_flat`
turns them into today's constructor arguments (the module's own parameters and its parts,
``controller.parts``), so that the module decides exactly as the one that saved it did. A flag
at its "off" value (``oa_hold = 0``, ``monotony_steps = 0``, ``limiter = False``, ...) leaves
its part out; parameters of a part the flags leave out are moot and dropped (the weighted
neuron's ``bias`` under the switch, ``oa_arc_short`` without the arc test).
:func:`to_flat` is the inverse for any module whose parts the flat parameters can describe
(tests write older files with it).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from .base import DEFAULT_SPEED
from .cm import OWN_PARAMS
from .fields import DEFAULT_D_MAX, DEFAULT_REACH, N_SENSORS
from .gap import DEFAULT_LOOKAHEAD, DEFAULT_MARGIN, DEFAULT_STEP
from .limiter import DEFAULT_SLOW_DISTANCE, DEFAULT_SLOW_SPEED, DEFAULT_STOP_DISTANCE
from .oa import ARC_SHORT_DEG
from .parts import FORMS, MONOTONY_EXTINCTIONS, Neurons
from .proposal import NO_BEHIND_YIELD, TIE_BREAKS
from .scanmemory import MEMORY_CYCLES

#: The flat parameters of format 12 and their defaults there, in that format's order.
FLAT_DEFAULTS: dict[str, Any] = {
    "vigilance": 0.9,
    "rate": 0.2,
    "weight_rate": 0.3,
    "v0": 1.0,
    "bias": 0.05,
    "history": 10,
    "credit_decay": 1.0,
    "capture_history": 10,
    "capture_decay": 0.85,
    "similarity": "or_min",
    "target_similarity": "dice",
    "od_width": 1.0,
    "od_sensors": N_SENSORS,
    "od_spread": 0.0,
    "ta_width": 1.0,
    "td_width": 1.0,
    "ta_spread": 3.0,
    "td_spread": 3.0,
    "tnorm": "product",
    "snorm": "max",
    "background": 0.1,
    "od_update": "move",
    "extinction": 0.3,
    "decay": 0.0,
    "prune_below": 0.05,
    "monotony_steps": 40,
    "contact_learning": True,
    "oa_hold": 10,
    "monotony_extinction": "firing",
    "near_miss": 0.0,
    "od_mirror": True,
    "tie_break": "oa",
    "contact_reflex": True,
    "behind_yield": 150.0,
    "behind_yield_cycles": 30,
    "turn_guard_cycles": 1000,
    "turn_guard_gap": 5.0,
    "oa_arc_sides": True,
    "oa_arc_short": ARC_SHORT_DEG,
    "oa_reversal": True,
    "oa_memory": MEMORY_CYCLES,
    "oa_reflex": 0.0,
    "output": "switch",
    "contrast": 4.0,
    "capacity": 200,
    "speed": DEFAULT_SPEED,
    "reach": DEFAULT_REACH,
    "d_max": DEFAULT_D_MAX,
    "n_direction": N_SENSORS,
    "n_distance": N_SENSORS,
    "seek": "gap",
    "limiter": True,
    "switch_distance": 0.45,
    "switch_span": 0.5,
}
FLAT_NAMES = tuple(FLAT_DEFAULTS)

#: Flat parameters that moved into a slot part: flat name -> (part, its parameter).
_SLOTS: dict[str, tuple[str, str]] = {
    "history": ("credit", "history"),
    "credit_decay": ("credit", "decay"),
    "capture_history": ("credit", "capture_history"),
    "capture_decay": ("credit", "capture_decay"),
    "od_sensors": ("fields", "od_sensors"),
    "n_direction": ("fields", "n_direction"),
    "n_distance": ("fields", "n_distance"),
    "d_max": ("fields", "d_max"),
    **{k: ("neurons", k) for k in Neurons.PARAMS},
}
#: Where each other flat parameter went: a part and its parameter, for :func:`hint`.
_MOVED: dict[str, str] = {
    "oa_arc_sides": "the part 'arc' (leave it out for False)",
    "oa_arc_short": "'arc.short'",
    "oa_reversal": "the part 'reversal'",
    "oa_memory": "'memory.cycles' (leave 'memory' out for 0)",
    "seek": "the part 'gap' (leave it out for \"target\")",
    "oa_hold": "'hold.cycles' (leave 'hold' out for 0)",
    "behind_yield": "'yield.behind'",
    "behind_yield_cycles": "'yield.cycles' (leave 'yield' out for 0)",
    "near_miss": "'near-miss.distance' (the part 'near-miss')",
    "output": "the output part: 'switch', or 'weighted' with 'weighted.form'",
    "bias": "'weighted.bias'",
    "contrast": "'weighted.contrast'",
    "tie_break": "'weighted.tie'",
    "switch_distance": "'switch.distance'",
    "switch_span": "'switch.span'",
    "turn_guard_cycles": "'guard.cycles' (leave 'guard' out for 0)",
    "turn_guard_gap": "'guard.gap'",
    "contact_reflex": "the part 'contact'",
    "oa_reflex": "'reflex.distance' (the part 'reflex')",
    "contact_learning": "the part 'contact-learning'",
    "monotony_steps": "'monotony.steps' (leave 'monotony' out for 0)",
    "monotony_extinction": "'monotony.extinction'",
    "od_mirror": "the part 'mirror'",
    "limiter": "the part 'limiter'",
    **{k: f"'{part}.{param}'" for k, (part, param) in _SLOTS.items()},
}


def hint(name: str) -> str:
    """What to write instead of the flat parameter ``name`` (a TypeError's message)."""
    where = _MOVED.get(name)
    if where is None:
        return f"CoordinationModule has no parameter {name!r}"
    return (
        f"CoordinationModule's {name!r} is now {where}; "
        "CoordinationModule.from_flat takes the flat parameters of state formats 1-12"
    )


def _nonneg(flat: Mapping[str, Any], key: str) -> Any:
    value = flat[key]
    if not value >= 0:
        raise ValueError(f"{key} must be >= 0, got {value!r}")
    return value


#: Flat parameters format 12 turned into whole numbers with ``int()``.
_COUNTS = (
    "history",
    "capture_history",
    "od_sensors",
    "monotony_steps",
    "oa_hold",
    "behind_yield_cycles",
    "turn_guard_cycles",
    "oa_memory",
    "capacity",
    "n_direction",
    "n_distance",
)


def _validate(f: Mapping[str, Any]) -> None:
    """The checks format 12's constructor made on parameters whose part may be left out."""
    checks = (
        ("behind_yield", 90.0 <= f["behind_yield"] <= NO_BEHIND_YIELD, "in [90, 180] degrees"),
        ("turn_guard_gap", 0.0 <= f["turn_guard_gap"] <= 180.0, "in [0, 180] degrees"),
        ("oa_arc_short", 0.0 <= f["oa_arc_short"] <= 180.0, "in [0, 180] degrees"),
        ("near_miss", math.isfinite(f["near_miss"]), "finite"),
        ("output", f["output"] in (*FORMS, "switch"), f"one of {(*FORMS, 'switch')}"),
        ("bias", f["bias"] >= 0.0 and math.isfinite(f["bias"]), ">= 0"),
        ("contrast", f["contrast"] > 0.0 and math.isfinite(f["contrast"]), "> 0"),
        ("tie_break", f["tie_break"] in TIE_BREAKS, f"one of {TIE_BREAKS}"),
        (
            "monotony_extinction",
            f["monotony_extinction"] in MONOTONY_EXTINCTIONS,
            f"one of {MONOTONY_EXTINCTIONS}",
        ),
        ("switch_distance", f["switch_distance"] >= 0.0, ">= 0 m"),
        ("switch_span", f["switch_span"] >= 0.0, ">= 0 m"),
    )
    for key, ok, what in checks:
        if not ok:
            raise ValueError(f"{key} must be {what}, got {f[key]!r}")


def from_flat(params: Mapping[str, Any]) -> dict[str, Any]:
    """The constructor arguments (own parameters, ``parts``) the flat ``params`` describe; a
    flat parameter left out takes format 12's default. ValueError for an unknown name or a
    flag out of range (a part's own checks run when the module is built)."""
    unknown = sorted(set(params) - set(FLAT_DEFAULTS))
    if unknown:
        raise ValueError(f"unknown flat parameter {unknown[0]!r}")
    f = {**FLAT_DEFAULTS, **params}
    for key in _COUNTS:  # format 12 took int() of them: 0.5 cycles was 0, off
        value = f[key]
        if not isinstance(value, int | float) or not math.isfinite(value):
            raise ValueError(f"{key} must be a whole number, got {value!r}")
        f[key] = int(value)
    _validate(f)
    parts: list[Any] = []
    if f["oa_arc_sides"]:
        parts.append({"arc": {"short": f["oa_arc_short"]}})
    if f["oa_reversal"]:
        parts.append("reversal")
    if _nonneg(f, "oa_memory"):
        parts.append({"memory": {"cycles": f["oa_memory"]}})
    parts.append("contact-turn")  # every flat CM turned in contact (cm-paper is not flat)
    if f["seek"] not in ("target", "gap"):
        raise ValueError(f"seek must be 'target' or 'gap', got {f['seek']!r}")
    if f["seek"] == "gap":
        parts.append("gap")
    if _nonneg(f, "oa_hold"):
        parts.append({"hold": {"cycles": f["oa_hold"]}})
    if _nonneg(f, "behind_yield_cycles") and f["behind_yield"] < NO_BEHIND_YIELD:
        parts.append({"yield": {"behind": f["behind_yield"], "cycles": f["behind_yield_cycles"]}})
    if _nonneg(f, "near_miss"):
        parts.append({"near-miss": {"distance": f["near_miss"]}})
    if f["output"] == "switch":
        parts.append({"switch": {"distance": f["switch_distance"], "span": f["switch_span"]}})
    else:
        form = {"form": f["output"], "bias": f["bias"], "contrast": f["contrast"]}
        parts.append({"weighted": {**form, "tie": f["tie_break"]}})
    if _nonneg(f, "turn_guard_cycles"):
        parts.append({"guard": {"cycles": f["turn_guard_cycles"], "gap": f["turn_guard_gap"]}})
    if f["contact_reflex"]:
        parts.append("contact")
    if _nonneg(f, "oa_reflex"):
        parts.append({"reflex": {"distance": f["oa_reflex"]}})
    if f["contact_learning"]:
        parts.append("contact-learning")
    if _nonneg(f, "monotony_steps"):
        mono = {"steps": f["monotony_steps"], "extinction": f["monotony_extinction"]}
        parts.append({"monotony": mono})
    if f["od_mirror"]:
        parts.append("mirror")
    if f["limiter"]:
        parts.append("limiter")
    slots: dict[str, dict[str, Any]] = {}
    for key, (part, param) in _SLOTS.items():
        slots.setdefault(part, {})[param] = f[key]
    parts.extend({name: kw} for name, kw in slots.items())
    return {"parts": parts, **{k: f[k] for k in OWN_PARAMS}}


def to_flat(params: Mapping[str, Any]) -> dict[str, Any]:
    """The flat parameters (format 12's names) of a module's ``params()``: the inverse of
    :func:`from_flat`. ValueError for parts the flat parameters cannot describe (no
    ``contact-turn``, or a part's option the flat parameters never had)."""
    names = set(str(params["parts"]).split(","))
    s = params
    if "contact-turn" not in names:
        raise ValueError("every flat CM turned in contact: a module without 'contact-turn'")
    if "limiter" in names and any(s[k] != v for k, v in _LIMITER.items()):
        raise ValueError("the flat 'limiter' had the SpeedLimiter's defaults only")
    if "gap" in names and any(s[k] != v for k, v in _GAP.items()):
        raise ValueError("the flat seek='gap' had GapSeeking's defaults only")
    f = dict(FLAT_DEFAULTS)
    f.update({k: s[k] for k in OWN_PARAMS})
    for key, (part, param) in _SLOTS.items():
        f[key] = s[f"{part}.{param}"]
    f["oa_arc_sides"] = "arc" in names
    f["oa_arc_short"] = s.get("arc.short", ARC_SHORT_DEG)
    f["oa_reversal"] = "reversal" in names
    f["oa_memory"] = s.get("memory.cycles", 0)
    f["seek"] = "gap" if "gap" in names else "target"
    f["oa_hold"] = s.get("hold.cycles", 0)
    f["behind_yield"] = s.get("yield.behind", NO_BEHIND_YIELD)
    f["behind_yield_cycles"] = s.get("yield.cycles", 0)
    f["near_miss"] = s.get("near-miss.distance", 0.0)
    if "switch" in names:
        f["output"] = "switch"
        f["switch_distance"], f["switch_span"] = s["switch.distance"], s["switch.span"]
    else:
        f["output"] = s["weighted.form"]
        f["bias"], f["contrast"], f["tie_break"] = (
            s["weighted.bias"],
            s["weighted.contrast"],
            s["weighted.tie"],
        )
    f["turn_guard_cycles"] = s.get("guard.cycles", 0)
    f["turn_guard_gap"] = s.get("guard.gap", 5.0)
    f["contact_reflex"] = "contact" in names
    f["oa_reflex"] = s.get("reflex.distance", 0.0)
    f["contact_learning"] = "contact-learning" in names
    f["monotony_steps"] = s.get("monotony.steps", 0)
    f["monotony_extinction"] = s.get("monotony.extinction", "firing")
    f["od_mirror"] = "mirror" in names
    f["limiter"] = "limiter" in names
    return f


#: GapSeeking's defaults: the only gap seeking the flat parameters could describe.
_GAP = {"gap.lookahead": DEFAULT_LOOKAHEAD, "gap.margin": DEFAULT_MARGIN, "gap.step": DEFAULT_STEP}
#: The speed limiter's defaults: the only limiter the flat parameters could describe.
_LIMITER = {
    "limiter.slow_distance": DEFAULT_SLOW_DISTANCE,
    "limiter.stop_distance": DEFAULT_STOP_DISTANCE,
    "limiter.slow_speed": DEFAULT_SLOW_SPEED,
}
