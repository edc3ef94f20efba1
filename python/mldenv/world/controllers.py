"""Controllers that do not learn, for any arm of the cell: ``idle`` (stands still),
``random`` (uniform actions) and ``scripted`` (joint-space pursuit of the pose above its
box, blind to the person and the mate). A controller maps an arm's name and observation
to an action in [-1, 1]^6; trained arms are controllers too (:mod:`mldenv.learning.arms`).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import numpy.typing as npt

from mldenv.world.observation import Obs
from mldenv.world.workspace import Workspace

__all__ = ["FIXED_CONTROLLERS", "Controller", "fixed_controller", "scripted_action"]

FloatArray = npt.NDArray[np.float64]
Controller = Callable[[str, Obs], npt.ArrayLike]
FIXED_CONTROLLERS = ("idle", "scripted", "random")


def scripted_action(world: Workspace, agent: str, cell: int = 0) -> FloatArray:
    """The scripted controller's action for ``agent``: joint-space pursuit of the pose
    above its box computed at its episode's start, in [-1, 1]^6."""
    arm = world.cell.robots[agent]
    gap = world.task.target_pose(agent, cell) - world.joint_positions(agent, cell)
    action: FloatArray = np.clip(2.0 * gap / arm.max_velocity, -1.0, 1.0)
    return action


def fixed_controller(name: str, world: Workspace, seed: int) -> Controller:
    """The controller called ``name`` (one of :data:`FIXED_CONTROLLERS`); ``random``
    draws from its own generator seeded with ``seed``."""
    if name == "idle":
        return lambda agent, obs: np.zeros(6)
    if name == "scripted":
        return lambda agent, obs: scripted_action(world, agent)
    if name == "random":
        rng = np.random.default_rng(seed)
        return lambda agent, obs: rng.uniform(-1.0, 1.0, 6)
    raise ValueError(f"controller must be one of {FIXED_CONTROLLERS}, got {name!r}")
