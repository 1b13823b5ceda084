"""What the routers share: path parameters and the app's state by name."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import Path as PathParam
from fastapi import Request

from hsoc.client.mcap_export import shipped_world
from hsoc.web.errors import ApiError
from hsoc.web.models import ID_PATTERN
from hsoc.web.robots import Directory
from hsoc.web.settings import Settings

RobotId = Annotated[str, PathParam(pattern=ID_PATTERN, description="robot id")]
RunId = Annotated[str, PathParam(pattern=ID_PATTERN, description="run id")]


def get_dir(request: Request) -> Directory:
    d: Directory = request.app.state.directory
    return d


def settings_of(request: Any) -> Settings:
    """The app's settings (``request`` or a WebSocket)."""
    s: Settings = request.app.state.settings
    return s


def robot_or_404(request: Request, rid: str) -> Any:
    st = get_dir(request).get(rid)
    if st is None:
        raise ApiError(404, f"robot {rid!r} is not on the network")
    return st


def shipped_world_dict(name: str) -> dict[str, Any] | None:
    """A shipped world's geometry as the page draws it, or None (not a shipped world)."""
    w = shipped_world(name)
    if w is not None:
        w["target_index"] = 0
    return w
