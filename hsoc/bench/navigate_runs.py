"""The runs of ``hsoc bench navigate``: one BARN episode per cell, locally or on a cluster.

Each run is one episode of the in-process harness (:func:`hsoc.bench.episode.run_episode`) from
a fresh controller (or a trained arm's state), with no start jitter; the first collision ends
it. Its metrics: success, collision, timeout, the time to the goal, the path driven, SPL and
BARN's score. With ``--train`` the learning controllers first learn through the train corpus.
"""

from __future__ import annotations

import os
import re
from collections.abc import Callable, Mapping
from typing import Any

from hsoc.bench.configs import config_label
from hsoc.bench.corpus import WorldSpec
from hsoc.bench.episode import run_episode
from hsoc.bench.grid import MAX_WORKERS, map_cells
from hsoc.bench.navigate_plan import CYCLE_S, Plan, world_budget
from hsoc.bench.navigate_worlds import analyse, load
from hsoc.bench.specs import make_controller, parse_spec

#: The robot's top speed (m/s) for BARN's optimal time: a Pioneer 1's (``server.sim.motion``).
TOP_SPEED = 0.6
#: BARN's score clips the actual time to [2 OT, 8 OT].
SCORE_CLIP = (2.0, 8.0)


def score(success: bool, time_s: float | None, reference_m: float) -> float:
    """BARN's score: success x OT / clip(AT, 2 OT, 8 OT), OT = reference / top speed."""
    if not success or time_s is None or reference_m <= 0:
        return 0.0
    ot = reference_m / TOP_SPEED
    lo, hi = SCORE_CLIP
    return ot / min(max(time_s, lo * ot), hi * ot)


def episode(world: Any, cell: tuple[Any, ...]) -> dict[str, Any]:
    """One run of ``cell`` = (world name, controller, ranger, model, seed, budget, shortest,
    reference[, spec, state]) in ``world``; the run's metrics. A trained arm's cell adds the
    controller it is (``spec``) and the state file it starts from."""
    name, ctl, ranger, model, seed, budget, shortest, reference = cell[:8]
    spec, state = cell[8:] if len(cell) > 8 else (ctl, None)
    r = run_episode(
        world,
        ranger,
        model,
        parse_spec(spec),
        seed,
        steps_budget=budget,
        start_jitter=None,
        stop_on_collision=True,
        state=state,
    )
    success = r["collisions"] == 0 and r["captures"] == r["targets_total"]
    collision = r["collisions"] > 0
    time_s = r["capture_steps"][-1] * CYCLE_S if success else None
    path = float(r["path_length"])
    return {
        "world": name,
        "controller": ctl,
        "ranger": ranger,
        "model": model,
        "seed": seed,
        "success": success,
        "collision": collision,
        "timeout": not success and not collision,
        "captures": r["captures"],
        "targets": r["targets_total"],
        "steps": r["steps"],
        "time_s": None if time_s is None else round(time_s, 1),
        "path_m": round(path, 3),
        "spl": round(shortest / max(path, shortest), 4) if success and shortest > 0 else 0.0,
        "score": round(score(success, time_s, reference), 4),
        "elapsed_s": r["elapsed_s"],
    }


def train_one(job: tuple[str, str, str, tuple[WorldSpec, ...], int, str]) -> dict[str, Any]:
    """One learning controller's experience: a fresh ``spec`` runs every train world once in
    order (seed = its index, no start jitter, learning on, going on after a collision), then
    saves its state to ``path``; what it met on the way."""
    spec, ranger, model, train_worlds, budget, path = job
    ctl = make_controller(parse_spec(spec))
    captures = collisions = 0
    for i, ws in enumerate(train_worlds):
        world = load(ws)
        steps = budget if ws.barn_index is not None else world_budget(budget, ws.reference_m)
        r = run_episode(world, ranger, model, ctl, i, steps_budget=steps, start_jitter=None)
        captures += r["captures"]
        collisions += r["collisions"]
    ctl.save(path)  # type: ignore[attr-defined]
    return {
        "controller": spec,
        "config": config_label(ranger, model),
        "runs": len(train_worlds),
        "captures": captures,
        "collisions": collisions,
        "neurons": {k: int(v) for k, v in ctl.introspect().items() if k.startswith("n_")},
    }


