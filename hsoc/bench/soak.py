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

The viewers' process is :mod:`~hsoc.bench.soak_viewers`, the listener
:mod:`~hsoc.bench.soak_listener`, the result and its table :mod:`~hsoc.bench.soak_report`; this
module starts, watches and stops the processes.
"""

from __future__ import annotations

import contextlib
import importlib.util
import json
import multiprocessing as mp
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, TextIO

from hsoc.bench.procs import cpu_s, free_port, rss_kib, wait_port
from hsoc.bench.soak_listener import Listener
from hsoc.bench.soak_report import RunEnd, Window, print_table, soak_result
from hsoc.bench.soak_viewers import viewers_main

ROOT = Path(__file__).resolve().parents[2]
ROBOT = "r1"
DAEMON = "soak"
TOKEN = "soak:soak-bench-token"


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
    """Poll ``ok()`` until it is true; RuntimeError when a process exits or after ``timeout``."""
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


def web_available() -> str | None:
    """None if the dashboard and the viewers can run here, else why not."""
    for mod in ("fastapi", "uvicorn", "websockets"):  # the dashboard and the viewers
        if importlib.util.find_spec(mod) is None:
            return f"the Python package {mod!r} (an hsoc dependency) is not installed"
    if importlib.util.find_spec("hsoc.web.app") is None:
        return "the dashboard (web/app.py) is not part of this build"
    return None


def msgpack_map(data: bytes) -> dict[str, Any]:
    """A msgpack map (the server's ``stats`` reply); RuntimeError if it is something else."""
    import msgpack

    m = msgpack.unpackb(data)
    if not isinstance(m, dict):
        raise RuntimeError("the server's stats reply is not a map")
    return m


def _say(progress: TextIO | None, msg: str) -> None:
    if progress is not None:
        progress.write(f"hsoc bench soak: {msg}\n")
        progress.flush()


# ---------------------------------------------------------------- the soak


class _Soak:
    """One soak's processes and this process's watch on them, from the start to the clean-up:
    each step of :func:`run_soak` is a method, :meth:`close` undoes whatever was started."""

    def __init__(
        self, world: str, router: bool, viewers: int, skip_web: str | None, progress: TextIO | None
    ) -> None:
        self.world, self.router, self.viewers, self.skip_web = world, router, viewers, skip_web
        self.progress = progress
        self.tmp = Path(tempfile.mkdtemp(prefix="hsoc-soak-"))
        self.port = free_port()
        self.ep = f"tcp/127.0.0.1:{self.port}"
        # peer to peer: the server listens, the others connect; via a router: all are its clients
        self.via = (
            ("--zenoh-mode", "client", "--connect", self.ep) if router else ("--connect", self.ep)
        )
        self.hport = free_port()
        self.procs: dict[str, subprocess.Popen[bytes]] = {}
        self.logs: list[Any] = []
        self.session: Any = None
        self.listener: Listener | None = None
        self.vproc: Any = None
        self.vstop: Any = None
        self.parent: Any = None
        self.run_id = ""
        self.samples: list[dict[str, Any]] = []
        self.t0 = 0.0

    def say(self, msg: str) -> None:
        _say(self.progress, msg)

    def _start(self, name: str, *args: str) -> None:
        """Start ``hsoc ARGS`` as ``name``, its output in ``name.log`` of the soak's folder."""
        f = open(self.tmp / f"{name}.log", "wb")  # noqa: SIM115 (closed in close())
        self.logs.append(f)
        self.procs[name] = subprocess.Popen(
            [sys.executable, "-m", "hsoc", *args],
            cwd=ROOT,
            stdout=f,
            stderr=subprocess.STDOUT,
            start_new_session=True,
            env={**os.environ, "HSOC_DATA": str(self.tmp / "data")},
        )

    def start_processes(self) -> None:
        """The router (``--router``), the simulator, the client daemon, the dashboard and the
        viewers' process."""
        ep, via = self.ep, self.via
        if self.router:
            self._start("router", "router", "--listen", ep)
            wait_port(self.port)
        self._start(
            "server", "server", "sim", "--robot", ROBOT, "--world", self.world, "--ranger",
            "laser", "--model", "ideal", "--clock", "realtime",
            *(via if self.router else ("--listen", ep)),
        )  # fmt: skip
        self._start(
            "client", "daemon", "--name", DAEMON, "--robots", ROBOT,
            "--data-dir", str(self.tmp / "data"), *via,
        )  # fmt: skip
        if not self.skip_web:
            self._start("web", "web", "--port", str(self.hport), "--token", TOKEN, *via)
            # every fork before this process opens its zenoh session
            ctx = mp.get_context("spawn")
            self.vstop = ctx.Event()
            self.parent, child = ctx.Pipe(duplex=False)
            url = f"ws://127.0.0.1:{self.hport}/ws/robots/{ROBOT}?ack=1"
            self.vproc = ctx.Process(
                target=viewers_main, args=(url, self.viewers, self.vstop, child)
            )
            self.vproc.start()
            child.close()

    def connect(self) -> None:
        """This process's zenoh session and listener; wait for the client daemon to answer."""
        from hsoc.protocol import keys
        from hsoc.protocol.runs import ClientStatus, decode_run
        from hsoc.protocol.zconf import ZenohOptions, open_session

        if self.router:
            self.session = open_session(ZenohOptions(mode="client", connect=[self.ep]))
        else:
            self.session = open_session(ZenohOptions(listen=[], connect=[self.ep]))
        self.listener = Listener(self.session, ROBOT, f"{DAEMON}.")
        s = self.session
        _wait(
            "the client daemon",
            lambda: decode_run(_ask(s, keys.client_status(DAEMON), timeout=1.0), ClientStatus),
            60,
            self.procs,
        )

    def start_run(self) -> None:
        """Start the CM run (learning on, a budget far beyond the soak) as the dashboard does;
        then wait until every viewer got a frame."""
        from hsoc.protocol import keys
        from hsoc.protocol.runs import MAX_STEPS, RunRequest, RunStarted, decode_run, encode_run

        req = RunRequest(
            robot=ROBOT, controller="cm", seed=0, steps=MAX_STEPS, learning=True,
            until_done=False, operator="hsoc bench soak",
        )  # fmt: skip
        started = _ask(self.session, keys.run_start(DAEMON), encode_run(req))
        self.run_id = decode_run(started, RunStarted).run_id
        path = "through an hsoc router" if self.router else "peer to peer"
        self.say(
            f"run {self.run_id} started (cm, learning, {self.world}, laser, 10 Hz, {path}); "
            f"logs in {self.tmp}"
        )
        if self.parent is not None and self.vproc is not None:
            if not self.parent.poll(60) or self.parent.recv() != "ready":
                raise RuntimeError(f"the {self.viewers} viewers did not get a frame within 60 s")
            self.say(f"{self.viewers} dashboard viewers connected")

    def _pids(self) -> dict[str, int]:
        pids = {name: p.pid for name, p in self.procs.items()}
        if self.vproc is not None and self.vproc.pid is not None:
            pids["viewers"] = self.vproc.pid
        return pids

    def _sample(self, pids: dict[str, int]) -> dict[str, Any]:
        """One sample: every process's RSS and the run's progress; RuntimeError when the run or
        a process has ended."""
        from hsoc.protocol import keys
        from hsoc.protocol.runs import ClientStatus, decode_run

        assert self.listener is not None
        self.listener.drain()
        st = decode_run(_ask(self.session, keys.client_status(DAEMON), timeout=5.0), ClientStatus)
        run = next((a for a in st.running if a.run_id == self.run_id), None)
        if run is None:
            raise RuntimeError(f"run {self.run_id} is no longer running (client status {st})")
        rec: dict[str, Any] = {
            "t": round(time.monotonic() - self.t0, 1),
            "rss_kib": {n: rss_kib(pid) for n, pid in pids.items()},
            "step": run.step,
            "captures": run.captures,
            "collisions": run.collisions,
        }
        self.samples.append(rec)
        mib = "  ".join(f"{n} {v / 1024:.1f}" for n, v in rec["rss_kib"].items() if v is not None)
        self.say(
            f"t={rec['t']:.0f}s step {run.step} captures {run.captures} collisions "
            f"{run.collisions}; RSS MiB: {mib}"
        )
        for n, p in self.procs.items():
            if p.poll() is not None:
                raise RuntimeError(f"{n} exited with {p.returncode} during the soak")
        return rec

    def watch(self, seconds: float, sample_s: float) -> Window:
        """Sample every ``sample_s`` for ``seconds`` (and once at each end); the window."""
        pids = self._pids()
        self.t0 = time.monotonic()
        cpu0 = {n: cpu_s(pid) for n, pid in pids.items()}
        self._sample(pids)
        end = self.t0 + seconds
        while True:
            now = time.monotonic()
            if now >= end:
                break
            time.sleep(min(sample_s, end - now))
            self._sample(pids)
        span = time.monotonic() - self.t0
        cpu1 = {n: cpu_s(pid) for n, pid in pids.items()}
        return Window(pids, self.samples, cpu0, cpu1, span)

    def _stop_viewers(self) -> list[dict[str, Any]]:
        """Stop the viewers; what each received (none if they did not answer in time)."""
        results: list[dict[str, Any]] = []
        if self.vstop is not None and self.parent is not None and self.vproc is not None:
            self.vstop.set()
            if self.parent.poll(30):
                results = self.parent.recv()
            self.vproc.join(timeout=30)
        return results

    def stop(self) -> RunEnd:
        """Stop the viewers and the run; read the server's counters and the run's record."""
        from hsoc.protocol import keys
        from hsoc.protocol.runs import RunRecord, RunStop, RunStopped, decode_run, encode_run

        assert self.listener is not None
        viewer_results = self._stop_viewers()
        s, run_id = self.session, self.run_id
        stopped = decode_run(
            _ask(s, keys.run_stop(DAEMON), encode_run(RunStop(run_id=run_id))), RunStopped
        )
        time.sleep(1.0)  # the run's last commands reach the server and the listener
        self.listener.drain()
        stats = msgpack_map(_ask(s, keys.stats(ROBOT), timeout=5.0))
        record = decode_run(_ask(s, keys.run_record(DAEMON, run_id)), RunRecord)
        return RunEnd(run_id, stopped, record, stats, viewer_results)

    def dump_logs(self) -> None:
        """The tail of every process's log on the progress stream (after a failure)."""
        for f in self.logs:
            f.flush()
        if self.progress is not None:
            for name in self.procs:
                tail = (self.tmp / f"{name}.log").read_text(errors="replace")[-1500:]
                self.progress.write(f"--- {name} log (tail) ---\n{tail}\n")

    def close(self) -> None:
        """Stop listening, stop every process (the last started first), remove the folder."""
        if self.listener is not None:
            self.listener.close()
        if self.session is not None:
            self.session.close()
        if self.vstop is not None:
            self.vstop.set()
        if self.vproc is not None:
            self.vproc.join(timeout=10)
            if self.vproc.is_alive():
                self.vproc.terminate()
                self.vproc.join(timeout=5)
        for p in reversed(list(self.procs.values())):
            if p.poll() is None:
                p.terminate()
            try:
                p.wait(timeout=15)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        for f in self.logs:
            f.close()
        shutil.rmtree(self.tmp, ignore_errors=True)


def run_soak(
    seconds: float,
    viewers: int = 5,
    sample_s: float = 60.0,
    world: str = "clutter30",
    router: bool = False,
    progress: TextIO | None = sys.stderr,
) -> dict[str, Any]:
    """Run the soak for ``seconds`` of real time; the result as a JSON-ready dict."""
    skip_web = web_available() if viewers > 0 else "no viewers asked for"
    if skip_web and viewers > 0:
        _say(progress, f"no dashboard viewers: {skip_web}")
    soak = _Soak(world, router, viewers, skip_web, progress)
    try:
        soak.start_processes()
        soak.connect()
        soak.start_run()
        window = soak.watch(seconds, sample_s)
        end = soak.stop()
        assert soak.listener is not None
        return soak_result(world, router, viewers, skip_web, window, end, soak.listener)
    except BaseException:
        soak.dump_logs()
        raise
    finally:
        soak.close()


def main_soak(
    seconds: float, viewers: int, sample_s: float | None, as_json: bool, router: bool = False
) -> int:
    """``hsoc bench soak``: run it, print the result (a table or JSON); 0 when no command was
    lost and the watchdog never stopped the robot, 1 otherwise or when it failed, 2 for bad
    arguments."""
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
