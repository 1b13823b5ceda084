"""The robots on the network: ``/api/health``, ``/api/robots``, a robot, its world and its stats."""

from __future__ import annotations

import time
from typing import Any

import msgpack
from fastapi import APIRouter, Request

from hsoc.protocol import ProtocolError, WorldDescription, decode, keys
from hsoc.web.errors import ApiError
from hsoc.web.robot_state import world_dict
from hsoc.web.routes.common import RobotId, get_dir, robot_or_404
from hsoc.web.values import json_safe

#: The largest stats reply read from a robot (a real one sends about 1 kB).
MAX_STATS_BYTES = 64 * 1024

router = APIRouter()


@router.get("/api/health", tags=["robots"])
async def health(request: Request) -> dict[str, Any]:
    d = get_dir(request)
    st = request.app.state
    return {
        "ok": True,
        "uptime_s": round(time.time() - st.started, 1),
        "robots": len(d.robots),
        "daemons": sorted(st.runs.daemons),
        "viewers": st.streamer.summary(),
        "dropped_samples": d.dropped,
        "bad_packets": d.bad_packets,
        "refused_logins": st.auth.refused,
        "connections": conns.as_dict() if (conns := getattr(st, "connections", None)) else None,
    }


@router.get("/api/robots", tags=["robots"])
async def robots(request: Request) -> list[dict[str, Any]]:
    return get_dir(request).list()


@router.get("/api/robots/{rid}", tags=["robots"])
async def robot(request: Request, rid: RobotId) -> dict[str, Any]:
    st = robot_or_404(request, rid)
    out: dict[str, Any] = st.summary()
    out["world"] = world_dict(st.world) if st.world else None
    return out


@router.get("/api/robots/{rid}/world", tags=["robots"])
async def robot_world(request: Request, rid: RobotId) -> dict[str, Any]:
    robot_or_404(request, rid)
    try:
        data = await get_dir(request).query(keys.world(rid))
    except LookupError:
        raise ApiError(404, f"robot {rid!r} is not answering") from None
    except ValueError as e:
        raise ApiError(404, f"robot {rid!r}: {e}") from None
    try:
        return world_dict(decode(data, WorldDescription))
    except ProtocolError as e:
        raise ApiError(424, f"robot {rid!r} sent a bad world: {e}") from None


@router.get("/api/robots/{rid}/stats", tags=["robots"])
async def robot_stats(request: Request, rid: RobotId) -> dict[str, Any]:
    robot_or_404(request, rid)
    try:
        data = await get_dir(request).query(keys.stats(rid))
    except (LookupError, ValueError):
        raise ApiError(404, f"robot {rid!r} is not answering") from None
    try:
        obj = msgpack.unpackb(data) if len(data) <= MAX_STATS_BYTES else None
    except Exception:
        obj = None
    if not isinstance(obj, dict):
        raise ApiError(424, f"robot {rid!r} sent bad stats")
    safe: dict[str, Any] = json_safe(obj)
    return safe
