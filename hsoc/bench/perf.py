"""``hsoc bench perf``: simulator, controller and zenoh-loop figures, measured in one run.

Figures printed (and returned for ``--json``):
- simulator steps/s with the 361-beam laser among 30 obstacles (and the brute-force ray caster as
  the in-run baseline, so the ratio says what the culling buys), and in a BARN world (365
  cylinders, merged into 110 rectangles) against the 3,000 steps/s floor, each with the numpy
  caster (the simulator server's) and the compiled one (the in-process benches');
- controller decisions/s with the 361-beam laser field;
- lockstep loop steps/s with server and client in one process (one shared session) and in two
  processes over zenoh;
- SIP->command latency p50/p99 between two processes (the server timestamps the SIP it publishes
  and the first command that answers it);
- the same two-process loop with each process pinned to a core of its own (``--cpus``), where
  this process may use two or more, and its ratio to the unpinned loop of the same run;
- the planning layer (``cm+gradient``) through BARN's world 250 on a 20 x 20 m grid at 5 cm
  (400 x 400 cells): what the layer costs per cycle (grid update, and replan when it plans)
  p50/p99 and the p99 of replanning cycles, against issue 29's 10 ms limit and the 100 ms cycle
  in the same run, and the whole decision's p99.
"""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
from typing import IO, Any

import numpy as np

from hsoc import affinity
from hsoc.protocol.zconf import ZenohOptions, open_session

#: Issue 29's limit: grid update plus replan on a 400 x 400 grid, p99 over a BARN run (ms).
PLANNING_LIMIT_MS = 10.0
#: The decision cycle (ms): 10 Hz.
CYCLE_MS = 100.0
#: The planning bench's grid (m a side): 400 x 400 cells at 5 cm.
PLANNING_GRID_M = 20.0

#: Issue 27's floor: a BARN world must step at >= 3,000 steps/s with the 361-beam laser (30x
#: real time at 10 Hz, so a 100 s BARN run of the bench's sweep costs ~0.3 s of simulation).
BARN_FLOOR_STEPS_PER_S = 3000


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def bench_controllers(decisions: int) -> dict[str, float]:
    """Decisions per second of each innate controller on a 361-beam laser observation."""
    from hsoc.controller import registry
    from hsoc.controller.base import Observation

    rng = np.random.default_rng(0)
    angles = np.radians(np.linspace(-90, 90, 361)).astype(np.float32)
    obs = [
        Observation(
            ranges=rng.uniform(0.3, 8.0, 361).astype(np.float32),
            angles=angles,
            max_range=50.0,
            target_bearing=float(rng.uniform(-np.pi, np.pi)),
            target_distance=float(rng.uniform(0, 10)),
        )
        for _ in range(64)
    ]
    out: dict[str, float] = {}
    for name in registry.names():
        ctl = registry.make(name)
        for o in obs:
            ctl.step(o)
        t0 = time.perf_counter()
        for i in range(decisions):
            ctl.step(obs[i & 63])
        dt = time.perf_counter() - t0
        out[f"{name}_decisions_per_s"] = round(decisions / dt)
        out[f"{name}_us_per_decision"] = round(dt / decisions * 1e6, 2)
    return out


def _loop(session: Any, robot: str, steps: int) -> tuple[float, dict[str, Any]]:
    """Run OA for ``steps`` lockstep cycles; return steps/s and the server's stats."""
    from hsoc.client.daemon import RunConfig, run_controller
    from hsoc.client.robot import RobotClient
    from hsoc.controller.oa import ObstacleAvoidance

    rc = RobotClient(session, robot, name="bench")
    try:
        rc.wait_info(timeout=20)
        warm = run_controller(rc, ObstacleAvoidance(), RunConfig(steps=200, until_done=False))
        assert warm.steps == 200
        r = run_controller(rc, ObstacleAvoidance(), RunConfig(steps=steps, until_done=False))
        stats = rc.stats()
        return r.steps / r.elapsed_s, stats
    finally:
        rc.close()


