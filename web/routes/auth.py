"""The page and the operators' login: ``/``, the one-time ``/login`` link, ``/api/login``,
``/api/logout``, ``/api/me``."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

from fastapi import APIRouter, Depends, Query, Request
from fastapi.responses import FileResponse, JSONResponse, RedirectResponse, Response

from hsoc.web import auth as auth_mod
from hsoc.web.auth import COOKIE, Operator, viewer
from hsoc.web.models import LoginBody
from hsoc.web.routes.common import settings_of
from hsoc.web.teleop import Teleop

STATIC = Path(__file__).resolve().parent.parent / "static"

router = APIRouter()


@router.get("/", include_in_schema=False)
async def index() -> FileResponse:
    return FileResponse(STATIC / "index.html", headers={"Cache-Control": "no-cache"})


@router.get("/login", include_in_schema=False)
async def login_link(
    request: Request, token: Annotated[str, Query(max_length=512)] = ""
) -> Response:
    """The URL ``hsoc up`` prints: exchange its one-time token for a session, go home."""
    got = auth_mod.auth_of(request).login(token)
    if got is None:
        return JSONResponse(
            {"detail": "this login link is not valid (a one-time link works only once)"},
            status_code=401,
        )
    resp = RedirectResponse("/", status_code=303)
    _set_cookie(request, resp, got[0])
    return resp


def _set_cookie(request: Request, resp: Response, sid: str) -> None:
    resp.set_cookie(
        COOKIE,
        sid,
        httponly=True,
        samesite="strict",
        max_age=int(settings_of(request).session_ttl_s),
        path="/",
    )


@router.post("/api/login", tags=["auth"])
async def login(body: LoginBody, request: Request) -> JSONResponse:
    a = auth_mod.auth_of(request)
    if not a.origin_ok(request):
        return JSONResponse({"detail": "origin not allowed"}, status_code=403)
    got = a.login(body.token)
    if got is None:
        return JSONResponse({"detail": "not a valid operator token"}, status_code=401)
    resp = JSONResponse({"operator": got[1]})
    _set_cookie(request, resp, got[0])
    return resp


@router.post("/api/logout", tags=["auth"])
async def logout(request: Request) -> JSONResponse:
    auth_mod.auth_of(request).logout(request.cookies.get(COOKIE))
    resp = JSONResponse({"operator": None})
    resp.delete_cookie(COOKIE, path="/")
    return resp


@router.get("/api/me", tags=["auth"])
async def me(request: Request, op: Annotated[Operator | None, Depends(viewer)]) -> dict[str, Any]:
    teleop: Teleop | None = getattr(request.app.state, "teleop", None)
    return {
        "operator": op.name if op else None,
        "client": teleop.client_name(op.name) if op and teleop else None,
        "operators_configured": auth_mod.auth_of(request).has_operators,
    }
