"""The soak run (``hsoc bench soak``): a learning client and dashboard viewers for a long while.

Processes, all real and each its own (loopback, explicit endpoints): a simulator ``hsoc server
sim`` in real time at 10 Hz (clutter30, 361-beam laser), a client daemon ``hsoc daemon`` that
runs one CM run with learning on (started over zenoh as the dashboard does, budget far
beyond the soak), the dashboard ``hsoc web``, and ``N`` WebSocket viewers (asyncio, one spawned
process; they acknowledge frames as the page does and reconnect if dropped). With ``--router``
an ``hsoc router`` carries everything: every process is a zenoh client behind it. This process
only watches: it samples every process's memory (``VmRSS`` in /proc) and CPU time, and listens
on the robot's command and event keys.

Reported at the end:

- memory (RSS, MiB) of each process at the start of the soak window, at its end, and the peak;
- **commands lost**: the commands the run's client published (every message carries the
  sender's running count ``n``, so the listener proves it saw them all: ``listener_gaps``),
  less those the server took (its ``stats`` queryable: ``commands`` + ``refused`` +
  ``bad_packets``, read once the run has stopped); must be 0;
- **watchdog stops**: the server's ``watchdog_stops`` counter, the WATCHDOG events heard, and
  the run record's WATCHDOG events; must be 0;
- the run's steps, captures and collisions, and each viewer's frames per second. ::

    hsoc bench soak --minutes 30               # the soak (docs/PERFORMANCE.md)
    hsoc bench soak --minutes 30 --router      # the same through an hsoc router
    hsoc bench soak --seconds 20 --json        # a smoke run
"""

from __future__ import annotations

import asyncio
import contextlib
import importlib.util
import json
import multiprocessing as mp
import os
import queue
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, TextIO

ROOT = Path(__file__).resolve().parents[2]
ROBOT = "r1"
DAEMON = "soak"
TOKEN = "soak:soak-bench-token"
#: Commands the server does not count in ``stats.commands`` (control hand-over).
_CONTROL_CMDS = ("OPEN", "CLOSE")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def rss_kib(pid: int) -> int | None:
    """Resident memory of a process in KiB (``VmRSS`` of /proc/<pid>/status), None if gone."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except (OSError, ValueError, IndexError):
        return None
    return None


def cpu_s(pid: int) -> float | None:
    """User + system CPU seconds of a process (Linux /proc), None if gone."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except (OSError, IndexError):
        return None
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


# ---------------------------------------------------------------- the viewers (spawned process)


async def _viewer(url: str, stop: Any, out: dict[str, Any], ready: asyncio.Event) -> None:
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


def _viewers_main(url: str, n: int, stop: Any, conn: Any) -> None:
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


# ---------------------------------------------------------------- listening on the robot's keys


class _Listener:
    """The robot's command and event samples, queued by tiny callbacks, tallied by :meth:`drain`."""

    def __init__(self, session: Any, rid: str, client_prefix: str) -> None:
        from hsoc.protocol import keys

        self.prefix = client_prefix
        self._q: queue.SimpleQueue[tuple[str, bytes]] = queue.SimpleQueue()
        self.messages = 0
        self.commands = 0  # individual commands of the run's clients, OPEN/CLOSE aside
        self.control_cmds = 0
        self.other_clients = 0  # messages of other senders (the dashboard, a stray client)
        self.bad = 0
        self.seq: dict[str, tuple[int, int, int]] = {}  # client -> (first n, last n, seen)
        self.events: dict[str, int] = {}
        self.notes: list[dict[str, Any]] = []  # the first refusals and watchdog stops, as heard
        self.refused_control = 0  # refusals of an OPEN/CLOSE (the server counts them as refused)
        self._subs = [
            session.declare_subscriber(keys.cmd(rid), lambda s: self._q.put(("c", _bytes(s)))),
            session.declare_subscriber(keys.event(rid), lambda s: self._q.put(("e", _bytes(s)))),
        ]

    def drain(self) -> None:
        from hsoc.protocol import Command, CommandBatch, Event, ProtocolError, decode

        while True:
            try:
                what, data = self._q.get_nowait()
            except queue.Empty:
                return
            try:
                p = decode(data)
            except ProtocolError:
                self.bad += 1
                continue
            if what == "e" and isinstance(p, Event):
                self.events[str(p.kind)] = self.events.get(str(p.kind), 0) + 1
                if p.kind == "refused" and p.data.get("cmd") in _CONTROL_CMDS:
                    self.refused_control += 1
                if p.kind in ("refused", "watchdog") and len(self.notes) < 20:
                    self.notes.append({"kind": str(p.kind), "t": p.t, **p.data})
                continue
            if not isinstance(p, Command | CommandBatch):
                continue
            if not p.client.startswith(self.prefix):
                self.other_clients += 1
                continue
            self.messages += 1
            first, last, seen = self.seq.get(p.client, (p.n, p.n - 1, 0))
            self.seq[p.client] = (min(first, p.n), max(last, p.n), seen + 1)
            for c in p.commands() if isinstance(p, CommandBatch) else [p]:
                if c.cmd.name in _CONTROL_CMDS:
                    self.control_cmds += 1
                else:
                    self.commands += 1

    @property
    def gaps(self) -> int:
        """Messages of the run's clients the listener missed (holes in their running count)."""
        return sum(last - first + 1 - seen for first, last, seen in self.seq.values())

    def close(self) -> None:
        for s in self._subs:
            s.undeclare()


