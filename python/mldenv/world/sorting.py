"""The scripted sorting cell: each arm's pick-and-place cycle by inverse kinematics and
joint-space pursuit, the baselines a shift is measured against.

An arm's cycle: choose an item (the world's :class:`~mldenv.world.shift.ShiftTask` gives
the nearest free one of its kind in its reach that its mate has not claimed), approach
:data:`APPROACH` over it, descend to its grip point (the gripper closes when the tool is
there and slow), lift, carry to over its box, lower to the drop point (the gripper opens
over the opening), rise, and choose again; with no item, wait at its home point. Each
waypoint is a joint target worked out once by PyBullet's inverse kinematics (the tool
pointing down), pursued at ``gain`` times the joint gap per second, the command scaled
down as a whole where a joint would pass its speed limit (so the arm keeps to the straight
line in joint space).

Two coordinations (:data:`COORDINATIONS`):

- ``blind``: each arm on its own, blind to its mate and to the people (only the claims keep
  two arms off one item).
- ``turns``: what a plant would program: an arm reserves the point it works at (its item
  while it picks it, its box while it drops into it) and goes only if no point its mate
  has reserved lies within :data:`SEPARATION` of it across the arms' line (the x axis; its
  mate's on its own side of it), wherever they lie along the table (the y axis): the arms
  reach over the table from opposite ends, so two tools that far apart in x, each on its
  own side, keep their arms apart. It chooses, among the items it may take, the first its
  mate's reservation lets it have; with none it waits at home. Lifted, it goes to its box
  when it may reserve the box and the way there (no other work within the separation of
  that path, no crossing), else home (its own end, high: in no one's way) to wait; it
  gives its item's point up once its tool has drawn back from it by the separation
  (over its box at the latest) or is home. An arm waiting at home holds no
  reservation, so no two wait on each other.

With its mate out (failed: stopped where it stood), an arm takes only the trips whose
joint-space paths (sampled at :data:`PATH_SAMPLES` poses between waypoints, its solids as
their holding capsules) keep :data:`CLEARANCE` from the stopped arm's surface, and comes
back home the same way; where the stopped arm stands across the straight way to a box, the
trip goes by the arm's home point once lifted. An arm that makes no headway for
:data:`STUCK` periods (held by a protective stop, say) gives its trip up: it backs
:data:`RETREAT` straight up, and the item is left for a while (:data:`SKIP_SECONDS` of the
task), or, holding one, it goes home and carries it again. An arm that gives a trip up
(stuck, its item gone, nothing to close on, nothing to take) keeps the point its tool
stands over reserved until it has drawn back from it or is home: its mate does not come in
under it.

Neither sees the people: under ``shield="ssm"`` the monitor slows and stops them.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from mldenv import geometry
from mldenv.sim.cell import AGENTS, TABLE_HALF
from mldenv.world.kinematic import arm_model
from mldenv.world.shift import HOME, ShiftWorld, box_drop_point
from mldenv.world.task import reaching_pose

__all__ = ["APPROACH", "COORDINATIONS", "SEPARATION", "SortingCell"]

FloatArray = npt.NDArray[np.float64]

COORDINATIONS = ("blind", "turns")
#: Height (m) over an item's grip point at which the tool arrives before descending.
APPROACH = 0.10
#: Height (m) of the tool over the floor while it carries an item to a box and rises from
#: it: clear of the table's top (0.75 m) by the wrist's length, so that no joint-space path
#: between the table and a box dips into the table's edge.
CARRY = 1.0
#: Least gap (m) across the arms' line between two reserved points of the two arms, each
#: on its own arm's side, at any distance along the table (the table's 0.8 m across its
#: length keeps no two arms apart).
SEPARATION = 0.2
#: Least distance (m) between a reserved point off the table (a box) and any of the mate's.
BESIDE = 0.45
#: Poses sampled per joint-space leg, and the least gap (m) kept from a stopped mate.
PATH_SAMPLES = 8
CLEARANCE = 0.05
#: How far (m) a stuck arm backs up before it goes on.
RETREAT = 0.2
#: Periods without 5 mm of headway after which an arm gives its trip up.
STUCK = 8
#: How near (m) a waypoint counts as reached: passing points, and the ones the gripper
#: works at (it has its own tolerance there: these only end the wait).
PASSING = 0.04
#: Periods an arm waits at a grip point for the gripper before it leaves the item.
GRIP_WAIT = 5
#: The tool pointing down: the ``[x, y, z, w]`` quaternion of a half turn about x.
DOWN = (1.0, 0.0, 0.0, 0.0)


@dataclass
class _Arm:
    """One arm's place in its cycle."""

    phase: str = "choose"
    waypoint: FloatArray = field(default_factory=lambda: np.zeros(3))
    target: FloatArray | None = None
    item: int = -1
    box: int = -1
    waited: int = 0
    stalled: int = 0
    best: float = np.inf
    points: list[FloatArray] = field(default_factory=list)
    #: Whether its trip goes by its home point (lifted, and back from its box): the way
    #: clear of a stopped mate where the straight one is not.
    detour: bool = False


