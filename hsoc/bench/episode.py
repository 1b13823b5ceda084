"""One run of the in-process harness: a controller drives the simulator, the bench measures.

A run drives the simulator (``server.sim``) directly with a controller, in the order the client
daemon's sync loop uses (``client/daemon.py``): build the observation from the SIP and scan ->
``learn("collision"|"capture", obs)`` in the cycle the event is reported -> ``step(obs)`` ->
send DHEAD (or RVEL) and VEL (``client.actions``, the daemon's own mapping). So a result here
is what the same controller does over zenoh in lockstep::

    from hsoc.bench.episode import run_episode
    r = run_episode("table3", "laser", "ideal", "cm", seed=0)
    r["captures"], r["collisions"], r["collisions_first_half"], r["collisions_second_half"]

Targets are fixed by the world file (the same sequence for every controller and seed); the seed
drives only the realistic model's noise (odometry, laser, sonar) and, for seeds >= 1, a jitter
of the start pose (:data:`START_JITTER`).
"""

from __future__ import annotations

import math
import os
import time
from typing import TYPE_CHECKING, Any

import numpy as np

from hsoc.bench.specs import ControllerSpec, make_controller, spec_label
from hsoc.controller.base import Controller

if TYPE_CHECKING:
    from hsoc.server.sim import World

#: The step budget of one 15-target run (0.1 s cycles): 8000 steps are 800 s, 240 m at 0.3 m/s,
#: 16 m per target. The innate blend needs a median of about 3300 steps for table3 and table4
#: (docs/notes/controller-history.md §6); the learning CM about 2700-3200; 8000 leaves room for the
#: slowest seeds and makes a looping controller show up as misses, not as an endless run.
STEP_BUDGET = 8000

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
    from hsoc.client.episode import Hooks, RunConfig, run

    ctl = make_controller(controller, learning=learning, state=state)
    w, env = _sim_env(world, ranger, model, seed, start_jitter)
    metrics = _Metrics(env, ctl, len(w.targets), trace, stuck_steps, stop_on_collision)
    cfg = RunConfig(steps=steps_budget, seed=seed, until_done=not keep_going)
    t0 = time.perf_counter()
    r = run(env, ctl, cfg, Hooks(on_state=metrics.on_state))
    elapsed = time.perf_counter() - t0
    neurons = _neurons(ctl)
    if save_state is not None:
        _save(ctl, save_state)
    label = spec_label(controller) if isinstance(controller, str | tuple) else ctl.name
    identity: dict[str, Any] = {
        "world": w.name,
        "ranger": ranger,
        "model": model,
        "controller": label,
        "seed": seed,
        "steps_budget": steps_budget,
        "learning": bool(getattr(ctl, "learning", False)),
    }
    return _result(identity, r, metrics, ctl, neurons, elapsed)


def _sim_env(
    world: str | World,
    ranger: str,
    model: str,
    seed: int,
    start_jitter: tuple[float, float] | None,
) -> tuple[World, Any]:
    """The world (loaded unless it is one) and the loop's environment: the simulator in it,
    its start pose jittered for seeds >= 1 (:func:`_jitter_start`)."""
    from hsoc.client.env import SimEnv
    from hsoc.server.sim import Simulator, World, load_world

    w = world if isinstance(world, World) else load_world(world)
    sim = Simulator(w, ranger=ranger, model=model, seed=seed, caster="compiled")

    def start(s: Any, seed: int) -> Any:
        return _jitter_start(s, w, seed, start_jitter) if start_jitter and seed > 0 else None

    return w, SimEnv(sim, start=start)


def _neurons(ctl: Controller) -> dict[str, int]:
    """The sizes of a learning controller's networks {OD, TA, TD}; empty for innate ones."""
    neurons: dict[str, int] = {}
    intro = ctl.introspect()
    for k in ("OD", "TA", "TD"):
        key = f"n_{k}"
        if key in intro:
            neurons[k] = int(intro[key])
    return neurons


def _save(ctl: Controller, path: str | os.PathLike[str]) -> None:
    """Save a learning controller's state to ``path``; TypeError for one with none."""
    save = getattr(ctl, "save", None)
    if save is None:
        raise TypeError(f"controller {ctl.name!r} has no learned state to save")
    save(path)


def _result(
    identity: dict[str, Any],
    r: Any,
    m: _Metrics,
    ctl: Controller,
    neurons: dict[str, int],
    elapsed: float,
) -> dict[str, Any]:
    """The result of :func:`run_episode`: the run's identity, the loop's counts ``r``, what
    ``m`` measured, near misses (learning CM only) and, with a trace, the path."""
    result: dict[str, Any] = {
        **identity,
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
    if m.trace:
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
