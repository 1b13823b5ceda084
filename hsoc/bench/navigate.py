"""``hsoc bench navigate``: BARN's protocol on any corpus, for every controller and configuration.

Each run is one episode of the in-process harness (:func:`hsoc.bench.experiments.run_episode`, the
client's sync loop without zenoh) from a fresh controller, in a world of the corpus
(:mod:`hsoc.bench.corpus`): it succeeds when the robot reaches every target (BARN: within 1 m of the
goal) with no collision within the budget (BARN: 100 s, 1000 cycles; a longer task gets a
longer one, :func:`world_budget`); the first collision ends it.
Per run it records:

- ``success``, ``collision``, ``timeout`` (neither: the budget ran out);
- ``time_s``: the time to the goal (successes);
- ``path_m`` and ``spl``: the path driven, and success x shortest / max(driven, shortest), the
  shortest being the robot disc's shortest passable path to within the capture radius
  (:func:`server.sim.grid.shortest_path`);
- ``score``: BARN's, success x OT / clip(AT, 2 OT, 8 OT), OT = the reference path's length over
  the robot's top speed (:data:`TOP_SPEED`, a Pioneer's; BARN uses its Jackal's 2 m/s). The
  reference path is BARN's own (``path_N.npy``) for BARN worlds and our planner's path to the
  goal point for the others. At hsoc's constant 0.3 m/s, half the top speed, a run along the
  shortest path scores 0.5, BARN's maximum too.

Before anything runs, every world is analysed once: a world the robot's disc cannot pass
through is reported as such and not run; the others get their shortest paths and difficulty
measures (:func:`server.sim.grid.difficulty`). Results are summarised per controller and
configuration, and per difficulty band (BARN: its index, which orders its worlds by difficulty;
other corpora: the mean clearance along the shortest path), with a PNG of success against
difficulty. Cells run in up to two local processes, or on a Dask cluster (``--cluster``).
"""

from __future__ import annotations

import json
import math
import os
import platform
import re
import shutil
import statistics
import sys
import tempfile
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from hsoc.bench.configs import CONFIG_LABELS, CONFIGS
from hsoc.bench.corpus import SPLIT, CorpusError, WorldSpec, evenly, resolve
from hsoc.bench.episode import run_episode
from hsoc.bench.files import rewrite_block, write_json
from hsoc.bench.grid import MAX_WORKERS, map_cells
from hsoc.bench.progress import Progress
from hsoc.bench.provenance import code_at_start_and_end, code_version
from hsoc.bench.specs import make_controller, parse_spec
from hsoc.bench.summary import sign_test

#: The controllers a navigation bench compares, when they are registered.
CONTROLLERS = ("cm", "cm-paper", "ramp", "priority", "vfh", "vfhplus", "dwa")
#: BARN's budget: 100 s of 0.1 s cycles.
BUDGET = 1000
#: A longer task gets a longer budget: this many times the cycles its reference path takes at
#: the controllers' 0.3 m/s (BARN's 100 s is about 3 times its 10 m at 0.3 m/s), never less
#: than the plan's budget. BARN's worlds keep BARN's budget whatever their path (its protocol);
#: a generated world with five targets 40 m apart gets 4000.
BUDGET_FACTOR = 3.0
DRIVE_SPEED = 0.3


def world_budget(budget: int, reference_m: float | None) -> int:
    """The steps a run in a world of reference path ``reference_m`` gets (:data:`BUDGET_FACTOR`)."""
    if not reference_m:
        return budget
    return max(budget, math.ceil(BUDGET_FACTOR * reference_m / (DRIVE_SPEED * CYCLE_S)))


#: The simulator's cycle (s): ``server.sim.Simulator``'s default.
CYCLE_S = 0.1
#: The robot's top speed (m/s) for BARN's optimal time: a Pioneer 1's (``server.sim.motion``).
TOP_SPEED = 0.6
#: BARN's score clips the actual time to [2 OT, 8 OT].
SCORE_CLIP = (2.0, 8.0)
#: ``--quick``: this many worlds of the corpus, spread over its difficulty order ...
QUICK_WORLDS = 3
#: ... in these configurations.
QUICK_CONFIGS: tuple[tuple[str, str], ...] = (("laser", "ideal"), ("sonar", "realistic"))
#: BARN's difficulty bands: its index in steps of 50 (its worlds are ordered by difficulty).
BARN_BAND = 50
#: Other corpora's bands by the mean clearance (m) along the shortest path: open, moderate,
#: tight (bounds chosen once, on BARN's train worlds' spread; a reporting choice, not a setting).
CLEARANCE_BANDS = (0.9, 0.6)


