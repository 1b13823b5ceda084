"""The in-process experiment harness: the paper's tables without zenoh, one run at a time or a grid.

A run drives the simulator (``server.sim``) directly with a controller, in the order the client
daemon's sync loop uses (``client/daemon.py``): build the observation from the SIP and scan ->
``learn("collision"|"capture", obs)`` in the cycle the event is reported -> ``step(obs)`` ->
send DHEAD (or RVEL) and VEL (``client.actions``, the daemon's own mapping). So a result here
is what the same controller does over zenoh in lockstep::

    from hsoc.bench.experiments import run_episode, run_grid, summarise
    r = run_episode("table3", "laser", "ideal", "cm", seed=0)
    r["captures"], r["collisions"], r["collisions_first_half"], r["collisions_second_half"]
    rows = run_grid(["table3"], ["cm", "blend", "priority", "vfh"], seeds=range(10))
    print(format_table(summarise(rows)))

Targets are fixed by the world file (the same sequence for every controller and seed); the seed
drives only the realistic model's noise (odometry, laser, sonar), so the ideal model is the same
run for every seed.
"""

from __future__ import annotations

import math
import multiprocessing
import os
import statistics
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from hsoc.controller import registry
from hsoc.controller.base import Controller, Observation

if TYPE_CHECKING:
    from hsoc.server.sim import World

#: The step budget of one 15-target run (0.1 s cycles): 8000 steps are 800 s, 240 m at 0.3 m/s,
#: 16 m per target. The innate blend needs a median of about 3300 steps for table3 and table4
#: (docs/notes/controller-history.md §6); the learning CM about 2700-3200; 8000 leaves room for the
#: slowest seeds and makes a looping controller show up as misses, not as an endless run.
STEP_BUDGET = 8000

#: The four configurations of the paper's Tables I-IV: (ranger, model). "ideal" is RS (exact
#: sensors, no dynamics), "realistic" is SS (Saphira's noisy Pioneer 1).
CONFIGS: tuple[tuple[str, str], ...] = (
    ("laser", "ideal"),
    ("laser", "realistic"),
    ("sonar", "ideal"),
    ("sonar", "realistic"),
)

#: Start-pose jitter of seeds >= 1: up to this many metres in x and y and degrees of heading.
#: The ideal model has no noise, so without it every seed would be the same run; with it the
#: seeds of every configuration are different approaches to the same target sequence. Seed 0
#: is the world's own start pose (what ``hsoc client --seed 0`` drives over zenoh).
START_JITTER = (0.3, 30.0)

#: ``hsoc bench paper`` (and ``other`` here) end a run once the robot has been pressed against
#: an obstacle for this many consecutive cycles (50 s): it is stuck (only the fixed blend and TS
#: alone ever are; no other run stalls for more than about 50 cycles in all), and the rest of
#: the budget would only repeat the same numbers.
STUCK_STEPS = 500

#: At most this many worker processes: the machine is shared (2 cores).
MAX_WORKERS = 2

#: A controller as a grid cell names it: a registry name, or a name with constructor overrides
#: (for ablations), e.g. ``("cm", {"vigilance": 0.8})``.
ControllerSpec = str | tuple[str, Mapping[str, Any]]


def spec_label(spec: ControllerSpec) -> str:
    """A short, stable label for a controller spec: ``cm``, ``cm[vigilance=0.8]`` or
    ``cm[without=hold+yield]`` (a list of names joined by ``+``; any other list or mapping as
    compact JSON)."""
    import json

    if isinstance(spec, str):
        return spec
    name, kwargs = spec
    if not kwargs:
        return name

    def show(v: Any) -> str:
        if isinstance(v, list | tuple) and all(isinstance(x, str) for x in v):
            return "+".join(v)
        if isinstance(v, list | tuple | dict):
            return json.dumps(v, sort_keys=True, separators=(",", ":"))
        return str(v)

    inner = ",".join(f"{k}={show(kwargs[k])}" for k in sorted(kwargs))
    return f"{name}[{inner}]"


