"""Every endpoint of the dashboard's API against a real simulator and a real runs daemon (separate
processes, real zenoh): what viewers may read, what only operators may do, and bad input."""

from __future__ import annotations

import re
import time
from typing import Any

import pytest
from fastapi.testclient import TestClient
from starlette.websockets import WebSocketDisconnect
from web_helpers import AUTH, AUTH_BOB, BOB, ONE_TIME, Stack, robot_ready, wait_for
from zenoh_helpers import stderr_of

from hsoc.web.app import create_app

pytestmark = pytest.mark.timeout(180)


def _robot(c: TestClient) -> dict[str, Any]:
    r = c.get("/api/robots/r1")
    assert r.status_code == 200, r.text
    return r.json()  # type: ignore[no-any-return]


def _sip_v(c: TestClient) -> float:
    with c.websocket_connect("ws://127.0.0.1/ws/robots/r1") as ws:
        snap = ws.receive_json()
        return float(snap["live"]["sip"]["v"])


# ------------------------------------------------------------------ page, robots


def test_page_and_assets_are_served_by_the_app_itself(client: TestClient) -> None:
    r = client.get("/")
    assert r.status_code == 200 and "text/html" in r.headers["content-type"]
    html = r.text
    for asset in re.findall(r'(?:src|href)="([^"]+)"', html):
        assert not asset.startswith(("http:", "https:", "//")), f"external asset {asset}"
        if asset.startswith("/static/"):
            assert client.get(asset).status_code == 200, asset
    assert client.get("/static/app.js").text.count("WebSocket") >= 1
    assert client.get("/static/nope.js").status_code == 404
    assert client.get("/docs").status_code == 404, "FastAPI's /docs loads scripts from a CDN"


def test_robots_list_shows_the_simulator_with_its_info(client: TestClient) -> None:
    robots = client.get("/api/robots").json()
    r1 = next(r for r in robots if r["id"] == "r1")
    assert r1["kind"] == "sim"
    assert r1["world"] == "table1"
    assert r1["info"]["sensors"][0]["device"] == "laser"
    assert r1["info"]["sensors"][0]["beams"] > 100
    assert r1["step"] > 0


def test_robot_detail_world_and_stats(client: TestClient) -> None:
    d = _robot(client)
    assert d["world"]["name"] == "table1" and d["world"]["obstacles"]
    w = client.get("/api/robots/r1/world").json()
    assert w["size"] == d["world"]["size"] and len(w["targets"]) >= 1
    st = client.get("/api/robots/r1/stats").json()
    assert st["robot"] == "r1" and st["steps"] > 0


@pytest.mark.parametrize("path", ["/api/robots/r9", "/api/robots/r9/world", "/api/robots/r9/stats"])
def test_unknown_robot_is_404_with_a_reason(client: TestClient, path: str) -> None:
    r = client.get(path)
    assert r.status_code == 404
    assert "r9" in r.json()["detail"]


@pytest.mark.parametrize("rid", ["x" * 65, "a%20b", "@r1", "r*"])
def test_bad_robot_id_is_422(client: TestClient, rid: str) -> None:
    assert client.get(f"/api/robots/{rid}").status_code == 422
    assert client.post(f"/api/robots/{rid}/stop", headers=AUTH).status_code == 422


def test_shipped_world_geometry(client: TestClient) -> None:
    w = client.get("/api/worlds/table1").json()
    assert w["name"] == "table1" and w["obstacles"] and w["targets"]
    r = client.get("/api/worlds/atlantis")
    assert r.status_code == 404 and "table1" in r.json()["detail"]
    assert client.get("/api/worlds/..%2Fetc").status_code in (404, 422)


def test_options_and_health(client: TestClient) -> None:
    o = client.get("/api/options").json()
    assert "table1" in o["worlds"] and "cm" in o["controllers"]
    h = client.get("/api/health").json()
    assert h["ok"] and h["robots"] >= 1 and "d1" in h["daemons"]


# ------------------------------------------------------------------ auth