def bench_loop_in_process(steps: int, world: str = "clutter30") -> dict[str, float]:
    from hsoc.server.core import RobotServer
    from hsoc.server.sim import Simulator, load_world
    from hsoc.server.simbackend import SimBackend

    port = _free_port()
    session = open_session(ZenohOptions(listen=[f"tcp/127.0.0.1:{port}"], connect=[]))
    stop = threading.Event()
    try:
        server = RobotServer(
            session, "bench", SimBackend(Simulator(load_world(world))), clock="lockstep"
        )
        t = threading.Thread(target=server.run, args=(stop,), daemon=True)
        t.start()
        rate, stats = _loop(session, "bench", steps)
        stop.set()
        t.join(5)
    finally:
        session.close()
    return {
        "loop_in_process_steps_per_s": round(rate),
        "latency_in_process_p50_us": stats.get("latency_p50_us", float("nan")),
        "latency_in_process_p99_us": stats.get("latency_p99_us", float("nan")),
    }


def bench_loop_two_processes(
    steps: int, world: str = "clutter30", cpus: tuple[int, int] | None = None
) -> dict[str, float]:
    """The lockstep loop with the server in another process. ``cpus``: (the server's CPU,
    this process's CPU) -- both pinned (``--cpus``) for the loop, this one unpinned after."""
    port = _free_port()
    pinning = ["--cpus", str(cpus[0])] if cpus else []
    server = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "hsoc",
            "server",
            "sim",
            "--robot",
            "bench",
            "--world",
            world,
            "--clock",
            "lockstep",
            "--listen",
            f"tcp/127.0.0.1:{port}",
            *pinning,
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    before = affinity.available()
    try:
        if cpus:
            affinity.pin({cpus[1]})  # before the session opens: its threads inherit the pin
        session = open_session(ZenohOptions(listen=[], connect=[f"tcp/127.0.0.1:{port}"]))
        try:
            rate, stats = _loop(session, "bench", steps)
        finally:
            session.close()
    finally:
        server.terminate()
        server.wait(10)
        if cpus:
            affinity.pin(before)
    tag = "_pinned" if cpus else ""
    return {
        f"loop_two_processes{tag}_steps_per_s": round(rate),
        f"latency{tag}_p50_us": stats.get("latency_p50_us", float("nan")),
        f"latency{tag}_p99_us": stats.get("latency_p99_us", float("nan")),
    }


def bench_loop_pinned(steps: int) -> dict[str, float]:
    """The two-process loop, server and client on a core each (the two lowest this process
    may use); nothing where it may use only one."""
    cores = sorted(affinity.START)
    if len(cores) < 2 or not hasattr(os, "sched_setaffinity"):
        return {}
    return bench_loop_two_processes(steps, cpus=(cores[0], cores[1]))


