"""One phase of ``hsoc bench abuse``: an attack (or none) for the phase's seconds, measured.

The server's ``stats`` windows restart at the phase's start; during it this process samples the
server's RSS; after it the bench waits until the server has taken what is in flight, so the
counts of the attack are complete. The phase's figures are differences of those readings.
"""

from __future__ import annotations

import time
from typing import Any

from hsoc.bench.abuse_attacks import Attack
from hsoc.bench.abuse_rig import Rig
from hsoc.bench.procs import cpu_s

#: RSS samples per second during a phase.
RSS_HZ = 10
#: After an attack: at least this long, then until the server's counters stand still.
SETTLE_S = 1.0
SETTLE_MAX_S = 20.0
SETTLE_POLL_S = 0.5


def _sample_rss(rig: Rig, until: float, peak: int) -> int:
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


def _settle(rig: Rig, peak: int) -> tuple[dict[str, Any], int]:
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


def _phase(rig: Rig, name: str, attack: Attack | None) -> dict[str, Any]:
    """Run phase ``name`` (``attack`` None: quiet) and measure it (:func:`_phase_result`)."""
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
    """A phase's figures from the server's stats at its start, end and once settled: lateness,
    steps, RSS, CPU, the holder's commands sent against applied, the attack's counts."""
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


def run_phases(rig: Rig, attacks: list[Attack]) -> list[dict[str, Any]]:
    """Quiet, every attack in turn, quiet again: each phase's result."""
    phases = [_phase(rig, "quiet", None)]
    for a in attacks:
        phases.append(_phase(rig, a.name, a))
    phases.append(_phase(rig, "quiet again", None))
    return phases