class SortingCell:
    """Both arms' scripted cycles in a shift (see the module docstring).

    Args:
        world: the shift.
        coordination: ``"blind"`` or ``"turns"``.
        gain: joint pursuit's gain, 1/s (at 3 an arm covers 90% of a joint gap in a
            0.3 s period).
        arms: the arms it drives (the others another controller's: a learner's).
    """

    def __init__(
        self,
        world: ShiftWorld,
        coordination: str = "turns",
        gain: float = 3.0,
        arms: tuple[str, ...] = AGENTS,
    ) -> None:
        if coordination not in COORDINATIONS:
            raise ValueError(f"coordination must be one of {COORDINATIONS}, got {coordination!r}")
        if not (math.isfinite(gain) and gain > 0):
            raise ValueError(f"gain must be a finite number > 0, got {gain}")
        unknown = sorted(set(arms) - set(AGENTS))
        if unknown or not arms:
            raise ValueError(f"arms must name one or both of {AGENTS}, got {list(arms)}")
        self.world, self.coordination, self.gain = world, coordination, gain
        self.driven = tuple(AGENTS.index(a) for a in AGENTS if a in arms)
        world.auto_claim -= set(self.driven)
        self.arms = [_Arm() for _ in AGENTS]
        self._mates_out: set[int] = set()
        self._clear_cache: dict[tuple[float, ...], str | None] = {}
        models = [arm_model(world.sim, world.cell.robots[a]) for a in AGENTS]
        # The monitor's holding capsules at given angles, and the arms' distance field: a
        # path's clearance from a stopped mate.
        self._capsules = geometry.SeparationMonitor(models, 0.1, 0.1, 0.0)
        self._field = geometry.CellField(models)

    def reset(self) -> None:
        """A new shift: every arm chooses afresh, nothing reserved."""
        self.arms = [_Arm() for _ in AGENTS]
        self._mates_out = set()
        self._clear_cache = {}

    def actions(self) -> dict[str, FloatArray]:
        """Each active arm's action for the next period, in [-1, 1]^6."""
        out = {}
        for a, agent in enumerate(AGENTS):
            if a not in self.driven:
                continue
            if a not in self.world.active:
                self._release(a)
                continue
            if 1 - a not in self.world.active and a not in self._mates_out:
                self._mates_out.add(a)
                self._mate_stopped(a)
            self._advance(a)
            self._headway(a)
            out[agent] = self._pursue(a)
        return out

    # -- the cycle ---------------------------------------------------------------------------

    def _advance(self, a: int) -> None:
        """Moves arm ``a`` on through its cycle as far as the world lets it this period."""
        arm, world = self.arms[a], self.world
        heap, task = world.heap, world.task
        holding = heap.held_by(a) >= 0
        if (
            arm.phase in ("home", "wait")
            and arm.points
            and (self._reached(a) or all(self._left(a, p) for p in arm.points))
        ):
            # Drawn back from where it last worked: its mate may work there.
            self._release(a)
        if arm.phase in ("approach", "descend") and holding:
            # Its box by the kind the gripper found, which the camera may have mistaken.
            arm.box = task.box_held(a)
            self._go(a, "lift", _above(self._tool(a), APPROACH + 0.05))
        elif arm.phase in ("approach", "descend") and (
            task.claims.get(a, -1) != arm.item or task.sight.index(arm.item) < 0
        ):
            # The item is gone (a miss too many, off the table, out of sight too long).
            task.unclaim(a)
            self._hold_here(a)
            self._go(a, "choose", arm.waypoint)
        elif arm.phase == "lower" and not holding:
            self._go(a, "rise", self._over_box(arm.box))
        if arm.phase in ("choose", "home"):
            self._choose(a)
        elif arm.phase == "approach" and self._reached(a):
            self._go(a, "descend", task.grip_point(arm.item))
        elif arm.phase == "descend":
            self._follow_item(a)
        elif arm.phase == "lift" and arm.detour and self._reached(a):
            self._go(a, "wait", np.array(HOME[AGENTS[a]]))
        elif arm.phase in ("lift", "wait") and self._reached(a):
            self._to_box(a)
        elif arm.phase == "retreat" and self._reached(a):
            home = np.array(HOME[AGENTS[a]])
            self._go(a, "wait" if holding else "home", home)
        elif arm.phase == "carry" and self._reached(a):
            arm.points = arm.points[-1:]
            self._go(a, "lower", box_drop_point(self._box_xy(arm.box)))
        elif arm.phase == "carry" and len(arm.points) > 2 and self._left(a, arm.points[0]):
            arm.points = arm.points[1:]
        elif arm.phase == "rise" and self._reached(a):
            self._release(a)
            self._go(a, "choose", arm.waypoint)
            self._choose(a)

    def _choose(self, a: int) -> None:
        """Arm ``a``'s next item, if there is one its mate's reservation lets it have; else
        its home point."""
        arm, world = self.arms[a], self.world
        item = world.task.claim(
            a, lambda i: self._fits(a, [self._item_xy(i)]) and self._trip_way(a, i) is not None
        )
        if item >= 0 and self._reserve(a, [self._item_xy(item)]):
            arm.item, arm.box = item, world.task.box_of(item)
            arm.detour = self._trip_way(a, item) == "home"
            self._go(a, "approach", _above(world.task.grip_point(item), APPROACH))
            return
        if arm.phase != "home":
            self._hold_here(a)
            self._go(a, "home", np.array(HOME[AGENTS[a]]))

    def _follow_item(self, a: int) -> None:
        """At the grip point: follows the item if it moved (pushed, or settling), and leaves
        it when the gripper has not closed for :data:`GRIP_WAIT` periods."""
        arm, task = self.arms[a], self.world.task
        grip = task.grip_point(arm.item)
        if np.linalg.norm(grip - arm.waypoint) > 0.005:
            self._go(a, "descend", grip)
        if self._reached(a):
            arm.waited += 1
            if arm.waited > GRIP_WAIT:
                # Nothing to close on where the item was seen: left for a while.
                self.world.task.give_up(a)
                self._hold_here(a)
                self._go(a, "retreat", _above(self._tool(a), APPROACH))

    def _go(self, a: int, phase: str, waypoint: npt.ArrayLike) -> None:
        arm = self.arms[a]
        arm.phase, arm.waypoint, arm.target, arm.waited = (
            phase,
            np.asarray(waypoint, float),
            None,
            0,
        )
        arm.stalled, arm.best = 0, np.inf

    def _headway(self, a: int) -> None:
        """Gives arm ``a``'s trip up after :data:`STUCK` periods without headway to its
        waypoint (at a waypoint, waiting for the gripper, is not stuck)."""
        arm = self.arms[a]
        if arm.phase == "choose" or self._reached(a):
            arm.stalled = 0
            return
        gap = float(np.linalg.norm(self._tool(a) - arm.waypoint))
        if gap < arm.best - 0.005:
            arm.best, arm.stalled = gap, 0
            return
        arm.stalled += 1
        if arm.stalled < STUCK:
            return
        world = self.world
        self._hold_here(a)
        if world.heap.held_by(a) < 0:
            world.task.give_up(a)
        # Straight up, then (``retreat`` reached) home, to wait or choose again.
        self._go(a, "retreat", _above(self._tool(a), RETREAT))

    def _reached(self, a: int) -> bool:
        return bool(np.linalg.norm(self._tool(a) - self.arms[a].waypoint) <= PASSING)

    def _pursue(self, a: int) -> FloatArray:
        """Joint-space pursuit of arm ``a``'s waypoint (its joint target worked out once)."""
        arm, world = self.arms[a], self.world
        robot = world.cell.robots[AGENTS[a]]
        if arm.target is None:
            arm.target = reaching_pose(world.sim, robot, arm.waypoint, DOWN)
        gap = arm.target - world.workspace.joint_positions(AGENTS[a])
        action: FloatArray = self.gain * gap / robot.max_velocity
        # Scaled as a whole, not clipped joint by joint: the arm moves along the straight
        # line in joint space that :meth:`_clear_path` checks.
        return action / max(1.0, float(np.abs(action).max()))

    def _tool(self, a: int) -> FloatArray:
        out: FloatArray = self.world.workspace.distance_frames(AGENTS[a])[3]
        return out

    def _over_box(self, box: int) -> FloatArray:
        """(3,) where the tool carries to and rises to over box ``box``."""
        x, y = self._box_xy(box)
        return np.array([x, y, CARRY])

    def _box_xy(self, box: int) -> tuple[float, float]:
        return self.world.cell.box_xy(AGENTS[box])

    def _mate_stopped(self, a: int) -> None:
        """Arm ``a``'s mate has just stopped for good: a trip whose way on is not clear of
        it is given up (the item left for a while), home by a clear way if there is one."""
        arm, world = self.arms[a], self.world
        holding = world.heap.held_by(a) >= 0
        if arm.phase in ("choose", "home") or self._clear_path(a, [arm.waypoint]):
            return
        if not holding:
            world.task.give_up(a)
        home = np.array(HOME[AGENTS[a]])
        up = _above(self._tool(a), RETREAT)
        way = [home] if self._clear_path(a, [home]) else [up, home]
        self._go(a, "retreat" if len(way) > 1 else ("wait" if holding else "home"), way[0])

    def _trip_way(self, a: int, item: int) -> str | None:
        """How arm ``a``'s trip for ``item`` keeps :data:`CLEARANCE` from its mate, if the
        mate is out: ``"direct"`` (over it, down to it, up, over its box, down to the drop
        point, up and home), ``"home"`` (the same by its home point after the lift and
        after the box: the stopped arm may stand across the straight way), or None (no
        way clear); ``"direct"`` while both work (the reservations keep them apart)."""
        world = self.world
        if 1 - a in world.active:
            return "direct"
        grip = world.task.grip_point(item)
        q = world.workspace.joint_positions(AGENTS[a])
        # An arm waiting at home asks again every period: the same answer while neither it
        # nor the item has moved.
        key = (a, item, *np.round(grip, 3), *np.round(q, 3))
        if key not in self._clear_cache:
            box = world.task.box_of(item)
            home = np.array(HOME[AGENTS[a]])
            pick = [_above(grip, APPROACH), grip, _above(grip, APPROACH + 0.05)]
            place = [self._over_box(box), box_drop_point(self._box_xy(box)), self._over_box(box)]
            way = None
            if self._clear_path(a, [*pick, *place, home]):
                way = "direct"
            elif self._clear_path(a, [*pick, home, *place, home]):
                way = "home"
            self._clear_cache[key] = way
        return self._clear_cache[key]

    def _clear_path(self, a: int, waypoints: list[FloatArray]) -> bool:
        """Whether arm ``a``'s joint-space path through ``waypoints`` from where it stands
        keeps :data:`CLEARANCE` from its mate standing where it is."""
        world = self.world
        robot = world.cell.robots[AGENTS[a]]
        q = world.workspace.joint_positions(AGENTS[a])
        mate = world.workspace.joint_positions(AGENTS[1 - a])
        poses = [q]
        for w in waypoints:
            poses.append(reaching_pose(world.sim, robot, w, DOWN, start=poses[-1]))
        s = np.linspace(0.0, 1.0, PATH_SAMPLES)
        legs = itertools.pairwise(poses)
        path = np.concatenate([p0 + s[:, None] * (p1 - p0) for p0, p1 in legs])
        both = np.zeros((2, 6))
        both[1 - a] = mate
        near = np.inf
        for qa in path:
            caps = self._capsules.capsules(a, qa)
            points = caps[:, None, :3] + np.linspace(0.0, 1.0, 5)[None, :, None] * (
                caps[:, None, 3:6] - caps[:, None, :3]
            )
            d = self._field.distances(both, points.reshape(-1, 3))[:, 1 - a]
            near = min(near, float((d - np.repeat(caps[:, 6], 5)).min()))
        return near >= CLEARANCE

    # -- reservations (``turns``) ------------------------------------------------------------

    def _left(self, a: int, point: FloatArray) -> bool:
        """Whether arm ``a``'s tool has drawn back from ``point`` (x, y) towards its own end
        by :data:`SEPARATION`: its mate may work there."""
        side = -1.0 if a == 0 else 1.0
        return bool(side * (self._tool(a)[0] - point[0]) >= SEPARATION)

    def _item_xy(self, item: int) -> FloatArray:
        out: FloatArray = self.world.task.centre(item)[:2]
        return out

    def _to_box(self, a: int) -> None:
        """Lifted (or at home with its item): to its box if it may reserve the box as
        well, else home to wait; the item's point stays reserved until the arm has left
        it (over its box, or home)."""
        arm = self.arms[a]
        if arm.phase == "wait":
            self._release(a)
        box = np.array(self._box_xy(arm.box))
        path = np.stack([self._tool(a)[:2], box])
        if self._reserve(a, [*arm.points, path, box]):
            self._go(a, "carry", self._over_box(arm.box))
        elif arm.phase != "wait":
            self._go(a, "wait", np.array(HOME[AGENTS[a]]))

    def _fits(self, a: int, points: list[FloatArray]) -> bool:
        """Whether arm ``a`` may reserve ``points`` (points (2,), and the paths of its
        carries as (2, 2) segments): none too near one its mate has reserved (always,
        ``blind``)."""
        if self.coordination == "blind":
            return True
        side = -1.0 if a == 0 else 1.0
        for p in points:
            for q in self.arms[1 - a].points:
                if p.ndim == 2 or q.ndim == 2:
                    # A carry's path: no other work beside it, no crossing.
                    if _segment_gap(_segment(p), _segment(q)) < SEPARATION:
                        return False
                elif not (_on_table(p) and _on_table(q)):
                    # A box beside the table: the arms come at it from above.
                    if np.linalg.norm(p - q) < BESIDE:
                        return False
                elif side * (p[0] - q[0]) < SEPARATION:
                    # Too little clearance from q towards a's own end, across the line.
                    return False
        return True

    def _reserve(self, a: int, points: list[FloatArray]) -> bool:
        """Reserves ``points`` (x, y) for arm ``a``'s trip if it :meth:`_fits`."""
        if not self._fits(a, points):
            return False
        self.arms[a].points = [np.asarray(p, dtype=np.float64) for p in points]
        return True

    def _hold_here(self, a: int) -> None:
        """Arm ``a`` gives its trip up: it reserves only where its tool stands (if over the
        table), until it has drawn back from there or is home."""
        tool = self._tool(a)[:2].copy()
        self.arms[a].points = [tool] if _on_table(tool) else []

    def _release(self, a: int) -> None:
        """Arm ``a`` reserves nothing: it has given its trip up, waits at home, or is out
        (failed: its mate's protective stop, and giving up a trip without headway, keep the
        mate off it)."""
        self.arms[a].points = []


