"""A hostile zenoh peer against a real ``hsoc web`` process (issue 30, finding 6): a runs
daemon token whose name is not a key chunk, and a fake robot whose stats hold NaN, made
``/api/daemons``, ``/api/runs``, ``/api/robots/{id}/stats`` and the E-stop endpoint answer 500."""

from __future__ import annotations

import time
from collections.abc import Iterator
from typing import Any

import httpx2
import msgpack
import pytest
import zenoh
from web_helpers import start_web, wait_for
from zenoh_helpers import endpoint, free_port, stop

from hsoc.protocol import RobotInfo, encode, keys
from hsoc.protocol.runs import RunStarted, encode_run
from hsoc.protocol.zconf import ZenohOptions, open_session

pytestmark = pytest.mark.timeout(120)

TOKEN = "hostile-peer-token-0123456789"
AUTH = {"Authorization": f"Bearer {TOKEN}"}


@pytest.fixture
def peer_and_web() -> Iterator[tuple[zenoh.Session, str]]:
    zport = free_port()
    peer = open_session(ZenohOptions(listen=[endpoint(zport)], connect=[]))
    try:
        web, base = start_web(zport, "--token", TOKEN)
    except BaseException:
        peer.close()
        raise
    try:
        yield peer, base
    finally:
        _, err = stop(web)
        peer.close()
    assert "Traceback" not in err, err[-3000:]


def test_a_daemon_token_that_is_no_name_and_a_robot_with_nan_stats_get_no_500(
    peer_and_web: tuple[zenoh.Session, str],
) -> None:
    peer, base = peer_and_web
    held: list[Any] = [peer.liveliness().declare_token("@hsoc/client/x!y")]
    info = encode(RobotInfo(name="fake", kind="sim"))
    stats = msgpack.packb(
        {"steps": float("nan"), "late": float("inf"), "deep": [[[[[[[[[[1]]]]]]]]]]}
    )

    def answer(data: bytes) -> Any:
        return lambda q: q.reply(q.key_expr, data)

    held += [
        peer.declare_queryable(keys.info("fake"), answer(info)),
        peer.declare_queryable(keys.stats("fake"), answer(stats)),
        peer.liveliness().declare_token(keys.alive("fake")),
    ]
    try:
        with httpx2.Client(base_url=base, timeout=10) as h:
            wait_for(
                lambda: any(r.get("id") == "fake" for r in h.get("/api/robots").json()),
                30,
                "the fake robot to be listed",
            )
            time.sleep(0.5)  # the daemon token is in too
            answers = {
                "daemons": h.get("/api/daemons"),
                "runs": h.get("/api/runs"),
                "run": h.get("/api/runs/0123456789abcdef"),
                "stats": h.get("/api/robots/fake/stats"),
                "estop": h.post("/api/robots/fake/estop", headers=AUTH),
            }
            for name, r in answers.items():
                assert r.status_code < 500, (name, r.status_code, r.text)
            assert answers["daemons"].json() == [] or "x!y" not in answers["daemons"].text
            got = answers["stats"].json()
            assert got["steps"] is None and got["late"] is None, got
    finally:
        for ent in held:
            ent.undeclare()


def test_an_older_daemon_gets_no_options_it_would_drop(
    peer_and_web: tuple[zenoh.Session, str],
) -> None:
    """A runs daemon whose status names no features (an older hsoc ignores ``options``): the
    dashboard refuses a run with options rather than let it run on the defaults."""
    peer, base = peer_and_web
    status = msgpack.packb(
        {"v": 1, "type": "client_status", "name": "old", "robots": ["r1"], "running": []}
    )
    started = encode_run(RunStarted(run_id="20261224T000000-00000000", robot="r1"))
    asked: list[str] = []

    def on_start(q: zenoh.Query) -> None:
        asked.append(str(q.key_expr))
        q.reply(q.key_expr, started)

    held: list[Any] = [
        peer.declare_queryable(keys.client_status("old"), lambda q: q.reply(q.key_expr, status)),
        peer.declare_queryable(keys.run_start("old"), on_start),
        peer.liveliness().declare_token(keys.client_alive("old")),
    ]
    try:
        with httpx2.Client(base_url=base, timeout=10) as h:
            wait_for(lambda: "old" in h.get("/api/daemons").text, 30, "the old daemon listed")
            body = {"robot": "r1", "controller": "ts", "daemon": "old"}
            refused = h.post("/api/runs", json={**body, "options": {"speed": 0.2}}, headers=AUTH)
            assert refused.status_code == 400, refused.text
            assert refused.json()["field"] == "options" and "older" in refused.json()["message"]
            assert asked == []  # the request never reached it
            plain = h.post("/api/runs", json=body, headers=AUTH)
            assert plain.status_code == 200 and plain.json()["daemon"] == "old", plain.text
            assert len(asked) == 1
    finally:
        for ent in held:
            ent.undeclare()