def train_all(
    plan: Plan,
    folder: str,
    workers: int = MAX_WORKERS,
    progress: Callable[[int, int], None] | None = None,
) -> tuple[dict[tuple[str, str, str], str], list[dict[str, Any]]]:
    """Every trained arm's state per configuration, learned in ``folder``: (label, ranger,
    model) -> state file, and what each training met."""
    os.makedirs(folder, exist_ok=True)
    jobs, where = [], {}
    for label, spec in plan.trained:
        for ranger, model in plan.configs:
            safe = re.sub(r"[^A-Za-z0-9_.-]+", "_", f"{label}_{ranger}_{model}")
            path = os.path.join(folder, f"{safe}.state")
            jobs.append((spec, ranger, model, plan.train_worlds, plan.budget, path))
            where[(label, ranger, model)] = path
    met = map_cells(train_one, jobs, workers=workers, progress=progress)
    return where, met


def _local_cell(job: tuple[WorldSpec, tuple[Any, ...]]) -> dict[str, Any]:
    """A local worker's cell: load the world (cached per process), run it."""
    spec, cell = job
    return episode(load(spec), cell)


def _cells(
    plan: Plan,
    worlds: Mapping[str, Mapping[str, Any]],
    states: Mapping[tuple[str, str, str], str] | None = None,
) -> list[tuple[WorldSpec, tuple]]:
    """Every run of the plan in its passable worlds: (world spec, cell of :func:`episode`)."""
    trained = dict(plan.trained)
    out = []
    for spec in plan.worlds:
        info = worlds[spec.name]
        if not info["passable"]:
            continue
        for ranger, model in plan.configs:
            for ctl in plan.controllers:
                for seed in plan.seeds:
                    cell: tuple[Any, ...] = (
                        spec.name,
                        ctl,
                        ranger,
                        model,
                        seed,
                        plan.budget
                        if spec.barn_index is not None  # BARN's protocol: 100 s, whatever the path
                        else world_budget(plan.budget, info["reference_m"]),
                        info["shortest_m"],
                        info["reference_m"],
                    )
                    if ctl in trained:  # a trained arm: its controller and its state
                        cell += (trained[ctl], (states or {})[(ctl, ranger, model)])
                    out.append((spec, cell))
    return out


def run_local(
    plan: Plan,
    workers: int = MAX_WORKERS,
    progress: Callable[[int, int], None] | None = None,
    states: Mapping[tuple[str, str, str], str] | None = None,
) -> tuple[dict[str, dict[str, Any]], list[dict[str, Any]]]:
    """Analyse every world, then run every cell in up to ``workers`` local processes
    (``states``: the trained arms' state files, :func:`train_all`)."""
    infos = map_cells(analyse, list(plan.worlds), workers=workers)
    worlds = {i["name"]: i for i in infos}
    cells = _cells(plan, worlds, states)
    runs = map_cells(_local_cell, cells, workers=workers, progress=progress)
    return worlds, runs


def run_cluster(
    plan: Plan,
    address: str,
    progress: Callable[[int, int], None] | None = None,
    timeout: float | None = None,
) -> tuple[dict[str, dict[str, Any]], list[dict[str, Any]]]:
    """The same on a Dask cluster at ``address``: each world is loaded here once and sent to the
    workers (no shared file system needed), cells are spread over them, results come back in
    the plan's order. ``ConnectionError`` when the scheduler cannot be reached."""
    from hsoc.bench import cluster

    wait = cluster.CONNECT_TIMEOUT_S if timeout is None else timeout
    with cluster.connect(address, wait) as client:
        infos = cluster.map_ordered(client, analyse, list(plan.worlds))
        worlds = {i["name"]: i for i in infos}
        jobs = _cells(plan, worlds)
        loaded = {spec.name: load(spec) for spec, _ in jobs}
        shared = cluster.share(client, loaded)
        runs = cluster.map_with(
            client, episode, [(shared[spec.name], cell) for spec, cell in jobs], progress
        )
    return worlds, runs
