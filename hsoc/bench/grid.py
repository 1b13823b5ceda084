"""Many runs at once: a grid of episodes, or any list of cells, over a few worker processes.

Workers are spawned (no state inherited from the parent) and capped at :data:`MAX_WORKERS`, as
the machine is shared; results come back in the cells' order whatever order they finish in.
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Callable, Iterable, Sequence
from typing import Any

from hsoc.bench.configs import CONFIGS
from hsoc.bench.episode import STEP_BUDGET, run_episode
from hsoc.bench.specs import ControllerSpec

#: At most this many worker processes: the machine is shared (2 cores).
MAX_WORKERS = 2


def _run_cell(args: tuple[Any, ...]) -> dict[str, Any]:
    """One grid cell in a worker: a picklable tuple in, a result dict out (no trajectory)."""
    world, ranger, model, spec, seed, budget, learning, state, stuck = args
    return run_episode(
        world, ranger, model, spec, seed, budget, learning=learning, state=state, stuck_steps=stuck
    )


def run_grid(
    worlds: Sequence[str],
    controllers: Sequence[ControllerSpec],
    seeds: Iterable[int],
    configs: Sequence[tuple[str, str]] = CONFIGS,
    steps_budget: int = STEP_BUDGET,
    learning: bool | None = None,
    state: str | os.PathLike[str] | None = None,
    workers: int = MAX_WORKERS,
    stuck_steps: int | None = None,
) -> list[dict[str, Any]]:
    """Every (world, configuration, controller, seed) run, in up to ``workers`` processes.

    Each run starts from a fresh controller (or from ``state``), so cells are independent and
    the order of execution does not matter; results come back in the grid's order. Workers use
    the ``spawn`` context (no state inherited from the parent) and are capped at MAX_WORKERS.
    ``stuck_steps``: as in :func:`run_episode`.
    """
    cells = [
        (world, ranger, model, spec, seed, steps_budget, learning, state, stuck_steps)
        for world in worlds
        for ranger, model in configs
        for spec in controllers
        for seed in seeds
    ]
    n = max(1, min(workers, MAX_WORKERS, len(cells)))
    if n == 1:
        return [_run_cell(c) for c in cells]
    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(n) as pool:
        return pool.map(_run_cell, cells, chunksize=1)


def _indexed(job: tuple[Any, Any, Any]) -> tuple[Any, Any]:
    """A worker's wrapper: ``(index, fn, args)`` -> ``(index, fn(args))``."""
    i, fn, args = job
    return i, fn(args)


def map_cells(
    fn: Callable[[Any], Any],
    cells: Sequence[Any],
    workers: int = MAX_WORKERS,
    progress: Callable[[int, int], None] | None = None,
) -> list[Any]:
    """``[fn(c) for c in cells]`` in up to ``workers`` spawned processes, in the cells' order.

    ``fn`` must be a module-level function (picklable). Cells are handed out one at a time as
    workers come free (long cells first is the caller's business), and ``progress(done,
    total)`` is called in this process after every finished cell.
    """
    n = max(1, min(workers, MAX_WORKERS, len(cells)))
    out: list[Any] = [None] * len(cells)
    if progress is not None:
        progress(0, len(cells))
    if n == 1:
        for i, c in enumerate(cells):
            out[i] = fn(c)
            if progress is not None:
                progress(i + 1, len(cells))
        return out
    jobs = [(i, fn, c) for i, c in enumerate(cells)]
    with multiprocessing.get_context("spawn").Pool(n) as pool:
        for done, (i, r) in enumerate(pool.imap_unordered(_indexed, jobs, chunksize=1), 1):
            out[i] = r
            if progress is not None:
                progress(done, len(cells))
    return out
