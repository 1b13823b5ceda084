"""The MCAP export's cost: a synthetic record of a 30-minute run and the largest record the
history keeps, exported (``python -m hsoc.bench.mcap``; the figures in docs/RUNS.md)."""

from __future__ import annotations

import random
import time

from hsoc.client.mcap_export import record_to_mcap, shipped_world
from hsoc.protocol.runs import RunEvent, RunRecord, RunSummary


def bench(poses: int, events: int) -> str:
    """Time the export of a synthetic record (the figures in docs/RUNS.md)."""
    rnd = random.Random(1)
    s = RunSummary(
        run_id="20261214T000000-00000000", robot="r1", controller="cm", status="finished",
        source="daemon", client="ctl", world="clutter30", started=1.7e9, steps=poses * 5,
    )  # fmt: skip
    traj = [
        (i * 5, rnd.uniform(0, 20), rnd.uniform(0, 20), rnd.uniform(-3, 3)) for i in range(poses)
    ]
    kinds = ("collision", "capture", "target")
    ev = [
        RunEvent(step=i * 4, t=i * 0.4, kind=kinds[i % 3], pose=(1.0, 2.0, 0.3), data={"n": i})
        for i in range(events)
    ]
    curve = [(i * 4, i // 2, i - i // 2) for i in range(events)]
    rec = RunRecord(summary=s, events=ev, curve=curve, trajectory=traj, metrics={})
    world = shipped_world("clutter30")
    t = time.perf_counter()
    data = record_to_mcap(rec, world)
    dt = time.perf_counter() - t
    return (
        f"{poses} poses, {events} events, {events} curve points: "
        f"{len(data) / 1e6:.2f} MB of MCAP in {dt:.2f} s"
    )


if __name__ == "__main__":
    print(bench(3600, 100))  # a 30-minute run at 10 Hz
    print(bench(30_000, 20_000))  # the largest record the history keeps
