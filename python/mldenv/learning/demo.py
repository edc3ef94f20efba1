"""``mldenv demo``: a GIF of two arms in the cell with the person walking."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from mldenv.envs.parallel import SharedWorkspaceParallelEnv
from mldenv.learning.evaluation import act, load_controllers, policies_flat, start_episode

__all__ = ["record"]


def record(
    robot_1: str,
    robot_2: str,
    output: str | Path,
    seed: int = 10_000,
    episodes: int = 2,
    fps: int = 10,
    **world: Any,
) -> Path:
    """Plays ``episodes`` seeded episodes of both arms (trained directories or fixed
    controllers) and writes every control step's frame to ``output`` (a GIF)."""
    from PIL import Image

    out = Path(output)
    if out.suffix.lower() != ".gif":
        raise ValueError(f"output must be a .gif file, got {out}")
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    world.setdefault("flat_observation", policies_flat(robot_1, robot_2))
    env = SharedWorkspaceParallelEnv(render_mode="rgb_array", **world)
    frames = []
    try:
        controllers = load_controllers(robot_1, robot_2, env, seed)
        for i in range(episodes):
            obs, _ = env.reset(seed=seed + i)
            start_episode(controllers)
            frames.append(env.render())
            while env.agents:
                obs, *_ = env.step({a: act(controllers[a], a, obs[a]) for a in env.agents})
                frames.append(env.render())
    finally:
        env.close()
    images = [Image.fromarray(np.asarray(f)) for f in frames if f is not None]
    images[0].save(out, save_all=True, append_images=images[1:], duration=1000 // fps, loop=0)
    return out