@dataclass(frozen=True)
class Plan:
    """What one bench runs: worlds, controllers, configurations, seeds and budget."""

    corpus: str
    worlds: tuple[WorldSpec, ...]
    controllers: tuple[str, ...]
    configs: tuple[tuple[str, str], ...]
    seeds: tuple[int, ...] = (0,)
    budget: int = BUDGET
    quick: bool = False
    #: ``--train``: the corpus the learning controllers first learn through, its worlds, and
    #: each trained arm's label -> the controller it trains (``cm@barn-train:40`` -> ``cm``)
    train: str | None = None
    train_worlds: tuple[WorldSpec, ...] = ()
    trained: tuple[tuple[str, str], ...] = ()

    @property
    def block(self) -> str:
        """The name of this bench's block in a Markdown file: the corpus, and the train
        corpus after an ``@``."""
        return self.corpus if self.train is None else f"{self.corpus}@{self.train}"


def make_plan(
    corpus: str,
    controllers: Sequence[str] | None = None,
    configs: Sequence[tuple[str, str]] | None = None,
    seeds: int = 1,
    budget: int = BUDGET,
    quick: bool = False,
    barn_dir: str | None = None,
    train: str | None = None,
) -> Plan:
    """A plan for ``corpus``; ``CorpusError``/``ValueError`` for a bad corpus or controller.

    ``train``: a corpus every learning controller of the plan (one that saves a state: ``cm``,
    ``cm-paper``) first learns through, one run per world in its order and per configuration,
    from a fresh module; its trained arm (``cm@TRAIN``) then runs every test cell from that
    state, still learning, beside the fresh one. The train worlds must not be test worlds.
    """
    from hsoc.controller import registry

    known = set(registry.names())
    if controllers is None:
        chosen = tuple(c for c in CONTROLLERS if c in known)
    else:
        for c in controllers:  # a name, or name:{json parameters}; ValueError says which
            parse_spec(c)
        chosen = tuple(controllers)
    specs = resolve(corpus, barn_dir=barn_dir)  # after the names: a typo is told at once
    cfgs = tuple(configs) if configs is not None else CONFIGS
    if quick:
        specs = evenly(specs, QUICK_WORLDS)
        cfgs = tuple(c for c in cfgs if c in QUICK_CONFIGS) or cfgs[:1]
    if seeds < 1 or budget < 1:
        raise ValueError("seeds and budget must be >= 1")
    if train is None:
        return Plan(corpus, tuple(specs), chosen, cfgs, tuple(range(seeds)), budget, quick)
    train_specs = resolve(train, barn_dir=barn_dir)
    if quick:
        train_specs = evenly(train_specs, QUICK_WORLDS)
    both = sorted({w.name for w in specs} & {w.name for w in train_specs})
    if both:
        raise ValueError(f"train and test worlds overlap: {', '.join(both[:5])}")
    learners = [c for c in chosen if hasattr(make_controller(parse_spec(c)), "save")]
    if not learners:
        raise ValueError("--train needs a learning controller (cm, cm-paper)")
    trained = tuple((f"{c}@{train}", c) for c in learners)
    return Plan(
        corpus,
        tuple(specs),
        chosen + tuple(label for label, _ in trained),
        cfgs,
        tuple(range(seeds)),
        budget,
        quick,
        train,
        tuple(train_specs),
        trained,
    )


# ---------------------------------------------------------------- analysis (once per world)


#: Worlds a process has loaded, by name (a worker runs many cells of the same world).
_LOADED: dict[str, Any] = {}
#: ... at most this many at a time (a BARN world is ~1 MB with its segments and caches).
_LOADED_MAX = 8


def _world(spec: WorldSpec) -> Any:
    key = repr(spec)
    if key not in _LOADED:
        if len(_LOADED) >= _LOADED_MAX:
            _LOADED.pop(next(iter(_LOADED)))
        _LOADED[key] = spec.load()
    return _LOADED[key]


