"""Navigation controllers: sensor fields, innate OA/TS modules, coordination, baselines.

Pure numpy, no I/O: a controller maps an :class:`Observation` to an :class:`Action` once per SIP
cycle (``controller.base``). ``controller.fields`` encodes what the robot senses as the paper's
sensor fields; ``controller.oa`` and ``controller.ts`` are the innate modules (OA, TS), which
*propose*, and ``controller.proposal`` holds the output neuron (:func:`resolve`), which
*resolves* (``controller.innate`` gathers them, with the fixed blend); ``controller.cm`` is the
learning coordination module (its networks in ``controller.networks``, its persistence in
``controller.state``) that *weighs* them (``controller.cm_paper``: the same with every hsoc
addition off, the paper's method alone); ``controller.baselines`` has priority arbitration and
VFH, ``controller.ramp`` OA and TS by a fixed switch and blend with no learning;
``controller.registry`` builds any of them by name.

The names below load on first use (PEP 562), so a process that only needs
``controller.registry``'s names -- the simulator, the router, the dashboard, every ``hsoc``
command line -- does not import numba (``controller.kernels``: about 60 MiB and 0.3 s).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from .base import DEFAULT_SPEED, MAX_TURN, Action, Controller, Observation, observation_from
    from .baselines import VFH, PriorityArbitration
    from .cm import CoordinationModule
    from .cm_paper import PaperCM
    from .dwa import DWA
    from .fields import (
        DEFAULT_D_MAX,
        DEFAULT_REACH,
        N_SENSORS,
        decode_bearing,
        decode_distance,
        direction_centres,
        distance_centres,
        obstacle_field,
        target_direction_field,
        target_distance_field,
        wrap_angle,
    )
    from .innate import FixedBlend
    from .networks import FuzzyNetwork
    from .oa import ObstacleAvoidance
    from .proposal import Proposal, resolve
    from .ramp import Ramp
    from .state import StateError, load_controller
    from .ts import TargetSeeking
    from .vfhplus import VFHPlus

#: Each public name and the submodule it comes from.
_LAZY: dict[str, str] = {
    "MAX_TURN": "base",
    "Action": "base",
    "Controller": "base",
    "Observation": "base",
    "observation_from": "base",
    "DEFAULT_SPEED": "base",
    "VFH": "baselines",
    "PriorityArbitration": "baselines",
    "CoordinationModule": "cm",
    "DWA": "dwa",
    "PaperCM": "cm_paper",
    "DEFAULT_D_MAX": "fields",
    "DEFAULT_REACH": "fields",
    "N_SENSORS": "fields",
    "decode_bearing": "fields",
    "decode_distance": "fields",
    "direction_centres": "fields",
    "distance_centres": "fields",
    "obstacle_field": "fields",
    "target_direction_field": "fields",
    "target_distance_field": "fields",
    "wrap_angle": "fields",
    "FixedBlend": "innate",
    "FuzzyNetwork": "networks",
    "ObstacleAvoidance": "oa",
    "Proposal": "proposal",
    "resolve": "proposal",
    "Ramp": "ramp",
    "StateError": "state",
    "load_controller": "state",
    "TargetSeeking": "ts",
    "VFHPlus": "vfhplus",
}


def __getattr__(name: str) -> Any:
    try:
        module = _LAZY[name]
    except KeyError:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}") from None
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))


__all__ = [
    "DEFAULT_D_MAX",
    "DEFAULT_REACH",
    "DEFAULT_SPEED",
    "DWA",
    "MAX_TURN",
    "N_SENSORS",
    "VFH",
    "Action",
    "Controller",
    "CoordinationModule",
    "FixedBlend",
    "FuzzyNetwork",
    "Observation",
    "ObstacleAvoidance",
    "PaperCM",
    "PriorityArbitration",
    "Proposal",
    "Ramp",
    "StateError",
    "TargetSeeking",
    "VFHPlus",
    "decode_bearing",
    "decode_distance",
    "direction_centres",
    "distance_centres",
    "load_controller",
    "observation_from",
    "obstacle_field",
    "resolve",
    "target_direction_field",
    "target_distance_field",
    "wrap_angle",
]