def make_controller(
    spec: ControllerSpec | Controller,
    learning: bool | None = None,
    state: str | os.PathLike[str] | None = None,
) -> Controller:
    """A controller from a spec (or the instance itself), optionally loaded from a saved state.

    ``state`` names a file written by ``CoordinationModule.save``; the controller is then the
    saved one (its parameters come from the file, ``spec`` is only its label). A spec's
    parameters may hold ``"learning": false`` (``cm:{"learning": false}``): the module then
    acts untrained and frozen, as ``learning=False`` makes it. ``learning``
    False freezes a learning controller (it acts, it does not learn), True unfreezes it, None
    leaves it as it is (a fresh or loaded controller learns).
    """
    if state is not None:
        from hsoc.controller.state import load_controller

        ctl: Controller = load_controller(state)
        name, kw = (
            (spec, {}) if isinstance(spec, str) else spec if isinstance(spec, tuple) else ("", {})
        )
        if name:  # the saved module, steered by the spec's planner if it names one
            settings = {k[8:]: v for k, v in kw.items() if k.startswith("planner.")}
            ctl = registry.with_planner(ctl, registry.split(name)[1], settings)
    elif isinstance(spec, str):
        ctl = registry.make(spec)
    elif isinstance(spec, tuple):
        name, kwargs = spec
        params = dict(kwargs)
        frozen = params.pop("learning", None)  # a spec may freeze a learning controller
        ctl = registry.make(name, **params)
        if frozen is not None and learning is None:
            if not hasattr(ctl, "learning"):
                raise ValueError(f"{name!r} does not learn: 'learning' is not its parameter")
            ctl.learning = bool(frozen)
    else:
        ctl = spec
    if learning is not None and hasattr(ctl, "learning"):
        ctl.learning = learning
    return ctl


def _halves(targets_total: int) -> int:
    """Legs in the first half of a run: targets 1..floor(T/2); the second half has the rest.

    By legs rather than steps because learning happens at events: "fewer collisions in the
    second half" then means fewer per target, and with an odd count the second half has the
    extra leg, so the comparison is conservative.
    """
    return targets_total // 2


def run_episode(
    world: str | World,
    ranger: str,
    model: str,
    controller: ControllerSpec | Controller,
    seed: int,
    steps_budget: int = STEP_BUDGET,
    learning: bool | None = None,
    state: str | os.PathLike[str] | None = None,
    save_state: str | os.PathLike[str] | None = None,
    trace: bool = False,
    start_jitter: tuple[float, float] | None = START_JITTER,
    stuck_steps: int | None = None,
    keep_going: bool = False,
    stop_on_collision: bool = False,
) -> dict[str, Any]:
    """Run ``controller`` in ``world`` until every target is captured or the budget is spent.

    ``world``: a shipped world's name, a world file's path (any format ``load_world`` reads) or
    a loaded :class:`~server.sim.World`.

    ``controller``: a registry name, a spec with overrides, or an instance (kept as it is, so a
    learning controller carries its experience from run to run; ``reset()`` clears only its
    per-run transient state). ``learning``: freeze (False) or unfreeze (True) a learning
    controller for this run; None leaves it as it is. ``state``: start from a saved state file.
    ``save_state``: save the learned state there at the end (learning controllers only).
    ``trace``: also return the true path and the collision poses. ``start_jitter``: (m, deg)
    perturbation of the start pose for seeds >= 1 (:data:`START_JITTER`; None: the world's own
    start every time). ``stuck_steps``: end the run early once the robot has been pressed
    against an obstacle (the SIP's stall flag) for this many consecutive cycles -- it is stuck,
    the remaining targets are misses (``stuck`` True in the result); None: run out the budget.
    ``keep_going``: run the whole budget even after the last capture (``hsoc client
    --keep-going``: Table I's exploration; with no target left TS has no opinion).
    ``stop_on_collision``: end the run at its first collision (BARN's protocol: a collision is a
    failed run; ``hsoc bench navigate``).

    Returns a dict: ``captures``, ``collisions``, ``steps``, ``targets_total``, ``path_length``
    (m, true pose), ``stalled_steps``, ``collisions_first_half`` / ``collisions_second_half``
    (collisions while seeking targets 1..floor(T/2) / the rest, see :func:`_halves`),
    ``curve`` [(step, captures, collisions)] at every event, ``neurons`` {OD, TA, TD} at the end
    (empty for innate controllers), ``steps_per_capture``, ``collisions_per_capture``, for the
    learning CM ``near_misses`` and its halves (``near_misses_first_half``/``_second_half``: its
    virtual-bumper learning events, the ``near-miss`` part), and the run's identity
    (world, ranger, model, controller, seed, steps_budget, learning); ``capture_steps``: the
    step of every capture, in order.
    """
    from hsoc.client.env import SimEnv
    from hsoc.client.episode import Hooks, RunConfig, run
    from hsoc.server.sim import Simulator, World, load_world

    ctl = make_controller(controller, learning=learning, state=state)
    w = world if isinstance(world, World) else load_world(world)
    sim = Simulator(w, ranger=ranger, model=model, seed=seed, caster="compiled")

    def start(s: Any, seed: int) -> Any:
        return _jitter_start(s, w, seed, start_jitter) if start_jitter and seed > 0 else None

    env = SimEnv(sim, start=start)
    metrics = _Metrics(env, ctl, len(w.targets), trace, stuck_steps, stop_on_collision)
    cfg = RunConfig(steps=steps_budget, seed=seed, until_done=not keep_going)
    t0 = time.perf_counter()
    r = run(env, ctl, cfg, Hooks(on_state=metrics.on_state))
    elapsed = time.perf_counter() - t0
    neurons: dict[str, int] = {}
    intro = ctl.introspect()
    for k in ("OD", "TA", "TD"):
        key = f"n_{k}"
        if key in intro:
            neurons[k] = int(intro[key])
    if save_state is not None:
        save = getattr(ctl, "save", None)
        if save is None:
            raise TypeError(f"controller {ctl.name!r} has no learned state to save")
        save(save_state)
    m = metrics
    result: dict[str, Any] = {
        "world": w.name,
        "ranger": ranger,
        "model": model,
        "controller": spec_label(controller) if isinstance(controller, str | tuple) else ctl.name,
        "seed": seed,
        "steps_budget": steps_budget,
        "learning": bool(getattr(ctl, "learning", False)),
        "captures": r.captures,
        "collisions": r.collisions,
        "steps": r.steps,
        "targets_total": m.total,
        "path_length": round(m.path, 3),
        "stalled_steps": m.stalled,
        "stuck": m.stuck,
        "collisions_first_half": m.first_half,
        "collisions_second_half": m.second_half,
        "steps_per_capture": round(r.steps / r.captures, 1) if r.captures else None,
        "collisions_per_capture": round(r.collisions / r.captures, 3) if r.captures else None,
        "curve": r.curve,
        "capture_steps": m.capture_steps,
        "neurons": neurons,
        "elapsed_s": round(elapsed, 3),
    }
    nm_end = _near_misses(ctl)
    if m.nm0 is not None and nm_end is not None:
        first = (m.nm_split if m.nm_split is not None else nm_end) - m.nm0
        result["near_misses"] = nm_end - m.nm0
        result["near_misses_first_half"] = first
        result["near_misses_second_half"] = nm_end - m.nm0 - first
    if trace:
        result["trajectory"] = m.xs
        result["collision_poses"] = m.hits
    return result


