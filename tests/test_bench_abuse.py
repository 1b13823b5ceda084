"""``hsoc bench abuse``: a 1-second-a-phase run as a subprocess, the real processes, its JSON.

The full run's figures are in docs/PERFORMANCE.md ("Fuzz and flood"). Here only what cannot
depend on the machine's speed or load is checked: the shape of the result, that the holder lost
no command in any phase, that the server counted every hostile message it was sent, and that
each attack shows in the counter it should. Lateness ratios and memory are not asserted.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from hsoc.bench import abuse as bench_abuse
from hsoc.bench.abuse_attacks import ATTACKS, parse_attacks

ROOT = Path(__file__).resolve().parent.parent
PHASES = ["quiet", *(a.name for a in ATTACKS), "quiet again"]


@pytest.fixture(scope="module")
def abuse() -> dict[str, Any]:
    proc = subprocess.run(
        [sys.executable, "-m", "hsoc", "bench", "abuse", "--seconds", "1", "--json"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=240,
    )
    # 1: a timing or memory goal missed on a busy machine; the JSON is there all the same
    assert proc.returncode in (0, 1), f"rc {proc.returncode}\n{proc.stdout[-2000:]}\n{proc.stderr}"
    result: dict[str, Any] = json.loads(proc.stdout.strip().splitlines()[-1])
    assert (proc.returncode == 0) == result["meets_goals"]
    return result


@pytest.mark.timeout(300)
def test_the_result_has_every_phase_goal_and_the_machine(abuse: dict[str, Any]) -> None:
    assert abuse["command"] == "hsoc bench abuse --seconds 1 --json"
    assert abuse["goals"] == {
        "p99_ratio_max": 2.0,
        "rss_delta_mb_max": 50.0,
        "holder_lost_max": 0,
        "baseline": "quiet",
    }
    assert abuse["machine"]["cpus"] >= 1 and len(abuse["machine"]["loadavg"]) == 3
    assert [p["phase"] for p in abuse["phases"]] == PHASES
    for p in abuse["phases"]:
        assert set(p["goals"]) == {"p99", "rss", "holder"}
        assert p["meets_goals"] == all(p["goals"].values())
        assert p["late_p99_ms"] is not None and p["late_p99_ms"] >= p["late_p50_ms"] >= 0
        assert p["cycles"] > 0 and p["rss_peak_mb"] > 10
    assert abuse["phases"][0]["p99_ratio"] == 1.0 and abuse["phases"][0]["rss_delta_mb"] == 0
    missed = [
        f"{p['phase']}: {g}" for p in abuse["phases"] for g in p["goals"] if not p["goals"][g]
    ]
    assert abuse["goals_missed"] == missed and abuse["meets_goals"] == (not missed)


@pytest.mark.timeout(300)
def test_the_holder_loses_no_command_and_keeps_control(abuse: dict[str, Any]) -> None:
    assert abuse["holder_control_lost"] == 0
    for p in abuse["phases"]:
        h = p["holder"]
        assert h["sent"] > 0 and h["lost"] == 0 and h["counted"] == h["sent"], p
        assert p["goals"]["holder"]
        assert p["server_counted"]["watchdog_stops"] == 0 and p["server_counted"]["faults"] == 0


@pytest.mark.timeout(300)
def test_every_attack_is_counted_where_it_belongs(abuse: dict[str, Any]) -> None:
    by = {p["phase"]: p for p in abuse["phases"]}
    for name in ("quiet", "quiet again"):
        assert by[name]["attack"] is None
        assert all(v == 0 for v in by[name]["server_counted"].values()), by[name]
    for a in ATTACKS:
        att = by[a.name]["attack"]
        assert att["sent"] > 0 and att["senders"] == a.senders and att["cpu_pct"] >= 0
        # every hostile message was dropped or refused (a batch is refused once a command)
        assert att["unaccounted"] <= 0, by[a.name]
    assert by["oversize"]["server_counted"]["inbox_oversize"] == by["oversize"]["attack"]["sent"]
    assert by["oversize"]["server_counted"]["refused"] == 0
    assert by["many-senders"]["server_counted"]["inbox_dropped"] > 0
    assert by["many-senders"]["server_counted"]["refused"] > 0
    fuzz = by["fuzz"]["server_counted"]
    assert fuzz["bad_packets"] > 0 and fuzz["bad_senders"] > 0
    assert by["refused"]["server_counted"]["refused"] > 0
    assert by["refused"]["server_counted"]["bad_packets"] == 0
    assert by["sim-step"]["server_counted"]["refused"] > 0


def test_unknown_attacks_and_bad_durations_are_refused() -> None:
    with pytest.raises(ValueError, match="unknown attack"):
        parse_attacks("oversize,nope")
    assert [a.name for a in parse_attacks("fuzz,oversize")] == ["fuzz", "oversize"]
    assert parse_attacks(None) == list(ATTACKS)
    assert bench_abuse.main_abuse(0, None, True) == 2
    assert bench_abuse.main_abuse(1, "nope", True) == 2


def test_the_goals_are_judged_against_the_first_quiet_phase() -> None:
    def phase(name: str, p99: float, rss: float, lost: int) -> dict[str, Any]:
        return {"phase": name, "late_p99_ms": p99, "rss_peak_mb": rss, "holder": {"lost": lost}}

    phases = [
        phase("quiet", 0.5, 60.0, 0),
        phase("a", 1.0, 110.0, 0),
        phase("b", 1.1, 110.1, 1),
    ]
    missed = bench_abuse.judge(phases)
    assert missed == ["b: p99", "b: rss", "b: holder"]
    assert phases[1]["meets_goals"] and phases[1]["p99_ratio"] == 2.0
    assert phases[2]["rss_delta_mb"] == 50.1 and not phases[2]["meets_goals"]
