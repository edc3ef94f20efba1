"""What an arm perceives after a step, and the observation its policy reads.

:class:`ArmState` is one arm's obstacle state (from the Rust feature kernel) with the
world positions of its distance frames and the step's contacts; the task reads its
distances, the observation its base-frame points.

Observation (``Dict`` of float32): ``joint_positions`` (6,), ``obstacle_points``
(K, 4, 3) in the arm's base frame, ``obstacle_distances`` (K, 4), ``obstacle_mask`` (K,),
obstacles ordered by ``D_min`` from farthest to closest, padding after them. With
``flat_observation`` the original's 90-vector instead: 6 joint angles then 28 points
(7 obstacles x 4) in the base frame, empty slots filled with :data:`POINT_BOUND`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
from gymnasium import spaces

from mldenv import geometry
from mldenv.sim.robot import UR10
from mldenv.world.config import FLAT_SLOTS, WorkspaceConfig
from mldenv.world.truth import Truth

__all__ = [
    "DISTANCE_BOUND",
    "POINT_BOUND",
    "ArmState",
    "Obs",
    "SensorStatus",
    "observation",
    "observation_space",
]

FloatArray = npt.NDArray[np.float64]
Obs = dict[str, npt.NDArray[np.float32]] | npt.NDArray[np.float32]

#: Bound of the base-frame coordinates in the observation (points beyond are clipped);
#: also the flat observation's padding.
POINT_BOUND = 10.0
#: Bound of the distances in the observation.
DISTANCE_BOUND = 20.0


@dataclass(frozen=True)
class SensorStatus:
    """What the camera gave in a period and what the monitor made of it."""

    frame: str = "none"
    """The period's frame (:data:`~mldenv.sensing.faults.FRAME_STATES`): ``ok``, ``lost``,
    ``frozen`` or ``failed``; ``none`` without a camera (the privileged source)."""
    frame_age: float = 0.0
    """Seconds from the frame in hand being taken to now (inf: none yet)."""
    watchdog: bool = False
    """The monitor's last check found the camera silent past its bound, with no scanner
    to go on with: a protective stop."""
    scanner_returns: int = 0
    """The floor scanners' returns the monitor read at its last check."""

    def info(self) -> dict[str, Any]:
        """The step info's keys of it."""
        return {
            "camera_frame": self.frame,
            "camera_frame_age": self.frame_age,
            "watchdog_stop": self.watchdog,
            "scanner_returns": self.scanner_returns,
        }


@dataclass
class ArmState:
    """One arm's view of the world after a step."""

    features: geometry.ObstacleFeatures
    joints: FloatArray
    """(4, 3) world positions of the arm's distance frames (the tool last)."""
    collisions: dict[str, int]
    truth: Truth
    shield: tuple[float, bool, bool] = (1.0, False, False)
    """The shield's verdict on the arm's last command: scale, protective stop, whether a
    moving command was slowed (:mod:`~mldenv.world.separation`; 1, no, no unshielded)."""
    sensor: SensorStatus = SensorStatus()
    """The camera's frame and the monitor's watchdog."""


def observation_space(config: WorkspaceConfig, arm: UR10) -> spaces.Space[Any]:
    """The observation space of an arm of the cell under ``config``."""
    lo, hi = arm.lower.astype(np.float32), arm.upper.astype(np.float32)
    k = config.k_max
    if config.flat_observation:
        bound = np.full(FLAT_SLOTS * 12, POINT_BOUND, np.float32)
        return spaces.Box(np.concatenate([lo, -bound]), np.concatenate([hi, bound]))
    return spaces.Dict(
        {
            "joint_positions": spaces.Box(lo, hi, dtype=np.float32),
            "obstacle_points": spaces.Box(-POINT_BOUND, POINT_BOUND, (k, 4, 3), np.float32),
            "obstacle_distances": spaces.Box(0.0, DISTANCE_BOUND, (k, 4), np.float32),
            "obstacle_mask": spaces.Box(0.0, 1.0, (k,), np.float32),
        }
    )


def observation(config: WorkspaceConfig, q: npt.ArrayLike, state: ArmState) -> Obs:
    """The observation of an arm at joint angles ``q`` (6,) with obstacle state ``state``."""
    joints = np.asarray(q, dtype=np.float32)
    points = np.clip(state.features.points, -POINT_BOUND, POINT_BOUND).astype(np.float32)
    if config.flat_observation:
        return np.concatenate([joints, points.reshape(-1)])
    return {
        "joint_positions": joints,
        "obstacle_points": points,
        "obstacle_distances": np.clip(state.features.distances, 0.0, DISTANCE_BOUND).astype(
            np.float32
        ),
        "obstacle_mask": state.features.mask.astype(np.float32),
    }
