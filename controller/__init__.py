"""Navigation controllers: sensor fields, innate OA/TS modules, coordination, baselines.

Pure numpy, no I/O: a controller maps an :class:`Observation` to an :class:`Action` once per SIP
cycle (``controller.base``). ``controller.fields`` encodes what the robot senses as the paper's
sensor fields; ``controller.innate`` holds the innate modules (OA, TS), which *propose*, and the
output neuron (:func:`resolve`), which *resolves*; ``controller.cm`` is the learning coordination
module (its networks in ``controller.networks``, its persistence in ``controller.state``) that
*weighs* them; ``controller.baselines`` has priority arbitration and VFH; ``controller.registry``
builds any of them by name.
"""

from .base import MAX_TURN, Action, Controller, Observation, observation_from
from .baselines import VFH, PriorityArbitration
from .cm import CoordinationModule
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
from .innate import (
    DEFAULT_SPEED,
    FixedBlend,
    ObstacleAvoidance,
    Proposal,
    TargetSeeking,
    resolve,
)
from .networks import FuzzyNetwork
from .state import StateError, load_controller

__all__ = [
    "DEFAULT_D_MAX",
    "DEFAULT_REACH",
    "DEFAULT_SPEED",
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
    "PriorityArbitration",
    "Proposal",
    "StateError",
    "TargetSeeking",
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
