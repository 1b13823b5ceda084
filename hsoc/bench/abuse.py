"""Fuzz and flood (``hsoc bench abuse``): the robot loop's lateness and memory under attack.

One real ``hsoc server sim`` (clutter30, 361-beam laser, real time at 100 ms cycles) serves a
legitimate holder in this process: it takes control and answers every SIP with one command, as
a controller does (VEL while a phase is counted, PULSE between phases). An attacker, a zenoh peer
of its own in a spawned process and without control, runs each attack in turn against the same
server. The phases, each ``--seconds`` long: ``quiet`` (the baseline), every attack, ``quiet
again`` (did anything stay behind?). The attacks (:data:`ATTACKS`), each at a fixed rate it
may not reach (the rate it reached is reported):

- ``oversize``: 1 MiB random payloads on one sender's command key (issue 30: 2,565 in 10 s);
- ``many-senders``: small VEL and OPEN commands from 200 sender names (20,000 a second);
- ``fuzz``: random bytes, malformed msgpack, broken and mismatched commands, key chunks that
  are not client names (5,000 a second: 50,000 in 10 s);
- ``refused``: valid OPEN, VEL, SETA and SIM_LOAD_WORLD commands from four non-holders;
- ``sim-step``: ``SIM_STEP 1000`` from a non-holder.

Per phase, from the server's ``stats`` queryable (its windows restarted at the phase's start
through ``stats/reset``) and /proc: how late the loop's cycles started (p50/p99/max, ms), its
steps per second, the server's peak RSS and CPU, the holder's VEL commands sent against those
the server applied (``by_cmd``), and what the server counted of the attack (dropped unread for
size, dropped at the inbox's bounds, refused, bad packets) against what the attacker sent.
Goals (issue 30), against the quiet phase of the same run: lateness p99 at most 2 x quiet,
peak RSS at most quiet + 50 MB (MB = 10^6 bytes here), no holder command lost. Exit status 0
when every phase meets them, 1 when one does not, 2 when the bench could not run. ::

    hsoc bench abuse                           # 30 s a phase, a table (docs/PERFORMANCE.md)
    hsoc bench abuse --seconds 1 --json        # a smoke run, one JSON object
    hsoc bench abuse --attacks oversize,fuzz   # some attacks only
"""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import platform
import random
import shlex
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any, TextIO

from hsoc.bench.procs import cpu_s, rss_kib

ROOT = Path(__file__).resolve().parents[2]
ROBOT = "r1"
HOLDER = "holder"
CYCLE_MS = 100.0
WORLD = "clutter30"
#: The goals of issue 30, against the quiet phase of the same run.
GOAL_P99_RATIO = 2.0
GOAL_RSS_DELTA_MB = 50.0
GOAL_HOLDER_LOST = 0
#: RSS samples per second during a phase.
RSS_HZ = 10
#: After an attack: at least this long, then until the server's counters stand still.
SETTLE_S = 1.0
SETTLE_MAX_S = 20.0
SETTLE_POLL_S = 0.5


@dataclass(frozen=True, slots=True)
class Attack:
    """One attack: what it sends, how fast (messages a second) and from how many names."""

    name: str
    what: str
    rate: float
    senders: int


ATTACKS: tuple[Attack, ...] = (
    Attack("oversize", "1 MiB random payloads (the inbox reads 16 KiB at most)", 256, 1),
    Attack("many-senders", "small VEL and OPEN commands from 200 sender names", 20_000, 200),
    Attack("fuzz", "random bytes, bad msgpack, broken commands, bad key chunks", 5_000, 8),
    Attack("refused", "valid OPEN, VEL, SETA, SIM_LOAD_WORLD from 4 non-holders", 5_000, 4),
    Attack("sim-step", "SIM_STEP 1000 from a non-holder", 1_000, 1),
)
BY_NAME = {a.name: a for a in ATTACKS}


# ---------------------------------------------------------------- what the attacker sends

#: (the command keys to send on, [(index of the key, payload)]) for one attack.
Plan = tuple[list[str], list[tuple[int, bytes]]]


def _oversize(rid: str, rng: random.Random) -> Plan:
    return [_key(rid, "evil")], [(0, rng.randbytes(1 << 20)) for _ in range(4)]


