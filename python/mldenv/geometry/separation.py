"""Speed and separation monitoring (ISO/TS 15066) of the arms, in Rust."""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from mldenv import _core
from mldenv.geometry._types import ArrayLike, FloatArray
from mldenv.geometry.solids import ArmModel, _arm_args

__all__ = [
    "SeparationMonitor",
    "Verdicts",
]


class Verdicts(NamedTuple):
    """A :class:`SeparationMonitor`'s verdicts on N commands of each of its A arms."""

    scale: FloatArray
    """(N, A) the largest scale in [0, 1] of each command that keeps every person element
    beyond the protective separation distance."""
    stop: npt.NDArray[np.bool_]
    """(N, A) a protective stop of a moving command: no scale keeps the distance
    (``scale`` is 0)."""
    intervened: npt.NDArray[np.bool_]
    """(N, A) a moving command slowed or stopped (``scale`` under 1)."""
    separation: FloatArray
    """(N, A) the smallest gap from a solid the command moves to a person element, metres
    (infinite when none)."""
    protective: FloatArray
    """(N, A) the protective separation distance S_p of the pair that sets the verdict (at
    the granted scale), metres; 0 where no pair counts."""


class SeparationMonitor:
    """Speed and separation monitoring (ISO/TS 15066) of A arms, in Rust: for a command
    (joint angles and velocities) and the people about (capsules or points, each with the
    speed it may approach at), the largest scale of the command that keeps
    ``S_p = v_h (T_r + T_s) + S_r + S_s + C + Z_d + Z_r`` between every solid the command
    moves and every person element, or a protective stop.

    The arm's travel is bounded per solid (the capsule that holds it) in every direction,
    over the held command (``reaction_time``) and a brake to rest at constant deceleration
    (``stopping_time``); the bound holds over the whole motion, not only at its start (a
    property test runs scaled commands against people walking at the arm and finds no
    gap under ``C + Z_d + Z_r``).

    Args:
        arms: the arms (:class:`ArmModel`), with as many joint angles each.
        reaction_time: T_r, seconds (> 0): how long a command holds.
        stopping_time: T_s, seconds: braking to rest from full speed.
        intrusion: C, metres. person_uncertainty: Z_d. robot_uncertainty: Z_r.

    Raises:
        ValueError: a bad model (as :class:`KinematicCells`), a non-positive reaction time,
            a negative or non-finite margin, naming it.
    """

    __slots__ = ("_monitor",)

    def __init__(
        self,
        arms: Sequence[ArmModel],
        reaction_time: float,
        stopping_time: float,
        intrusion: float,
        person_uncertainty: float = 0.0,
        robot_uncertainty: float = 0.0,
    ) -> None:
        self._monitor = _core.SeparationMonitor(
            [_arm_args(a) for a in arms],
            reaction_time,
            stopping_time,
            intrusion,
            person_uncertainty,
            robot_uncertainty,
        )

    def __len__(self) -> int:
        """A, the number of arms."""
        return len(self._monitor)

    @property
    def dof(self) -> int:
        """Joint angles per arm."""
        return self._monitor.dof

    def capsules(self, arm: int, q: ArrayLike) -> FloatArray:
        """(P, 7) the capsule holding each of arm ``arm``'s solids at joint angles ``q``
        (D,): rows ``[ax, ay, az, bx, by, bz, radius]`` in the world."""
        return self._monitor.capsules(arm, q)

    def verdicts(
        self,
        q: ArrayLike,
        qdot: ArrayLike,
        people: ArrayLike,
        speeds: ArrayLike,
        counts: ArrayLike,
        current: ArrayLike | None = None,
        still: float = 0.0,
        body: ArrayLike | None = None,
    ) -> Verdicts:
        """Verdicts on N commands of every arm at once (on rayon's threads, the GIL
        released, from 8 commands on).

        Args:
            q, qdot: (N, A, D) joint angles (rad) and commanded velocities (rad/s).
            people: (M, 7) person elements ``[ax, ay, az, bx, by, bz, radius]`` in the
                world: capsules, or points where ``a == b`` and the radius is 0.
            speeds: (M,) how fast each element may approach, m/s.
            counts: (N,) how many consecutive rows of ``people`` are about command ``i``
                (of every arm).
            current: (N, A, D) the arms' joint velocities now, rad/s (None: at rest): a
                motion still being braked adds its travel over ``stopping_time``.
            still: a command with no joint faster than this (rad/s) is at rest: never
                stopped or slowed (its scale is reported all the same).
            body: (C, 7) a person's capsules in their own frame: then ``people`` are the
                people's (P, 4, 4) frames, ``speeds`` one per person and ``counts`` the
                people about each command (the capsules placed in Rust).
        """
        return Verdicts(
            *self._monitor.verdicts(q, qdot, people, speeds, counts, current, still, body)
        )
