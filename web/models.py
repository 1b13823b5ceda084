"""Request bodies and query parameters, validated by pydantic: bad input is a clear 422."""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal

from pydantic import AfterValidator, BaseModel, ConfigDict, Field

from hsoc.controller import registry
from hsoc.protocol.names import unknown
from hsoc.protocol.run_fields import options_problem
from hsoc.protocol.runs import MAX_LIMIT, MAX_OPTIONS, MAX_STEPS

#: One zenoh key chunk (robot ids, run ids, world and daemon names): protocol.keys.check_id.
ID_PATTERN = r"^[A-Za-z0-9_.\-]{1,64}$"
Ident = Annotated[str, Field(pattern=ID_PATTERN, description="letters, digits, _ - . (1-64)")]


def _wire_options(options: dict[str, Any]) -> dict[str, Any]:
    why = options_problem(options)
    if why is not None:
        raise ValueError(f"options{why}")
    return options


def _known_controller(name: str) -> str:
    known = registry.names()
    if name not in known:
        raise ValueError(f"not a controller: {unknown('controller', name, known)}")
    return name


#: controller.registry's names (hsoc's and other packages', as the registry finds them).
Controller = Annotated[
    str,
    AfterValidator(_known_controller),
    Field(json_schema_extra={"enum": registry.names()}),
]
#: protocol.runs.PLANNERS (a test keeps the two equal).
Planner = Literal["none", "gradient"]
Model = Literal["ideal", "realistic"]
Ranger = Literal["laser", "sonar", "ideal"]
Status = Literal["running", "finished", "stopped", "interrupted", "failed"]
Source = Literal["cli", "daemon"]

#: Teleop limits: generous bounds (the robot clamps to its own maximum speeds).
MAX_TELEOP_V = 2.0
MAX_TELEOP_RVEL = 5.0


class _Body(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


class LoginBody(_Body):
    token: Annotated[str, Field(min_length=1, max_length=512)]


class DriveBody(_Body):
    """Speed (m/s) and a heading change (rad, DHEAD) or a turn rate (rad/s, RVEL)."""

    v: Annotated[float, Field(ge=-MAX_TELEOP_V, le=MAX_TELEOP_V)] = 0.0
    dhead: Annotated[float, Field(ge=-math.pi, le=math.pi)] | None = None
    rvel: Annotated[float, Field(ge=-MAX_TELEOP_RVEL, le=MAX_TELEOP_RVEL)] | None = None


class RunBody(_Body):
    """A run to start (docs/RUNS.md ``run_request``); ``daemon`` picks one of several."""

    robot: Ident
    controller: Controller = "cm"
    planner: Planner = "none"
    world: Ident | None = None
    model: Model | None = None
    ranger: Ranger | None = None
    seed: Annotated[int, Field(ge=0, le=2**31 - 1)] | None = 0
    steps: Annotated[int, Field(ge=0, le=MAX_STEPS)] = 5000
    learning: bool = True
    initial_state: Ident | None = None
    until_done: bool = True
    daemon: Ident | None = None
    #: the controller's settings (``GET /api/controllers/{name}`` lists them with defaults)
    options: Annotated[
        dict[str, Any], Field(max_length=MAX_OPTIONS), AfterValidator(_wire_options)
    ] = {}


class StopBody(_Body):
    """Stop a run by id, or whatever runs on a robot."""

    robot: Ident | None = None


class RunFilters(BaseModel):
    robot: Ident | None = None
    controller: Controller | None = None
    world: Ident | None = None
    status: Status | None = None
    source: Source | None = None
    limit: Annotated[int, Field(ge=1, le=MAX_LIMIT)] = 50
    offset: Annotated[int, Field(ge=0, le=10**9)] = 0