class _Metrics:
    """What the benches measure of a run beyond the loop's counts, state by state: the true
    path, stalls, collisions before and after half the targets, near misses, and the stuck and
    BARN (first collision) stops."""

    def __init__(
        self,
        env: Any,
        ctl: Controller,
        total: int,
        trace: bool,
        stuck_steps: int | None,
        stop_on_collision: bool,
    ) -> None:
        self.env, self.ctl, self.total = env, ctl, total
        self.split = _halves(total)
        self.trace, self.stuck_steps, self.stop_on_collision = trace, stuck_steps, stop_on_collision
        self.stalled = self.first_half = self.second_half = self.pressed = 0
        self.path = 0.0
        self.stuck = False
        self.capture_steps: list[int] = []
        self.xs: list[tuple[float, float]] = []
        self.hits: list[tuple[float, float]] = []
        self.nm0 = _near_misses(ctl)  # the CM's own near-miss events (None: it has none)
        self.nm_split: int | None = None
        self._at: tuple[float, float] | None = None

    def on_state(self, r: Any, state: Any, new_col: int, new_cap: int) -> bool:
        x, y, _ = self.env.pose
        if self._at is None:  # the state the run begins on: where the path starts
            self._at = (x, y)
            self.xs.append((x, y))
            return False
        if new_col:
            if r.captures - new_cap < self.split:
                self.first_half += 1
            else:
                self.second_half += 1
        if new_cap:
            self.capture_steps.append(r.steps)
            if r.captures == self.split and self.nm0 is not None:
                self.nm_split = _near_misses(self.ctl)
        stall = bool(state.sip.stall)
        self.stalled += stall
        self.pressed = self.pressed + 1 if stall else 0
        x0, y0 = self._at
        self.path += math.hypot(x - x0, y - y0)
        self._at = (x, y)
        if self.trace:
            self.xs.append((x, y))
            if new_col:
                self.hits.append((x, y))
        if self.stuck_steps is not None and self.pressed >= self.stuck_steps:
            self.stuck = True
            return True
        return bool(self.stop_on_collision and new_col)


def _near_misses(ctl: Controller) -> int | None:
    """The controller's count of its own near-miss learning events, or None if it has none."""
    v = ctl.introspect().get("near_misses")
    return None if v is None else int(v)