def test_me_login_and_logout(client: TestClient) -> None:
    assert client.get("/api/me").json()["operator"] is None
    assert client.get("/api/me", headers=AUTH).json()["operator"] == "alice"
    bad = client.post("/api/login", json={"token": "not-a-token"})
    assert bad.status_code == 401
    ok = client.post("/api/login", json={"token": BOB})
    assert ok.status_code == 200 and ok.json() == {"operator": "bob"}
    cookie = ok.cookies.get("hsoc_session")
    assert cookie and "httponly" in ok.headers["set-cookie"].lower()
    assert "samesite=strict" in ok.headers["set-cookie"].lower()
    assert client.get("/api/me").json()["operator"] == "bob"
    client.post("/api/logout")
    client.cookies.clear()
    assert client.get("/api/me").json()["operator"] is None


def test_one_time_login_link_works_once(client: TestClient) -> None:
    first = client.get(f"/login?token={ONE_TIME}", follow_redirects=False)
    assert first.status_code == 303 and first.headers["location"] == "/"
    assert first.cookies.get("hsoc_session")
    assert client.get("/api/me").json()["operator"] == "operator"
    client.cookies.clear()
    again = client.get(f"/login?token={ONE_TIME}", follow_redirects=False)
    assert again.status_code == 401 and "only once" in again.json()["detail"]
    assert client.post("/api/login", json={"token": ONE_TIME}).status_code == 401


@pytest.mark.parametrize(
    "body",
    [{}, {"token": ""}, {"token": 5}, {"token": "x" * 513}, {"token": "a", "extra": 1}, []],
)
def test_login_bad_body_is_422(client: TestClient, body: object) -> None:
    r = client.post("/api/login", json=body)
    assert r.status_code == 422, r.text
    assert r.json()["detail"]


def test_login_not_json_is_422(client: TestClient) -> None:
    r = client.post(
        "/api/login", content=b"\xff\x00garbage", headers={"content-type": "text/plain"}
    )
    assert r.status_code == 422


OPERATOR_ONLY = [
    ("POST", "/api/robots/r1/control/take", None),
    ("POST", "/api/robots/r1/control/release", None),
    ("POST", "/api/robots/r1/drive", {"v": 0.2}),
    ("POST", "/api/robots/r1/stop", None),
    ("POST", "/api/robots/r1/estop", None),
    ("GET", "/api/teleop", None),
    ("POST", "/api/runs", {"robot": "r1"}),
    ("POST", "/api/runs/stop", {"robot": "r1"}),
    ("POST", "/api/runs/20261214T000000-deadbeef/stop", None),
]


@pytest.mark.parametrize(("method", "path", "body"), OPERATOR_ONLY)
def test_viewers_and_bad_tokens_are_refused(
    client: TestClient, method: str, path: str, body: object
) -> None:
    r = client.request(method, path, json=body)
    assert r.status_code == 401, r.text
    assert "operators only" in r.json()["detail"]
    bad = client.request(method, path, json=body, headers={"Authorization": "Bearer wrong-token"})
    assert bad.status_code == 401


def test_cookie_from_a_foreign_origin_is_refused(client: TestClient) -> None:
    assert client.post("/api/login", json={"token": BOB}).status_code == 200
    try:
        r = client.post("/api/robots/r1/stop", headers={"Origin": "http://evil.example"})
        assert r.status_code == 403 and "origin" in r.json()["detail"]
        same = client.post("/api/robots/r1/control/release", headers={"Origin": "http://127.0.0.1"})
        assert same.status_code == 200
    finally:
        client.post("/api/logout")
        client.cookies.clear()


# ------------------------------------------------------------------ teleop


def test_teleop_take_drive_stop_release(client: TestClient) -> None:
    assert client.post("/api/robots/r1/drive", json={"v": 0.2}, headers=AUTH).status_code == 409
    r = client.post("/api/robots/r1/control/take", headers=AUTH)
    assert r.status_code == 200, r.text
    try:
        wait_for(lambda: _robot(client)["holder"] == "web.alice", 10, "alice holding r1")
        refused = client.post("/api/robots/r1/control/take", headers=AUTH_BOB)
        assert refused.status_code == 409 and "web.alice" in refused.json()["detail"]
        d = client.post("/api/robots/r1/drive", json={"v": 0.3, "dhead": 0.2}, headers=AUTH)
        assert d.status_code == 200 and d.json()["sent"] == ["VEL", "DHEAD"]
        wait_for(lambda: _sip_v(client) > 0.1, 10, "r1 moving")
        assert client.post("/api/robots/r1/stop", headers=AUTH).status_code == 200
        wait_for(lambda: abs(_sip_v(client)) < 1e-6, 10, "r1 stopped")
        assert client.get("/api/teleop", headers=AUTH).json()[0]["held"] is True
    finally:
        rel = client.post("/api/robots/r1/control/release", headers=AUTH)
    assert rel.status_code == 200 and rel.json()["held"] is False
    wait_for(lambda: _robot(client)["holder"] is None, 10, "control released")
    assert client.post("/api/robots/r1/control/take", headers=AUTH_BOB).status_code == 200
    assert client.post("/api/robots/r1/control/release", headers=AUTH_BOB).status_code == 200
    wait_for(lambda: _robot(client)["holder"] is None, 10, "bob released")


