"""The soak's dashboard viewers: ``N`` WebSocket clients in one spawned process (asyncio).

Each acknowledges frames as the dashboard's page does and reconnects if dropped; the process
tells the soak once every viewer got a message, and at the end what each received.
"""

from __future__ import annotations

import asyncio
import time
from typing import Any


async def _viewer(url: str, stop: Any, out: dict[str, Any], ready: asyncio.Event) -> None:
    """One viewer until ``stop`` is set, counting into ``out``: connections, drops, messages,
    frames and their bytes."""
    import websockets

    while not stop.is_set():
        try:
            async with websockets.connect(url, max_size=2**24, open_timeout=10) as ws:
                out["connects"] += 1
                while not stop.is_set():
                    try:
                        raw = await asyncio.wait_for(ws.recv(), timeout=1.0)
                    except TimeoutError:
                        continue
                    msg = raw if isinstance(raw, str) else raw.decode()
                    out["messages"] += 1
                    if not msg.startswith('{"type":"frame"'):
                        continue
                    out["frames"] += 1
                    out["bytes"] += len(msg)
                    i = msg.find('"n":')  # acknowledge, as the dashboard's page does
                    if i >= 0:
                        await ws.send('{"ack":' + msg[i + 4 : msg.index(",", i)] + "}")
        except (OSError, TimeoutError, websockets.WebSocketException) as e:
            # before the first connection: the dashboard is still starting; after it: a drop
            out["drops" if out["connects"] else "refused_connects"] += 1
            out["last_error"] = f"{type(e).__name__}: {e}"
            await asyncio.sleep(0.5)


def viewers_main(url: str, n: int, stop: Any, conn: Any) -> None:
    """N viewers until ``stop`` is set; sends "ready" once each got a message, then results."""

    async def run() -> list[dict[str, Any]]:
        ready = asyncio.Event()
        outs: list[dict[str, Any]] = [
            {
                "connects": 0,
                "refused_connects": 0,
                "drops": 0,
                "messages": 0,
                "frames": 0,
                "bytes": 0,
            }
            for _ in range(n)
        ]
        tasks = [asyncio.create_task(_viewer(url, stop, o, ready)) for o in outs]
        while not stop.is_set() and not ready.is_set():
            if all(o["messages"] > 0 for o in outs):
                ready.set()
                conn.send("ready")
            await asyncio.sleep(0.2)
        t0 = time.monotonic()
        base = [o["frames"] for o in outs]
        while not stop.is_set():
            await asyncio.sleep(0.5)
        span = time.monotonic() - t0
        await asyncio.gather(*tasks)
        for o, b in zip(outs, base, strict=True):
            o["window_frames"] = o["frames"] - b
            o["fps"] = round(o["window_frames"] / span, 2) if span > 0 else 0.0
            o["bytes_per_frame"] = round(o["bytes"] / o["frames"]) if o["frames"] else 0
        return outs

    conn.send(asyncio.run(run()))
    conn.close()
