"""The attacker of ``hsoc bench abuse``: a hostile zenoh peer in a spawned process.

It holds no control and has a session of its own; the bench arms it with one attack at a time
(it declares that attack's publishers and answers "armed"), says "go", and gets back what was
sent: messages, bytes, the rate reached and the attacker's own CPU.
"""

from __future__ import annotations

import multiprocessing as mp
import random
import time
from typing import Any

from hsoc.bench.abuse_attacks import BY_NAME, PLANS


def _send_paced(
    pubs: list[Any], items: list[tuple[int, bytes]], rate: float, seconds: float
) -> dict[str, Any]:
    """Send ``items`` round and round at ``rate`` a second for ``seconds`` (behind: at once)."""
    n = nbytes = 0
    k = len(items)
    cpu0, t0 = time.process_time(), time.monotonic()
    end = t0 + seconds
    while True:
        now = time.monotonic()
        if now >= end:
            break
        due = int((now - t0) * rate) + 1
        if n >= due:
            time.sleep(0.001)
            continue
        for _ in range(min(due - n, 1000)):
            j, payload = items[n % k]
            pubs[j].put(payload)
            nbytes += len(payload)
            n += 1
    span = time.monotonic() - t0
    cpu = (time.process_time() - cpu0) / span * 100  # this process's, zenoh's threads too
    return {
        "sent": n,
        "bytes": nbytes,
        "seconds": round(span, 3),
        "rate": round(n / span, 1),
        "cpu_pct": round(cpu, 1),
    }


def _attack(session: Any, rid: str, name: str, seconds: float, conn: Any) -> dict[str, Any]:
    """One attack on ``conn``'s word: publishers declared, "armed", then on "go" its payloads
    for ``seconds``; what was sent."""
    import zenoh

    attack = BY_NAME[name]
    keys_, items = PLANS[name](rid, random.Random(f"hsoc-abuse-{name}"))
    block = zenoh.CongestionControl.BLOCK  # every message leaves: the server must take it
    pubs = [session.declare_publisher(k, congestion_control=block) for k in keys_]
    try:
        conn.send("armed")
        if conn.recv() != "go":
            return {"sent": 0, "bytes": 0, "seconds": 0.0, "rate": 0.0, "cpu_pct": 0.0}
        out = _send_paced(pubs, items, attack.rate, seconds)
    finally:
        for p in pubs:
            p.undeclare()
    return {**out, "senders": len(keys_)}


def _attacker_main(endpoint: str, rid: str, conn: Any) -> None:
    """The hostile peer: its own zenoh session; runs the attacks the bench asks for, in turn."""
    from hsoc.protocol.zconf import ZenohOptions, open_session

    session = open_session(ZenohOptions(listen=[], connect=[endpoint]))
    try:
        conn.send("ready")
        while True:
            msg = conn.recv()
            if msg[0] != "arm":
                break
            conn.send(_attack(session, rid, msg[1], msg[2], conn))
    finally:
        session.close()
        conn.close()


def spawn_attacker(endpoint: str, rid: str) -> tuple[Any, Any]:
    """Start the attacker against robot ``rid`` at ``endpoint``: (its process, its pipe), once
    its zenoh session is open."""
    ctx = mp.get_context("spawn")  # never fork a process that holds a zenoh session
    parent, child = ctx.Pipe()
    proc = ctx.Process(target=_attacker_main, args=(endpoint, rid, child), daemon=True)
    proc.start()
    child.close()
    if not parent.poll(60) or parent.recv() != "ready":
        raise RuntimeError("the attacker process did not open its zenoh session within 60 s")
    return proc, parent
