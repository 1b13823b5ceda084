"""What the soak reports: its measurements as a JSON-ready result, and that result as a table.

The result holds each process's memory (RSS at the start and end of the soak window, the peak)
and CPU share, the run's counts, the commands the run's client sent against those the server
took (``lost``, must be 0), and the watchdog stops (must be 0).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any, TextIO

from hsoc.bench.soak_listener import Listener


@dataclass(frozen=True)
class Window:
    """What the soak sampled over its window: each process's pid, the samples (time, RSS per
    process, the run's step and counts), CPU seconds per process at both ends, the length (s)."""

    pids: dict[str, int]
    samples: list[dict[str, Any]]
    cpu0: dict[str, float | None]
    cpu1: dict[str, float | None]
    span: float


@dataclass(frozen=True)
class RunEnd:
    """What the soak read once the window closed: the run's id, its stop reply and record, the
    server's ``stats`` and what each viewer received."""

    run_id: str
    stopped: Any
    record: Any
    stats: dict[str, Any]
    viewer_results: list[dict[str, Any]]


def soak_result(
    world: str,
    router: bool,
    viewers: int,
    skip_web: str | None,
    window: Window,
    end: RunEnd,
    listener: Listener,
) -> dict[str, Any]:
    """The soak's result: the setup, the run, memory, commands, watchdog stops, the samples;
    ``viewers``: the viewers asked for, ``skip_web``: why none ran (None: they did)."""
    record = end.record
    commands = _commands(listener, end.stats)
    result: dict[str, Any] = {
        "seconds": round(window.span, 1),
        "cycle_ms": 100,
        "world": world,
        "ranger": "laser",
        "router": router,
        "viewers": viewers if not skip_web else 0,
        "viewers_skipped": skip_web if viewers > 0 else None,
        "cpus": os.cpu_count(),
        "loadavg_1min": round(os.getloadavg()[0], 2),
        "run": {
            "run_id": end.run_id,
            "status": end.stopped.status,
            "steps": record.summary.steps,
            "captures": record.summary.captures,
            "collisions": record.summary.collisions,
            "server_losses": record.summary.server_losses,
            "events": len(record.events),
            "metrics_watchdog_stops": record.metrics.get("watchdog_stops"),
            "metrics_refused": record.metrics.get("refused"),
        },
        "memory": _memory(window),
        "commands": commands,
        "watchdog": {
            "server_stops": int(end.stats["watchdog_stops"]),
            "events": listener.events.get("watchdog", 0),
            "record_events": sum(1 for e in record.events if e.kind == "watchdog"),
        },
        "events_heard": dict(sorted(listener.events.items())),
        "refusals_and_stops": listener.notes,
        "viewer_results": end.viewer_results,
        "samples": window.samples,
    }
    result["watchdog_stops"] = max(result["watchdog"].values())
    result["commands_lost"] = max(0, commands["lost"]) + listener.gaps
    result["viewer_drops"] = sum(v["drops"] for v in end.viewer_results)
    return result


def _memory(window: Window) -> dict[str, dict[str, float | None]]:
    """Per process: RSS (MiB) at the window's first and last samples, the peak, the CPU share."""
    first, last, samples = window.samples[0], window.samples[-1], window.samples
    mem: dict[str, dict[str, float | None]] = {}
    for n in window.pids:
        c0, c1 = window.cpu0[n], window.cpu1[n]
        mem[n] = {
            "start_mib": _mib(first["rss_kib"][n]),
            "end_mib": _mib(last["rss_kib"][n]),
            "peak_mib": _mib(max((x["rss_kib"][n] or 0) for x in samples)),
            "cpu_pct": None
            if c0 is None or c1 is None
            else round((c1 - c0) / window.span * 100, 1),
        }
    return mem


def _commands(listener: Listener, stats: dict[str, Any]) -> dict[str, Any]:
    """The commands the run's client sent (as heard) against those the server took: applied,
    refused (with a reason, e.g. a STOP after the run released control) or bad."""
    refused = int(stats["refused"]) - listener.refused_control
    taken = int(stats["commands"]) + refused + int(stats["bad_packets"])
    sent = listener.commands
    return {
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
    }


def _mib(kib: int | None) -> float | None:
    return None if kib is None else round(kib / 1024, 1)


def _fmt_mib(v: float | None) -> str:
    return "gone" if v is None else f"{v:.1f} MiB"


def print_table(r: dict[str, Any], out: TextIO) -> None:
    """The result as a few lines of text on ``out``: the run, memory and CPU per process,
    commands, watchdog stops, each viewer's frame rate."""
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
