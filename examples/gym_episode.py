"""One episode of hsoc's Gymnasium env, driven by hsoc's own target-seeking controller.

Trains nothing: it shows the loop a learner would own. Run it with
``python examples/gym_episode.py`` after ``pip install hsoc[gym]``.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from hsoc.controller import registry


def main(world: str = "table2", seed: int = 3, steps: int = 400) -> dict[str, float]:
    env = gym.make("hsoc.gym:hsoc/Navigate-v0", world=world, max_episode_steps=steps)
    controller = registry.make("ts")  # any name of `hsoc client --controller` works here
    controller.reset()
    _, info = env.reset(seed=seed)
    total, done = 0.0, False
    while not done:
        act = controller.step(env.unwrapped.controller_observation())  # type: ignore[attr-defined]
        _, reward, terminated, truncated, info = env.step(np.array([act.dhead, act.vel]))
        total += float(reward)
        done = terminated or truncated
    env.close()
    return {"reward": total, "captures": info["captures"], "collisions": info["collisions"]}


if __name__ == "__main__":
    print(main())