def _bytes(sample: Any) -> bytes:
    return bytes(sample.payload.to_bytes())


# ---------------------------------------------------------------- the soak


def _ask(session: Any, key: str, payload: bytes | None = None, timeout: float = 15.0) -> bytes:
    """The first ok reply's bytes; RuntimeError with the error reply or without any reply."""
    from hsoc.protocol.runs import RunError, decode_run

    for r in session.get(key, payload=payload, timeout=timeout):
        if r.ok is not None:
            return bytes(r.ok.payload.to_bytes())
        err = decode_run(r.err.payload.to_bytes(), RunError)
        raise RuntimeError(f"{key}: {err.code}: {err.message}")
    raise RuntimeError(f"{key}: no reply within {timeout:.0f} s")


def _wait(what: str, ok: Any, timeout: float, procs: dict[str, subprocess.Popen[bytes]]) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        for name, p in procs.items():
            if p.poll() is not None:
                raise RuntimeError(f"{name} exited with {p.returncode} while waiting for {what}")
        with contextlib.suppress(Exception):
            if ok():
                return
        time.sleep(0.3)
    raise RuntimeError(f"{what}: not within {timeout:.0f} s")


def _wait_port(port: int, timeout: float = 20.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.1)
    raise RuntimeError(f"nothing listens on port {port} after {timeout:.0f} s")


def web_available() -> str | None:
    """None if the dashboard and the viewers can run here, else why not."""
    for mod in ("fastapi", "uvicorn", "websockets"):  # the dashboard and the viewers
        if importlib.util.find_spec(mod) is None:
            return f"the Python package {mod!r} (an hsoc dependency) is not installed"
    if importlib.util.find_spec("hsoc.web.app") is None:
        return "the dashboard (web/app.py) is not part of this build"
    return None


