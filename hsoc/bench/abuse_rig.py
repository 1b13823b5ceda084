"""The rig of ``hsoc bench abuse``: the server under attack and this process's hold on it.

One real ``hsoc server sim`` (:data:`WORLD`, 361-beam laser, real time at :data:`CYCLE_MS`
cycles) in its own process; this process's zenoh session, the legitimate holder on it, and the
pipe to the attacker's process. :func:`shut_down` ends whatever of it was started.
"""

from __future__ import annotations

import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any, TextIO

from hsoc.bench.abuse_holder import Holder
from hsoc.bench.procs import rss_kib

ROOT = Path(__file__).resolve().parents[2]
ROBOT = "r1"
CYCLE_MS = 100.0
WORLD = "clutter30"


@dataclass(slots=True)
class Rig:
    """The server process, this process's session and holder, and the attacker's pipe."""

    seconds: float
    server: subprocess.Popen[bytes]
    session: Any
    holder: Holder
    conn: Any
    progress: TextIO | None = None
    t0: float = field(default_factory=time.monotonic)

    def stats(self, reset: bool = False) -> dict[str, Any]:
        """The server's ``stats`` (``reset``: through ``stats/reset``, its windows restarted)."""
        import msgpack

        from hsoc.protocol import keys

        key = keys.stats_reset(ROBOT) if reset else keys.stats(ROBOT)
        for reply in self.session.get(key, timeout=10.0):
            if reply.ok is not None:
                data = msgpack.unpackb(reply.ok.payload.to_bytes())
                if isinstance(data, dict):
                    return data
        raise RuntimeError(f"robot {ROBOT!r}: no stats reply on {key}")

    def rss(self) -> int:
        """The server's RSS in KiB; RuntimeError once it has exited."""
        kib = rss_kib(self.server.pid)
        if kib is None:
            raise RuntimeError(f"the server exited with {self.server.poll()} during the bench")
        return kib

    def say(self, msg: str) -> None:
        """A progress line, stamped with the seconds since the rig was made."""
        if self.progress is not None:
            t = time.monotonic() - self.t0
            self.progress.write(f"hsoc bench abuse: [{t:6.1f} s] {msg}\n")
            self.progress.flush()


def start_server(port: int, log: IO[bytes]) -> subprocess.Popen[bytes]:
    """The server under attack, listening on ``port``; its stderr to ``log``."""
    args = ["server", "sim", "--robot", ROBOT, "--world", WORLD, "--ranger", "laser"]
    args += ["--model", "ideal", "--clock", "realtime", "--listen", f"tcp/127.0.0.1:{port}"]
    return subprocess.Popen(
        [sys.executable, "-m", "hsoc", *args],
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
        stderr=log,
        start_new_session=True,
    )


def shut_down(server: Any, session: Any, holder: Any, proc: Any, conn: Any) -> None:
    """Tell the attacker to quit and wait for it, close the holder and the session, stop the
    server (whichever of them were started: None for the others)."""
    if conn is not None:
        try:
            conn.send(("quit",))
        except (OSError, ValueError):
            pass
    if proc is not None:
        proc.join(timeout=10)
        if proc.is_alive():
            proc.terminate()
            proc.join(timeout=5)
    if holder is not None:
        holder.close()
    if session is not None:
        session.close()
    if server.poll() is None:
        server.terminate()
    try:
        server.wait(timeout=15)
    except subprocess.TimeoutExpired:
        server.kill()
        server.wait()