def test_a_dashboard_shutting_down_releases_teleop_by_close_not_by_vanishing(
    stack: Stack,
) -> None:
    """The app's shutdown sends STOP/CLOSE for what teleop holds and waits for the releases
    before it drops the control tokens and closes its session (Teleop.aclose). Without the wait
    one shutdown in three was released as "client vanished" (measured 2026-12-20), hence 8."""
    log = stack.procs[0]  # the simulator, started first
    closed = "control released by 'web.bob' (closed)"
    for i in range(8):
        before = stderr_of(log).count(closed)
        with TestClient(create_app(stack.settings()), base_url="http://127.0.0.1") as c:
            wait_for(lambda: robot_ready(c), 60, "robot r1 in /api/robots")
            r = c.post("/api/robots/r1/control/take", headers=AUTH_BOB)
            assert r.status_code == 200, r.text
            wait_for(lambda: _robot(c)["holder"] == "web.bob", 10, "bob holding r1")
        n = before + 1
        wait_for(lambda n=n: stderr_of(log).count(closed) == n, 10, f"bob's CLOSE {i}")
        assert "'web.bob' (client vanished)" not in stderr_of(log), stderr_of(log)


@pytest.mark.parametrize(
    "body",
    [
        {"v": 10},
        {"v": "fast"},
        {"v": 0.1, "dhead": 4},
        {"v": 0.1, "rvel": -99},
        {"v": 0.1, "speed": 1},
        {"v": None},
        "go",
    ],
)
def test_drive_bad_input_is_422(client: TestClient, body: object) -> None:
    r = client.post("/api/robots/r1/drive", json=body, headers=AUTH)
    assert r.status_code == 422, r.text


def test_teleop_on_unknown_robot_is_404(client: TestClient) -> None:
    r = client.post("/api/robots/r9/control/take", headers=AUTH)
    assert r.status_code == 404 and "r9" in r.json()["detail"]


def test_estop_stops_the_robot_until_control_is_taken_again(client: TestClient) -> None:
    assert client.post("/api/robots/r1/control/take", headers=AUTH).status_code == 200
    try:
        client.post("/api/robots/r1/drive", json={"v": 0.3}, headers=AUTH)
        wait_for(lambda: _sip_v(client) > 0.1, 10, "r1 moving")
        e = client.post("/api/robots/r1/estop", headers=AUTH)
        assert e.status_code == 200 and "E_STOP sent" in e.json()["steps"]
        wait_for(lambda: abs(_sip_v(client)) < 1e-6, 10, "r1 stopped by E-stop")
        client.post("/api/robots/r1/drive", json={"v": 0.3}, headers=AUTH)
        time.sleep(0.6)
        assert abs(_sip_v(client)) < 1e-6, "motion after an E-stop needs ENABLE again"
        assert client.post("/api/robots/r1/control/take", headers=AUTH).status_code == 200
        client.post("/api/robots/r1/drive", json={"v": 0.3}, headers=AUTH)
        wait_for(lambda: _sip_v(client) > 0.1, 10, "r1 moving after taking control again")
    finally:
        client.post("/api/robots/r1/control/release", headers=AUTH)
    wait_for(lambda: _robot(client)["holder"] is None, 10, "control released")


