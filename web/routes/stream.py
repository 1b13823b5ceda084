"""The live view: ``/ws/robots/{rid}``, a WebSocket of a robot's state (``web.stream``)."""

from __future__ import annotations

import logging

from fastapi import APIRouter, WebSocket

from hsoc.protocol import keys
from hsoc.web.auth import Auth
from hsoc.web.routes.common import settings_of
from hsoc.web.stream import Streamer

log = logging.getLogger(__name__)

router = APIRouter()


@router.websocket("/ws/robots/{rid}")
async def ws_robot(ws: WebSocket, rid: str, hz: float = 10.0, ack: bool = False) -> None:
    a: Auth = ws.app.state.auth
    if not a.origin_ok(ws):
        log.warning("websocket from origin %r refused", ws.headers.get("origin"))
        await ws.close(code=1008)
        return
    try:
        keys.check_id(rid)
    except ValueError:
        await ws.close(code=1008)
        return
    streamer: Streamer = ws.app.state.streamer
    await ws.accept()
    max_viewers = settings_of(ws).max_viewers
    if len(streamer.viewers) >= max_viewers:
        streamer.refused_viewers += 1
        await ws.close(code=1013, reason=f"too many viewers ({max_viewers})")
        return
    await streamer.serve(ws, rid, hz, ack=ack)
