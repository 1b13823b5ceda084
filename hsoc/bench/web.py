"""The dashboard under load: many WebSocket viewers on one realtime robot (``hsoc bench web``).

Processes (all real, all on loopback): a simulator ``hsoc server sim`` at 10 Hz, a controller
``hsoc client`` that keeps it moving (and publishes run telemetry, so frames carry plot data), the
dashboard ``hsoc web``, and the viewers: ``N`` WebSocket clients in one spawned process (asyncio).
This process only watches: it records the arrival time of every SIP (a zenoh subscriber) and reads
the dashboard's CPU time from /proc.

Phases, each ``seconds`` long: no viewer; ``N`` viewers; ``N - 1`` viewers and one slow viewer
that takes a second over each frame. Viewers acknowledge frames as the dashboard's page does.
Reported: frames/s per viewer, the SIP period seen by a subscriber (the robot loop's cycle
jitter: |period - cycle|, p50/p99/max), the dashboard's CPU (% of one core), bytes per frame. ::

    hsoc bench web                   # 20 viewers, 20 s per phase
    hsoc bench web --quick --json    # a smoke run: 5 s per phase
"""

from __future__ import annotations

import asyncio
import itertools
import json
import multiprocessing as mp
import os
import statistics
import subprocess
import sys
import threading
import time
import urllib.request
from pathlib import Path
from typing import Any, TextIO

from hsoc.bench.procs import free_port

ROOT = Path(__file__).resolve().parents[2]
CYCLE_S = 0.1


def _hsoc(*args: str) -> subprocess.Popen[bytes]:
    return subprocess.Popen(
        [sys.executable, "-m", "hsoc", *args],
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )


