"""The time of one CM decision, the brief's "well under a millisecond" (docs/CONTROLLER.md §11).

Run at the end of ``hsoc bench paper`` and by ``hsoc bench experiments bench``: not a test, a
figure for the docs.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from hsoc.controller.base import Observation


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
    obs = _observations(rng, beams)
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
    learn_times = _time_learning(cm, obs)
    return {
        "neurons": float(neurons),
        "neurons_timed": [float(n) for n in sizes],
        "beams": float(beams),
        "decision_us_median": round(float(medians.min()), 1),
        "decision_us_median_worst_round": round(float(medians.max()), 1),
        "decision_us_p90": round(float(np.percentile(times, 90)) * 1e6, 1),
        "learn_us_median": round(float(np.median(learn_times)) * 1e6, 1),
    }


def _observations(rng: np.random.Generator, beams: int) -> list[Observation]:
    """64 random ``beams``-beam laser observations, each with the pose of a robot driving 3 cm
    a cycle and weaving, so that OA's reversal test measures a turn as in a run (the 64th to
    the 1st is a pose jump: motion unknown)."""
    angles = np.radians(np.linspace(-90.0, 90.0, beams)).astype(np.float32)
    return [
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


def _time_learning(cm: Any, obs: Sequence[Observation]) -> np.ndarray:
    """Seconds of 200 ``learn("collision")`` calls, each after a decision, learning on."""
    cm.learning = True
    learn_times = np.empty(200)
    for i in range(200):
        cm.step(obs[i & 63])
        t = time.perf_counter()
        cm.learn("collision", obs[i & 63])
        learn_times[i] = time.perf_counter() - t
    return learn_times
