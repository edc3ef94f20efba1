"""The scripted sorting cell: each arm's pick-and-place cycle by inverse kinematics and
joint-space pursuit, the baselines a shift is measured against.

An arm's cycle: choose an item (the world's :class:`~mldenv.world.shift.ShiftTask` gives
the nearest free one of its kind in its reach that its mate has not claimed), approach
:data:`APPROACH` over it, descend to its grip point (the gripper closes when the tool is
there and slow), lift, carry to over its box, lower to the drop point (the gripper opens
over the opening), rise, and choose again; with no item, wait at its home point. Each
waypoint is a joint target worked out once by PyBullet's inverse kinematics (the tool
pointing down), pursued at ``gain`` times the joint gap per second.

Two coordinations (:data:`COORDINATIONS`):

- ``blind``: each arm on its own, blind to its mate and to the people (only the claims keep
  two arms off one item).
- ``turns``: what a plant would program: the cell is cut into zones, the table into three
  bands across the arms' line (each arm's own end, and the middle both reach into,
  :data:`MIDDLE` wide either side of the centre) and each box's surroundings; a cycle
  takes the zones its trip needs before it starts (its own band for an item on its own
  end, every band for one in the middle or beyond it; its item's box), waiting at home
  until the mate has left them, lets the bands go once the item is over its box and the
  box once it has risen from it. Zones never taken by both arms at once keep the arms
  apart.

Neither sees the people: under ``shield="ssm"`` the monitor slows and stops them.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from mldenv.sim.cell import AGENTS
from mldenv.world.shift import HOME, ShiftWorld, box_drop_point
from mldenv.world.task import reaching_pose

__all__ = ["APPROACH", "COORDINATIONS", "MIDDLE", "SortingCell"]

FloatArray = npt.NDArray[np.float64]

COORDINATIONS = ("blind", "turns")
#: Height (m) over an item's grip point at which the tool arrives before descending.
APPROACH = 0.10
#: Height (m) of the tool over the floor while it carries an item to a box and rises from
#: it: clear of the table's top (0.75 m) by the wrist's length, so that no joint-space path
#: between the table and a box dips into the table's edge.
CARRY = 1.0
#: Half width (m) of the table's middle band, which both arms reach into.
MIDDLE = 0.12
#: How near (m) a waypoint counts as reached: passing points, and the ones the gripper
#: works at (it has its own tolerance there: these only end the wait).
PASSING = 0.04
#: Periods an arm waits at a grip point for the gripper before approaching again.
GRIP_WAIT = 5
#: The tool pointing down: the ``[x, y, z, w]`` quaternion of a half turn about x.
DOWN = (1.0, 0.0, 0.0, 0.0)
BANDS = ("band_1", "middle", "band_2")


@dataclass
class _Arm:
    """One arm's place in its cycle."""

    phase: str = "choose"
    waypoint: FloatArray = field(default_factory=lambda: np.zeros(3))
    target: FloatArray | None = None
    item: int = -1
    box: int = -1
    waited: int = 0
    zones: set[str] = field(default_factory=set)


