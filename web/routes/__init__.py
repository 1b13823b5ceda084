"""The dashboard's HTTP and WebSocket API, one ``APIRouter`` per area (``web/app.py`` includes
them in this order)."""

from __future__ import annotations

from hsoc.web.routes import auth, robots, runs, stream, teleop

ROUTERS = (auth.router, robots.router, teleop.router, runs.router, stream.router)
