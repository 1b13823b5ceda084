"""Robots appear and vanish on the dashboard as real ``hsoc server sim`` processes come and go; and
``hsoc web`` itself, as a process: its URL, its one-time login, a clean exit on SIGTERM."""

from __future__ import annotations

import re
import time

import httpx2
import pytest
from fastapi.testclient import TestClient
from web_helpers import wait_for
from zenoh_helpers import endpoint, finish, free_port, kill9, start, start_server, stop

from hsoc.protocol.zconf import ZenohOptions
from hsoc.web.app import create_app
from hsoc.web.settings import Settings

pytestmark = pytest.mark.timeout(120)


def _ids(c: TestClient) -> list[str]:
    return [r["id"] for r in c.get("/api/robots").json()]


def test_robots_appear_with_info_and_vanish_when_their_server_dies() -> None:
    port = free_port()
    settings = Settings(zenoh=ZenohOptions(listen=["tcp/127.0.0.1:0"], connect=[endpoint(port)]))
    with TestClient(create_app(settings), base_url="http://127.0.0.1") as c:
        assert _ids(c) == []
        a = start_server(port, "--world", "table2", "--ranger", "sonar", robot="alpha")
        b = None
        try:
            wait_for(lambda: "alpha" in _ids(c), 20, "alpha to appear")
            info = wait_for(lambda: c.get("/api/robots/alpha").json()["info"], 10, "alpha's info")
            assert info["kind"] == "sim" and info["sensors"][0]["device"] == "sonar"
            assert c.get("/api/robots/alpha").json()["world"]["name"] == "table2"
            # a second robot, in another process, on the same network (it connects to alpha's)
            b = start(
                "server", "sim", "--robot", "beta", "--listen", "tcp/127.0.0.1:0",
                "--connect", endpoint(port),
            )  # fmt: skip
            wait_for(lambda: _ids(c) == ["alpha", "beta"], 20, "beta to appear")
            kill9(b)
            b = None
            t0 = time.monotonic()
            wait_for(lambda: _ids(c) == ["alpha"], 15, "beta to vanish after SIGKILL")
            assert time.monotonic() - t0 < 10
            with c.websocket_connect("ws://127.0.0.1/ws/robots/alpha") as ws:
                assert ws.receive_json()["type"] == "snapshot"
                stop(a)
                # the viewer is told, and the socket stays open for when it comes back
                while (m := ws.receive_json())["type"] != "gone":
                    pass
                assert m["robot"] == "alpha"
                a = start_server(port, "--world", "open", robot="alpha")
                while (m := ws.receive_json())["type"] != "snapshot" or not m["world"]:
                    pass
                assert m["world"]["name"] == "open"
        finally:
            for p in (a, b):
                if p is not None:
                    stop(p)
        wait_for(lambda: _ids(c) == [], 15, "alpha to vanish")


def test_hsoc_web_prints_a_login_url_serves_and_exits_cleanly() -> None:
    zport, hport = free_port(), free_port()
    server = start_server(zport)
    web = start("web", "--port", str(hport), "--connect", endpoint(zport))
    try:
        line = web.stdout.readline() if web.stdout else ""
        m = re.search(r"(http://127\.0\.0\.1:(\d+))/login\?token=(\S+)", line)
        assert m, f"no login URL in {line!r}"
        base = m.group(1)
        assert int(m.group(2)) == hport
        wait_for(
            lambda: any(r["id"] == "r1" for r in httpx2.get(f"{base}/api/robots").json()),
            20,
            "r1 listed by hsoc web",
        )
        with httpx2.Client(base_url=base) as h:
            assert h.get("/api/me").json()["operator"] is None
            r = h.get(f"/login?token={m.group(3)}", follow_redirects=False)
            assert r.status_code == 303
            assert h.get("/api/me").json()["operator"] == "operator"
            assert h.get(f"/login?token={m.group(3)}").status_code == 401
    finally:
        t0 = time.monotonic()
        _, err = stop(web)
        took = time.monotonic() - t0
        stop(server)
    assert web.returncode == 0, err
    assert "dashboard stopped (zenoh session closed)" in err
    assert took < 8, f"hsoc web took {took:.1f} s to exit"


def test_hsoc_web_refuses_a_short_token() -> None:
    web = start("web", "--port", str(free_port()), "--token", "short")
    _, err = finish(web, 30)
    assert web.returncode != 0 and "shorter than" in err


def test_hsoc_up_serves_the_dashboard_and_starts_a_default_run(tmp_path: object) -> None:
    """``hsoc up``: one process with the simulator, the runs daemon and the dashboard; it starts a
    run by itself (the robot moves), the dashboard sees it, SIGTERM stops it as "stopped"."""
    up = start(
        "up", "--data-dir", str(tmp_path), "--controller", "oa", "--steps", "100000",
        "--listen", endpoint(free_port()), "--web-port", str(free_port()),
    )  # fmt: skip
    try:
        assert up.stdout is not None
        url = None
        for _ in range(10):
            m = re.search(r"dashboard (http://\S+?)/ ", up.stdout.readline())
            if m:
                url = m.group(1)
                break
        assert url, "no dashboard URL printed"

        def running() -> dict[str, object] | None:
            robots = httpx2.get(f"{url}/api/robots").json()
            run = robots[0]["run"] if robots else None
            return run if run and run["status"] == "running" and run["step"] > 20 else None

        run = wait_for(running, 30, "the default run to be running")
        assert run["controller"] == "oa" and run["client"] == "up"
        listed = httpx2.get(f"{url}/api/runs").json()["runs"]
        assert listed[0]["run_id"] == run["run_id"] and listed[0]["operator"] == "hsoc up"
    finally:
        _, err = stop(up)
    assert up.returncode == 0, err[-2000:]
    from hsoc.client.history import History

    h = History(str(tmp_path))
    try:
        s = h.summary(str(run["run_id"]))
    finally:
        h.close()
    assert s is not None and s.status == "stopped" and s.steps > 20