def run_soak(
    seconds: float,
    viewers: int = 5,
    sample_s: float = 60.0,
    world: str = "clutter30",
    router: bool = False,
    progress: TextIO | None = sys.stderr,
) -> dict[str, Any]:
    """Run the soak for ``seconds`` of real time; the result as a JSON-ready dict."""
    from hsoc.protocol import keys
    from hsoc.protocol.runs import (
        MAX_STEPS,
        ClientStatus,
        RunRecord,
        RunRequest,
        RunStarted,
        RunStop,
        RunStopped,
        decode_run,
        encode_run,
    )
    from hsoc.protocol.zconf import ZenohOptions, open_session

    def say(msg: str) -> None:
        if progress is not None:
            progress.write(f"hsoc bench soak: {msg}\n")
            progress.flush()

    skip_web = web_available() if viewers > 0 else "no viewers asked for"
    if skip_web and viewers > 0:
        say(f"no dashboard viewers: {skip_web}")
    tmp = Path(tempfile.mkdtemp(prefix="hsoc-soak-"))
    port = _free_port()
    ep = f"tcp/127.0.0.1:{port}"
    # peer to peer: the server listens, the others connect; via a router: all are its clients
    via = ("--zenoh-mode", "client", "--connect", ep) if router else ("--connect", ep)
    hport = _free_port()
    procs: dict[str, subprocess.Popen[bytes]] = {}
    logs: list[Any] = []

    def start(name: str, *args: str) -> None:
        f = open(tmp / f"{name}.log", "wb")  # noqa: SIM115 (closed in finally)
        logs.append(f)
        procs[name] = subprocess.Popen(
            [sys.executable, "-m", "hsoc", *args],
            cwd=ROOT,
            stdout=f,
            stderr=subprocess.STDOUT,
            start_new_session=True,
            env={**os.environ, "HSOC_DATA": str(tmp / "data")},
        )

    session = None
    listener = None
    vproc = None
    vstop = None
    parent = None
    try:
        if router:
            start("router", "router", "--listen", ep)
            _wait_port(port)
        start(
            "server", "server", "sim", "--robot", ROBOT, "--world", world, "--ranger", "laser",
            "--model", "ideal", "--clock", "realtime",
            *(via if router else ("--listen", ep)),
        )  # fmt: skip
        start(
            "client", "daemon", "--name", DAEMON, "--robots", ROBOT,
            "--data-dir", str(tmp / "data"), *via,
        )  # fmt: skip
        if not skip_web:
            start("web", "web", "--port", str(hport), "--token", TOKEN, *via)
            # every fork before this process opens its zenoh session
            ctx = mp.get_context("spawn")
            vstop = ctx.Event()
            parent, child = ctx.Pipe(duplex=False)
            url = f"ws://127.0.0.1:{hport}/ws/robots/{ROBOT}?ack=1"
            vproc = ctx.Process(target=_viewers_main, args=(url, viewers, vstop, child))
            vproc.start()
            child.close()
        if router:
            session = open_session(ZenohOptions(mode="client", connect=[ep]))
        else:
            session = open_session(ZenohOptions(listen=[], connect=[ep]))
        listener = lis = _Listener(session, ROBOT, f"{DAEMON}.")
        s = session
        _wait(
            "the client daemon",
            lambda: decode_run(_ask(s, keys.client_status(DAEMON), timeout=1.0), ClientStatus),
            60,
            procs,
        )
        req = RunRequest(
            robot=ROBOT, controller="cm", seed=0, steps=MAX_STEPS, learning=True,
            until_done=False, operator="hsoc bench soak",
        )  # fmt: skip
        run_id = decode_run(_ask(s, keys.run_start(DAEMON), encode_run(req)), RunStarted).run_id
        path = "through an hsoc router" if router else "peer to peer"
        say(f"run {run_id} started (cm, learning, {world}, laser, 10 Hz, {path}); logs in {tmp}")
        if parent is not None and vproc is not None:
            if not parent.poll(60) or parent.recv() != "ready":
                raise RuntimeError(f"the {viewers} viewers did not get a frame within 60 s")
            say(f"{viewers} dashboard viewers connected")
        pids = {name: p.pid for name, p in procs.items()}
        if vproc is not None and vproc.pid is not None:
            pids["viewers"] = vproc.pid
        samples: list[dict[str, Any]] = []

        def sample() -> dict[str, Any]:
            lis.drain()
            st = decode_run(_ask(s, keys.client_status(DAEMON), timeout=5.0), ClientStatus)
            run = next((a for a in st.running if a.run_id == run_id), None)
            if run is None:
                raise RuntimeError(f"run {run_id} is no longer running (client status {st})")
            rec: dict[str, Any] = {
                "t": round(time.monotonic() - t0, 1),
                "rss_kib": {n: rss_kib(pid) for n, pid in pids.items()},
                "step": run.step,
                "captures": run.captures,
                "collisions": run.collisions,
            }
            samples.append(rec)
            mib = "  ".join(
                f"{n} {v / 1024:.1f}" for n, v in rec["rss_kib"].items() if v is not None
            )
            say(
                f"t={rec['t']:.0f}s step {run.step} captures {run.captures} collisions "
                f"{run.collisions}; RSS MiB: {mib}"
            )
            for n, p in procs.items():
                if p.poll() is not None:
                    raise RuntimeError(f"{n} exited with {p.returncode} during the soak")
            return rec

        t0 = time.monotonic()
        cpu0 = {n: cpu_s(pid) for n, pid in pids.items()}
        sample()
        end = t0 + seconds
        while True:
            now = time.monotonic()
            if now >= end:
                break
            time.sleep(min(sample_s, end - now))
            sample()
        span = time.monotonic() - t0
        cpu1 = {n: cpu_s(pid) for n, pid in pids.items()}
        viewer_results: list[dict[str, Any]] = []
        if vstop is not None and parent is not None and vproc is not None:
            vstop.set()
            if parent.poll(30):
                viewer_results = parent.recv()
            vproc.join(timeout=30)
        stopped = decode_run(
            _ask(s, keys.run_stop(DAEMON), encode_run(RunStop(run_id=run_id))), RunStopped
        )
        time.sleep(1.0)  # the run's last commands reach the server and the listener
        listener.drain()
        stats = msgpack_map(_ask(s, keys.stats(ROBOT), timeout=5.0))
        record = decode_run(_ask(s, keys.run_record(DAEMON, run_id)), RunRecord)
        # what the server took of the non-control commands: applied, refused (with a reason,
        # e.g. a STOP after the run released control) or bad
        refused = int(stats["refused"]) - listener.refused_control
        taken = int(stats["commands"]) + refused + int(stats["bad_packets"])
        sent = listener.commands
        first, last = samples[0], samples[-1]
        mem: dict[str, dict[str, float | None]] = {}
        for n in pids:
            c0, c1 = cpu0[n], cpu1[n]
            mem[n] = {
                "start_mib": _mib(first["rss_kib"][n]),
                "end_mib": _mib(last["rss_kib"][n]),
                "peak_mib": _mib(max((x["rss_kib"][n] or 0) for x in samples)),
                "cpu_pct": None if c0 is None or c1 is None else round((c1 - c0) / span * 100, 1),
            }
        result: dict[str, Any] = {
            "seconds": round(span, 1),
            "cycle_ms": 100,
            "world": world,
            "ranger": "laser",
            "router": router,
            "viewers": viewers if not skip_web else 0,
            "viewers_skipped": skip_web if viewers > 0 else None,
            "cpus": os.cpu_count(),
            "loadavg_1min": round(os.getloadavg()[0], 2),
            "run": {
                "run_id": run_id,
                "status": stopped.status,
                "steps": record.summary.steps,
                "captures": record.summary.captures,
                "collisions": record.summary.collisions,
                "server_losses": record.summary.server_losses,
                "events": len(record.events),
                "metrics_watchdog_stops": record.metrics.get("watchdog_stops"),
                "metrics_refused": record.metrics.get("refused"),
            },
            "memory": mem,
            "commands": {
                "sent": sent,
                "messages": listener.messages,
                "control": listener.control_cmds,
                "listener_gaps": listener.gaps,
                "server_commands": int(stats["commands"]),
                "server_refused": int(stats["refused"]),
                "refused_control": listener.refused_control,
                "server_bad_packets": int(stats["bad_packets"]),
                "other_senders": listener.other_clients,
                "lost": sent - taken,
                "latency_p50_us": stats.get("latency_p50_us"),
                "latency_p99_us": stats.get("latency_p99_us"),
            },
            "watchdog": {
                "server_stops": int(stats["watchdog_stops"]),
                "events": listener.events.get("watchdog", 0),
                "record_events": sum(1 for e in record.events if e.kind == "watchdog"),
            },
            "events_heard": dict(sorted(listener.events.items())),
            "refusals_and_stops": listener.notes,
            "viewer_results": viewer_results,
            "samples": samples,
        }
        result["watchdog_stops"] = max(result["watchdog"].values())
        result["commands_lost"] = max(0, result["commands"]["lost"]) + listener.gaps
        result["viewer_drops"] = sum(v["drops"] for v in viewer_results)
        return result
    except BaseException:
        for f in logs:
            f.flush()
        if progress is not None:
            for name in procs:
                tail = (tmp / f"{name}.log").read_text(errors="replace")[-1500:]
                progress.write(f"--- {name} log (tail) ---\n{tail}\n")
        raise
    finally:
        if listener is not None:
            listener.close()
        if session is not None:
            session.close()
        if vstop is not None:
            vstop.set()
        if vproc is not None:
            vproc.join(timeout=10)
            if vproc.is_alive():
                vproc.terminate()
                vproc.join(timeout=5)
        for p in reversed(list(procs.values())):
            if p.poll() is None:
                p.terminate()
            try:
                p.wait(timeout=15)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        for f in logs:
            f.close()
        shutil.rmtree(tmp, ignore_errors=True)


