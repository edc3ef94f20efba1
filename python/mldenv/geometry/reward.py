"""The paper's piecewise reward (Eq. 1)."""

from __future__ import annotations

import enum
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from mldenv import _core
from mldenv.geometry._types import ArrayLike, FloatArray

__all__ = [
    "DEFAULT_REWARD_WEIGHTS",
    "RewardCase",
    "piecewise_reward",
    "piecewise_reward_batch",
    "piecewise_reward_case",
]

#: The original code's weights of the 4 joint distances in ``D_min``.
DEFAULT_REWARD_WEIGHTS: tuple[float, float, float, float] = (0.25, 0.25, 0.25, 0.25)


class RewardCase(enum.IntEnum):
    """Which branch of the paper's Eq. 1 produced a reward."""

    GOAL = 0
    """The tool is within ``l2`` of its goal: reward 2."""
    UNSAFE = 1
    """An obstacle lies strictly inside a joint's safety sphere: ``2 D_min - l1 - d/2``."""
    FREE = 2
    """Neither: ``-d/2``."""


def piecewise_reward_case(
    d_goal: float,
    joint_distances: ArrayLike,
    weights: Sequence[float] = DEFAULT_REWARD_WEIGHTS,
    safety_radius: float = 0.4,
    l1: float = 5.0,
    l2: float = 0.15,
) -> tuple[float, RewardCase]:
    """The paper's Eq. 1 and the branch that fired.

    ``2`` if ``d_goal <= l2``; else ``2 * D_min - l1 - d_goal / 2`` if some joint distance
    is strictly below ``safety_radius``; else ``-d_goal / 2``; ``D_min = sum(w_i * d_i)``.

    Args:
        d_goal: distance of the tool to its goal, >= 0, metres.
        joint_distances: (4,) distance of each of the 4 joints to its nearest obstacle
            point, >= 0; ``inf`` where there is no obstacle.
        weights: (4,) weights of ``D_min``, >= 0.
        safety_radius: radius of the sphere around each joint, > 0, metres.
        l1: penalty while an obstacle is inside a sphere.
        l2: goal tolerance, >= 0, metres.
    """
    reward, case = _core.piecewise_reward(d_goal, joint_distances, weights, safety_radius, l1, l2)
    return reward, RewardCase(case)


def piecewise_reward(
    d_goal: float,
    joint_distances: ArrayLike,
    weights: Sequence[float] = DEFAULT_REWARD_WEIGHTS,
    safety_radius: float = 0.4,
    l1: float = 5.0,
    l2: float = 0.15,
) -> float:
    """The paper's Eq. 1; see :func:`piecewise_reward_case` for the arguments."""
    return piecewise_reward_case(d_goal, joint_distances, weights, safety_radius, l1, l2)[0]


def piecewise_reward_batch(
    d_goal: ArrayLike,
    joint_distances: ArrayLike,
    weights: Sequence[float] = DEFAULT_REWARD_WEIGHTS,
    safety_radius: float = 0.4,
    l1: float = 5.0,
    l2: float = 0.15,
) -> tuple[FloatArray, npt.NDArray[np.uint8]]:
    """Eq. 1 over B environments: ``d_goal`` (B,) and ``joint_distances`` (B, 4) to
    ``(rewards (B,), cases (B,))``, cases valued as :class:`RewardCase`."""
    return _core.piecewise_reward_batch(d_goal, joint_distances, weights, safety_radius, l1, l2)
