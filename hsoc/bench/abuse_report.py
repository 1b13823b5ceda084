"""The table of ``hsoc bench abuse``: one line per phase, the goals and the verdict."""

from __future__ import annotations

from typing import Any, TextIO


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
    """The result on ``out``: the command, the machine, a line per phase (lateness, its ratio
    to quiet, steps, CPU, RSS, the holder's commands, the server's counts, goals), the verdict."""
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
