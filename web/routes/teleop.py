"""Teleoperation by operators: take and release control, drive, stop, E-stop (``web.teleop``)."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Depends, Request

from hsoc.web.auth import Operator, operator
from hsoc.web.models import DriveBody
from hsoc.web.routes.common import RobotId
from hsoc.web.runs import Runs
from hsoc.web.teleop import Teleop

router = APIRouter()


def _teleop(request: Request) -> Teleop:
    t: Teleop = request.app.state.teleop
    return t


@router.post("/api/robots/{rid}/control/take", tags=["teleop"])
async def take(
    request: Request, rid: RobotId, op: Annotated[Operator, Depends(operator)]
) -> dict[str, Any]:
    return await _teleop(request).take(rid, op.name)


@router.post("/api/robots/{rid}/control/release", tags=["teleop"])
async def release(
    request: Request, rid: RobotId, op: Annotated[Operator, Depends(operator)]
) -> dict[str, Any]:
    return await _teleop(request).release(rid, op.name)


@router.post("/api/robots/{rid}/drive", tags=["teleop"])
async def drive(
    request: Request,
    rid: RobotId,
    body: DriveBody,
    op: Annotated[Operator, Depends(operator)],
) -> dict[str, Any]:
    return await _teleop(request).drive(rid, op.name, body.v, body.dhead, body.rvel)


@router.post("/api/robots/{rid}/stop", tags=["teleop"])
async def stop(
    request: Request, rid: RobotId, op: Annotated[Operator, Depends(operator)]
) -> dict[str, Any]:
    return await _teleop(request).stop(rid, op.name)


@router.post("/api/robots/{rid}/estop", tags=["teleop"])
async def estop(
    request: Request, rid: RobotId, op: Annotated[Operator, Depends(operator)]
) -> dict[str, Any]:
    runs_: Runs = request.app.state.runs
    stopper = runs_.stop_robot if runs_.daemons else None
    return await _teleop(request).estop(rid, op.name, stop_runs=stopper)


@router.get("/api/teleop", tags=["teleop"])
async def teleop_status(
    request: Request, op: Annotated[Operator, Depends(operator)]
) -> list[dict[str, Any]]:
    return _teleop(request).status(op.name)