class SortingCell:
    """Both arms' scripted cycles in a shift (see the module docstring).

    Args:
        world: the shift.
        coordination: ``"blind"`` or ``"turns"``.
        gain: joint pursuit's gain, 1/s (at 3 an arm covers 90% of a joint gap in a
            0.3 s period).
    """

    def __init__(self, world: ShiftWorld, coordination: str = "turns", gain: float = 3.0) -> None:
        if coordination not in COORDINATIONS:
            raise ValueError(f"coordination must be one of {COORDINATIONS}, got {coordination!r}")
        if not gain > 0:
            raise ValueError(f"gain must be > 0, got {gain}")
        self.world, self.coordination, self.gain = world, coordination, gain
        self.arms = [_Arm() for _ in AGENTS]
        self.taken: dict[str, int] = {}

    def reset(self) -> None:
        """A new shift: every arm chooses afresh, no zone taken."""
        self.arms = [_Arm() for _ in AGENTS]
        self.taken = {}

    def actions(self) -> dict[str, FloatArray]:
        """Each active arm's action for the next period, in [-1, 1]^6."""
        out = {}
        for a, agent in enumerate(AGENTS):
            if a not in self.world.active:
                self._let_go(a)
                continue
            self._advance(a)
            out[agent] = self._pursue(a)
        return out

    # -- the cycle ---------------------------------------------------------------------------

    def _advance(self, a: int) -> None:
        """Moves arm ``a`` on through its cycle as far as the world lets it this period."""
        arm, world = self.arms[a], self.world
        heap, task = world.heap, world.task
        holding = heap.held_by(a) >= 0
        if arm.phase in ("approach", "descend") and holding:
            self._go(a, "lift", _above(self._tool(a), APPROACH + 0.05))
        elif arm.phase in ("approach", "descend") and task.claims.get(a, -1) != arm.item:
            # The world took the item away (a miss too many, or it moved off the table).
            self._go(a, "choose", arm.waypoint)
        elif arm.phase == "lower" and not holding:
            self._go(a, "rise", self._over_box(arm.box))
        if arm.phase in ("choose", "home"):
            self._choose(a)
        elif arm.phase == "approach" and self._reached(a):
            self._go(a, "descend", heap.grip_point(arm.item))
        elif arm.phase == "descend":
            self._follow_item(a)
        elif arm.phase == "lift" and self._reached(a):
            self._go(a, "carry", self._over_box(arm.box))
        elif arm.phase == "carry" and self._reached(a):
            self._release_zones(a, BANDS)
            self._go(a, "lower", box_drop_point(self._box_xy(arm.box)))
        elif arm.phase == "rise" and self._reached(a):
            self._release_zones(a, tuple(arm.zones))
            self._go(a, "choose", arm.waypoint)
            self._choose(a)

    def _choose(self, a: int) -> None:
        """Arm ``a``'s next item, if there is one and (``turns``) its zones are free; else
        its home point."""
        arm, world = self.arms[a], self.world
        item = world.task.claim(a)
        if item >= 0:
            box = int(world.heap.target_box[item])
            zones = self._zones(a, float(world.heap.centres()[item][0]), box)
            if self._take_zones(a, zones):
                arm.item, arm.box = item, box
                self._go(a, "approach", _above(world.heap.grip_point(item), APPROACH))
                return
        if arm.phase != "home":
            self._go(a, "home", np.array(HOME[AGENTS[a]]))

    def _follow_item(self, a: int) -> None:
        """At the grip point: follows the item if it moved (pushed, or settling), and
        approaches again when the gripper has not closed for :data:`GRIP_WAIT` periods."""
        arm, heap = self.arms[a], self.world.heap
        grip = heap.grip_point(arm.item)
        if np.linalg.norm(grip - arm.waypoint) > 0.005:
            self._go(a, "descend", grip)
        if self._reached(a):
            arm.waited += 1
            if arm.waited > GRIP_WAIT:
                self._go(a, "approach", _above(grip, APPROACH))

    def _go(self, a: int, phase: str, waypoint: npt.ArrayLike) -> None:
        arm = self.arms[a]
        arm.phase, arm.waypoint, arm.target, arm.waited = (
            phase,
            np.asarray(waypoint, float),
            None,
            0,
        )

    def _reached(self, a: int) -> bool:
        return bool(np.linalg.norm(self._tool(a) - self.arms[a].waypoint) <= PASSING)

    def _pursue(self, a: int) -> FloatArray:
        """Joint-space pursuit of arm ``a``'s waypoint (its joint target worked out once)."""
        arm, world = self.arms[a], self.world
        robot = world.cell.robots[AGENTS[a]]
        if arm.target is None:
            arm.target = reaching_pose(world.sim, robot, arm.waypoint, DOWN)
        gap = arm.target - world.workspace.joint_positions(AGENTS[a])
        action: FloatArray = np.clip(self.gain * gap / robot.max_velocity, -1.0, 1.0)
        return action

    def _tool(self, a: int) -> FloatArray:
        out: FloatArray = self.world.workspace.distance_frames(AGENTS[a])[3]
        return out

    def _over_box(self, box: int) -> FloatArray:
        """(3,) where the tool carries to and rises to over box ``box``."""
        x, y = self._box_xy(box)
        return np.array([x, y, CARRY])

    def _box_xy(self, box: int) -> tuple[float, float]:
        return self.world.cell.box_xy(AGENTS[box])

    # -- zones (``turns``) -------------------------------------------------------------------

    def _zones(self, a: int, x: float, box: int) -> set[str]:
        """The zones arm ``a``'s trip to an item at ``x`` on the table, bound for box
        ``box``, needs: its own band if the item lies there, else every band; the box."""
        own = BANDS[0] if a == 0 else BANDS[2]
        side = -1.0 if a == 0 else 1.0
        bands = {own} if side * x > MIDDLE else set(BANDS)
        return bands | {f"box_{box}"}

    def _take_zones(self, a: int, zones: set[str]) -> bool:
        """Takes ``zones`` for arm ``a`` if none is the mate's (always, ``blind``)."""
        if self.coordination == "blind":
            return True
        if any(self.taken.get(z, a) != a for z in zones):
            return False
        for z in zones:
            self.taken[z] = a
        self.arms[a].zones |= zones
        return True

    def _release_zones(self, a: int, zones: tuple[str, ...]) -> None:
        arm = self.arms[a]
        for z in zones:
            if self.taken.get(z) == a:
                del self.taken[z]
            arm.zones.discard(z)

    def _let_go(self, a: int) -> None:
        """Arm ``a`` is out (failed, or never in): of its zones it keeps only the band its
        tool stands over, the rest free for its mate."""
        arm = self.arms[a]
        if not arm.zones:
            return
        x, y = self._tool(a)[:2]
        here = BANDS[0] if x < -MIDDLE else (BANDS[2] if x > MIDDLE else BANDS[1])
        keep = here if abs(y) <= 0.45 else ""
        self._release_zones(a, tuple(z for z in arm.zones if z != keep))


def _above(point: npt.ArrayLike, height: float) -> FloatArray:
    """(3,) ``height`` metres over ``point``."""
    out: FloatArray = np.asarray(point, dtype=np.float64) + np.array([0.0, 0.0, height])
    return out
