"""The dashboard is only a window: killing it (SIGKILL) mid-run loses nothing, and a new one shows
the truth. Every part is its own process: simulator, runs daemon, two dashboards in turn."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import httpx2
import pytest
from web_helpers import start_web, wait_for
from zenoh_helpers import endpoint, free_port, kill9, start, stop

pytestmark = pytest.mark.timeout(150)

TOKEN = "fault-test-token-0123456789"
AUTH = {"Authorization": f"Bearer {TOKEN}"}


def _web(zport: int) -> tuple[Any, str]:
    return start_web(zport, "--token", TOKEN)


def _run_step(h: httpx2.Client, run_id: str) -> int:
    """The step of ``run_id`` as the dashboard sees it live (the daemon's telemetry), or -1."""
    run = h.get("/api/robots/r1").json().get("run") or {}
    return int(run.get("step", -1)) if run.get("run_id") == run_id else -1


def test_killing_the_dashboard_mid_run_loses_nothing(tmp_path: Path) -> None:
    zport = free_port()
    server = start(
        "server", "sim", "--robot", "r1", "--listen", endpoint(zport), "--speedup", "5",
        log_level="warning",
    )  # fmt: skip
    daemon = start(
        "daemon", "--name", "d1", "--robots", "r1", "--data-dir", str(tmp_path),
        "--connect", endpoint(zport), log_level="warning",
    )  # fmt: skip
    web, base = _web(zport)
    web2 = None
    try:
        with httpx2.Client(base_url=base, timeout=10) as h:
            wait_for(lambda: h.get("/api/daemons").status_code == 200 and h.get(
                "/api/daemons").json(), 30, "the daemon to be listed")  # fmt: skip
            body = {"robot": "r1", "controller": "oa", "seed": 2, "steps": 100000,
                    "until_done": False, "learning": False}  # fmt: skip
            r = h.post("/api/runs", json=body, headers=AUTH)
            assert r.status_code == 200, r.text
            run_id = r.json()["run_id"]
            before = wait_for(lambda: max(0, _run_step(h, run_id)), 30, "the run's telemetry")
        kill9(web)
        web = None
        time.sleep(2.0)  # the run goes on with no dashboard at all
        web2, base2 = _web(zport)
        with httpx2.Client(base_url=base2, timeout=10) as h:
            wait_for(lambda: _run_step(h, run_id) > before + 20, 30, "the run, still going")
            listed = wait_for(lambda: h.get("/api/runs").json().get("runs"), 20, "history")
            mine = [s for s in listed if s["run_id"] == run_id]
            assert mine and mine[0]["status"] == "running"
            s = h.post(f"/api/runs/{run_id}/stop", headers=AUTH)
            assert s.status_code == 200 and s.json()["status"] == "stopped", s.text
            rec = h.get(f"/api/runs/{run_id}").json()
            assert rec["status"] == "stopped" and rec["steps"] > before + 20
    finally:
        for p in (web, web2, daemon, server):
            if p is not None:
                stop(p)