def test_estop_during_a_run_stops_the_run_and_the_robot(client: TestClient) -> None:
    body = {"robot": "r1", "controller": "oa", "seed": 4, "steps": 5000, "until_done": False}
    r = client.post("/api/runs", json=body, headers=AUTH)
    assert r.status_code == 200, r.text
    run_id = r.json()["run_id"]
    wait_for(lambda: _sip_v(client) > 0.05, 15, "the run driving r1")
    e = client.post("/api/robots/r1/estop", headers=AUTH_BOB)
    assert e.status_code == 200, e.text
    steps = e.json()["steps"]
    assert steps == ["E_STOP sent", f"run {run_id} stopped"], steps  # the stop comes first
    wait_for(lambda: abs(_sip_v(client)) < 1e-6, 10, "r1 stopped")
    assert client.get(f"/api/runs/{run_id}").json()["status"] == "stopped"
    wait_for(lambda: _robot(client)["holder"] is None, 10, "the run lost control at the E-stop")


# ------------------------------------------------------------------ runs


def _run_status(c: TestClient, run_id: str) -> str:
    return str(c.get(f"/api/runs/{run_id}").json()["status"])


def test_run_start_busy_list_stop_detail_download(client: TestClient) -> None:
    body = {"robot": "r1", "controller": "oa", "seed": 3, "steps": 2000, "learning": False}
    r = client.post("/api/runs", json=body, headers=AUTH)
    assert r.status_code == 200, r.text
    run_id = r.json()["run_id"]
    assert r.json()["daemon"] == "d1"
    try:
        busy = client.post("/api/runs", json=body, headers=AUTH_BOB)
        assert busy.status_code == 409 and busy.json()["code"] == "busy"
        wait_for(lambda: str(_robot(client)["holder"] or "").startswith("d1"), 10, "d1 holds r1")
        t = client.post("/api/robots/r1/control/take", headers=AUTH)
        assert t.status_code == 409 and "d1" in t.json()["detail"], t.text
        wait_for(lambda: (_robot(client)["run"] or {}).get("run_id") == run_id, 10, "telemetry")
        listed = client.get("/api/runs", params={"robot": "r1", "controller": "oa"}).json()
        assert listed["runs"][0]["run_id"] == run_id and listed["runs"][0]["status"] == "running"
        assert listed["runs"][0]["operator"] == "web:alice"
        none = client.get("/api/runs", params={"controller": "vfh"}).json()
        assert all(s["run_id"] != run_id for s in none["runs"])
    finally:
        s = client.post(f"/api/runs/{run_id}/stop", headers=AUTH)
    assert s.status_code == 200 and s.json() == {
        "run_id": run_id,
        "status": "stopped",
        "daemon": "d1",
    }
    rec = client.get(f"/api/runs/{run_id}").json()
    assert rec["status"] == "stopped" and rec["steps"] > 0
    assert rec["trajectory"] and rec["events"] and "metrics" in rec
    dl = client.get(f"/api/runs/{run_id}/record.json")
    assert dl.status_code == 200 and "attachment" in dl.headers["content-disposition"]
    assert dl.json()["run_id"] == run_id
    _check_mcap(client, run_id, rec)
    no_state = client.get(f"/api/runs/{run_id}/state")
    assert no_state.status_code == 404 and no_state.json()["code"] == "not_found"
    again = client.post(f"/api/runs/{run_id}/stop", headers=AUTH)
    assert again.status_code == 200 and again.json()["status"] == "stopped"
    wait_for(lambda: _robot(client)["holder"] is None, 10, "the run released r1")


def test_cm_run_learns_and_its_state_seeds_another(client: TestClient) -> None:
    body = {"robot": "r1", "controller": "cm", "seed": 1, "steps": 80, "until_done": False}
    r = client.post("/api/runs", json=body, headers=AUTH)
    assert r.status_code == 200, r.text
    run_id = r.json()["run_id"]
    wait_for(lambda: _run_status(client, run_id) != "running", 60, "the cm run to end")
    rec = client.get(f"/api/runs/{run_id}").json()
    assert rec["status"] == "finished" and rec["steps"] == 80, rec["error"]
    assert rec["has_state"]
    state = client.get(f"/api/runs/{run_id}/state")
    assert state.status_code == 200 and len(state.content) > 100
    assert "attachment" in state.headers["content-disposition"]
    body2 = {**body, "initial_state": run_id, "steps": 10}
    r2 = client.post("/api/runs", json=body2, headers=AUTH)
    assert r2.status_code == 200, r2.text
    wait_for(lambda: _run_status(client, r2.json()["run_id"]) != "running", 60, "second run")
    rec2 = client.get(f"/api/runs/{r2.json()['run_id']}").json()
    assert rec2["initial_state"] == run_id
    wait_for(lambda: _robot(client)["holder"] is None, 10, "the run released r1")


