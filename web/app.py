"""The dashboard application: ``create_app(settings)`` builds the FastAPI app.

::

    app = create_app(Settings.from_env())
    uvicorn.run(app, host="127.0.0.1", port=8080)

The app is another zenoh node (client role, like ``hsoc client``): its lifespan opens the session
(or uses ``settings.session``) and closes it in its ``finally``. The page (``web/static``) is
served by the app itself: no CDN, no build step. Every request is validated (a clear 4xx on bad
input); viewers may read everything, operators (``web.auth``) act.
"""

from __future__ import annotations

import contextlib
import logging
import time
from collections.abc import AsyncIterator, Callable
from pathlib import Path
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from fastapi.staticfiles import StaticFiles

from hsoc.protocol.zconf import open_session
from hsoc.web.auth import Auth
from hsoc.web.errors import ApiError
from hsoc.web.guard import Guard
from hsoc.web.robots import Directory
from hsoc.web.routes import ROUTERS
from hsoc.web.runs import Runs, RunsError
from hsoc.web.settings import Settings
from hsoc.web.stream import Streamer
from hsoc.web.teleop import Teleop

log = logging.getLogger(__name__)

STATIC = Path(__file__).resolve().parent / "static"


def _lifespan(
    settings: Settings,
) -> Callable[[FastAPI], contextlib.AbstractAsyncContextManager[None]]:
    """Open the zenoh session (or use ``settings.session``) and the parts on it; close them all
    in ``finally``."""

    @contextlib.asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        own = settings.session is None
        session: Any = open_session(settings.zenoh) if own else settings.session
        directory = teleop = runs = None
        try:
            directory = Directory(
                session,
                query_timeout=settings.query_timeout_s,
                trail_len=settings.trail_len,
                plot_len=settings.plot_len,
            )
            directory.start()
            runs = Runs(session, timeout=settings.query_timeout_s)
            runs.start()
            teleop = Teleop(
                session,
                directory,
                idle_s=settings.teleop_idle_s,
                prefix=settings.zenoh.username() or "web",
            )
            teleop.start()
            app.state.directory = directory
            app.state.runs = runs
            app.state.teleop = teleop
            app.state.streamer = Streamer(directory, max_hz=settings.stream_hz)
            app.state.started = time.time()
            yield
        finally:
            interrupted: BaseException | None = None
            if teleop is not None:
                try:
                    await teleop.aclose()
                except BaseException as e:  # cancelled on the way out: release without the wait
                    teleop.close()
                    interrupted = e
            if runs is not None:
                runs.close()
            if directory is not None:
                directory.close()
            if own:
                session.close()
            log.info("dashboard stopped (zenoh session %s)", "closed" if own else "left open")
            if interrupted is not None:
                raise interrupted

    return lifespan


async def _invalid(request: Request, exc: Exception) -> JSONResponse:
    """422 with where and what, without echoing the input (it may not even be text)."""
    assert isinstance(exc, RequestValidationError)
    errors = [
        {
            "loc": [str(x) for x in e.get("loc", ())],
            "msg": str(e.get("msg", "invalid")),
            "type": str(e.get("type", "")),
        }
        for e in exc.errors()
    ]
    return JSONResponse({"detail": errors}, status_code=422)


async def _api_error(request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, ApiError)
    return JSONResponse({"detail": exc.message}, status_code=exc.status)


async def _runs_error(request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, RunsError)
    return JSONResponse({"detail": exc.message, **exc.detail()}, status_code=exc.status)


def create_app(settings: Settings | None = None) -> FastAPI:
    """The dashboard on ``settings`` (default: from the environment): the page, the routers of
    ``web.routes``, the front door (``web.guard``) and the error replies."""
    settings = settings or Settings.from_env()
    app = FastAPI(
        title="hsoc dashboard",
        version="1",
        lifespan=_lifespan(settings),
        docs_url=None,  # FastAPI's /docs and /redoc pages load their scripts from a CDN
        redoc_url=None,
        description="Robots, live views, teleoperation, runs and their history.",
    )
    app.state.auth = Auth(
        settings.tokens,
        login_token=settings.login_token,
        session_ttl_s=settings.session_ttl_s,
        allowed_origins=settings.allowed_origins,
    )
    app.state.settings = settings
    app.add_middleware(Guard, allowed_hosts=settings.allowed_hosts)
    app.add_exception_handler(RequestValidationError, _invalid)
    app.add_exception_handler(ApiError, _api_error)
    app.add_exception_handler(RunsError, _runs_error)
    app.mount("/static", StaticFiles(directory=STATIC), name="static")
    for router in ROUTERS:
        app.include_router(router)
    return app