def _many_senders(rid: str, rng: random.Random) -> Plan:
    from hsoc.protocol import Cmd, Command, encode

    names = [f"flood{j:03d}" for j in range(200)]
    items = [(j, encode(Command(Cmd.VEL, 0.5, client=n, n=1))) for j, n in enumerate(names)]
    items += [(j, encode(Command(Cmd.OPEN, client=n, n=2))) for j, n in enumerate(names)]
    return [_key(rid, n) for n in names], items


def _refused(rid: str, rng: random.Random) -> Plan:
    from hsoc.protocol import Cmd, Command, encode

    names = [f"intruder{j}" for j in range(4)]
    cmds: list[tuple[Cmd, Any]] = [
        (Cmd.OPEN, None),
        (Cmd.VEL, 0.5),
        (Cmd.SETA, -0.01),
        (Cmd.SIM_LOAD_WORLD, "/etc/passwd"),
    ]
    items = [
        (j, encode(Command(c, a, client=n, n=i)))
        for i, (c, a) in enumerate(cmds)
        for j, n in enumerate(names)
    ]
    return [_key(rid, n) for n in names], items


def _sim_step(rid: str, rng: random.Random) -> Plan:
    from hsoc.protocol import Cmd, Command, encode

    return [_key(rid, "stepper")], [(0, encode(Command(Cmd.SIM_STEP, 1000, client="stepper")))]


def _fuzz(rid: str, rng: random.Random) -> Plan:
    # the last two names are no client names: the server must refuse them by the key alone
    names = [f"fuzz{j}" for j in range(6)] + ["x!y", "n" * 100]
    makers = (_random_bytes, _random_msgpack, _broken_command, _truncated, _mismatched, _nested)
    items = [(rng.randrange(len(names)), rng.choice(makers)(rng)) for _ in range(8192)]
    return [_key(rid, n) for n in names], items


def _key(rid: str, name: str) -> str:
    from hsoc.protocol import keys

    return f"{keys.robot(rid)}/cmd/{name}"  # not keys.cmd: it would refuse the bad names


def _random_bytes(rng: random.Random) -> bytes:
    return rng.randbytes(rng.randrange(1, 2048))


def _junk(rng: random.Random, depth: int = 0) -> Any:
    """A random msgpack-able value: numbers at the edges, text, bytes, lists, maps."""
    kinds = 7 if depth < 3 else 5
    k = rng.randrange(kinds)
    if k == 0:
        return rng.choice([0, -1, 2**63 - 1, -(2**63), 2**64 - 1, rng.randrange(-1000, 1000)])
    if k == 1:
        return rng.choice([float("nan"), float("inf"), -float("inf"), 1e308, rng.uniform(-9, 9)])
    if k == 2:
        return "".join(chr(rng.randrange(32, 0x2FFF)) for _ in range(rng.randrange(0, 80)))
    if k == 3:
        return rng.randbytes(rng.randrange(0, 200))
    if k == 4:
        return rng.choice([None, True, False])
    if k == 5:
        return [_junk(rng, depth + 1) for _ in range(rng.randrange(0, 6))]
    return {str(_junk(rng, 3))[:20]: _junk(rng, depth + 1) for _ in range(rng.randrange(0, 6))}


def _random_msgpack(rng: random.Random) -> bytes:
    import msgpack

    return bytes(msgpack.packb(_junk(rng), use_bin_type=True))


def _fuzz_cmd_name(rng: random.Random) -> Any:
    """A command field: a real name now and then (never E_STOP, PULSE or CONFIG, which a
    non-holder may send), else junk."""
    from hsoc.protocol import Cmd

    usable = [c.name for c in Cmd if c.name not in ("E_STOP", "PULSE", "CONFIG")]
    return rng.choice(usable) if rng.random() < 0.5 else _junk(rng, 2)


def _broken_command(rng: random.Random) -> bytes:
    import msgpack

    m: dict[str, Any] = {
        "v": rng.choice([1, 1, 1, 0, 99, "1"]),
        "type": rng.choice(["cmd", "cmds"]),
    }
    m["cmd"] = _fuzz_cmd_name(rng)
    m["arg"] = _junk(rng, 1)
    if m["type"] == "cmds":
        m["cmds"] = [[_fuzz_cmd_name(rng), _junk(rng, 2)] for _ in range(rng.randrange(0, 4))]
    if rng.random() < 0.5:
        m["client"] = rng.choice(["", "a" * 70, "bad name", "fuzz0", _junk(rng, 2)])
    return bytes(msgpack.packb(m, use_bin_type=True))


