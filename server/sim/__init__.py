"""The 2D simulator backend: worlds, kinematics, rangers, collisions and captures, no network.

Gymnasium-style and pure Python + numpy; the zenoh server wraps it::

    from hsoc.server.sim import Simulator, load_world
    sim = Simulator(load_world("table1"), ranger="laser", model="ideal", seed=0)
    out = sim.reset()
    out = sim.step([Command(Cmd.VEL, 0.5), Command(Cmd.DHEAD, 0.2)])
    out.sip, out.scans, out.events, out.done
"""

from .commands import SimCommandError
from .simulator import Simulator, StepOutput
from .world import World, WorldError, load_world, world_names

__all__ = [
    "SimCommandError",
    "Simulator",
    "StepOutput",
    "World",
    "WorldError",
    "load_world",
    "world_names",
]
