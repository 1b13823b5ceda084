"""The live stream over real sockets (uvicorn + the websockets client): throttled per viewer, a slow
viewer gets fewer, fresher frames, and a viewer that stops reading slows neither the others nor
the robot. Frame rates are checked with wide margins: this is behaviour, not a benchmark (that is
``hsoc bench web``)."""

from __future__ import annotations

import asyncio
import itertools
import json
import time
from typing import Any

import pytest
import zenoh
from web_helpers import Stack, serve, wait_for

from hsoc.protocol import keys
from hsoc.protocol.zconf import ZenohOptions, open_session
from hsoc.web.app import create_app

pytestmark = pytest.mark.timeout(120)

SECONDS = 4.0


async def _count(url: str, seconds: float, ack: bool = False) -> list[dict[str, Any]]:
    import websockets

    frames: list[dict[str, Any]] = []
    async with websockets.connect(url) as ws:
        snap = json.loads(await ws.recv())
        assert snap["type"] == "snapshot"
        t_end = time.monotonic() + seconds
        while (left := t_end - time.monotonic()) > 0:
            try:
                m = json.loads(await asyncio.wait_for(ws.recv(), left))
            except TimeoutError:
                break
            frames.append(m)
            if ack:
                await ws.send(json.dumps({"ack": m["n"]}))
    return frames


async def _stalled(url: str, seconds: float) -> None:
    """Connect and never read: the client library stops reading its socket once one message is
    queued, so the socket buffers fill and the server's sends to this viewer wait."""
    import websockets

    async with websockets.connect(url, max_queue=1):
        await asyncio.sleep(seconds)


def test_stalled_viewer_slows_neither_other_viewers_nor_the_robot(stack: Stack) -> None:
    sips: list[float] = []
    s = open_session(ZenohOptions(listen=[], connect=[f"tcp/127.0.0.1:{stack.port}"]))
    sub = s.declare_subscriber(keys.sip("r1"), lambda _: sips.append(time.monotonic()))
    try:
        with serve(create_app(stack.settings(stream_hz=8.0))) as base:
            ws = base.replace("http", "ws") + "/ws/robots/r1"
            import httpx2

            wait_for(lambda: httpx2.get(f"{base}/api/robots").json(), 60, "r1 listed")

            async def scene() -> list[list[dict[str, Any]]]:
                stalled = [asyncio.create_task(_stalled(ws, SECONDS + 1)) for _ in range(3)]
                await asyncio.sleep(0.3)
                counts = await asyncio.gather(
                    _count(ws, SECONDS), _count(ws + "?hz=2", SECONDS), _count(ws, SECONDS)
                )
                for t in stalled:
                    t.cancel()
                return list(counts)

            n0 = len(sips)
            fast, slow_hz, fast2 = asyncio.run(scene())
            robot_rate = (len(sips) - n0) / SECONDS
    finally:
        sub.undeclare()
        s.close()
    # the server's limit is 8/s; a viewer asking 2/s gets about 2/s; the stalled ones cost nothing
    for frames in (fast, fast2):
        assert 0.5 * 8 * SECONDS <= len(frames) <= 8 * SECONDS + 3, len(frames)
    assert 0.5 * 2 * SECONDS <= len(slow_hz) <= 2 * SECONDS + 2, len(slow_hz)
    # the robot (x4 speed-up: 40 SIPs/s) went on at its own rate
    assert robot_rate > 0.6 * 40, robot_rate
    # frames skip to the freshest state: consecutive frames are several robot cycles apart
    seqs = [f["live"]["sip"]["seq"] for f in slow_hz]
    assert all(b - a >= 5 for a, b in itertools.pairwise(seqs)), seqs


def test_a_slow_page_in_ack_mode_gets_fewer_fresher_frames(stack: Stack) -> None:
    """A viewer that takes 0.7 s over each frame gets about one frame per 0.7 s, each one fresh
    (close to the robot's current cycle), not a growing backlog of old frames."""
    import websockets

    with serve(create_app(stack.settings(stream_hz=10.0))) as base:
        url = base.replace("http", "ws") + "/ws/robots/r1?ack=1"
        import httpx2

        wait_for(lambda: httpx2.get(f"{base}/api/robots").json(), 60, "r1 listed")
        s = open_session(ZenohOptions(listen=[], connect=[f"tcp/127.0.0.1:{stack.port}"]))
        latest = {"seq": -1}
        sub = s.declare_subscriber(
            keys.sip("r1"),
            lambda sample: latest.__setitem__("seq", _seq(sample)),
        )

        async def slow_page() -> list[tuple[int, int]]:
            lags = []
            async with websockets.connect(url) as ws:
                await ws.recv()  # the snapshot
                for _ in range(6):
                    m = json.loads(await ws.recv())
                    lags.append((m["live"]["sip"]["seq"], latest["seq"]))
                    await asyncio.sleep(0.7)  # drawing takes long
                    await ws.send(json.dumps({"ack": m["n"]}))
            return lags

        try:
            t0 = time.monotonic()
            lags = asyncio.run(slow_page())
            took = time.monotonic() - t0
        finally:
            sub.undeclare()
            s.close()
    assert took >= 6 * 0.7 - 0.5
    # each frame, when it arrives, shows a state at most ~1 s old (40 cycles at x4 speed-up);
    # without the window the page would fall further behind with every frame
    behind = [now - got for got, now in lags[1:]]
    assert max(behind) <= 45, lags


def _seq(sample: zenoh.Sample) -> int:
    from hsoc.protocol import Sip, decode

    return decode(sample.payload.to_bytes(), Sip).seq