def _truncated(rng: random.Random) -> bytes:
    from hsoc.protocol import Cmd, Command, encode

    data = encode(Command(Cmd.VEL, 0.3, client="", n=rng.randrange(1, 1000)))
    return data[: rng.randrange(1, len(data))]


def _mismatched(rng: random.Random) -> bytes:
    """A valid command that names another client than its key does (forged identity)."""
    from hsoc.protocol import Cmd, Command, encode

    return encode(Command(Cmd.VEL, 0.3, client=HOLDER, n=rng.randrange(1, 1000)))


def _nested(rng: random.Random) -> bytes:
    depth = rng.randrange(100, 5000)
    return b"\x91" * depth + b"\xc0"  # [[[...[nil]...]]]


PLANS: dict[str, Callable[[str, random.Random], Plan]] = {
    "oversize": _oversize,
    "many-senders": _many_senders,
    "fuzz": _fuzz,
    "refused": _refused,
    "sim-step": _sim_step,
}


# ---------------------------------------------------------------- the attacker (spawned process)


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


# ---------------------------------------------------------------- the legitimate holder


class _Holder:
    """Holds control and answers every SIP with one command: VEL 0 between :meth:`begin` and
    :meth:`end` (counted), PULSE otherwise (the watchdog and the lease stay fed)."""

    def __init__(self, session: Any, rid: str) -> None:
        from hsoc.client.robot import RobotClient

        self.robot = RobotClient(session, rid, name=HOLDER)
        self._lock = threading.Lock()
        self._counting = False
        self._sent = 0
        self.releases = 0  # CONTROL events that took control from the holder
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="holder", daemon=True)

    def start(self, timeout: float) -> None:
        self.robot.wait_info(timeout)
        self.robot.take_control()
        self._thread.start()

    def _run(self) -> None:
        from hsoc.client.robot import Update
        from hsoc.protocol import Cmd, EventKind

        while not self._stop.is_set():
            u = self.robot.next_update(timeout=0.5)
            if not isinstance(u, Update):
                continue
            for ev in u.events:
                if ev.kind == EventKind.CONTROL and ev.data.get("client") == HOLDER:
                    self.releases += 0 if ev.data.get("granted") else 1
            with self._lock:  # end() waits for a command on its way
                if self._counting:
                    self._sent += 1
                    self.robot.send(Cmd.VEL, 0.0)
                else:
                    self.robot.send(Cmd.PULSE)

    def begin(self) -> None:
        with self._lock:
            self._sent = 0
            self._counting = True

    def end(self) -> int:
        """Stop counting; the VEL commands sent since :meth:`begin`."""
        with self._lock:
            self._counting = False
            return self._sent

    def close(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=5)
        self.robot.close()


# ---------------------------------------------------------------- the rig and one phase


@dataclass(slots=True)
class _Rig:
    """The server process, this process's session and holder, and the attacker's pipe."""

    seconds: float
    server: subprocess.Popen[bytes]
    session: Any
    holder: _Holder
    conn: Any
    progress: TextIO | None = None
    t0: float = field(default_factory=time.monotonic)

    def stats(self, reset: bool = False) -> dict[str, Any]:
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
        kib = rss_kib(self.server.pid)
        if kib is None:
            raise RuntimeError(f"the server exited with {self.server.poll()} during the bench")
        return kib

    def say(self, msg: str) -> None:
        if self.progress is not None:
            t = time.monotonic() - self.t0
            self.progress.write(f"hsoc bench abuse: [{t:6.1f} s] {msg}\n")
            self.progress.flush()


def _sample_rss(rig: _Rig, until: float, peak: int) -> int:
    """Sample the server's RSS until ``until`` (monotonic); the peak in KiB."""
    while True:
        peak = max(peak, rig.rss())
        left = until - time.monotonic()
        if left <= 0:
            return peak
        time.sleep(min(left, 1.0 / RSS_HZ))


def _taken(st: dict[str, Any]) -> int:
    """Hostile messages the server has counted: dropped unread for their size, dropped at the
    inbox's bounds, or refused (a bad packet is refused too)."""
    return int(st["inbox_oversize"]) + int(st["inbox_dropped"]) + int(st["refused"])