@pytest.mark.parametrize(
    "body",
    [
        {},
        {"robot": "r1", "steps": -1},
        {"robot": "r1", "steps": 10**8},
        {"robot": "r1", "controller": "skynet"},
        {"robot": "r1", "world": "../etc/passwd"},
        {"robot": "r1", "model": "perfect"},
        {"robot": "r1", "ranger": "radar"},
        {"robot": "r1", "seed": -5},
        {"robot": "r1", "learning": "maybe"},
        {"robot": "r1", "initial_state": "a/b"},
        {"robot": "r1", "colour": "red"},
        {"robot": "bad id"},
    ],
)
def test_run_bad_input_is_422(client: TestClient, body: object) -> None:
    r = client.post("/api/runs", json=body, headers=AUTH)
    assert r.status_code == 422, r.text


def test_run_refusals_from_the_daemon_are_clear_4xx(client: TestClient) -> None:
    unknown = client.post("/api/runs", json={"robot": "r9"}, headers=AUTH)
    assert unknown.status_code == 404 and unknown.json()["code"] == "unknown_robot"
    missing = client.post(
        "/api/runs", json={"robot": "r1", "initial_state": "20200101T000000-00000000"}, headers=AUTH
    )
    assert 400 <= missing.status_code < 500 and missing.json()["message"]
    world = client.post("/api/runs", json={"robot": "r1", "world": "atlantis"}, headers=AUTH)
    assert 400 <= world.status_code < 500 and "atlantis" in world.json()["message"]
    nothing = client.post("/api/runs/stop", json={"robot": "r1"}, headers=AUTH)
    assert nothing.status_code == 404
    assert client.post("/api/runs/stop", json={}, headers=AUTH).status_code == 400
    gone = client.get("/api/runs/20200101T000000-00000000")
    assert gone.status_code == 404 and gone.json()["code"] == "not_found"
    for name, options, words in [
        ("ts", {"sped": 0.2}, "sped"),  # not one of the controller's options
        ("ts", {"speed": "fast"}, "speed"),
        ("ts", {"planner.safe": 0.5}, "no planner"),
        ("ts", {"n_direction": 10**9}, "n_direction"),  # the controller's own bound
        ("blend+gradient", {"planner.radius": 1000.0}, "radius"),  # no gigabyte cost map
        ("vfhplus", {"grid": 20001}, "grid"),
        ("blend", {"oa": 1}, "AttributeError"),  # any constructor error is a bad request
    ]:
        base, _, planner = name.partition("+")
        body = {"robot": "r1", "controller": base, "planner": planner or "none", "options": options}
        bad = client.post("/api/runs", json=body, headers=AUTH)
        assert bad.status_code == 400 and bad.json()["field"] == "options", bad.text
        assert words in bad.json()["message"], bad.text
    wait_for(lambda: _robot(client)["holder"] is None, 10, "r1 free")


@pytest.mark.parametrize(
    "options",
    [
        {"x": {"a": {"b": {"c": {"d": [1]}}}}},  # too deep for the wire
        {"x": 2**70},  # beyond 64 bits
        {"x": "y" * 9000},  # beyond the options' 8 KiB
        {"": 1},
    ],
)
def test_options_the_wire_cannot_carry_are_422(client: TestClient, options: object) -> None:
    body = {"robot": "r1", "controller": "ts", "options": options}
    r = client.post("/api/runs", json=body, headers=AUTH)
    assert r.status_code == 422 and "options" in r.text, r.text
    wait_for(lambda: _robot(client)["holder"] is None, 10, "r1 free")


def test_a_controller_describes_itself(client: TestClient) -> None:
    ts = client.get("/api/controllers/ts").json()
    assert ts["options"] == {"n_direction": 50, "speed": 0.3} and not ts["learns"], ts
    cm = client.get("/api/controllers/cm+gradient").json()
    assert cm["learns"] and "planner.safe" in cm["options"] and "Weights" in cm["plots"]
    assert client.get("/api/controllers/cmx").status_code == 404
    assert "cmx" in client.get("/api/controllers/cmx").json()["detail"]