def _cpu_s(pid: int) -> float:
    """User + system CPU seconds of a process (Linux /proc)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


# ---------------------------------------------------------------- the viewers (spawned process)


async def _viewer(url: str, seconds: float, slow: bool, out: dict[str, Any]) -> None:
    import websockets

    frames = 0
    nbytes = 0
    async with websockets.connect(url, max_size=2**24) as ws:
        t0 = time.monotonic()
        first = True
        while True:
            left = seconds - (time.monotonic() - t0)
            if left <= 0:
                break
            try:
                raw = await asyncio.wait_for(ws.recv(), timeout=left)
            except TimeoutError:
                break
            msg = raw if isinstance(raw, str) else raw.decode()
            if first:  # the snapshot
                first = False
                continue
            frames += 1
            nbytes += len(msg)
            if slow:
                await asyncio.sleep(1.0)  # a page that takes a second to draw each frame
            # acknowledge, as the dashboard's page does (frames begin {"type":"frame","n":N,)
            i = msg.find('"n":')
            if i >= 0:
                await ws.send('{"ack":' + msg[i + 4 : msg.index(",", i)] + "}")
        out["fps"] = frames / seconds
        out["bytes_per_frame"] = nbytes / frames if frames else 0


def _viewers_main(url: str, n: int, seconds: float, slow: int, conn: Any) -> None:
    async def run() -> list[dict[str, Any]]:
        outs: list[dict[str, Any]] = [{"slow": i < slow} for i in range(n)]
        await asyncio.gather(*(_viewer(url, seconds, o["slow"], o) for o in outs))
        return outs

    conn.send(asyncio.run(run()))
    conn.close()


# ---------------------------------------------------------------- the measurement


class _SipClock:
    """Arrival times of the robot's SIPs at a zenoh subscriber in this process."""

    def __init__(self, session: Any, rid: str) -> None:
        from hsoc.protocol import keys

        self.times: list[float] = []
        self._on = False
        self._lock = threading.Lock()

        def on_sip(_: Any) -> None:
            if self._on:
                t = time.perf_counter()
                with self._lock:
                    self.times.append(t)

        self._sub = session.declare_subscriber(keys.sip(rid), on_sip)

    def start(self) -> None:
        with self._lock:
            self.times = []
        self._on = True

    def stop(self) -> dict[str, float]:
        self._on = False
        with self._lock:
            ts = list(self.times)
        periods = [b - a for a, b in itertools.pairwise(ts)]
        if len(periods) < 2:
            return {"sips": len(ts)}
        jit = sorted(abs(p - CYCLE_S) * 1000 for p in periods)
        return {
            "sips": len(ts),
            "period_mean_ms": round(statistics.fmean(periods) * 1000, 2),
            "jitter_p50_ms": round(jit[len(jit) // 2], 2),
            "jitter_p99_ms": round(jit[min(len(jit) - 1, int(len(jit) * 0.99))], 2),
            "jitter_max_ms": round(jit[-1], 2),
        }

    def close(self) -> None:
        self._sub.undeclare()


def _server_stats(session: Any, rid: str, reset: bool) -> dict[str, Any]:
    """The robot server's stats; with ``reset``, its latency and lateness windows start anew."""
    import msgpack

    from hsoc.protocol import keys

    for reply in session.get(keys.stats_reset(rid) if reset else keys.stats(rid), timeout=5.0):
        if reply.ok is not None:
            data = msgpack.unpackb(reply.ok.payload.to_bytes())
            if isinstance(data, dict):
                return data
    raise RuntimeError(f"robot {rid!r}: no stats reply")


def _phase(
    clock: _SipClock,
    web_pid: int,
    ws_url: str,
    viewers: int,
    slow: int,
    seconds: float,
    session: Any = None,
) -> dict[str, Any]:
    proc = None
    parent = None
    if viewers:
        ctx = mp.get_context("spawn")  # never fork a process that holds a zenoh session
        parent, child = ctx.Pipe(duplex=False)
        proc = ctx.Process(target=_viewers_main, args=(ws_url, viewers, seconds, slow, child))
        proc.start()
        time.sleep(1.5)  # the viewers connect and take their snapshots
    cpu0, t0 = _cpu_s(web_pid), time.monotonic()
    if session is not None:
        _server_stats(session, "r1", reset=True)
    clock.start()
    time.sleep(seconds if not viewers else max(0.5, seconds - 1.5))
    sips = clock.stop()
    cpu = (_cpu_s(web_pid) - cpu0) / (time.monotonic() - t0) * 100
    out: dict[str, Any] = {"viewers": viewers, "slow_viewers": slow, **sips}
    if session is not None:  # the loop's own jitter: how late its cycles started
        st = _server_stats(session, "r1", reset=False)
        for k in ("cycle_late_p50_ms", "cycle_late_p99_ms", "cycle_late_max_ms"):
            if k in st:
                out["server_" + k] = st[k]
    out["web_cpu_pct"] = round(cpu, 1)
    if proc is not None and parent is not None:
        results = parent.recv() if parent.poll(seconds + 30) else []
        proc.join(timeout=30)
        normal = sorted(r["fps"] for r in results if not r["slow"])
        stalled = [r["fps"] for r in results if r["slow"]]
        if normal:
            out["fps_min"] = round(normal[0], 2)
            out["fps_median"] = round(statistics.median(normal), 2)
            out["fps_max"] = round(normal[-1], 2)
            out["fps_each"] = [round(f, 2) for f in normal]
            out["bytes_per_frame"] = round(
                statistics.fmean(r["bytes_per_frame"] for r in results if not r["slow"])
            )
        if stalled:
            out["stalled_viewer_fps"] = [round(f, 2) for f in stalled]
    return out


def run_web_bench(
    viewers: int = 20, seconds: float = 20.0, out: TextIO | None = sys.stdout
) -> dict[str, Any]:
    from hsoc.protocol.zconf import ZenohOptions, open_session

    zport, hport = free_port(), free_port()
    ep = f"tcp/127.0.0.1:{zport}"
    procs = [_hsoc("server", "sim", "--robot", "r1", "--world", "clutter30", "--listen", ep)]
    session = None
    try:
        time.sleep(1.0)
        procs.append(
            _hsoc(
                "client", "--robot", "r1", "--controller", "cm", "--steps", "1000000",
                "--keep-going", "--connect", ep, "--name", "bench-driver",
            )
        )  # fmt: skip
        web = _hsoc("web", "--port", str(hport), "--connect", ep, "--token", "bench:benchbench")
        procs.append(web)
        session = open_session(ZenohOptions(listen=[], connect=[ep]))
        clock = _SipClock(session, "r1")
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{hport}/api/robots", timeout=2) as r:
                    if json.loads(r.read()):
                        break
            except (OSError, ValueError):  # not listening yet (URLError is an OSError)
                pass
            time.sleep(0.2)
        else:
            raise RuntimeError("the dashboard did not come up")
        time.sleep(2.0)  # the controller is running
        ws_url = f"ws://127.0.0.1:{hport}/ws/robots/r1?ack=1"
        phases = [
            ("no viewer", _phase(clock, web.pid, ws_url, 0, 0, seconds, session)),
            (f"{viewers} viewers", _phase(clock, web.pid, ws_url, viewers, 0, seconds, session)),
            (
                f"{viewers - 1} viewers + 1 slow",
                _phase(clock, web.pid, ws_url, viewers, 1, seconds, session),
            ),
        ]
        clock.close()
        result = {
            "cycle_ms": CYCLE_S * 1000,
            "seconds_per_phase": seconds,
            "stream_hz": 10.0,
            "cpus": os.cpu_count(),
            "loadavg_1min": round(os.getloadavg()[0], 2),  # others' work on the machine too
            "phases": {name: p for name, p in phases},
        }
        if out is not None:
            _print(result, out)
        return result
    finally:
        if session is not None:
            session.close()
        for p in reversed(procs):
            p.terminate()
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


def _print(r: dict[str, Any], out: TextIO) -> None:
    out.write(
        f"hsoc bench web: robot at {r['cycle_ms']:.0f} ms cycles, stream limit "
        f"{r['stream_hz']:.0f} Hz, {r['seconds_per_phase']:.0f} s per phase\n"
    )
    hdr = (
        f"{'phase':28} {'fps min/med/max':>18} {'SIP jitter p50/p99/max':>22} "
        f"{'loop late p50/p99/max':>22} {'web CPU':>8}\n"
    )
    out.write(hdr)
    for name, p in r["phases"].items():
        fps = (
            f"{p['fps_min']:.1f}/{p['fps_median']:.1f}/{p['fps_max']:.1f}"
            if "fps_min" in p
            else "–"
        )
        jit = f"{p.get('jitter_p50_ms', 0):.1f}/{p.get('jitter_p99_ms', 0):.1f}/" + (
            f"{p.get('jitter_max_ms', 0):.1f}"
        )
        late = (
            f"{p['server_cycle_late_p50_ms']:.1f}/{p['server_cycle_late_p99_ms']:.1f}/"
            f"{p['server_cycle_late_max_ms']:.1f}"
            if "server_cycle_late_p50_ms" in p
            else "–"
        )
        out.write(f"{name:28} {fps:>18} {jit:>22} {late:>22} {p['web_cpu_pct']:>7.1f}%\n")
        if "stalled_viewer_fps" in p:
            out.write(f"{'':28} slow viewer: {p['stalled_viewer_fps'][0]:.2f} frames/s\n")
        if "bytes_per_frame" in p:
            out.write(f"{'':28} {p['bytes_per_frame']} bytes per frame\n")


def main_web(viewers: int, seconds: float, as_json: bool) -> int:
    result = run_web_bench(viewers, seconds, out=None if as_json else sys.stdout)
    if as_json:
        print(json.dumps(result))
    return 0
