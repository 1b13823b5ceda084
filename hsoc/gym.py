"""A Gymnasium face on the in-process simulator (``pip install hsoc[gym]``).

``hsoc/Navigate-v0`` is one robot in one world (a shipped world's name, or any world file
``load_world`` reads) reaching its targets in turn, on the same :class:`~hsoc.client.env.SimEnv`
and the same collision and capture counting as every hsoc run (``client/episode.py``)::

    import gymnasium as gym

    # "module:id" imports hsoc.gym, which registers the id
    env = gym.make("hsoc.gym:hsoc/Navigate-v0", world="table3", ranger="laser", model="realistic")
    obs, info = env.reset(seed=1)
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())

- **action** ``[dhead, vel]``: turn by ``dhead`` rad (within +-15 degrees, the paper's largest
  turn) and drive at ``vel`` m/s (DHEAD and VEL, as a controller's :class:`Action` is sent).
  The space is float32, as Gymnasium's checker expects; a float64 action is applied as it is
  (a controller's 0.3 m/s, not float32's 0.30000001).
- **observation** a dict: ``ranges`` (the ranger's readings, m; ``max_range`` is nothing seen),
  ``target`` (bearing in rad, robot frame, and distance in m of the current target; zeros when
  none is left) and ``velocity`` (the SIP's measured v in m/s and w in rad/s).
- **reward** ``capture_reward`` per captured target, ``-collision_penalty`` per collision,
  ``-step_cost`` per step (1, 1, 0 by default).
- **terminated** when every target is captured (and at the first collision with
  ``end_on_collision``, BARN's rule); **truncated** after ``max_episode_steps`` (5000).
- **info** ``pose`` (odometry, as the SIP reports it), ``true_pose``, ``captures``,
  ``collisions``, ``events`` (this step's event kinds).

``env.unwrapped.controller_observation()`` is the last state as hsoc's controllers see it, so a
controller of ``controller.registry`` can drive the env (``examples/gym_episode.py``).
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from hsoc.client.actions import action_commands
from hsoc.client.env import SimEnv, State
from hsoc.client.episode import Counts, observe
from hsoc.controller.base import MAX_TURN, Action, Observation
from hsoc.protocol import EventKind

ENV_ID = "hsoc/Navigate-v0"
MAX_EPISODE_STEPS = 5000


class NavigateEnv(gym.Env[dict[str, np.ndarray], np.ndarray]):
    """One robot reaching its world's targets in turn (the module docstring)."""

    metadata = {"render_modes": []}  # noqa: RUF012 (gymnasium's own attribute)

    def __init__(
        self,
        world: str = "table3",
        ranger: str = "laser",
        model: str = "ideal",
        capture_reward: float = 1.0,
        collision_penalty: float = 1.0,
        step_cost: float = 0.0,
        end_on_collision: bool = False,
    ) -> None:
        from hsoc.server.sim import Simulator, load_world

        self.world = load_world(world)
        self.sim = Simulator(self.world, ranger=ranger, model=model, caster="compiled")
        self._env = SimEnv(self.sim)
        self.rewards = (capture_reward, collision_penalty, step_cost)
        self.end_on_collision = end_on_collision
        info = self._env.describe()
        first = self._env.begin(0)
        scan = first.scan(None)
        assert scan is not None, "the simulator has no ranger"
        self.max_range = float(scan.max_range)
        far = float(math.hypot(*self.world.size))  # no target is farther than the diagonal
        vlo = np.array([-info.max_vel, -info.max_rvel], np.float32)
        vhi = np.array([info.max_vel, info.max_rvel], np.float32)
        self._vel_box = (vlo, vhi)
        self.observation_space = spaces.Dict(  # type: ignore[assignment]
            {
                "ranges": spaces.Box(
                    0.0, self.max_range, shape=scan.ranges.shape, dtype=np.float32
                ),
                "target": spaces.Box(
                    np.array([-math.pi, 0.0], np.float32), np.array([math.pi, far], np.float32)
                ),
                "velocity": spaces.Box(vlo, vhi),
            }
        )
        self._act_box = (
            np.array([-MAX_TURN, -info.max_vel], np.float32),
            np.array([MAX_TURN, info.max_vel], np.float32),
        )
        self.action_space = spaces.Box(*self._act_box)
        self._far = far
        self._state: State = first
        self._counts = Counts()
        self._new = (0, 0)
        self._last_vel: float | None = None

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        super().reset(seed=seed)
        sim_seed = seed if seed is not None else int(self.np_random.integers(2**31 - 1))
        self._state = self._env.begin(sim_seed)
        self._counts = Counts()
        self._counts.update(self._state.sip)  # the baseline: this run counts from here
        self._new = (0, 0)
        self._last_vel = None
        return self._obs(), self._info()

    def step(
        self, action: np.ndarray
    ) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        dhead, vel = (float(v) for v in np.clip(action, *self._act_box))
        # VEL only when it changes, as every hsoc loop sends it: the same command stream
        self._env.act(action_commands(Action(dhead=dhead, vel=vel), self._last_vel))
        self._last_vel = vel
        state = self._env.next()
        assert state is not None  # in process every action is one cycle
        self._state = state
        self._new = new_col, new_cap = self._counts.update(state.sip)
        capture, collision, step = self.rewards
        reward = capture * new_cap - collision * new_col - step
        done = any(e.kind == EventKind.DONE for e in state.events)
        terminated = done or bool(self.end_on_collision and new_col)
        return self._obs(), float(reward), terminated, False, self._info()

    def controller_observation(self) -> Observation:
        """The last state as an hsoc controller's :class:`Observation` (with this step's
        collision and capture), for driving the env with ``controller.registry``'s controllers."""
        obs = observe(self._state, None, *self._new)
        assert obs is not None
        return obs

    def close(self) -> None:
        self._env.end()

    def _obs(self) -> dict[str, np.ndarray]:
        sip, scan = self._state.sip, self._state.scan(None)
        assert scan is not None
        bearing = distance = 0.0
        if sip.target is not None:
            dx, dy = sip.target[0] - sip.x, sip.target[1] - sip.y
            distance = math.hypot(dx, dy)
            b = math.atan2(dy, dx) - sip.th
            bearing = math.atan2(math.sin(b), math.cos(b))
        lo, hi = self._vel_box
        return {
            "ranges": np.clip(scan.ranges, 0.0, self.max_range).astype(np.float32),
            "target": np.array([bearing, min(distance, self._far)], np.float32),
            "velocity": np.clip(np.array([sip.v, sip.w], np.float32), lo, hi),
        }

    def _info(self) -> dict[str, Any]:
        sip = self._state.sip
        return {
            "pose": (sip.x, sip.y, sip.th),
            "true_pose": self._env.pose,
            "captures": self._counts.captures.total,
            "collisions": self._counts.collisions.total,
            "events": [e.kind.name for e in self._state.events],
        }


def register_envs() -> None:
    """Register hsoc's ids with Gymnasium (importing this module does)."""
    if ENV_ID not in gym.registry:
        gym.register(
            id=ENV_ID, entry_point="hsoc.gym:NavigateEnv", max_episode_steps=MAX_EPISODE_STEPS
        )


register_envs()