def _jitter_start(sim: Any, world: Any, seed: int, jitter: tuple[float, float]) -> Any:
    """Move the robot to a seeded free pose near the world's start; return the new output."""
    from hsoc.protocol import Cmd, Command

    rng = np.random.default_rng([seed, 0x5EED])
    dxy, dth = jitter
    x0, y0, th0 = world.robot_start
    for _ in range(100):
        x, y = x0 + rng.uniform(-dxy, dxy), y0 + rng.uniform(-dxy, dxy)
        th = th0 + math.radians(rng.uniform(-dth, dth))
        clearance = world.robot_radius + 0.05
        if world.free(np.array([[x, y]]), clearance)[0]:
            sim.apply(Command(Cmd.SIM_SET_POSE, (x, y, th)))
            return sim.observe()
    return sim.observe()


# ---------------------------------------------------------------- grids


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


def _stat(values: Sequence[float]) -> dict[str, float]:
    return {
        "median": float(statistics.median(values)),
        "min": float(min(values)),
        "max": float(max(values)),
    }


def summarise(rows: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Group runs by (world, ranger, model, controller): median, min and max of each metric."""
    groups: dict[tuple[str, str, str, str, bool], list[Mapping[str, Any]]] = {}
    for r in rows:
        key = (r["world"], r["ranger"], r["model"], r["controller"], bool(r["learning"]))
        groups.setdefault(key, []).append(r)
    out = []
    for (world, ranger, model, ctl, learning), rs in groups.items():
        s: dict[str, Any] = {
            "world": world,
            "ranger": ranger,
            "model": model,
            "controller": ctl,
            "learning": learning,
            "runs": len(rs),
            "targets_total": rs[0]["targets_total"],
        }
        for m in (
            "captures",
            "collisions",
            "collisions_first_half",
            "collisions_second_half",
            "steps",
            "path_length",
        ):
            s[m] = _stat([float(r[m]) for r in rs])
        s["second_half_fewer"] = sum(
            r["collisions_second_half"] < r["collisions_first_half"] for r in rs
        )
        s["all_captured"] = sum(r["captures"] == r["targets_total"] for r in rs)
        out.append(s)
    return out


def _fmt(s: Mapping[str, float]) -> str:
    """``median [min-max]``; a median between two counts keeps its half (0.5, not 0)."""

    def num(v: float) -> str:
        return f"{v:.0f}" if float(v).is_integer() else f"{v:.1f}"

    return f"{num(s['median'])} [{num(s['min'])}-{num(s['max'])}]"


def format_table(summary: Sequence[Mapping[str, Any]]) -> str:
    """A plain-text table of :func:`summarise` output: median [min-max] over seeds."""
    head = (
        f"{'world':10} {'config':17} {'controller':28} {'n':>3} {'captures':>13} "
        f"{'collisions':>13} {'1st half':>11} {'2nd half':>11} {'steps':>18}"
    )
    lines = [head, "-" * len(head)]
    for s in summary:
        cfg = f"{s['model'][:5]}/{s['ranger']}"
        lines.append(
            f"{s['world']:10} {cfg:17} {s['controller'][:28]:28} {s['runs']:>3} "
            f"{_fmt(s['captures']):>13} {_fmt(s['collisions']):>13} "
            f"{_fmt(s['collisions_first_half']):>11} {_fmt(s['collisions_second_half']):>11} "
            f"{_fmt(s['steps']):>18}"
        )
    return "\n".join(lines)


# ---------------------------------------------------------------- timing


def bench_cm_decision(
    neurons: int = 200,
    beams: int = 361,
    decisions: int = 2000,
    rounds: int = 5,
    seed: int = 0,
    params: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """Time one CM decision (OA + TS + OD/TA/TD + output neuron) on a laser field.

    Builds a CM whose three networks hold ``neurons`` neurons each (random prototypes from a
    seeded generator), then times ``step`` on 64 random ``beams``-beam observations, each
    with a pose along a weaving path (OA's reversal test reads the motion), in ``rounds``
    rounds of ``decisions``, with learning frozen (the networks keep exactly ``neurons``
    neurons; ``neurons_timed`` reports them). Returns the median microseconds per decision
    of the quietest round (on a shared machine another process only ever adds time), the
    slowest round's median, the 90th percentile over all decisions, and the median of
    ``learn`` at a collision (10 inputs of credit). ``params``: the CM's parameters other
    than its defaults (``{"without": ["arc"]}``, say). Not a test: a figure for the docs.
    """
    from hsoc.controller.cm import CoordinationModule

    rng = np.random.default_rng(seed)
    angles = np.radians(np.linspace(-90.0, 90.0, beams)).astype(np.float32)
    # each with the pose of a robot driving 3 cm a cycle and weaving, so that OA's reversal
    # test measures a turn as in a run (the 64th to the 1st is a pose jump: motion unknown)
    obs = [
        Observation(
            ranges=rng.uniform(0.3, 8.0, beams).astype(np.float32),
            angles=angles,
            max_range=50.0,
            target_bearing=float(rng.uniform(-np.pi, np.pi)),
            target_distance=float(rng.uniform(0.0, 10.0)),
            pose=(0.03 * i, 0.0, 0.3 * math.sin(i / 4.0)),
        )
        for i in range(64)
    ]
    cm = CoordinationModule(**dict(params or {}))
    cm.step(obs[0])  # fixes the obstacle field's width
    cm.fill_random(neurons, rng, n_obstacle=beams)
    # frozen while deciding: no monotony event (every 100 decisions) changes the networks, so
    # every timed decision reads exactly ``neurons`` neurons in each of OD, TA and TD
    cm.learning = False
    for o in obs:
        cm.step(o)
    times = np.empty((rounds, decisions))
    for k in range(rounds):
        for i in range(decisions):
            t = time.perf_counter()
            cm.step(obs[i & 63])
            times[k, i] = time.perf_counter() - t
    medians = np.median(times, axis=1) * 1e6
    sizes = (cm.od.size, cm.ta.size, cm.td.size)
    cm.learning = True
    learn_times = np.empty(200)
    for i in range(200):
        cm.step(obs[i & 63])
        t = time.perf_counter()
        cm.learn("collision", obs[i & 63])
        learn_times[i] = time.perf_counter() - t
    return {
        "neurons": float(neurons),
        "neurons_timed": [float(n) for n in sizes],
        "beams": float(beams),
        "decision_us_median": round(float(medians.min()), 1),
        "decision_us_median_worst_round": round(float(medians.max()), 1),
        "decision_us_p90": round(float(np.percentile(times, 90)) * 1e6, 1),
        "learn_us_median": round(float(np.median(learn_times)) * 1e6, 1),
    }


# ---------------------------------------------------------------- the documented experiments

#: The controllers of the Table III/IV comparison (EXPERIMENTS.md): the learning CM, the fixed
#: baselines (all but VFH driving the same innate OA/TS) and the innate modules alone, all at
#: the same speed.
TABLE_CONTROLLERS: tuple[ControllerSpec, ...] = ("cm", "blend", "priority", "vfh", "oa", "ts")

#: Seeds of the reported tables: 10..19, held out from the seeds 0..4 the defaults were tuned on.
REPORT_SEEDS = tuple(range(10, 20))

#: Ablations (docs/notes/controller-history.md §6.5): each varies one reconstructed choice of the
#: CM's defaults.
ABLATIONS: tuple[ControllerSpec, ...] = (
    "cm",
    ("cm", {"vigilance": 0.7}),
    ("cm", {"vigilance": 0.8}),
    ("cm", {"vigilance": 0.95}),
    ("cm", {"rate": 0.05}),
    ("cm", {"rate": 0.5}),
    ("cm", {"weight_rate": 0.1}),
    ("cm", {"weight_rate": 0.6}),
    ("cm", {"credit.history": 3}),
    ("cm", {"credit.history": 5}),
    ("cm", {"credit.history": 20}),
    ("cm", {"credit.decay": 0.7}),
    ("cm", {"without": ["switch"], "weighted.form": "additive", "weighted.contrast": 1.0}),
    ("cm", {"without": ["switch"], "weighted.form": "additive"}),
    ("cm", {"without": ["switch"], "weighted.form": "gated_oa"}),
    ("cm", {"without": ["switch"]}),
    ("cm", {"without": ["switch"], "weighted.contrast": 1.0}),
    ("cm", {"without": ["switch"], "weighted.bias": 0.5}),
    ("cm", {"switch.span": 0.0}),
    ("cm", {"switch.span": 1.0}),
    ("cm", {"neurons.similarity": "l1", "neurons.od_width": 0.3}),
    ("cm", {"neurons.similarity": "gaussian", "neurons.od_width": 0.15}),
    ("cm", {"neurons.similarity": "dice", "neurons.od_width": 0.25}),
    ("cm", {"neurons.similarity": "inclusion", "neurons.od_width": 0.25}),
    ("cm", {"neurons.similarity": "or_product"}),
    ("cm", {"neurons.od_spread": 2.0}),
    ("cm", {"fields.od_sensors": 0}),
    ("cm", {"extinction": 0.0}),
    ("cm", {"extinction": 0.6}),
    ("cm", {"without": ["monotony"]}),
    ("cm", {"monotony.steps": 50}),
    ("cm", {"monotony.steps": 200}),
    ("cm", {"without": ["contact-learning"]}),
    ("cm", {"neurons.snorm": "probsum"}),
    ("cm", {"neurons.ta_spread": 1.0, "neurons.td_spread": 1.0}),
    ("cm", {"credit.capture_history": 30, "credit.capture_decay": 1.0}),
)


def paper_tables(
    seeds: Iterable[int] = REPORT_SEEDS,
    worlds: Sequence[str] = ("table3", "table4"),
    controllers: Sequence[ControllerSpec] = TABLE_CONTROLLERS,
    workers: int = MAX_WORKERS,
) -> list[dict[str, Any]]:
    """Tables III and IV: every controller, configuration and seed, learning from scratch."""
    return run_grid(worlds, controllers, list(seeds), workers=workers)


def run_chain(
    spec: ControllerSpec,
    ranger: str,
    model: str,
    seed: int,
    train: Sequence[str],
    test: str,
    steps_budget: int = STEP_BUDGET,
    test_budget: int | None = None,
    stuck_steps: int | None = None,
) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """One module learns ``train`` in order (one run each, learning on), is saved to a file,
    loaded back and run frozen in ``test`` (for ``test_budget`` steps, default
    ``steps_budget``): (the training runs, the frozen run). ``stuck_steps``: as in
    :func:`run_episode`.

    The first training run is an ordinary from-scratch run; each later one starts with the
    experience of the ones before. The state goes through a file (save, then
    ``load_controller``), as a robot would carry it from one run to the next.
    """
    import tempfile

    ctl = make_controller(spec)
    learned = [
        run_episode(w, ranger, model, ctl, seed, steps_budget, stuck_steps=stuck_steps)
        for w in train
    ]
    with tempfile.TemporaryDirectory() as d:
        path = os.path.join(d, "cm.state")
        save = getattr(ctl, "save", None)
        if save is None:
            raise TypeError(f"{spec_label(spec)} has no learned state to transfer")
        save(path)
        budget = steps_budget if test_budget is None else test_budget
        frozen = run_episode(
            test,
            ranger,
            model,
            spec,
            seed,
            budget,
            learning=False,
            state=path,
            stuck_steps=stuck_steps,
        )
    frozen["controller"] = f"{spec_label(spec)} frozen after {'+'.join(train)}"
    return learned, frozen


def _run_transfer_cell(args: tuple[Any, ...]) -> dict[str, Any]:
    """Learn in ``train`` (one run each, one module), save, load, run frozen in ``test``."""
    spec, ranger, model, seed, train, test, budget = args
    learned, frozen = run_chain(spec, ranger, model, seed, train, test, budget)
    frozen["training"] = [
        {k: r[k] for k in ("world", "captures", "collisions", "steps")} for r in learned
    ]
    return frozen


def transfer(
    seeds: Iterable[int] = REPORT_SEEDS,
    train: Sequence[str] = ("table3", "table4"),
    test: str = "transfer",
    spec: ControllerSpec = "cm",
    configs: Sequence[tuple[str, str]] = CONFIGS,
    steps_budget: int = STEP_BUDGET,
    workers: int = MAX_WORKERS,
) -> list[dict[str, Any]]:
    """Transfer: learn in ``train`` (in order, one module), save it, run it frozen in ``test``.

    The state goes through a file (save, then ``CoordinationModule.load``), as a robot would
    carry it from one run to the next, so this also exercises persistence.
    """
    cells = [
        (spec, ranger, model, seed, tuple(train), test, steps_budget)
        for ranger, model in configs
        for seed in seeds
    ]
    n = max(1, min(workers, MAX_WORKERS, len(cells)))
    if n == 1:
        return [_run_transfer_cell(c) for c in cells]
    with multiprocessing.get_context("spawn").Pool(n) as pool:
        return pool.map(_run_transfer_cell, cells, chunksize=1)


def learning_curve(run: Mapping[str, Any]) -> list[int]:
    """One run's cumulative collisions against captures: element k (k = 0..captures) is the
    number of collisions the run had suffered when it captured its (k+1)-th target -- for the
    last element, by the end of the run. So ``curve[0]`` are the collisions on the way to the
    first target and ``curve[-1] == collisions``.
    """
    out: list[int] = []
    for _, caps, cols in run["curve"]:
        while len(out) < caps:  # this event made the len(out)+1-th capture (maybe with a hit)
            out.append(int(cols))
    out.append(int(run["collisions"]))
    return out


def collisions_by_capture(rows: Sequence[Mapping[str, Any]]) -> list[tuple[int, float, float]]:
    """The learning curve pooled over runs: for k = 1..T, the median and mean number of
    collisions a run had suffered when it captured its k-th target (runs that never got there
    are left out of that k)."""
    total = max((int(r["targets_total"]) for r in rows), default=0)
    out = []
    for k in range(1, total + 1):
        at_k = []
        for r in rows:
            hits = [c for _, caps, c in r["curve"] if caps >= k]
            if hits:
                at_k.append(hits[0])
        if at_k:
            out.append((k, float(statistics.median(at_k)), round(statistics.fmean(at_k), 2)))
    return out


def ablation(
    settings: Sequence[ControllerSpec] = ABLATIONS,
    seeds: Iterable[int] = range(5),
    worlds: Sequence[str] = ("table3", "table4"),
    workers: int = MAX_WORKERS,
) -> list[dict[str, Any]]:
    """Each ablation setting over ``worlds`` x the four configurations x ``seeds``."""
    return run_grid(worlds, settings, list(seeds), workers=workers)


def ablation_table(rows: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """One line per setting, pooled over worlds, configurations and seeds."""
    by: dict[str, list[Mapping[str, Any]]] = {}
    for r in rows:
        by.setdefault(r["controller"], []).append(r)
    out = []
    for name, rs in by.items():
        out.append(
            {
                "setting": name,
                "runs": len(rs),
                "all_captured": sum(r["captures"] == r["targets_total"] for r in rs),
                "captures_fraction": round(
                    sum(r["captures"] for r in rs) / sum(r["targets_total"] for r in rs), 3
                ),
                "collisions_median": float(statistics.median(r["collisions"] for r in rs)),
                "collisions_mean": round(statistics.fmean(r["collisions"] for r in rs), 2),
                "collisions_max": max(r["collisions"] for r in rs),
                "first_half": sum(r["collisions_first_half"] for r in rs),
                "second_half": sum(r["collisions_second_half"] for r in rs),
                "near_misses_mean": round(statistics.fmean(r.get("near_misses", 0) for r in rs), 1),
            }
        )
    return out


def parse_spec(text: str) -> ControllerSpec:
    """A controller spec from the command line: ``cm`` or ``cm:{"monotony.steps": 100}``.

    ValueError (with the text) if the name is not registered or the JSON is not an object.
    """
    import json

    from hsoc.controller import registry

    name, sep, params = text.partition(":")
    try:
        registry.split(name)
    except ValueError as e:
        raise ValueError(
            f"{text!r}: {e}, each optionally +{'|+'.join(registry.PLANNERS)}"
        ) from None
    if not sep:
        return name
    try:
        kwargs = json.loads(params)
    except json.JSONDecodeError as e:
        raise ValueError(f"{text!r}: the parameters are not JSON ({e})") from e
    if not isinstance(kwargs, dict):
        raise ValueError(f"{text!r}: the parameters must be a JSON object")
    return (name, kwargs)


def totals(rows: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Per (world, controller) over every configuration and seed: targets captured / offered,
    collisions, runs that captured every target."""
    groups: dict[tuple[str, str], list[Mapping[str, Any]]] = {}
    for r in rows:
        groups.setdefault((r["world"], r["controller"]), []).append(r)
    return [
        {
            "world": w,
            "controller": c,
            "runs": len(rs),
            "captured": sum(r["captures"] for r in rs),
            "offered": sum(r["targets_total"] for r in rs),
            "collisions": sum(r["collisions"] for r in rs),
            "complete": sum(r["captures"] == r["targets_total"] for r in rs),
        }
        for (w, c), rs in groups.items()
    ]


def sign_test(
    pairs: Iterable[tuple[tuple[int, int], tuple[int, int]]],
) -> tuple[int, int, int, float]:
    """Run against run: ``pairs`` of ((captures, collisions) of A, the same of B), each pair on
    the same world, configuration and seed. A pair goes to A where its run is better by Pareto
    (as many captures and fewer collisions, or more captures and no more), to B the reverse,
    else to neither. Returns (A's, B's, neither, p): p is the one-sided sign test of "A is
    better", the chance of at least A's wins among the decided pairs if each were a fair coin
    (binomial, 1/2), to 2 significant digits: small -- A's lead is unlikely to be luck; near 1
    -- B leads."""
    better = worse = neither = 0
    for (cap, col), (b_cap, b_col) in pairs:
        if (cap >= b_cap and col < b_col) or (cap > b_cap and col <= b_col):
            better += 1
        elif (b_cap >= cap and b_col < col) or (b_cap > cap and b_col <= col):
            worse += 1
        else:
            neither += 1
    n = better + worse
    p = sum(math.comb(n, k) for k in range(better, n + 1)) / 2**n
    return better, worse, neither, float(f"{p:.2g}")


def paired_runs(
    rows: Sequence[Mapping[str, Any]], a: str, b: str
) -> dict[str, tuple[int, int, int, float]]:
    """:func:`sign_test` of controller ``a`` against ``b`` per world, over every configuration
    and seed both ran."""
    runs: dict[tuple[str, str, str, int], dict[str, tuple[int, int]]] = {}
    for r in rows:
        key = (r["world"], r["ranger"], r["model"], r["seed"])
        runs.setdefault(key, {})[r["controller"]] = (r["captures"], r["collisions"])
    worlds = sorted({k[0] for k in runs})
    return {
        w: sign_test((v[a], v[b]) for k, v in runs.items() if k[0] == w and a in v and b in v)
        for w in worlds
    }


def main(argv: Sequence[str] | None = None) -> int:
    """``hsoc bench experiments tables|transfer|ablation|other|grid|bench [--seeds ...]``.

    ``grid`` runs ``--worlds`` x the four configurations x ``--spec`` controllers (each
    ``NAME`` or ``NAME:{json parameters}``, repeatable) x the seeds, learning from scratch, and
    prints the table and the totals per world and controller.
    """
    import argparse
    import json

    p = argparse.ArgumentParser(prog="hsoc bench experiments", description=main.__doc__)
    p.add_argument("what", choices=("tables", "transfer", "ablation", "other", "grid", "bench"))
    p.add_argument("--seeds", type=int, nargs=2, metavar=("FIRST", "STOP"), default=None)
    p.add_argument("--workers", type=int, default=MAX_WORKERS)
    p.add_argument("--out", default=None, help="write every run as JSON here")
    p.add_argument("--worlds", nargs="+", default=["table3", "table4"], help="grid: worlds")
    p.add_argument(
        "--spec", action="append", default=None, help='grid: NAME or NAME:{"param": value}'
    )
    a = p.parse_args(argv)
    specs: list[ControllerSpec] = []
    try:
        specs = [parse_spec(t) for t in (a.spec or ["cm"])]
        if a.what == "grid":
            from hsoc.server.sim import load_world

            for w in a.worlds:
                load_world(w)  # a bad name fails here, with the shipped worlds listed
            for spec in specs:
                try:  # a misspelt or invalid parameter fails here, not in a worker
                    make_controller(spec)
                except TypeError as e:
                    raise ValueError(f"{spec_label(spec)}: {e}") from e
    except ValueError as e:
        p.error(str(e))
    seeds = range(*a.seeds) if a.seeds else None
    rows: list[dict[str, Any]]
    if a.what == "bench":
        print(json.dumps(bench_cm_decision()))
        return 0
    if a.what == "tables":
        rows = paper_tables(seeds or REPORT_SEEDS, workers=a.workers)
        print(format_table(summarise(rows)))
    elif a.what == "other":
        rows = run_grid(
            ["cluttered", "highrisk", "trap", "transfer"],
            TABLE_CONTROLLERS,
            list(seeds or REPORT_SEEDS),
            workers=a.workers,
            stuck_steps=STUCK_STEPS,
        )
        print(format_table(summarise(rows)))
    elif a.what == "grid":
        rows = run_grid(
            a.worlds,
            specs,
            list(seeds or REPORT_SEEDS),
            workers=a.workers,
            stuck_steps=STUCK_STEPS,
        )
        print(format_table(summarise(rows)))
        for t in totals(rows):
            print(
                f"{t['world']} {t['controller']}: {t['captured']}/{t['offered']} captured, "
                f"{t['collisions']} collisions, {t['complete']}/{t['runs']} runs complete"
            )
        labels = list(dict.fromkeys(spec_label(spec) for spec in specs))
        for other in labels[1:]:
            for w, (wins, losses, neither, p_sign) in paired_runs(rows, labels[0], other).items():
                print(
                    f"{w} {labels[0]} vs {other}, run against run: {labels[0]} better {wins}, "
                    f"{other} better {losses}, neither {neither}; sign test p = {p_sign:g}"
                )
    elif a.what == "transfer":
        rows = transfer(seeds or REPORT_SEEDS, workers=a.workers)
        print(format_table(summarise(rows)))
        for r in rows:
            print(r["ranger"], r["model"], r["seed"], "trained:", r["training"])
    else:
        rows = ablation(seeds=seeds or range(5), workers=a.workers)
        for line in ablation_table(rows):
            print(json.dumps(line))
    if a.out:
        with open(a.out, "w", encoding="utf-8") as f:
            json.dump(rows, f)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
