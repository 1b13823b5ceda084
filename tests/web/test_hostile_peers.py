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