def analyse(spec: WorldSpec) -> dict[str, Any]:
    """Load ``spec`` and measure it: passable?, shortest and reference lengths, difficulty."""
    from hsoc.server.sim import WorldError
    from hsoc.server.sim.grid import difficulty, passable, shortest_path

    info: dict[str, Any] = spec.label()
    try:
        world = _world(spec)
    except WorldError as e:
        return info | {"passable": False, "reason": f"cannot load: {e}"}
    info["targets"] = len(world.targets)
    ok = passable(world)
    if not ok.passable:
        return info | {"passable": False, "reason": ok.reason}
    start = world.robot_start[:2]
    shortest = reference = 0.0
    legs = []
    for goal in world.targets:
        near = shortest_path(world, start, goal, goal_tolerance=world.target_radius)
        full = shortest_path(world, start, goal)
        if near is None or full is None:  # passable() said it is; a planner disagreement
            return info | {"passable": False, "reason": f"no path to {goal}"}
        shortest += near.length
        reference += full.length
        legs.append(full)
        start = goal
    diff = difficulty(world, legs[0]) if len(legs) == 1 else difficulty(world)
    info |= {
        "passable": True,
        "shortest_m": round(shortest, 3),
        "planner_reference_m": round(reference, 3),
        "difficulty": {k: round(float(v), 4) for k, v in diff.items()},
    }
    if spec.reference_m is None:
        info["reference_m"] = round(reference, 3)
    return info


# ---------------------------------------------------------------- one run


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
        world = _world(ws)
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
    return episode(_world(spec), cell)


# ---------------------------------------------------------------- running


def _cells(
    plan: Plan,
    worlds: Mapping[str, Mapping[str, Any]],
    states: Mapping[tuple[str, str, str], str] | None = None,
) -> list[tuple[WorldSpec, tuple]]:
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
        loaded = {spec.name: _world(spec) for spec, _ in jobs}
        shared = cluster.share(client, loaded)
        runs = cluster.map_with(
            client, episode, [(shared[spec.name], cell) for spec, cell in jobs], progress
        )
    return worlds, runs


# ---------------------------------------------------------------- summaries


