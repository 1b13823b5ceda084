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

import asyncio
import contextlib
import logging
import time
from collections.abc import AsyncIterator
from pathlib import Path
from typing import Annotated, Any

import msgpack
from fastapi import Depends, FastAPI, Query, Request, WebSocket
from fastapi import Path as PathParam
from fastapi.exceptions import RequestValidationError
from fastapi.responses import FileResponse, JSONResponse, RedirectResponse, Response
from fastapi.staticfiles import StaticFiles

from hsoc.client.mcap_export import record_to_mcap, shipped_world
from hsoc.controller import registry
from hsoc.protocol import ProtocolError, WorldDescription, decode, keys
from hsoc.protocol.runs import RunQuery, RunRequest
from hsoc.protocol.zconf import open_session
from hsoc.server.sim.world import world_names
from hsoc.web import auth as auth_mod
from hsoc.web.auth import COOKIE, Auth, Operator, operator, viewer
from hsoc.web.errors import ApiError
from hsoc.web.guard import Guard
from hsoc.web.models import ID_PATTERN, DriveBody, LoginBody, RunBody, RunFilters, StopBody
from hsoc.web.robots import Directory, world_dict
from hsoc.web.runs import Runs, RunsError
from hsoc.web.settings import Settings
from hsoc.web.stream import Streamer
from hsoc.web.teleop import Teleop
from hsoc.web.values import json_safe

log = logging.getLogger(__name__)

#: The largest stats reply read from a robot (a real one sends about 1 kB).
MAX_STATS_BYTES = 64 * 1024

STATIC = Path(__file__).resolve().parent / "static"

RobotId = Annotated[str, PathParam(pattern=ID_PATTERN, description="robot id")]
RunId = Annotated[str, PathParam(pattern=ID_PATTERN, description="run id")]


def _get_dir(request: Request) -> Directory:
    d: Directory = request.app.state.directory
    return d


def _robot_or_404(request: Request, rid: str) -> Any:
    st = _get_dir(request).get(rid)
    if st is None:
        raise ApiError(404, f"robot {rid!r} is not on the network")
    return st


def _shipped_world(name: str) -> dict[str, Any] | None:
    """A shipped world's geometry as the page draws it, or None (not a shipped world)."""
    w = shipped_world(name)
    if w is not None:
        w["target_index"] = 0
    return w


