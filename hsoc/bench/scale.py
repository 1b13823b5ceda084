"""``hsoc bench scale``: how many robots one simulator process steps in real time, and what a
router costs the control loop.

1. **Robots in real time.** One process (``server/multi.py``) serves N robots with 361-beam SICK
   lasers at 10 Hz real time, every robot driving its own arc (setpoints given at the start, the
   watchdog off), while a viewer in another process subscribes to every robot's SIP and scan, so
   every cycle's telemetry really leaves the process. The loop's work per cycle (handle commands,
   move, cast, publish) is timed; N passes while its p99 stays under the 100 ms period. N grows
   until it fails; the figure is the largest N that passed. Separate worlds (clutter30, each robot
   alone) and a shared one (robots see and block each other) are measured, and the largest
   separate-world N once more with the batched ray cast off (the in-run baseline).
2. **SIP->command latency through a router.** The lockstep OA loop of ``hsoc bench perf`` with
   server and client in two processes, peer to peer and then both in zenoh client mode through one
   ``hsoc router`` process; p50/p99 from the server's stats queryable.

::

    hsoc bench scale            # about 5 minutes
    hsoc bench scale --quick    # a smoke run
    hsoc bench scale --json
"""

from __future__ import annotations

import subprocess
import sys
import threading
import time
from typing import IO, Any

import zenoh

from hsoc.bench.procs import free_port
from hsoc.protocol.zconf import ZenohOptions, open_session

#: The 10 Hz SIP cycle of a Pioneer: the real-time budget per cycle.
PERIOD_S = 0.1
#: Robot counts tried in order (until one fails).
LADDER = (25, 50, 100, 150, 200, 250, 300, 400, 500, 700)
QUICK_LADDER = (10, 50)
#: A trial passes while at most this share of its cycles overran the period.
MAX_OVERRUN_SHARE = 0.01


# ---------------------------------------------------------------- the viewer process


def viewer_main(endpoint: str) -> None:
    """Subscribe to every robot's SIP and scans; print how many arrived when stdin closes."""
    session = open_session(ZenohOptions(listen=[], connect=[endpoint]))
    counts = {"sip": 0, "ranges": 0}

    def on_sip(_: zenoh.Sample) -> None:
        counts["sip"] += 1

    def on_ranges(_: zenoh.Sample) -> None:
        counts["ranges"] += 1

    subs = [
        session.declare_subscriber("hsoc/robot/*/sip", on_sip),
        session.declare_subscriber("hsoc/robot/*/ranges/*", on_ranges),
    ]
    try:
        print("ready", flush=True)
        for line in sys.stdin:
            if line.strip() == "count":
                print(f"{counts['sip']} {counts['ranges']}", flush=True)
    finally:
        for s in subs:
            s.undeclare()
        session.close()


