"""Cells stepped in Rust without a physics engine, and the signed distances of points to a
cell's bodies."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from mldenv import _core
from mldenv.geometry._types import ArrayLike, FloatArray, IntArray
from mldenv.geometry.solids import ArmModel, Solid, _arm_args, _solid_args

__all__ = [
    "CONTACT_KINDS",
    "STOP_GAP",
    "CellField",
    "KinematicCells",
]

#: The kinds of obstacle :class:`KinematicCells` counts contacts with, in its order.
CONTACT_KINDS = ("arm_table", "arm_fixture", "arm_arm", "arm_person")
#: Gap, metres, at which a kinematic arm's own motion stops it, and within which two solids
#: count as touching.
STOP_GAP = 1e-3


class KinematicCells:
    """N cells of one model stepped without a physics engine, in Rust: two arms following
    their commanded joint velocities exactly (held at their limits), people following
    their walks, every contact found by conservative advancement, and an arm's protective
    stop at :data:`STOP_GAP` from whatever its own motion would touch.

    Args:
        arms: the two arms (:class:`ArmModel`), with as many joint angles each.
        fixtures: ``(table, pose (4, 4), solid)`` per solid fixed to the world; contacts
            with ``table`` ones count as ``arm_table``, with the others as ``arm_fixture``.
        body: ``(local (4, 4), solid)`` per solid of a person's body in its frame.
        cells: N.
        people: person slots per cell (:meth:`set_walk`).

    Raises:
        ValueError: a wrong shape, a NaN or inf, a non-positive dimension, a parent that
            is not an earlier link, limits out of order, naming the argument and where.
    """

    __slots__ = ("_cells",)

    def __init__(
        self,
        arms: Sequence[ArmModel],
        fixtures: Sequence[tuple[bool, ArrayLike, Solid]],
        body: Sequence[tuple[ArrayLike, Solid]],
        cells: int = 1,
        people: int = 0,
    ) -> None:
        arm_args = [_arm_args(a) for a in arms]
        fixture_args = [(table, pose, *_solid_args(solid)) for table, pose, solid in fixtures]
        body_args = [(local, *_solid_args(solid)) for local, solid in body]
        self._cells = _core.KinematicCells(arm_args, fixture_args, body_args, cells, people)

    def __len__(self) -> int:
        """N, the number of cells."""
        return len(self._cells)

    @property
    def dof(self) -> int:
        """Joint angles per arm."""
        return self._cells.dof

    @property
    def people(self) -> int:
        """Person slots per cell."""
        return self._cells.people

    def set_angles(self, cell: int, arm: int, q: ArrayLike) -> None:
        """Puts arm ``arm`` (0 or 1) of cell ``cell`` at angles ``q`` (D,), within its
        limits."""
        self._cells.set_angles(cell, arm, q)

    def set_time(self, cell: int, t: float) -> None:
        """Sets cell ``cell``'s world clock, seconds."""
        self._cells.set_time(cell, t)

    def set_walk(
        self,
        cell: int,
        slot: int,
        walk: tuple[tuple[float, float], tuple[float, float], float, float, float, float] | None,
    ) -> None:
        """Gives person ``slot`` of cell ``cell`` a walk ``(start, end, speed, pause,
        delay, begins)`` on the world clock (as :class:`mldenv.sim.people.Walk` has it,
        begun at world time ``begins``), or None for no one."""
        self._cells.set_walk(cell, slot, walk)

    def angles(self) -> FloatArray:
        """(N, 2, D) joint angles."""
        return self._cells.angles()

    def times(self) -> FloatArray:
        """(N,) world clocks."""
        return self._cells.times()

    def link_poses(self, arm: int) -> FloatArray:
        """(N, J, 4, 4) world frames of arm ``arm``'s links (URDF frames)."""
        return self._cells.link_poses(arm)

    def link_positions(self, arm: int, links: ArrayLike) -> FloatArray:
        """(N, L, 3) world positions of arm ``arm``'s links ``links`` (L,)."""
        return self._cells.link_positions(arm, links)

    def people_poses(self) -> tuple[FloatArray, npt.NDArray[np.bool_]]:
        """(N, P, 4, 4) each person's body frame now and (N, P) whether they are in."""
        return self._cells.people_poses()

    def gaps(self) -> FloatArray:
        """(N, 2, 4) gaps from each arm to each kind of :data:`CONTACT_KINDS` (infinite
        where there is none), metres; negative where solids overlap."""
        return self._cells.gaps()

    def person_gaps(self) -> FloatArray:
        """(N, 2, P) gaps from each arm to each person slot (infinite where nobody is in
        the scene), metres: the true separations, measured on the bodies' solids."""
        return self._cells.person_gaps()

    def advance(
        self, qdot: ArrayLike, duration: float, ticks: int
    ) -> tuple[IntArray, FloatArray, IntArray]:
        """Every cell on by ``duration`` seconds at joint velocities ``qdot`` (N, 2, D),
        rad/s, on rayon's threads with the GIL released.

        Returns:
            ``(contacts (N, 2, 4), stop_time (N, 2), stop_kind (N, 2))``: ticks of the
            ``ticks``-step grid each arm spent touching each kind of
            :data:`CONTACT_KINDS`; when its protective stop engaged (seconds into the
            period, NaN if it did not) and the kind that stopped it (-1 if none).
        """
        return self._cells.advance(qdot, duration, ticks)


class CellField:
    """How far points lie from a cell's known bodies, in Rust: each point's signed distance
    to each of A arms' surfaces at given joint angles (the capsules that hold the arm's
    solids: exact for capsule links, the tight capsule about a hull), then to each of G
    groups of solids fixed in the cell (boxes exactly, other solids by their holding
    capsule). What a segmenter that knows the cell reads: camera points on an arm or a
    fixture lie on its surface (through a renderer's polygons, just inside), a person
    beside it outside.

    Args:
        arms: the arms (:class:`ArmModel`), with as many joint angles each.
        fixtures: ``(group, pose (4, 4), solid)`` per fixed solid, the groups numbered
            ``0 .. G-1`` without gaps.

    Raises:
        ValueError: a bad model or solid (as :class:`KinematicCells`), no arm, arms with
            different numbers of joint angles, or a group without a solid.
    """

    __slots__ = ("_field",)

    def __init__(
        self, arms: Sequence[ArmModel], fixtures: Sequence[tuple[int, ArrayLike, Solid]] = ()
    ) -> None:
        self._field = _core.CellField(
            [_arm_args(a) for a in arms],
            [(group, pose, *_solid_args(solid)) for group, pose, solid in fixtures],
        )

    @property
    def arms(self) -> int:
        """A, the number of arms."""
        return self._field.arms

    @property
    def groups(self) -> int:
        """G, the number of groups of fixed solids."""
        return self._field.groups

    @property
    def channels(self) -> int:
        """A + G: the distances per point."""
        return self._field.arms + self._field.groups

    @property
    def dof(self) -> int:
        """Joint angles per arm."""
        return self._field.dof

    def distances(self, q: ArrayLike, points: ArrayLike) -> FloatArray:
        """Signed distances, metres, negative inside (the GIL released; on rayon's threads
        from 8,192 points on).

        Args:
            q: (A, D) the arms' joint angles, rad (outside the limits too: a distance is
                defined in every pose); or (B, A, D), one set per cloud.
            points: (N, 3) world points; or (B, N, 3), B clouds.

        Returns:
            (N, A + G), or (B, N, A + G): each point's distance to each arm's surface,
            then to each group's.
        """
        return self._field.distances(q, points)
