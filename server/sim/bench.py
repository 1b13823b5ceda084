"""Performance benchmark of the simulator: steps per second of ``Simulator.step``.

Drives the simulator with a fixed, deterministic wander (no controller dependency: steer away
when the front is close or the robot stalls, otherwise weave gently) and times only
``sim.step``, so the figure is the simulator's own cost per cycle -- kinematics, collision check,
capture, ray casting and packet construction::

    from hsoc.server.sim.bench import bench_sim
    bench_sim("clutter30", ranger="laser", model="ideal", steps=5000)
    # {'steps_per_s': ..., 'us_per_step': ..., ...}
    bench_sim(BARN)                         # a BARN world (worlds/barn/README.md), BARN's task

or ``python -m server.sim.bench --ranger laser --caster brute`` (``--world barn``).
"""

from __future__ import annotations

import argparse
import json
import math
import time
from importlib import resources

from hsoc.protocol import Cmd, Command

from .raycast import cast, cast_brute, cast_compiled
from .simulator import Simulator
from .world import World, load_world

#: Cruise speed of the wander (m/s): a typical controller's.
WANDER_VEL = 0.5
#: Turn away (rad per step) when the front third of the scan is nearer than WANDER_CLEAR (m).
WANDER_TURN = math.radians(15.0)
WANDER_CLEAR = 0.8
#: Otherwise weave: DHEAD of this amplitude (rad), period WANDER_PERIOD steps.
WANDER_WEAVE = math.radians(6.0)
WANDER_PERIOD = 50

#: ``bench_sim(BARN)`` steps BARN's world 250 (package data, worlds/barn/README.md: the train
#: world with the most segments), with BARN's protocol (its run.py): start (-2, 3) heading +y,
#: goal (-2, 13), reached within 1 m.
BARN = "barn"
BARN_FILE = "world_250.world.gz"
BARN_START = (-2.0, 3.0, 90.0)
BARN_GOAL = (-2.0, 13.0)
BARN_GOAL_RADIUS = 1.0


def barn_world() -> World:
    """The benchmark's BARN world, loaded from the package with BARN's start and goal."""
    ref = resources.files(__package__).joinpath("worlds", "barn", BARN_FILE)
    with resources.as_file(ref) as path:
        return load_world(path, start=BARN_START, goal=BARN_GOAL, goal_radius=BARN_GOAL_RADIUS)


def bench_sim(
    world: str | World = "clutter30",
    ranger: str = "laser",
    model: str = "ideal",
    steps: int = 5000,
    seed: int = 0,
    caster: str = "fast",
) -> dict[str, object]:
    """Time ``steps`` calls of ``Simulator.step``; ``caster`` "fast" (numpy) | "brute" |
    "compiled" picks the ray caster.

    ``world`` is a shipped name, a World, or BARN.

    Returns steps_per_s, us_per_step and what the run did (captures, collisions), so that two
    measurements can be checked to have simulated the same thing.
    """
    casters = {"fast": cast, "brute": cast_brute, "compiled": cast_compiled}
    if caster not in casters:
        raise ValueError(f"caster must be one of {', '.join(casters)}, got {caster!r}")
    sim = Simulator(barn_world() if world == BARN else world, ranger=ranger, model=model, seed=seed)
    sim.ranger.caster = casters[caster]
    out = sim.reset()
    commands = [Command(Cmd.VEL, WANDER_VEL)]
    elapsed = 0.0
    for k in range(steps):
        t0 = time.perf_counter()
        out = sim.step(commands)
        elapsed += time.perf_counter() - t0
        r = out.scans[0].ranges
        n = r.size
        front = float(r[n // 3 : max(n // 3 + 1, 2 * n // 3)].min())
        if out.sip.stall or front < WANDER_CLEAR:
            turn = WANDER_TURN
        else:
            turn = WANDER_WEAVE * math.sin(2.0 * math.pi * k / WANDER_PERIOD)
        commands = [Command(Cmd.DHEAD, turn)]
    return {
        "world": sim.world.name,
        "ranger": ranger,
        "model": model,
        "caster": caster,
        "steps": steps,
        "segments": int(sim.world.segments.shape[0]),
        "beams": int(sim.ranger.angles.size),
        "steps_per_s": steps / elapsed if elapsed > 0 else math.inf,
        "us_per_step": 1e6 * elapsed / steps if steps else 0.0,
        "captures": sim.captures,
        "collisions": sim.collisions,
    }


def main(argv: list[str] | None = None) -> None:
    """Command line: print one benchmark result as JSON."""
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--world", default="clutter30", help=f"a shipped world, or {BARN!r}")
    p.add_argument("--ranger", default="laser", choices=["laser", "sonar", "ideal"])
    p.add_argument("--model", default="ideal", choices=["ideal", "realistic"])
    p.add_argument("--steps", type=int, default=5000)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--caster", default="fast", choices=["fast", "brute", "compiled"])
    a = p.parse_args(argv)
    print(json.dumps(bench_sim(a.world, a.ranger, a.model, a.steps, a.seed, a.caster)))


if __name__ == "__main__":
    main()