def _segment(e: FloatArray) -> FloatArray:
    """(2, 2) a reservation as a segment (a point: both ends the same)."""
    out: FloatArray = e if e.ndim == 2 else np.stack([e, e])
    return out


def _segment_gap(s: FloatArray, u: FloatArray) -> float:
    """The least distance between two (2, 2) segments in the plane (zero where they
    cross)."""
    (a, b), (c, d) = s, u

    def cross(o: FloatArray, p: FloatArray, q: FloatArray) -> float:
        return float((p[0] - o[0]) * (q[1] - o[1]) - (p[1] - o[1]) * (q[0] - o[0]))

    d1, d2, d3, d4 = cross(c, d, a), cross(c, d, b), cross(a, b, c), cross(a, b, d)
    if d1 * d2 < 0 and d3 * d4 < 0:
        return 0.0

    def to_segment(p: FloatArray, e0: FloatArray, e1: FloatArray) -> float:
        v = e1 - e0
        length2 = float(v @ v)
        f = 0.0 if length2 < 1e-18 else min(max(float((p - e0) @ v) / length2, 0.0), 1.0)
        return float(np.linalg.norm(p - (e0 + f * v)))

    return min(to_segment(a, c, d), to_segment(b, c, d), to_segment(c, a, b), to_segment(d, a, b))


def _on_table(xy: FloatArray) -> bool:
    return bool((np.abs(xy) <= np.array(TABLE_HALF)).all())


def _above(point: npt.ArrayLike, height: float) -> FloatArray:
    """(3,) ``height`` metres over ``point``."""
    out: FloatArray = np.asarray(point, dtype=np.float64) + np.array([0.0, 0.0, height])
    return out