class _Viewer:
    def __init__(self, endpoint: str) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "hsoc.bench.scale", "viewer", endpoint],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
        )
        assert self.proc.stdout is not None
        if self.proc.stdout.readline().strip() != "ready":
            raise RuntimeError("the viewer process did not start")

    def count(self) -> tuple[int, int]:
        assert self.proc.stdin is not None and self.proc.stdout is not None
        self.proc.stdin.write("count\n")
        self.proc.stdin.flush()
        sip, ranges = self.proc.stdout.readline().split()
        return int(sip), int(ranges)

    def close(self) -> None:
        if self.proc.stdin is not None:
            self.proc.stdin.close()
        try:
            self.proc.wait(10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(10)


# ---------------------------------------------------------------- robots in real time


def trial(
    session: zenoh.Session,
    viewer: _Viewer,
    n: int,
    seconds: float,
    shared: bool,
    batch: bool = True,
    world: str = "clutter30",
) -> dict[str, Any]:
    """Serve ``n`` laser robots at 10 Hz for ``seconds``; the loop's work per cycle."""
    from hsoc.protocol import Cmd, Command
    from hsoc.server.multi import MultiSimServer, make_sims
    from hsoc.server.sim import load_world

    sims = make_sims(load_world(world), n, shared=shared, ranger="laser", model="ideal")
    for k, sim in enumerate(sims.values()):  # every robot its own arc
        sim.apply(Command(Cmd.VEL, 0.2 + 0.3 * ((k * 7) % 11) / 10))
        sim.apply(Command(Cmd.RVEL, 0.4 * (((k * 5) % 9) - 4) / 4))
    server = MultiSimServer(
        session, sims, clock="realtime", watchdog=0.0, shared=shared, batch=batch
    )
    stop = threading.Event()
    t = threading.Thread(target=server.run, args=(stop,), name="multi-sim", daemon=True)
    t.start()
    time.sleep(1.0)  # warm-up: declarations, the viewer's interest, first casts
    server.reset_cycle_stats()
    c0 = server.cycles
    s0, _ = viewer.count()
    t0 = time.monotonic()
    time.sleep(seconds)
    elapsed = time.monotonic() - t0
    s1, _ = viewer.count()
    cycles = server.cycles - c0
    stats = server.cycle_stats()
    stop.set()
    t.join(10)
    p99 = float(stats.get("work_p99_ms", float("inf")))
    overruns = int(stats.get("overruns", 0))
    return {
        "robots": n,
        "shared": shared,
        "batch": batch,
        "cycles": cycles,
        "cycle_rate_hz": round(cycles / elapsed, 2),
        "work_p50_ms": stats.get("work_p50_ms"),
        "work_p99_ms": p99,
        "work_max_ms": stats.get("work_max_ms"),
        "overruns": overruns,
        "viewer_sips_per_s": round((s1 - s0) / elapsed),
        "passed": p99 < PERIOD_S * 1e3 and overruns <= MAX_OVERRUN_SHARE * max(cycles, 1),
    }


def bench_robots(seconds: float, ladder: tuple[int, ...], out: IO[str] | None) -> dict[str, Any]:
    port = free_port()
    session = open_session(ZenohOptions(listen=[f"tcp/127.0.0.1:{port}"], connect=[]))
    viewer = _Viewer(f"tcp/127.0.0.1:{port}")
    figures: dict[str, Any] = {"trials": []}
    try:
        for shared in (False, True):
            best = 0
            for n in ladder:
                r = trial(session, viewer, n, seconds, shared)
                figures["trials"].append(r)
                if out is not None:
                    print(f"  {_describe(r)}", file=out, flush=True)
                if not r["passed"]:
                    break
                best = n
            figures["max_robots_shared" if shared else "max_robots_separate"] = best
        best = figures["max_robots_separate"]
        if best:
            r = trial(session, viewer, best, seconds, shared=False, batch=False)
            figures["trials"].append(r)
            figures["unbatched_work_p99_ms_at_max"] = r["work_p99_ms"]
            if out is not None:
                print(f"  {_describe(r)}", file=out, flush=True)
    finally:
        viewer.close()
        session.close()
    return figures


def _describe(r: dict[str, Any]) -> str:
    world = "shared" if r["shared"] else "separate"
    cast = "" if r["batch"] else ", unbatched"
    verdict = "ok" if r["passed"] else "FAILS"
    return (
        f"{r['robots']:4d} robots ({world}{cast}): work p50 {r['work_p50_ms']} ms, "
        f"p99 {r['work_p99_ms']} ms, max {r['work_max_ms']} ms, {r['cycle_rate_hz']} Hz, "
        f"overruns {r['overruns']}/{r['cycles']}, viewer {r['viewer_sips_per_s']} SIPs/s  {verdict}"
    )


# ---------------------------------------------------------------- the batched cast alone


def bench_cast(n: int = 100, rounds: int = 30, world: str = "clutter30") -> dict[str, Any]:
    """One cycle's laser casts for ``n`` robots: batched (one call) against one call per robot."""
    import math

    import numpy as np

    from hsoc.server.sim import load_world
    from hsoc.server.sim.batch import cast_many
    from hsoc.server.sim.rangers import LASER_ANGLES_DEG, LASER_MAX_RANGE
    from hsoc.server.sim.raycast import cast, prepare_beams, prepare_segments

    w = load_world(world)
    segs = prepare_segments(w.segments)
    beams = prepare_beams(np.radians(LASER_ANGLES_DEG))
    rng = np.random.default_rng(0)
    poses: list[tuple[float, float, float]] = []
    while len(poses) < n:
        x, y = rng.uniform(0.3, w.size[0] - 0.3), rng.uniform(0.3, w.size[1] - 0.3)
        if w.free(np.array([[x, y]]), w.robot_radius)[0]:
            poses.append((float(x), float(y), float(rng.uniform(-math.pi, math.pi))))
    arr = np.array(poses)

    def best(fn: Any) -> float:
        times = []
        for _ in range(rounds):
            t0 = time.perf_counter()
            fn()
            times.append(time.perf_counter() - t0)
        return min(times) * 1e3

    batched = best(lambda: cast_many(arr, beams, segs, LASER_MAX_RANGE))
    single = best(lambda: [cast(p, beams, segs, LASER_MAX_RANGE, False) for p in poses])
    return {
        "cast_robots": n,
        "cast_batched_ms": round(batched, 2),
        "cast_one_by_one_ms": round(single, 2),
    }


# ---------------------------------------------------------------- latency through a router


def _start(*args: str) -> subprocess.Popen[bytes]:
    return subprocess.Popen(
        [sys.executable, "-m", "hsoc", *args],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )


def _wait_port(port: int, timeout: float = 10.0) -> None:
    import socket

    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.05)
    raise RuntimeError(f"nothing listens on port {port}")