def _settle(rig: _Rig, peak: int) -> tuple[dict[str, Any], int]:
    """Wait until the server has taken what is in flight: its counts of hostile messages stand
    still for :data:`SETTLE_POLL_S` (the loop takes up to 256 queued messages every cycle; the
    holder's next command is always queued, so ``inbox_queued`` is not 0)."""
    peak = _sample_rss(rig, time.monotonic() + SETTLE_S, peak)
    deadline = time.monotonic() + SETTLE_MAX_S
    last = -1
    while True:
        st = rig.stats()
        peak = max(peak, rig.rss())
        if _taken(st) == last or time.monotonic() > deadline:
            return st, peak
        last = _taken(st)
        time.sleep(SETTLE_POLL_S)


def _phase(rig: _Rig, name: str, attack: Attack | None) -> dict[str, Any]:
    rig.say(f"phase {name} ({rig.seconds:g} s)")
    if attack is not None:
        rig.conn.send(("arm", attack.name, rig.seconds))
        if not rig.conn.poll(60) or rig.conn.recv() != "armed":
            raise RuntimeError(f"the attacker did not get ready for {attack.name}")
    s0 = rig.stats(reset=True)  # new lateness window from here
    cpu0, t0 = cpu_s(rig.server.pid), time.monotonic()
    rig.holder.begin()
    if attack is not None:
        rig.conn.send("go")
    peak = _sample_rss(rig, t0 + rig.seconds, 0)
    sent = rig.holder.end()
    s1 = rig.stats()
    span, cpu1 = time.monotonic() - t0, cpu_s(rig.server.pid)
    result: dict[str, Any] | None = None
    if attack is not None:
        if not rig.conn.poll(rig.seconds + 60):
            raise RuntimeError(f"the attacker did not finish {attack.name}")
        result = rig.conn.recv()
    rig.say("settling")
    s2, peak = _settle(rig, peak)
    cpu = None if cpu0 is None or cpu1 is None else (cpu1 - cpu0) / span * 100
    return _phase_result(name, attack, (s0, s1, s2), sent, span, cpu, peak, result)


def _phase_result(
    name: str,
    attack: Attack | None,
    stats: tuple[dict[str, Any], dict[str, Any], dict[str, Any]],
    holder_sent: int,
    span: float,
    cpu: float | None,
    peak_kib: int,
    attacked: dict[str, Any] | None,
) -> dict[str, Any]:
    s0, s1, s2 = stats

    def delta(k: str) -> int:
        return int(s2.get(k, 0)) - int(s0.get(k, 0))

    counted = int(s2["by_cmd"].get("VEL", 0)) - int(s0["by_cmd"].get("VEL", 0))
    out: dict[str, Any] = {
        "phase": name,
        "what": attack.what if attack is not None else "no attack",
        "seconds": round(span, 2),
        "late_p50_ms": s1.get("cycle_late_p50_ms"),
        "late_p99_ms": s1.get("cycle_late_p99_ms"),
        "late_max_ms": s1.get("cycle_late_max_ms"),
        "cycles": s1.get("cycle_samples", 0),
        "steps_per_s": round((int(s1["steps"]) - int(s0["steps"])) / span, 2),
        "rss_peak_mb": round(peak_kib * 1024 / 1e6, 1),
        "server_cpu_pct": None if cpu is None else round(cpu, 1),
        "holder": {"sent": holder_sent, "counted": counted, "lost": holder_sent - counted},
        "server_counted": {
            k: delta(k)
            for k in ("inbox_oversize", "inbox_dropped", "refused", "bad_packets", "bad_senders")
        }
        | {"watchdog_stops": delta("watchdog_stops"), "faults": delta("faults")},
        "attack": None,
    }
    if attack is not None and attacked is not None:
        taken = _taken(s2) - _taken(s0)
        out["attack"] = {
            "rate_asked": attack.rate,
            **attacked,
            "server_counted": taken,
            # a batch of N valid commands is refused N times: below 0 is no loss
            "unaccounted": int(attacked["sent"]) - taken,
        }
    return out


# ---------------------------------------------------------------- goals and the run