def band_of(info: Mapping[str, Any]) -> tuple[int, str]:
    """A world's difficulty band: ``(order, label)``; BARN by index, others by clearance."""
    idx = info.get("barn_index")
    if idx is not None:
        lo = (int(idx) // BARN_BAND) * BARN_BAND
        return lo, f"BARN {lo}-{lo + BARN_BAND - 1}"
    c = info.get("difficulty", {}).get("clearance_mean")
    if c is None:
        return 99, "unknown"
    hi, mid = CLEARANCE_BANDS
    if c >= hi:
        return 0, f"clearance >= {hi:g} m"
    if c >= mid:
        return 1, f"clearance {mid:g}-{hi:g} m"
    return 2, f"clearance < {mid:g} m"


def _rates(rs: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    n = len(rs)
    wins = [r for r in rs if r["success"]]
    out: dict[str, Any] = {
        "runs": n,
        "success": round(sum(r["success"] for r in rs) / n, 4),
        "collision": round(sum(r["collision"] for r in rs) / n, 4),
        "timeout": round(sum(r["timeout"] for r in rs) / n, 4),
        "score": round(statistics.fmean(r["score"] for r in rs), 4),
        "spl": round(statistics.fmean(r["spl"] for r in rs), 4),
        "time_s_median": round(statistics.median(r["time_s"] for r in wins), 1) if wins else None,
        "path_m_median": round(statistics.median(r["path_m"] for r in rs), 2),
    }
    return out


def config_label(ranger: str, model: str) -> str:
    return CONFIG_LABELS.get((ranger, model), f"{model}/{ranger}")


def summarise(
    worlds: Mapping[str, Mapping[str, Any]], runs: Sequence[Mapping[str, Any]]
) -> dict[str, Any]:
    """Per controller x configuration, and per controller x configuration x band."""
    by: dict[tuple[str, str], list[Mapping[str, Any]]] = {}
    bands: dict[tuple[str, str, int, str], list[Mapping[str, Any]]] = {}
    for r in runs:
        cfg = config_label(r["ranger"], r["model"])
        by.setdefault((r["controller"], cfg), []).append(r)
        order, label = band_of(worlds[r["world"]])
        bands.setdefault((r["controller"], cfg, order, label), []).append(r)
    table: dict[str, dict[str, Any]] = {}
    for (ctl, cfg), rs in by.items():
        table.setdefault(ctl, {})[cfg] = _rates(rs)
    band_rows = [
        {"controller": ctl, "config": cfg, "band": label, "order": order} | _rates(rs)
        for (ctl, cfg, order, label), rs in sorted(bands.items(), key=lambda kv: kv[0][2])
    ]
    return {"table": table, "bands": band_rows}


def document(
    plan: Plan,
    worlds: Mapping[str, Mapping[str, Any]],
    runs: Sequence[Mapping[str, Any]],
    wall: float,
    engine: str,
    code: Mapping[str, Any] | None = None,
    training: Sequence[Mapping[str, Any]] = (),
) -> dict[str, Any]:
    """The results document: plan, split, code version (``code``: taken at the start, see
    :func:`code_at_start_and_end`), worlds, summaries, every run; with ``--train``, what each
    training met."""
    splits = sorted({w["split"] for w in worlds.values()})
    train = None
    if plan.train is not None:
        train = {
            "corpus": plan.train,
            "worlds": [w.name for w in plan.train_worlds],
            "split": sorted({w.split for w in plan.train_worlds}),
            "arms": dict(plan.trained),
            "met": list(training),
        }
    return {
        "bench": "navigate",
        "meta": {
            "corpus": plan.corpus,
            "block": plan.block,
            "train": train,
            "controllers": list(plan.controllers),
            "configs": [config_label(*c) for c in plan.configs],
            "seeds": list(plan.seeds),
            "budget_steps": plan.budget,
            "cycle_s": CYCLE_S,
            "top_speed": TOP_SPEED,
            "quick": plan.quick,
            "engine": engine,
            "runs": len(runs),
            "wall_s": round(wall, 1),
            "cpus": os.cpu_count(),
            "python": platform.python_version(),
            "code": dict(code) if code is not None else code_version(),
            "split": {"declared": SPLIT, "worlds_in": splits},
        },
        "worlds": dict(worlds),
        "impassable": sorted(n for n, w in worlds.items() if not w["passable"]),
        "summary": summarise(worlds, runs),
        "runs": [{k: v for k, v in r.items() if k != "elapsed_s"} for r in runs],
    }


# ---------------------------------------------------------------- printing


def _pct(x: float) -> str:
    return f"{100 * x:.0f}%"


def _rows(doc: Mapping[str, Any]) -> tuple[list[str], list[list[str]]]:
    table = doc["summary"]["table"]
    configs = doc["meta"]["configs"]
    head = ["controller", *configs]
    rows = []
    for ctl in doc["meta"]["controllers"]:
        row = [ctl]
        for cfg in configs:
            s = table.get(ctl, {}).get(cfg)
            row.append(
                "-"
                if s is None
                else f"{_pct(s['success'])} ({_pct(s['collision'])} col) {s['score']:.3f}"
            )
        rows.append(row)
    return head, rows


def _band_rows(doc: Mapping[str, Any]) -> tuple[list[str], list[list[str]]]:
    bands = doc["summary"]["bands"]
    labels: list[str] = []
    for b in bands:
        if b["band"] not in labels:
            labels.append(b["band"])
    head = ["controller", "config", *labels]
    cell = {(b["controller"], b["config"], b["band"]): b for b in bands}
    rows = []
    for ctl in doc["meta"]["controllers"]:
        for cfg in doc["meta"]["configs"]:
            vals = [cell.get((ctl, cfg, lab)) for lab in labels]
            if all(v is None for v in vals):
                continue
            rows.append(
                [ctl, cfg]
                + ["-" if v is None else f"{_pct(v['success'])} of {v['runs']}" for v in vals]
            )
    return head, rows


def _plain(head: list[str], rows: list[list[str]]) -> str:
    widths = [max(len(r[i]) for r in [head, *rows]) for i in range(len(head))]
    lines = ["  ".join(h.ljust(w) for h, w in zip(head, widths, strict=True))]
    lines += ["  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)) for r in rows]
    return "\n".join(lines)


def _md(head: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def _header(doc: Mapping[str, Any]) -> str:
    m = doc["meta"]
    n_worlds = sum(w["passable"] for w in doc["worlds"].values())
    code = str(m["code"].get("commit", m["code"].get("package")))[:12]
    if m["code"].get("dirty"):
        code += " (dirty)"
    if m["code"].get("changed_during_run"):
        code += " (CHANGED DURING THE RUN: not a result)"
    trained = ""
    if m.get("train"):
        t = m["train"]
        met = "; ".join(
            f"{x['controller']} {x['config']}: {x['captures']} captures, {x['collisions']} "
            f"collisions"
            for x in t["met"]
        )
        trained = (
            f"; the @ arms first learned through {t['corpus']} ({len(t['worlds'])} worlds, "
            f"{', '.join(t['split'])}; {met})"
        )
    return (
        f"corpus {m['corpus']}: {n_worlds} worlds ({', '.join(m['split']['worlds_in'])}), "
        f"{len(m['controllers'])} controllers, {len(m['configs'])} configurations, "
        f"{len(m['seeds'])} seed(s), budget {m['budget_steps']} steps (BARN's; other worlds: "
        f"{BUDGET_FACTOR:g}x a longer reference path's); {m['runs']} runs in "
        f"{m['wall_s']} s ({m['engine']}); code {code}{trained}"
    )


#: Controllers compared run for run when a bench has both: the learner and its twin without
#: learning (``ramp``: the same innate parts, a fixed switch).
PAIRS = (("cm", "ramp"),)


def _pair_rows(doc: Mapping[str, Any]) -> tuple[list[str], list[list[str]]]:
    """Per pair of :data:`PAIRS` in the bench and per configuration, the runs on the same world
    and seed compared by :func:`hsoc.bench.experiments.sign_test` (captures, collisions; BARN: a
    success beats a failure, a timeout beats a collision)."""
    ctls = doc["meta"]["controllers"]
    by: dict[tuple[str, str, str, int], dict[str, tuple[int, int]]] = {}
    for r in doc["runs"]:
        key = (r["world"], r["ranger"], r["model"], r["seed"])
        by.setdefault(key, {})[r["controller"]] = (int(r["captures"]), int(r["collision"]))
    head = ["pair", "config", "pairs", "first better", "second better", "neither", "p (first)"]
    rows = []
    arms = (doc["meta"].get("train") or {}).get("arms", {})
    pairs_of = [*PAIRS, *((a, b) for a, b in arms.items()), *((a, "ramp") for a in arms)]
    for a, b in pairs_of:
        if a not in ctls or b not in ctls:
            continue
        for ranger, model in sorted({(k[1], k[2]) for k in by}):
            pairs = [(v[a], v[b]) for k, v in by.items() if k[1:3] == (ranger, model)]
            pairs = [(x, y) for x, y in pairs if x is not None and y is not None]
            better, worse, neither, p = sign_test(pairs)
            rows.append(
                [
                    f"{a} vs {b}",
                    config_label(ranger, model),
                    str(len(pairs)),
                    str(better),
                    str(worse),
                    str(neither),
                    f"{p:.2g}",
                ]
            )
    return head, rows


def format_text(doc: Mapping[str, Any]) -> str:
    """The tables as plain text: success (collision rate) and mean BARN score per cell."""
    parts = [_header(doc), "", "success (collisions) mean score", _plain(*_rows(doc))]
    head, pairs = _pair_rows(doc)
    if pairs:
        parts += ["", "run for run (sign test)", _plain(head, pairs)]
    parts += ["", "success by difficulty band", _plain(*_band_rows(doc))]
    if doc["impassable"]:
        parts += ["", "impassable, not run: " + ", ".join(doc["impassable"])]
    return "\n".join(parts)


def format_markdown(doc: Mapping[str, Any]) -> str:
    """The same tables as Markdown."""
    parts = [_header(doc), "", "Success (collision rate) and mean BARN score:", ""]
    parts += [_md(*_rows(doc))]
    head, pairs = _pair_rows(doc)
    if pairs:
        parts += [
            "",
            "Run for run, same world and seed (sign test; p: the chance of the first's wins or "
            "more if each decided pair were a coin toss):",
            "",
            _md(head, pairs),
        ]
    parts += ["", "Success by difficulty band:", "", _md(*_band_rows(doc))]
    if doc["impassable"]:
        parts += ["", "Impassable, not run: " + ", ".join(doc["impassable"])]
    return "\n".join(parts)


def write_plot(doc: Mapping[str, Any], path: str) -> str | None:
    """A PNG of success rate against difficulty band, one line per controller and one panel per
    configuration; the reason when it cannot be drawn (no matplotlib), else None."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return "no PNG: matplotlib is not installed (pip install 'hsoc[plots]')"
    bands = doc["summary"]["bands"]
    configs = doc["meta"]["configs"]
    labels: list[str] = []
    for b in sorted(bands, key=lambda b: b["order"]):
        if b["band"] not in labels:
            labels.append(b["band"])
    cols = min(2, len(configs))
    rows = (len(configs) + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(6 * cols, 3.6 * rows), squeeze=False)
    for ax, cfg in zip(axes.flat, configs, strict=False):
        for ctl in doc["meta"]["controllers"]:
            cells = [b for b in bands if b["controller"] == ctl and b["config"] == cfg]
            if not cells:
                continue
            ys = {b["band"]: b["success"] for b in cells}
            xs = [i for i, lab in enumerate(labels) if lab in ys]
            ax.plot(xs, [ys[labels[i]] for i in xs], marker="o", label=ctl)
        ax.set_title(cfg)
        ax.set_xticks(range(len(labels)), labels, rotation=20, fontsize=8)
        ax.set_ylim(-0.05, 1.05)
        ax.set_ylabel("success")
        ax.grid(alpha=0.3)
    for ax in list(axes.flat)[len(configs) :]:
        ax.axis("off")
    axes.flat[0].legend(fontsize=8)
    fig.suptitle(f"hsoc bench navigate: {doc['meta']['corpus']} (harder to the right)")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return None


# ---------------------------------------------------------------- the generated block of a doc

#: The block of a Markdown file that ``--doc FILE`` rewrites (one per corpus).
DOC_BEGIN = "<!-- hsoc bench navigate --worlds {corpus}: generated, do not edit by hand -->"
DOC_END = "<!-- end of hsoc bench navigate --worlds {corpus} -->"


def update_doc(path: str, doc: Mapping[str, Any], png: str | None = None) -> None:
    """Rewrite ``path``'s block for this corpus with the Markdown tables; ``png`` is copied
    beside it, to ``img/navigate_<corpus>.png``, and linked. ``ValueError`` when the file has
    no such block (it is never appended blindly)."""
    corpus = doc["meta"].get("block", doc["meta"]["corpus"])
    begin, end = DOC_BEGIN.format(corpus=corpus), DOC_END.format(corpus=corpus)
    with open(path, encoding="utf-8") as f:
        text = f.read()
    i, j = text.find(begin), text.find(end)
    if i < 0 or j < i:  # checked before the PNG is copied
        raise ValueError(f"{path}: no block '{begin}' ... '{end}' to rewrite")
    body = format_markdown(doc)
    if png is not None:
        rel = f"img/navigate_{re.sub(r'[^A-Za-z0-9_-]+', '_', corpus).strip('_')}.png"
        dest = os.path.join(os.path.dirname(os.path.abspath(path)), rel)
        os.makedirs(os.path.dirname(dest), exist_ok=True)
        if os.path.abspath(png) != dest:
            shutil.copyfile(png, dest)
        body += f"\n\n![success against difficulty, {corpus}]({rel})"
    rewrite_block(path, begin, end, body + "\n")


# ---------------------------------------------------------------- the command


def planned(specs: Sequence[str] | None, planner: str) -> list[str] | None:
    """``specs`` (None: :data:`CONTROLLERS`) each steered by ``planner``: ``dwa:{...}`` ->
    ``dwa+gradient:{...}``; a spec that names a planner already keeps its own. "none": as
    they are."""
    if planner == "none":
        return None if specs is None else list(specs)
    out = []
    for spec in CONTROLLERS if specs is None else specs:
        name, colon, rest = spec.partition(":")
        out.append(spec if "+" in name else f"{name}+{planner}{colon}{rest}")
    return out


def main(
    corpus: str,
    controllers: Sequence[str] | None = None,
    configs: Sequence[tuple[str, str]] | None = None,
    seeds: int = 1,
    budget: int = BUDGET,
    quick: bool = False,
    as_json: bool = False,
    markdown: bool = False,
    out_dir: str | None = None,
    workers: int = MAX_WORKERS,
    cluster: str | None = None,
    cluster_timeout: float | None = None,
    barn_dir: str | None = None,
    doc_file: str | None = None,
    from_file: str | None = None,
    train: str | None = None,
) -> int:
    """``hsoc bench navigate``: plan, run (locally or on a cluster), print, write the files;
    ``from_file``: print (and ``--doc``) a saved navigate.json instead of running; ``train``:
    the learning controllers' trained arms (:func:`make_plan`)."""
    if from_file is not None:
        try:
            with open(from_file, encoding="utf-8") as f:
                saved = json.load(f)
            if not isinstance(saved, dict) or saved.get("bench") != "navigate":
                raise ValueError(f"{from_file}: not a bench navigate result file")
        except (OSError, ValueError) as e:
            print(f"hsoc bench navigate: {e}", file=sys.stderr)
            return 2
        if doc_file is not None:
            beside = os.path.join(os.path.dirname(os.path.abspath(from_file)), "navigate.png")
            try:
                update_doc(doc_file, saved, beside if os.path.exists(beside) else None)
            except (OSError, ValueError) as e:
                print(f"hsoc bench navigate: {e}", file=sys.stderr)
                return 2
        fmt = format_markdown if markdown else format_text
        print(json.dumps(saved) if as_json else fmt(saved))
        return 0
    try:
        if train is not None and cluster is not None:
            raise ValueError("--train runs on this machine: leave out --cluster")
        plan = make_plan(corpus, controllers, configs, seeds, budget, quick, barn_dir, train)
    except (CorpusError, ValueError) as e:
        print(f"hsoc bench navigate: {e}", file=sys.stderr)
        return 2
    progress = Progress("bench navigate", quiet=as_json)
    code = code_version()
    t0 = time.monotonic()
    training: list[dict[str, Any]] = []
    try:
        if cluster is not None:
            worlds, runs = run_cluster(plan, cluster, progress, cluster_timeout)
            engine = f"dask {cluster}"
        else:
            with tempfile.TemporaryDirectory(prefix="hsoc-train-") as folder:
                states = None
                if plan.train is not None:
                    states, training = train_all(
                        plan, out_dir or folder, workers, Progress("bench navigate: train")
                    )
                worlds, runs = run_local(plan, workers, progress, states)
            engine = f"{min(workers, MAX_WORKERS)} local processes"
    except (ConnectionError, ImportError, OSError) as e:
        print(f"hsoc bench navigate: {e}", file=sys.stderr)
        return 2
    doc = document(
        plan, worlds, runs, time.monotonic() - t0, engine, code_at_start_and_end(code), training
    )
    notes = []
    if out_dir is not None:
        os.makedirs(out_dir, exist_ok=True)
        png = os.path.join(out_dir, "navigate.png")
        why = write_plot(doc, png)
        doc["plot"] = None if why else os.path.basename(png)
        path = os.path.join(out_dir, "navigate.json")
        write_json(path, doc)
        notes.append(f"wrote {path}" + (f" ({why})" if why else f" and {png}"))
    if doc_file is not None:
        png_path = os.path.join(out_dir, "navigate.png") if out_dir and doc.get("plot") else None
        try:
            update_doc(doc_file, doc, png_path)
        except (OSError, ValueError) as e:
            print(f"hsoc bench navigate: {e}", file=sys.stderr)
            return 2
        notes.append(f"rewrote the {plan.block} block of {doc_file}")
    if as_json:
        print(json.dumps(doc))
    else:
        print(format_markdown(doc) if markdown else format_text(doc))
    for n in notes:
        print(f"bench navigate: {n}", file=sys.stderr)
    return 0


__all__ = ["Plan", "analyse", "episode", "main", "make_plan", "score", "summarise"]
