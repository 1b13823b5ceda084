"""``hsoc bench perf --quick --json``: every figure is there and is a measurement (no timing is
asserted: speed is the benchmark's business, not the tests')."""

from __future__ import annotations

import json
import math
import os
import subprocess

from zenoh_helpers import ROOT, hsoc_cmd

from hsoc.affinity import START


def test_bench_perf_reports_every_figure() -> None:
    r = subprocess.run(
        hsoc_cmd("bench", "perf", "--quick", "--json"),
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    fig = json.loads(r.stdout.strip().splitlines()[-1])
    keys = [
        "sim_laser_ideal_steps_per_s",
        "sim_laser_ideal_brute_force_steps_per_s",
        "cm_us_per_decision",
        "loop_in_process_steps_per_s",
        "loop_two_processes_steps_per_s",
        "latency_p50_us",
        "latency_p99_us",
        "zenoh_floor_rtt_p50_us",
        "two_processes_vs_zenoh_floor",
        "culled_vs_brute_force",
        "sim_barn_laser_ideal_steps_per_s",
        "barn_vs_3000_floor",
        "planning_layer_p50_ms",
        "planning_layer_p99_ms",
        "planning_replan_cycles_p99_ms",
        "planning_decision_p99_ms",
        "planning_p99_vs_10ms_limit",
    ]
    if len(START) >= 2 and hasattr(os, "sched_setaffinity"):
        keys += [
            "loop_two_processes_pinned_steps_per_s",
            "latency_pinned_p50_us",
            "pinned_vs_unpinned",
        ]
    for k in keys:
        assert isinstance(fig.get(k), int | float) and math.isfinite(fig[k]) and fig[k] > 0, k
    assert fig["latency_p50_us"] <= fig["latency_p99_us"]
    assert fig["planning_layer_p50_ms"] <= fig["planning_layer_p99_ms"]
    assert fig["planning_grid_cells"] >= 400 * 400  # the 20 x 20 m at 5 cm
    assert 0 < fig["planning_replans"] < fig["planning_cycles"]