def judge(phases: list[dict[str, Any]]) -> list[str]:
    """Add each phase's ratios to the first (quiet) phase and its goals; the goals missed."""
    base = phases[0]
    q99, qrss = base["late_p99_ms"], base["rss_peak_mb"]
    missed = []
    for p in phases:
        p99 = p["late_p99_ms"]
        ratio = None if p99 is None or not q99 else round(p99 / q99, 2)
        p["p99_ratio"] = ratio
        p["rss_delta_mb"] = round(p["rss_peak_mb"] - qrss, 1)
        p["goals"] = {
            "p99": ratio is not None and ratio <= GOAL_P99_RATIO,
            "rss": p["rss_delta_mb"] <= GOAL_RSS_DELTA_MB,
            "holder": p["holder"]["lost"] <= GOAL_HOLDER_LOST,
        }
        p["meets_goals"] = all(p["goals"].values())
        missed += [f"{p['phase']}: {g}" for g, ok in p["goals"].items() if not ok]
    return missed


def _start_server(port: int, log: IO[bytes]) -> subprocess.Popen[bytes]:
    args = ["server", "sim", "--robot", ROBOT, "--world", WORLD, "--ranger", "laser"]
    args += ["--model", "ideal", "--clock", "realtime", "--listen", f"tcp/127.0.0.1:{port}"]
    return subprocess.Popen(
        [sys.executable, "-m", "hsoc", *args],
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
        stderr=log,
        start_new_session=True,
    )


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _spawn_attacker(endpoint: str) -> tuple[Any, Any]:
    ctx = mp.get_context("spawn")  # never fork a process that holds a zenoh session
    parent, child = ctx.Pipe()
    proc = ctx.Process(target=_attacker_main, args=(endpoint, ROBOT, child), daemon=True)
    proc.start()
    child.close()
    if not parent.poll(60) or parent.recv() != "ready":
        raise RuntimeError("the attacker process did not open its zenoh session within 60 s")
    return proc, parent


def _machine() -> dict[str, Any]:
    return {
        "cpus": os.cpu_count(),
        "loadavg": [round(x, 2) for x in os.getloadavg()],
        "python": platform.python_version(),
        "platform": platform.platform(),
    }


def _run_phases(rig: _Rig, attacks: list[Attack]) -> list[dict[str, Any]]:
    phases = [_phase(rig, "quiet", None)]
    for a in attacks:
        phases.append(_phase(rig, a.name, a))
    phases.append(_phase(rig, "quiet again", None))
    return phases


def run_abuse(
    seconds: float, attacks: list[Attack], progress: TextIO | None = sys.stderr
) -> dict[str, Any]:
    """The bench: one server, the phases in order; the result as a JSON-ready dict."""
    from hsoc.protocol.zconf import ZenohOptions, open_session

    machine_start = _machine()
    port = _free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    log = tempfile.TemporaryFile()  # noqa: SIM115 (closed in finally): a pipe could fill
    server = _start_server(port, log)
    session = holder = proc = conn = None
    try:
        session = open_session(ZenohOptions(listen=[], connect=[endpoint]))
        holder = _Holder(session, ROBOT)
        holder.start(timeout=60.0)
        proc, conn = _spawn_attacker(endpoint)
        rig = _Rig(seconds, server, session, holder, conn, progress)
        time.sleep(1.0)  # the holder's first commands are in; the attacker's links are up
        phases = _run_phases(rig, attacks)
        missed = judge(phases)
        return {
            "bench": "abuse",
            "robot": {"world": WORLD, "ranger": "laser", "clock": "realtime", "cycle_ms": CYCLE_MS},
            "seconds_per_phase": seconds,
            "goals": {
                "p99_ratio_max": GOAL_P99_RATIO,
                "rss_delta_mb_max": GOAL_RSS_DELTA_MB,
                "holder_lost_max": GOAL_HOLDER_LOST,
                "baseline": "quiet",
            },
            "machine": machine_start,
            "loadavg_end": [round(x, 2) for x in os.getloadavg()],
            "holder_control_lost": holder.releases,
            "phases": phases,
            "goals_missed": missed,
            "meets_goals": not missed,
        }
    except BaseException:
        if progress is not None:
            log.flush()
            tail = os.pread(log.fileno(), 4000, max(0, os.fstat(log.fileno()).st_size - 4000))
            progress.write(f"--- server log (tail) ---\n{tail.decode(errors='replace')}\n")
        raise
    finally:
        _shut_down(server, session, holder, proc, conn)
        log.close()


def _shut_down(server: Any, session: Any, holder: Any, proc: Any, conn: Any) -> None:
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


# ---------------------------------------------------------------- output


def _fmt(v: float | None, spec: str = ".2f") -> str:
    return "–" if v is None else format(v, spec)