def msgpack_map(data: bytes) -> dict[str, Any]:
    import msgpack

    m = msgpack.unpackb(data)
    if not isinstance(m, dict):
        raise RuntimeError("the server's stats reply is not a map")
    return m


def _mib(kib: int | None) -> float | None:
    return None if kib is None else round(kib / 1024, 1)


def _fmt_mib(v: float | None) -> str:
    return "gone" if v is None else f"{v:.1f} MiB"


def print_table(r: dict[str, Any], out: TextIO) -> None:
    run = r["run"]
    path = "through an hsoc router" if r.get("router") else "peer to peer"
    out.write(
        f"hsoc bench soak: {r['seconds'] / 60:.1f} min real time, cm learning on {r['world']} "
        f"(laser, 10 Hz, {path}), {r['viewers']} dashboard viewers\n"
    )
    if r.get("viewers_skipped"):
        out.write(f"  viewers skipped: {r['viewers_skipped']}\n")
    out.write(
        f"  run {run['run_id']}: {run['steps']} steps, {run['captures']} captures, "
        f"{run['collisions']} collisions, server losses {run['server_losses']}\n"
    )
    out.write(f"  {'process':10} {'RSS start':>10} {'RSS end':>10} {'peak':>10} {'CPU':>7}\n")
    for n, m in r["memory"].items():
        cpu = "–" if m["cpu_pct"] is None else f"{m['cpu_pct']:.1f}%"
        a, b, c = (_fmt_mib(m[k]) for k in ("start_mib", "end_mib", "peak_mib"))
        out.write(f"  {n:10} {a:>10} {b:>10} {c:>10} {cpu:>7}\n")
    c = r["commands"]
    out.write(
        f"  commands: {c['sent']} sent ({c['messages']} messages, listener gaps "
        f"{c['listener_gaps']}), server took {c['server_commands']} "
        f"(+{c['server_refused'] - c['refused_control']} refused, {c['server_bad_packets']} "
        f"bad): lost {r['commands_lost']}\n"
    )
    w = r["watchdog"]
    out.write(
        f"  watchdog stops: {r['watchdog_stops']} (server counter {w['server_stops']}, events "
        f"{w['events']}, run record {w['record_events']})\n"
    )
    for i, v in enumerate(r["viewer_results"]):
        out.write(
            f"  viewer {i + 1}: {v['fps']:.2f} frames/s, {v['window_frames']} frames, "
            f"{v['connects']} connection(s), {v['drops']} drop(s)\n"
        )


def main_soak(
    seconds: float, viewers: int, sample_s: float | None, as_json: bool, router: bool = False
) -> int:
    if seconds <= 0:
        print("hsoc: bench soak: the duration must be positive", file=sys.stderr)
        return 2
    if viewers < 0:
        print("hsoc: bench soak: --viewers must be >= 0", file=sys.stderr)
        return 2
    every = sample_s if sample_s is not None else min(60.0, max(1.0, seconds / 10))
    try:
        result = run_soak(seconds, viewers, every, router=router)
    except RuntimeError as e:
        print(f"hsoc: bench soak failed: {e}", file=sys.stderr)
        return 1
    if as_json:
        print(json.dumps(result))
    else:
        print_table(result, sys.stdout)
    ok = result["commands_lost"] == 0 and result["watchdog_stops"] == 0
    return 0 if ok else 1
