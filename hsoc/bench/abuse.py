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

The attacks are in :mod:`~hsoc.bench.abuse_attacks`, the attacker's process in
:mod:`~hsoc.bench.abuse_attacker`, the holder in :mod:`~hsoc.bench.abuse_holder`, the server and
its tear-down in :mod:`~hsoc.bench.abuse_rig`, a phase and its figures in
:mod:`~hsoc.bench.abuse_phase`, the table in :mod:`~hsoc.bench.abuse_report`; this module runs
the phases in order and judges them against the goals.
"""

from __future__ import annotations

import json
import os
import platform
import shlex
import sys
import tempfile
import time
from typing import Any, TextIO

from hsoc.bench.abuse_attacker import spawn_attacker
from hsoc.bench.abuse_attacks import Attack, parse_attacks
from hsoc.bench.abuse_holder import Holder
from hsoc.bench.abuse_phase import run_phases
from hsoc.bench.abuse_report import print_table
from hsoc.bench.abuse_rig import CYCLE_MS, ROBOT, WORLD, Rig, shut_down, start_server
from hsoc.bench.procs import free_port

#: The goals of issue 30, against the quiet phase of the same run.
GOAL_P99_RATIO = 2.0
GOAL_RSS_DELTA_MB = 50.0
GOAL_HOLDER_LOST = 0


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


def _machine() -> dict[str, Any]:
    """The machine the bench ran on: CPUs, load, Python, platform."""
    return {
        "cpus": os.cpu_count(),
        "loadavg": [round(x, 2) for x in os.getloadavg()],
        "python": platform.python_version(),
        "platform": platform.platform(),
    }


def run_abuse(
    seconds: float, attacks: list[Attack], progress: TextIO | None = sys.stderr
) -> dict[str, Any]:
    """The bench: one server, the phases in order; the result as a JSON-ready dict."""
    from hsoc.protocol.zconf import ZenohOptions, open_session

    machine_start = _machine()
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    log = tempfile.TemporaryFile()  # noqa: SIM115 (closed in finally): a pipe could fill
    server = start_server(port, log)
    session = holder = proc = conn = None
    try:
        session = open_session(ZenohOptions(listen=[], connect=[endpoint]))
        holder = Holder(session, ROBOT)
        holder.start(timeout=60.0)
        proc, conn = spawn_attacker(endpoint, ROBOT)
        rig = Rig(seconds, server, session, holder, conn, progress)
        time.sleep(1.0)  # the holder's first commands are in; the attacker's links are up
        phases = run_phases(rig, attacks)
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
        shut_down(server, session, holder, proc, conn)
        log.close()


def command_line(seconds: float, names: list[str], as_json: bool) -> str:
    """The command as typed, if this process is it; else one that runs the same bench."""
    argv = sys.argv[1:]
    if "bench" in argv and "abuse" in argv:
        return shlex.join(["hsoc", *argv])
    parts = ["hsoc", "bench", "abuse", "--seconds", f"{seconds:g}", "--attacks", ",".join(names)]
    return shlex.join([*parts, "--json"] if as_json else parts)


def main_abuse(seconds: float, attacks: str | None, as_json: bool) -> int:
    """``hsoc bench abuse``: run the chosen attacks (``oversize,fuzz``; None: all), print the
    table or JSON; 0 when every phase meets the goals, 1 when one does not, 2 when the bench
    could not run."""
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