def create_app(settings: Settings | None = None) -> FastAPI:
    settings = settings or Settings.from_env()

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

    app = FastAPI(
        title="hsoc dashboard",
        version="1",
        lifespan=lifespan,
        docs_url=None,  # FastAPI's /docs and /redoc pages load their scripts from a CDN
        redoc_url=None,
        description="Robots, live views, teleoperation, runs and their history (issue 5).",
    )
    app.state.auth = Auth(
        settings.tokens,
        login_token=settings.login_token,
        session_ttl_s=settings.session_ttl_s,
        allowed_origins=settings.allowed_origins,
    )
    app.state.settings = settings
    app.add_middleware(Guard, allowed_hosts=settings.allowed_hosts)

    @app.exception_handler(RequestValidationError)
    async def _invalid(request: Request, exc: RequestValidationError) -> JSONResponse:
        """422 with where and what, without echoing the input (it may not even be text)."""
        errors = [
            {
                "loc": [str(x) for x in e.get("loc", ())],
                "msg": str(e.get("msg", "invalid")),
                "type": str(e.get("type", "")),
            }
            for e in exc.errors()
        ]
        return JSONResponse({"detail": errors}, status_code=422)

    @app.exception_handler(ApiError)
    async def _api_error(request: Request, exc: ApiError) -> JSONResponse:
        return JSONResponse({"detail": exc.message}, status_code=exc.status)

    @app.exception_handler(RunsError)
    async def _runs_error(request: Request, exc: RunsError) -> JSONResponse:
        return JSONResponse({"detail": exc.message, **exc.detail()}, status_code=exc.status)

    app.mount("/static", StaticFiles(directory=STATIC), name="static")

    # ------------------------------------------------------------ page and login

    @app.get("/", include_in_schema=False)
    async def index() -> FileResponse:
        return FileResponse(STATIC / "index.html", headers={"Cache-Control": "no-cache"})

    @app.get("/login", include_in_schema=False)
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
        _set_cookie(resp, got[0])
        return resp

    def _set_cookie(resp: Response, sid: str) -> None:
        resp.set_cookie(
            COOKIE,
            sid,
            httponly=True,
            samesite="strict",
            max_age=int(settings.session_ttl_s),
            path="/",
        )

    @app.post("/api/login", tags=["auth"])
    async def login(body: LoginBody, request: Request) -> JSONResponse:
        a = auth_mod.auth_of(request)
        if not a.origin_ok(request):
            return JSONResponse({"detail": "origin not allowed"}, status_code=403)
        got = a.login(body.token)
        if got is None:
            return JSONResponse({"detail": "not a valid operator token"}, status_code=401)
        resp = JSONResponse({"operator": got[1]})
        _set_cookie(resp, got[0])
        return resp

    @app.post("/api/logout", tags=["auth"])
    async def logout(request: Request) -> JSONResponse:
        auth_mod.auth_of(request).logout(request.cookies.get(COOKIE))
        resp = JSONResponse({"operator": None})
        resp.delete_cookie(COOKIE, path="/")
        return resp

    @app.get("/api/me", tags=["auth"])
    async def me(
        request: Request, op: Annotated[Operator | None, Depends(viewer)]
    ) -> dict[str, Any]:
        teleop: Teleop | None = getattr(request.app.state, "teleop", None)
        return {
            "operator": op.name if op else None,
            "client": teleop.client_name(op.name) if op and teleop else None,
            "operators_configured": auth_mod.auth_of(request).has_operators,
        }

    # ------------------------------------------------------------ robots

    @app.get("/api/health", tags=["robots"])
    async def health(request: Request) -> dict[str, Any]:
        d = _get_dir(request)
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

    @app.get("/api/robots", tags=["robots"])
    async def robots(request: Request) -> list[dict[str, Any]]:
        return _get_dir(request).list()

    @app.get("/api/robots/{rid}", tags=["robots"])
    async def robot(request: Request, rid: RobotId) -> dict[str, Any]:
        st = _robot_or_404(request, rid)
        out: dict[str, Any] = st.summary()
        out["world"] = world_dict(st.world) if st.world else None
        return out

    @app.get("/api/robots/{rid}/world", tags=["robots"])
    async def robot_world(request: Request, rid: RobotId) -> dict[str, Any]:
        _robot_or_404(request, rid)
        try:
            data = await _get_dir(request).query(keys.world(rid))
        except LookupError:
            raise ApiError(404, f"robot {rid!r} is not answering") from None
        except ValueError as e:
            raise ApiError(404, f"robot {rid!r}: {e}") from None
        try:
            return world_dict(decode(data, WorldDescription))
        except ProtocolError as e:
            raise ApiError(424, f"robot {rid!r} sent a bad world: {e}") from None

    @app.get("/api/robots/{rid}/stats", tags=["robots"])
    async def robot_stats(request: Request, rid: RobotId) -> dict[str, Any]:
        _robot_or_404(request, rid)
        try:
            data = await _get_dir(request).query(keys.stats(rid))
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

    # ------------------------------------------------------------ teleop (operators)

    def _teleop(request: Request) -> Teleop:
        t: Teleop = request.app.state.teleop
        return t

    @app.post("/api/robots/{rid}/control/take", tags=["teleop"])
    async def take(
        request: Request, rid: RobotId, op: Annotated[Operator, Depends(operator)]
    ) -> dict[str, Any]:
        return await _teleop(request).take(rid, op.name)

    @app.post("/api/robots/{rid}/control/release", tags=["teleop"])
    async def release(
        request: Request, rid: RobotId, op: Annotated[Operator, Depends(operator)]
    ) -> dict[str, Any]:
        return await _teleop(request).release(rid, op.name)

    @app.post("/api/robots/{rid}/drive", tags=["teleop"])
    async def drive(
        request: Request,
        rid: RobotId,
        body: DriveBody,
        op: Annotated[Operator, Depends(operator)],
    ) -> dict[str, Any]:
        return await _teleop(request).drive(rid, op.name, body.v, body.dhead, body.rvel)

    @app.post("/api/robots/{rid}/stop", tags=["teleop"])
    async def stop(
        request: Request, rid: RobotId, op: Annotated[Operator, Depends(operator)]
    ) -> dict[str, Any]:
        return await _teleop(request).stop(rid, op.name)

    @app.post("/api/robots/{rid}/estop", tags=["teleop"])
    async def estop(
        request: Request, rid: RobotId, op: Annotated[Operator, Depends(operator)]
    ) -> dict[str, Any]:
        runs_: Runs = request.app.state.runs
        stopper = runs_.stop_robot if runs_.daemons else None
        return await _teleop(request).estop(rid, op.name, stop_runs=stopper)

    @app.get("/api/teleop", tags=["teleop"])
    async def teleop_status(
        request: Request, op: Annotated[Operator, Depends(operator)]
    ) -> list[dict[str, Any]]:
        return _teleop(request).status(op.name)

    # ------------------------------------------------------------ runs

    def _runs(request: Request) -> Runs:
        r: Runs = request.app.state.runs
        return r

    @app.get("/api/options", tags=["runs"])
    async def options() -> dict[str, Any]:
        """What a run may be asked to use."""
        return {
            "worlds": world_names(),
            "controllers": registry.names(),
            "planners": ["none", *registry.PLANNERS],
            "models": ["ideal", "realistic"],
            "rangers": ["laser", "sonar", "ideal"],
        }

    @app.get("/api/worlds/{name}", tags=["runs"])
    async def shipped_world(name: Annotated[str, PathParam(pattern=ID_PATTERN)]) -> dict[str, Any]:
        """A shipped world's geometry (the history draws a run's trajectory in it)."""
        w = _shipped_world(name)
        if w is None:
            known = ", ".join(world_names())
            raise ApiError(404, f"no shipped world {name!r} (shipped: {known})")
        return w

    @app.get("/api/daemons", tags=["runs"])
    async def daemons(request: Request) -> list[dict[str, Any]]:
        return await _runs(request).status()

    @app.post("/api/runs", tags=["runs"])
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
        )
        return await _runs(request).start_run(req, daemon=body.daemon)

    @app.post("/api/runs/{run_id}/stop", tags=["runs"])
    async def stop_run(
        request: Request, run_id: RunId, op: Annotated[Operator, Depends(operator)]
    ) -> dict[str, Any]:
        return await _runs(request).stop_run(run_id=run_id)

    @app.post("/api/runs/stop", tags=["runs"])
    async def stop_robot_run(
        request: Request, body: StopBody, op: Annotated[Operator, Depends(operator)]
    ) -> dict[str, Any]:
        if body.robot is None:
            raise ApiError(400, "give the robot whose run to stop")
        return await _runs(request).stop_run(robot=body.robot)

    @app.get("/api/runs", tags=["runs"])
    async def list_runs(
        request: Request, filters: Annotated[RunFilters, Query()]
    ) -> dict[str, Any]:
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

    @app.get("/api/runs/{run_id}", tags=["runs"])
    async def run_detail(request: Request, run_id: RunId) -> dict[str, Any]:
        return await _runs(request).record(run_id)

    @app.get("/api/runs/{run_id}/record.json", tags=["runs"])
    async def run_download(request: Request, run_id: RunId) -> JSONResponse:
        rec = await _runs(request).record(run_id)
        return JSONResponse(
            rec,
            headers={"Content-Disposition": f'attachment; filename="hsoc-run-{run_id}.json"'},
        )

    @app.get("/api/runs/{run_id}/record.mcap", tags=["runs"])
    async def run_mcap(request: Request, run_id: RunId) -> Response:
        """The record as MCAP (Foxglove / Lichtblick): poses, world, events, learning curve."""
        rec = await _runs(request).record(run_id)
        world = _shipped_world(rec["world"]) if isinstance(rec.get("world"), str) else None
        data = await asyncio.to_thread(record_to_mcap, rec, world)
        return Response(
            data,
            media_type="application/octet-stream",
            headers={"Content-Disposition": f'attachment; filename="hsoc-run-{run_id}.mcap"'},
        )

    @app.get("/api/runs/{run_id}/state", tags=["runs"])
    async def run_state(request: Request, run_id: RunId) -> Response:
        data = await _runs(request).state(run_id)
        return Response(
            data,
            media_type="application/octet-stream",
            headers={"Content-Disposition": f'attachment; filename="hsoc-{run_id}.state"'},
        )

    # ------------------------------------------------------------ live stream

    @app.websocket("/ws/robots/{rid}")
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
        if len(streamer.viewers) >= settings.max_viewers:
            streamer.refused_viewers += 1
            await ws.close(code=1013, reason=f"too many viewers ({settings.max_viewers})")
            return
        await streamer.serve(ws, rid, hz, ack=ack)

    return app