def bench_zenoh_floor(rounds: int) -> dict[str, float]:
    """Round trips to an echo peer that answers like a server but computes nothing."""
    import zenoh

    port = _free_port()
    echo = subprocess.Popen(
        [sys.executable, "-m", "hsoc.bench.echo", str(port)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    session = open_session(ZenohOptions(listen=[], connect=[f"tcp/127.0.0.1:{port}"]))
    try:
        pongs = session.declare_subscriber("bench/pong/sip", zenoh.handlers.FifoChannel(64))
        ping = session.declare_publisher(
            "bench/ping", congestion_control=zenoh.CongestionControl.BLOCK
        )
        deadline = time.monotonic() + 20
        # the stub says bool; the object (always truthy) has .matching (ZENOH-NOTES.md)
        while not getattr(ping.matching_status, "matching", False) and time.monotonic() < deadline:
            time.sleep(0.05)
        payload = b"c" * 60
        rtts = []
        for i in range(rounds + 200):
            t0 = time.perf_counter()
            ping.put(payload)
            pongs.recv()
            if i >= 200:
                rtts.append(time.perf_counter() - t0)
        ping.put(b"quit")
    finally:
        session.close()
        echo.wait(10)
    rtts.sort()
    return {
        "zenoh_floor_rtt_p50_us": round(rtts[len(rtts) // 2] * 1e6, 1),
        "zenoh_floor_rtt_p99_us": round(rtts[int(len(rtts) * 0.99)] * 1e6, 1),
        "zenoh_floor_round_trips_per_s": round(len(rtts) / sum(rtts)),
    }


def bench_simulator(steps: int) -> dict[str, float]:
    from hsoc.server.sim.bench import BARN, bench_sim

    def rate(world: str = "clutter30", **kw: object) -> int:
        r = bench_sim(world=world, **kw)  # type: ignore[arg-type]
        return round(float(r["steps_per_s"]))  # type: ignore[arg-type]

    out: dict[str, float] = {}
    for ranger in ("laser", "sonar"):
        for model in ("ideal", "realistic"):
            out[f"sim_{ranger}_{model}_steps_per_s"] = rate(ranger=ranger, model=model, steps=steps)
    out["sim_laser_ideal_brute_force_steps_per_s"] = rate(
        ranger="laser", model="ideal", steps=max(200, steps // 10), caster="brute"
    )
    out["sim_laser_ideal_compiled_steps_per_s"] = rate(
        ranger="laser", model="ideal", steps=steps, caster="compiled"
    )
    out["sim_barn_laser_ideal_steps_per_s"] = rate(BARN, ranger="laser", model="ideal", steps=steps)
    out["sim_barn_laser_ideal_compiled_steps_per_s"] = rate(
        BARN, ranger="laser", model="ideal", steps=steps, caster="compiled"
    )
    return out


class _Timed:
    """A controller that keeps, per decision, its wall time and what the planning layer
    reported it cost (``map_ms``) and whether it replanned."""

    def __init__(self, inner: Any) -> None:
        self.inner, self.name = inner, inner.name
        self.decision_ms: list[float] = []
        self.map_ms: list[float] = []
        self.replanned: list[bool] = []

    def reset(self) -> None:
        self.inner.reset()

    def learn(self, event: str, obs: Any = None) -> None:
        self.inner.learn(event, obs)

    def introspect(self) -> dict[str, float]:
        return dict(self.inner.introspect())

    def step(self, obs: Any) -> Any:
        plans = self.inner.plans
        t0 = time.perf_counter()
        act = self.inner.step(obs)
        self.decision_ms.append((time.perf_counter() - t0) * 1e3)
        self.map_ms.append(float(act.info["map_ms"]))
        self.replanned.append(self.inner.plans > plans)
        return act


def bench_planning(steps: int) -> dict[str, float]:
    """The planning layer's cost per cycle through BARN's world 250 (module docstring)."""
    from hsoc.bench.episode import run_episode
    from hsoc.controller import registry
    from hsoc.controller.occupancy import OccupancyGrid
    from hsoc.controller.planned import Planned
    from hsoc.server.sim.bench import barn_world

    planned = Planned(registry.make("cm"), grid=OccupancyGrid(size=PLANNING_GRID_M))
    ctl = _Timed(planned)
    warm = Planned(registry.make("cm"))  # compiles / loads the kernels outside the timing
    run_episode(barn_world(), "laser", "ideal", warm, 0, steps_budget=20, start_jitter=None)
    r = run_episode(barn_world(), "laser", "ideal", ctl, 0, steps_budget=steps, start_jitter=None)
    layer = np.asarray(ctl.map_ms)
    replans = layer[np.asarray(ctl.replanned)]
    p99 = float(np.percentile(layer, 99))
    return {
        "planning_grid_cells": int(planned.grid.logodds.size),
        "planning_cycles": int(layer.size),
        "planning_replans": int(replans.size),
        "planning_captured": int(r["captures"]),
        "planning_layer_p50_ms": round(float(np.percentile(layer, 50)), 2),
        "planning_layer_p99_ms": round(p99, 2),
        "planning_replan_cycles_p99_ms": round(float(np.percentile(replans, 99)), 2),
        "planning_decision_p99_ms": round(float(np.percentile(ctl.decision_ms, 99)), 2),
        "planning_p99_vs_10ms_limit": round(p99 / PLANNING_LIMIT_MS, 2),
        "planning_decision_p99_vs_cycle": round(
            float(np.percentile(ctl.decision_ms, 99)) / CYCLE_MS, 3
        ),
    }


def run_perf(quick: bool = False, out: IO[str] | None = sys.stdout) -> dict[str, Any]:
    """Measure everything; print a table to ``out`` (if given); return the figures."""
    n_sim = 2000 if quick else 20000
    n_ctl = 2000 if quick else 20000
    n_loop = 1000 if quick else 10000
    figures: dict[str, Any] = {"quick": quick}
    sections = [
        ("simulator (clutter30, 30 obstacles; BARN world 250)", lambda: bench_simulator(n_sim)),
        ("controllers (361-beam laser field)", lambda: bench_controllers(n_ctl)),
        (
            "planning layer (cm+gradient, BARN world 250, 400 x 400 grid)",
            lambda: bench_planning(300 if quick else 1500),
        ),
        ("lockstep loop, one process", lambda: bench_loop_in_process(n_loop)),
        ("lockstep loop, two processes over zenoh", lambda: bench_loop_two_processes(n_loop)),
        ("the same, each process pinned to a core (--cpus)", lambda: bench_loop_pinned(n_loop)),
        ("zenoh floor: echo peer, same payloads, no work", lambda: bench_zenoh_floor(n_loop)),
    ]
    for title, fn in sections:
        t0 = time.perf_counter()
        res = fn()
        figures.update(res)
        if out is not None:
            print(f"{title}  ({time.perf_counter() - t0:.1f} s)", file=out)
            for k, v in res.items():
                print(f"  {k:44s} {v:>12}", file=out)
    a = figures.get("loop_in_process_steps_per_s")
    b = figures.get("loop_two_processes_steps_per_s")
    if a and b:
        figures["two_processes_vs_in_process"] = round(b / a, 2)
    pinned = figures.get("loop_two_processes_pinned_steps_per_s")
    if b and pinned:
        figures["pinned_vs_unpinned"] = round(pinned / b, 2)
    floor = figures.get("zenoh_floor_round_trips_per_s")
    if b and floor:
        figures["two_processes_vs_zenoh_floor"] = round(b / floor, 2)
    brute = figures.get("sim_laser_ideal_brute_force_steps_per_s")
    if brute:
        figures["culled_vs_brute_force"] = round(figures["sim_laser_ideal_steps_per_s"] / brute, 2)
    barn = figures.get("sim_barn_laser_ideal_steps_per_s")
    compiled = figures.get("sim_barn_laser_ideal_compiled_steps_per_s")
    if barn:
        figures["barn_vs_3000_floor"] = round(barn / BARN_FLOOR_STEPS_PER_S, 2)
    if barn and compiled:
        figures["barn_compiled_vs_3000_floor"] = round(compiled / BARN_FLOOR_STEPS_PER_S, 2)
        figures["barn_compiled_vs_numpy"] = round(compiled / barn, 2)
    if out is not None:
        for k in (
            "two_processes_vs_in_process",
            "pinned_vs_unpinned",
            "two_processes_vs_zenoh_floor",
            "culled_vs_brute_force",
            "barn_vs_3000_floor",
            "barn_compiled_vs_3000_floor",
            "barn_compiled_vs_numpy",
        ):
            if k in figures:
                print(f"  {k:44s} {figures[k]:>12}", file=out)
    return figures