@pytest.mark.parametrize(
    "params",
    [
        {"limit": 0},
        {"limit": 5000},
        {"offset": -1},
        {"status": "exploded"},
        {"controller": "x"},
        {"robot": "a b"},
    ],
)
def test_run_list_bad_filters_are_422(client: TestClient, params: dict[str, object]) -> None:
    assert client.get("/api/runs", params=params).status_code == 422


def test_daemons_status(client: TestClient) -> None:
    ds = client.get("/api/daemons").json()
    d1 = next(d for d in ds if d["name"] == "d1")
    assert d1["answering"] and d1["robots"] == ["r1"]


# ------------------------------------------------------------------ the live stream


def test_ws_snapshot_then_throttled_frames(client: TestClient) -> None:
    with client.websocket_connect("ws://127.0.0.1/ws/robots/r1?hz=4") as ws:
        snap = ws.receive_json()
        assert snap["type"] == "snapshot"
        assert snap["world"]["name"] == "table1" and snap["info"]["kind"] == "sim"
        assert snap["live"]["scan"]["device"] == "laser" and snap["live"]["scan"]["ranges"]
        t0 = time.monotonic()
        seqs = []
        while time.monotonic() - t0 < 3.0:
            m = ws.receive_json()
            if m["type"] == "frame":
                seqs.append(m["live"]["sip"]["seq"])
        dt = time.monotonic() - t0
    # 4 Hz asked, the robot makes 40 SIPs/s (x4 speed-up): about 12 frames, never 40 a second
    assert 4 <= len(seqs) <= 4 * dt + 3, (len(seqs), dt)
    assert seqs == sorted(seqs) and seqs[-1] - seqs[0] > 20, "frames skip to the freshest SIP"


def test_ws_foreign_origin_is_refused(client: TestClient) -> None:
    with (
        pytest.raises(WebSocketDisconnect),
        client.websocket_connect(
            "ws://127.0.0.1/ws/robots/r1", headers={"Origin": "http://evil.example"}
        ) as ws,
    ):
        ws.receive_json()
    with client.websocket_connect(
        "ws://127.0.0.1/ws/robots/r1", headers={"Origin": "http://127.0.0.1"}
    ) as ok:
        assert ok.receive_json()["type"] == "snapshot"


def test_ws_unknown_robot_says_gone_and_bad_id_is_refused(client: TestClient) -> None:
    with client.websocket_connect("ws://127.0.0.1/ws/robots/r9") as ws:
        assert ws.receive_json() == {"type": "gone", "robot": "r9"}
    with (
        pytest.raises(WebSocketDisconnect),
        client.websocket_connect("ws://127.0.0.1/ws/robots/@x") as ws,
    ):
        ws.receive_json()


def _check_mcap(client: TestClient, run_id: str, rec: dict[str, Any]) -> None:
    """The MCAP download: Foxglove's schemas, one pose per trajectory row, every event."""
    import io
    import json

    from mcap.reader import make_reader

    r = client.get(f"/api/runs/{run_id}/record.mcap")
    assert r.status_code == 200 and "attachment" in r.headers["content-disposition"]
    reader = make_reader(io.BytesIO(r.content))
    counts: dict[str, int] = {}
    schemas: dict[str, str] = {}
    first_pose = None
    for schema, channel, message in reader.iter_messages():
        counts[channel.topic] = counts.get(channel.topic, 0) + 1
        schemas[channel.topic] = schema.name if schema else ""
        if channel.topic == "/robot/pose" and first_pose is None:
            first_pose = json.loads(message.data)
    assert schemas["/robot/pose"] == "foxglove.PoseInFrame"
    assert schemas["/world"] == "foxglove.SceneUpdate" and counts["/world"] == 1
    assert counts["/robot/pose"] == len(rec["trajectory"])
    assert counts["/run/events"] == len(rec["events"])
    assert counts.get("/run/curve", 0) == len(rec["curve"]) and counts["/run/summary"] == 1
    assert first_pose is not None and first_pose["frame_id"] == "world"
    x0 = rec["trajectory"][0][1]
    assert abs(first_pose["pose"]["position"]["x"] - x0) < 1e-9