def _attack_cell(p: dict[str, Any]) -> str:
    a = p["attack"]
    if a is None:
        return "–"
    return f"{a['sent']:,} ({a['rate']:,.0f}/s of {a['rate_asked']:,.0f})"


def _goal_cell(p: dict[str, Any]) -> str:
    missed = [g for g, ok in p["goals"].items() if not ok]
    return "✓" if not missed else "✗ " + ",".join(missed)


def print_table(r: dict[str, Any], out: TextIO) -> None:
    m = r["machine"]
    out.write(f"{r['command']}\n")
    out.write(
        f"robot server: {r['robot']['world']}, laser, real time at {r['robot']['cycle_ms']:.0f} "
        f"ms cycles; {r['seconds_per_phase']:g} s a phase; {m['cpus']} CPUs, load average "
        f"{' '.join(map(str, m['loadavg']))} (start), {' '.join(map(str, r['loadavg_end']))} "
        f"(end); {r['date']}\n"
    )
    out.write(
        f"{'phase':13} {'attack sent (rate)':>28} {'late p50/p99/max ms':>20} {'p99 ×q':>7} "
        f"{'steps/s':>7} {'CPU':>6} {'RSS MB (Δ)':>13} {'holder sent/applied':>19} "
        f"{'oversize/dropped/refused/bad':>29}  goals\n"
    )
    for p in r["phases"]:
        late = "/".join(_fmt(p[k]) for k in ("late_p50_ms", "late_p99_ms", "late_max_ms"))
        c = p["server_counted"]
        counts = f"{c['inbox_oversize']}/{c['inbox_dropped']}/{c['refused']}/{c['bad_packets']}"
        h = p["holder"]
        out.write(
            f"{p['phase']:13} {_attack_cell(p):>28} {late:>20} {_fmt(p['p99_ratio']):>7} "
            f"{p['steps_per_s']:>7.2f} {_fmt(p['server_cpu_pct'], '.0f'):>5}% "
            f"{p['rss_peak_mb']:>6.1f} ({p['rss_delta_mb']:+.1f}) "
            f"{h['sent']:>9}/{h['counted']:<9} {counts:>29}  {_goal_cell(p)}\n"
        )
    verdict = "every goal met" if r["meets_goals"] else "missed: " + "; ".join(r["goals_missed"])
    out.write(
        f"goals: p99 ≤ {r['goals']['p99_ratio_max']:g} × quiet, RSS ≤ quiet + "
        f"{r['goals']['rss_delta_mb_max']:g} MB, 0 holder commands lost: {verdict}\n"
    )


def command_line(seconds: float, names: list[str], as_json: bool) -> str:
    """The command as typed, if this process is it; else one that runs the same bench."""
    argv = sys.argv[1:]
    if "bench" in argv and "abuse" in argv:
        return shlex.join(["hsoc", *argv])
    parts = ["hsoc", "bench", "abuse", "--seconds", f"{seconds:g}", "--attacks", ",".join(names)]
    return shlex.join([*parts, "--json"] if as_json else parts)


def parse_attacks(text: str | None) -> list[Attack]:
    """``oversize,fuzz`` -> those attacks, in the order given; None or "all": every one."""
    if text is None or text == "all":
        return list(ATTACKS)
    names = [n.strip() for n in text.split(",") if n.strip()]
    unknown = [n for n in names if n not in BY_NAME]
    if unknown or not names:
        raise ValueError(
            f"unknown attack(s) {', '.join(unknown) or '(none given)'}; known: {', '.join(BY_NAME)}"
        )
    return [BY_NAME[n] for n in names]


def main_abuse(seconds: float, attacks: str | None, as_json: bool) -> int:
    if seconds <= 0:
        print("hsoc: bench abuse: --seconds must be positive", file=sys.stderr)
        return 2
    try:
        chosen = parse_attacks(attacks)
    except ValueError as e:
        print(f"hsoc: bench abuse: {e}", file=sys.stderr)
        return 2
    try:
        result = run_abuse(seconds, chosen)
    except RuntimeError as e:
        print(f"hsoc: bench abuse failed: {e}", file=sys.stderr)
        return 2
    result = {
        "command": command_line(seconds, [a.name for a in chosen], as_json),
        "date": time.strftime("%Y-%m-%d %H:%M:%S %z"),
        **result,
    }
    if as_json:
        print(json.dumps(result))
    else:
        print_table(result, sys.stdout)
    return 0 if result["meets_goals"] else 1
