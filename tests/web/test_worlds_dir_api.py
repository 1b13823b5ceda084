"""A runs daemon with a worlds folder (``hsoc daemon --worlds-dir DIR``), through the
dashboard's API: the daemon lists the folder's world files, a run may name one by its file name
and drives in it, and every other name is refused saying why -- never a path on the machine.
Also: the run form's controllers are the run protocol's (the newer baselines start)."""

from __future__ import annotations

import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient
from web_helpers import AUTH, Stack, robot_ready, wait_for
from world_files import write_worlds
from zenoh_helpers import free_port, start_server, stop

from hsoc.protocol import WorldDescription
from hsoc.server.sim import load_world
from hsoc.web.app import create_app
from hsoc.web.robot_state import same_world

pytestmark = pytest.mark.timeout(180)

#: A broken ARIA map in the folder: listed (by its ending), refused when a run names it.
BROKEN = "2D-Map\nLINES\n0 0 1000\n"


@pytest.fixture(scope="module")
def worlds(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("worlds")
    write_worlds(d)
    (d / "broken.map").write_text(BROKEN)
    return d


@pytest.fixture(scope="module")
def client(worlds: Path, tmp_path_factory: pytest.TempPathFactory) -> Iterator[TestClient]:
    """A simulator in a shipped world (x4 speed-up) and a daemon d1, both with the worlds folder,
    and the app."""
    port = free_port()
    st = Stack(port, tmp_path_factory.mktemp("worlds-history"))
    st.procs.append(  # the server loads only what its own --worlds-dir holds
        start_server(port, "--speedup", "4", "--world", "table1", "--worlds-dir", str(worlds))
    )
    try:
        st.start_daemon("d1", "r1", "--worlds-dir", str(worlds))
        with TestClient(create_app(st.settings()), base_url="http://127.0.0.1") as c:
            wait_for(lambda: robot_ready(c), 60, "robot r1 in /api/robots")
            wait_for(lambda: c.get("/api/health").json()["daemons"], 60, "the runs daemon")
            yield c
    finally:
        for p in reversed(st.procs):
            stop(p)


def _free(c: TestClient) -> bool:
    return c.get("/api/robots/r1").json()["holder"] is None


def _start(c: TestClient, **body: Any) -> Any:
    return c.post("/api/runs", json={"robot": "r1", "seed": 1, "steps": 0, **body}, headers=AUTH)


def _stop(c: TestClient, run_id: str) -> dict[str, Any]:
    r = c.post(f"/api/runs/{run_id}/stop", headers=AUTH)
    assert r.status_code == 200, r.text
    wait_for(lambda: _free(c), 15, "r1 free")
    got: dict[str, Any] = c.get(f"/api/runs/{run_id}").json()
    return got


def test_the_daemon_lists_its_world_files(client: TestClient) -> None:
    d1 = next(d for d in client.get("/api/daemons").json() if d["name"] == "d1")
    assert d1["worlds"] == ["broken.map", "lab.map", "room.yaml", "world_0.world.gz"]


@pytest.mark.parametrize("name", ["lab.map", "room.yaml", "world_0.world.gz"])
def test_a_run_names_a_world_file_and_drives_in_it(
    client: TestClient, worlds: Path, name: str
) -> None:
    want = load_world(worlds / name)
    wait_for(lambda: _free(client), 15, "r1 free")
    r = _start(client, controller="vfh", world=name)
    assert r.status_code == 200, r.text
    run_id = r.json()["run_id"]
    got = client.get("/api/robots/r1/world").json()
    assert got["name"] == want.name and len(got["obstacles"]) == len(want.obstacles)
    assert got["size"] == pytest.approx(want.size)
    start = want.robot_start

    def moved() -> bool:
        run = client.get("/api/robots/r1").json()["run"]
        if run is None or run["run_id"] != run_id or run["step"] < 20:
            return False  # the run's own steps, after its reset in the new world
        with client.websocket_connect("ws://127.0.0.1/ws/robots/r1") as ws:
            s = ws.receive_json()["live"]["sip"]
        return math.hypot(s["x"] - start[0], s["y"] - start[1]) > 0.3

    wait_for(moved, 30, f"the robot to drive in {name}")
    rec = _stop(client, run_id)
    assert rec["status"] == "stopped" and rec["world"] == want.name, rec


@pytest.mark.parametrize(
    ("name", "status", "why"),
    [
        ("..", 400, "not a file name in the worlds folder"),
        (".hidden.toml", 400, "not a file name in the worlds folder"),
        ("room.task.toml", 400, "is not a world file"),
        ("room.pgm", 400, "is not a world file"),
        ("missing.toml", 400, "no world file 'missing.toml' in the worlds folder (there: broken"),
        ("../world_0.world.gz", 422, None),
        ("/etc/passwd", 422, None),
    ],
)
def test_other_world_names_are_refused(
    client: TestClient, worlds: Path, name: str, status: int, why: str | None
) -> None:
    wait_for(lambda: _free(client), 15, "r1 free")
    r = _start(client, controller="oa", world=name)
    assert r.status_code == status, r.text
    if why is not None:
        body = r.json()
        assert body["field"] == "world" and why in body["message"], body
        assert str(worlds) not in body["message"]
    assert _free(client), "a refused run does not take the robot"


def test_a_refused_broken_file_says_where_and_what(client: TestClient) -> None:
    r = _start(client, controller="oa", world="broken.map")
    assert r.status_code == 400
    message = r.json()["message"]
    assert "broken.map" in message and "line" in message, message


def test_the_newer_controllers_start_from_the_dashboard(client: TestClient) -> None:
    wait_for(lambda: _free(client), 15, "r1 free")
    r = _start(client, controller="ramp", world="table1")
    assert r.status_code == 200, r.text
    rec = _stop(client, r.json()["run_id"])
    assert rec["controller"] == "ramp" and rec["world"] == "table1"
    bad = _start(client, controller="skynet")
    assert bad.status_code == 422 and "not a controller: unknown controller" in bad.text


def test_a_world_of_the_same_name_from_another_file_is_another_world() -> None:
    """The live view takes a new snapshot when the robot's world changes, not only its name:
    lab.map and a lab.yaml are both called lab."""

    def desc(obstacles: int, target_index: int = 0) -> WorldDescription:
        box = ((0.0, 0.0), (1.0, 0.0), (1.0, 1.0))
        return WorldDescription(
            "lab", (8.0, 6.0), (box,) * obstacles, ((7.0, 5.0),), 0.3, (1, 1, 0), 0.25, target_index
        )

    assert same_world(desc(2), desc(2, target_index=1))  # the same world, another target
    assert not same_world(desc(2), desc(3))
