"""Runs through the runs daemons (``web.runs``): what a run may use, start, stop, the history,
a record as JSON or MCAP, a learned state."""

from __future__ import annotations

import asyncio
import functools
from typing import Annotated, Any

from fastapi import APIRouter, Depends, Query, Request
from fastapi import Path as PathParam
from fastapi.responses import JSONResponse, Response

from hsoc.client.mcap_export import record_to_mcap
from hsoc.controller import registry
from hsoc.protocol.runs import RunQuery, RunRequest
from hsoc.server.sim.world import world_names
from hsoc.web.auth import Operator, operator
from hsoc.web.errors import ApiError
from hsoc.web.models import ID_PATTERN, RunBody, RunFilters, StopBody
from hsoc.web.routes.common import RunId, shipped_world_dict
from hsoc.web.runs import Runs

router = APIRouter()


def _runs(request: Request) -> Runs:
    r: Runs = request.app.state.runs
    return r


@router.get("/api/options", tags=["runs"])
async def options() -> dict[str, Any]:
    """What a run may be asked to use."""
    return {
        "worlds": world_names(),
        "controllers": registry.names(),
        "planners": ["none", *registry.PLANNERS],
        "models": ["ideal", "realistic"],
        "rangers": ["laser", "sonar", "ideal"],
    }


@router.get("/api/controllers/{name}", tags=["runs"])
def controller(name: Annotated[str, PathParam(pattern=r"^[A-Za-z0-9_.+\-]{1,64}$")]) -> Any:
    """What a controller says of itself: its summary, whether it learns, its options with
    their defaults (a run's ``options``), what it plots (``controller.registry.describe``)."""
    try:
        return _described(name)
    except ValueError as e:
        raise ApiError(404, str(e)) from None
    except Exception as e:  # another package's controller that cannot be built alone
        raise ApiError(422, f"controller {name!r} cannot describe itself: {e!r}"[:500]) from None


@functools.lru_cache(maxsize=64)
def _described(name: str) -> dict[str, Any]:
    return registry.describe(name).as_dict()


@router.get("/api/worlds/{name}", tags=["runs"])
async def shipped_world(name: Annotated[str, PathParam(pattern=ID_PATTERN)]) -> dict[str, Any]:
    """A shipped world's geometry (the history draws a run's trajectory in it)."""
    w = shipped_world_dict(name)
    if w is None:
        known = ", ".join(world_names())
        raise ApiError(404, f"no shipped world {name!r} (shipped: {known})")
    return w


@router.get("/api/daemons", tags=["runs"])
async def daemons(request: Request) -> list[dict[str, Any]]:
    return await _runs(request).status()


@router.post("/api/runs", tags=["runs"])
async def start_run(
    request: Request, body: RunBody, op: Annotated[Operator, Depends(operator)]
) -> dict[str, Any]:
    req = RunRequest(
        robot=body.robot,
        controller=body.controller,
        planner=body.planner,
        world=body.world,
        model=body.model,
        ranger=body.ranger,
        seed=body.seed,
        steps=body.steps,
        learning=body.learning,
        initial_state=body.initial_state,
        operator=f"web:{op.name}",
        until_done=body.until_done,
        options=body.options,
    )
    return await _runs(request).start_run(req, daemon=body.daemon)


@router.post("/api/runs/{run_id}/stop", tags=["runs"])
async def stop_run(
    request: Request, run_id: RunId, op: Annotated[Operator, Depends(operator)]
) -> dict[str, Any]:
    return await _runs(request).stop_run(run_id=run_id)


@router.post("/api/runs/stop", tags=["runs"])
async def stop_robot_run(
    request: Request, body: StopBody, op: Annotated[Operator, Depends(operator)]
) -> dict[str, Any]:
    if body.robot is None:
        raise ApiError(400, "give the robot whose run to stop")
    return await _runs(request).stop_run(robot=body.robot)


@router.get("/api/runs", tags=["runs"])
async def list_runs(request: Request, filters: Annotated[RunFilters, Query()]) -> dict[str, Any]:
    q = RunQuery(
        robot=filters.robot,
        controller=filters.controller,
        world=filters.world,
        status=filters.status,
        source=filters.source,
        limit=filters.limit,
        offset=filters.offset,
    )
    return await _runs(request).list(q)


@router.get("/api/runs/{run_id}", tags=["runs"])
async def run_detail(request: Request, run_id: RunId) -> dict[str, Any]:
    return await _runs(request).record(run_id)


@router.get("/api/runs/{run_id}/record.json", tags=["runs"])
async def run_download(request: Request, run_id: RunId) -> JSONResponse:
    rec = await _runs(request).record(run_id)
    return JSONResponse(
        rec,
        headers={"Content-Disposition": f'attachment; filename="hsoc-run-{run_id}.json"'},
    )


@router.get("/api/runs/{run_id}/record.mcap", tags=["runs"])
async def run_mcap(request: Request, run_id: RunId) -> Response:
    """The record as MCAP (Foxglove / Lichtblick): poses, world, events, learning curve."""
    rec = await _runs(request).record(run_id)
    world = shipped_world_dict(rec["world"]) if isinstance(rec.get("world"), str) else None
    data = await asyncio.to_thread(record_to_mcap, rec, world)
    return Response(
        data,
        media_type="application/octet-stream",
        headers={"Content-Disposition": f'attachment; filename="hsoc-run-{run_id}.mcap"'},
    )


@router.get("/api/runs/{run_id}/state", tags=["runs"])
async def run_state(request: Request, run_id: RunId) -> Response:
    data = await _runs(request).state(run_id)
    return Response(
        data,
        media_type="application/octet-stream",
        headers={"Content-Disposition": f'attachment; filename="hsoc-{run_id}.state"'},
    )