def bench_latency(steps: int) -> dict[str, Any]:
    """The lockstep OA loop, two processes: peer to peer, then through one router."""
    from hsoc.bench.perf import _loop

    lock = ("server", "sim", "--robot", "bench", "--world", "clutter30", "--clock", "lockstep")
    out: dict[str, Any] = {}
    port = free_port()
    server = _start(*lock, "--listen", f"tcp/127.0.0.1:{port}")
    try:
        session = open_session(ZenohOptions(listen=[], connect=[f"tcp/127.0.0.1:{port}"]))
        try:
            rate, stats = _loop(session, "bench", steps)
        finally:
            session.close()
    finally:
        server.terminate()
        server.wait(10)
    out["p2p_steps_per_s"] = round(rate)
    out["p2p_latency_p50_us"] = stats.get("latency_p50_us")
    out["p2p_latency_p99_us"] = stats.get("latency_p99_us")
    rport = free_port()
    router = _start("router", "--listen", f"tcp/127.0.0.1:{rport}")
    routed: subprocess.Popen[bytes] | None = None
    try:
        _wait_port(rport)
        via = ("--zenoh-mode", "client", "--connect", f"tcp/127.0.0.1:{rport}")
        routed = _start(*lock, *via)
        session = open_session(ZenohOptions(mode="client", connect=[f"tcp/127.0.0.1:{rport}"]))
        try:
            rate, stats = _loop(session, "bench", steps)
        finally:
            session.close()
    finally:
        for p in (routed, router):
            if p is not None:
                p.terminate()
                p.wait(10)
    out["router_steps_per_s"] = round(rate)
    out["router_latency_p50_us"] = stats.get("latency_p50_us")
    out["router_latency_p99_us"] = stats.get("latency_p99_us")
    return out


def run_scale(quick: bool = False, out: IO[str] | None = sys.stdout) -> dict[str, Any]:
    seconds = 3.0 if quick else 12.0
    ladder = QUICK_LADDER if quick else LADDER
    figures: dict[str, Any] = {"quick": quick, "period_ms": PERIOD_S * 1e3, "seconds": seconds}
    t0 = time.perf_counter()
    if out is not None:
        print("robots with 361-beam lasers stepped in real time at 10 Hz, one process", file=out)
    cast = bench_cast(rounds=5 if quick else 30)
    figures.update(cast)
    if out is not None:
        print(
            f"  the laser casts of {cast['cast_robots']} robots, one cycle (best of rounds): "
            f"batched {cast['cast_batched_ms']} ms, one by one {cast['cast_one_by_one_ms']} ms",
            file=out,
        )
    figures.update(bench_robots(seconds, ladder, out))
    if out is not None:
        print(f"  ({time.perf_counter() - t0:.0f} s)", file=out)
        print("SIP->command latency, lockstep OA loop, two processes", file=out)
    t0 = time.perf_counter()
    lat = bench_latency(1000 if quick else 5000)
    figures.update(lat)
    if out is not None:
        for k, v in lat.items():
            print(f"  {k:32s} {v:>10}", file=out)
        print(f"  ({time.perf_counter() - t0:.0f} s)", file=out)
        for k in ("max_robots_separate", "max_robots_shared", "unbatched_work_p99_ms_at_max"):
            print(f"  {k:32s} {figures.get(k)!s:>10}", file=out)
    return figures


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] == "viewer":
        viewer_main(sys.argv[2])
    else:
        raise SystemExit("usage: python -m hsoc.bench.scale viewer ENDPOINT (hsoc bench scale)")
