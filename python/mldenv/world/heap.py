"""The heap a shift sorts: where every item is, what the arms do to it, and the gripper.

Each item is in one place at a time (:data:`PLACES`): ``pool`` (not yet in play), ``table``
(on the shared table), ``held`` (in an arm's gripper), ``box`` (inside a box: which one in
:attr:`Heap.box`), ``dropped`` (off the table: on the floor, a stand, a box's rim, at
rest), ``falling`` (the physics mode: let go of or knocked off, not yet at rest anywhere)
or ``lost`` (nowhere in the cell: a fault of the simulation, which the metrics report and
a test forbids). :meth:`Heap.account` counts them; an item is never in two. An item lands
in a box once: a landing counts the first time it comes to rest in one.

The gripper is simulated: it closes on an item when the tool (``tool0``) is within
:attr:`GripperConfig.tolerance` of the item's grip point (:data:`TOOL_CLEARANCE` over its
top, so that the tool's end clears it) and slower than :attr:`GripperConfig.speed`; a
closing misses with probability :attr:`GripperConfig.failure` (seeded), and the item stays
where it is. It opens when the tool, slower than :attr:`GripperConfig.release_speed`,
holds its item over a box's opening, wholly inside it: the item falls.

Both dynamics keep the same places with the same rules:

- physics: every item is a rigid body PyBullet drops, rests and lets the arms push; a held
  item hangs from the tool by a fixed constraint and falls when let go; an arm's contact
  points with a free item are its item contacts (:class:`~mldenv.world.physics.PhysicsDynamics`
  counts them as ``arm_item``);
- kinematic: the heap keeps the poses. A held item moves with the tool; a free item an
  arm's solids sweep into over the period (checked at :data:`SWEEP_SAMPLES` poses along the
  arm's joint-space path, against the item's spheres, by :class:`mldenv.geometry.CellField`:
  exact for the UR10's capsules) is an item contact and is pushed out along the arm's
  surface normal, falling off the table if pushed past its edge; a released item falls
  straight down into the box, onto the table or to the floor below it.

Why this module is long: it is one record of every item's place kept by two dynamics'
rules, each rule a few lines over the same arrays (places, poses, holders); apart, the
dynamics would hand those arrays back and forth.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from mldenv import geometry
from mldenv.sim.cell import AGENTS, BOX_HEIGHT, BOX_INNER_HALF, TABLE_HALF, TABLE_TOP, Cell
from mldenv.sim.items import (
    ITEM_KINDS,
    KIND_NAMES,
    ItemBodies,
    lying_orientation,
    multiply_quaternions,
)
from mldenv.sim.simulation import Simulation

__all__ = [
    "FALLING",
    "KIND_BOX",
    "PLACES",
    "REACH",
    "TOOL_CLEARANCE",
    "GripperConfig",
    "Heap",
]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

PLACES = ("pool", "table", "held", "box", "dropped", "lost", "falling")
POOL, TABLE, HELD, BOX, DROPPED, LOST, FALLING = range(len(PLACES))
#: Below this speed (m/s) an item the physics moves has come to rest where it is.
RESTING = 0.05
#: Which arm's box each kind belongs in: robot-1 sorts bolts into the grey box, robot-2
#: nuts into the white one.
KIND_BOX = {"bolt": AGENTS[0], "nut": AGENTS[1]}
#: How far over an item's top the tool's frame closes on it, metres: the tool's last
#: capsule (the UR10's wrist 3) ends 4.5 cm beyond its frame, and 2 cm more keeps it clear.
TOOL_CLEARANCE = 0.065
#: Poses along an arm's joint-space path over a period at which the kinematic mode looks
#: for item contacts (the last is where it ended).
SWEEP_SAMPLES = 6
#: How far (m) beyond the arm's surface a pushed item comes to rest, and the most pushes it
#: takes at one pose to get there.
PUSH_MARGIN = 0.005
PUSHES = 8
#: Least gap (m) between two items laid out at rest, beyond their reaches: more than the
#: camera's clustering radius, so that it tells them apart.
SPACING = 0.015
#: Horizontal reach (m) from an arm's base axis within which its tool, pointing down,
#: closes on an item on the table (PyBullet's inverse kinematics reaches every point of
#: the table's top within 1.25 m to the millimetre: ``tests/world/test_shift.py``). Piles
#: land within it of both arms, less the item's size, so that every item can be sorted.
REACH = 1.25


@dataclass(frozen=True)
class GripperConfig:
    """The simulated gripper (see the module docstring)."""

    tolerance: float = 0.02
    """Greatest distance (m) from the tool's frame to an item's grip point to close on it."""
    speed: float = 0.06
    """The tool must be slower than this (m/s, over the last period) to close."""
    failure: float = 0.03
    """Probability that a closing misses (the item stays)."""
    release_speed: float = 0.12
    """The tool must be slower than this (m/s) to open over a box."""

    def __post_init__(self) -> None:
        for name in ("tolerance", "speed", "release_speed"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ValueError(f"gripper {name} must be a finite number > 0, got {value!r}")
        if not (isinstance(self.failure, int | float) and 0.0 <= self.failure < 1.0):
            raise ValueError(f"gripper failure must be in [0, 1), got {self.failure!r}")


class Heap:
    """Every item of a shift and its place (see the module docstring).

    Args:
        sim: the simulation the items live in.
        cell: the cell (its table, boxes and arms).
        bodies: the items' bodies, loaded into ``sim``.
        dynamics: ``"physics"`` or ``"kinematic"``.
        gripper: the gripper's options.
        field: the arms' distance field (the kinematic mode's item contacts); None in the
            physics mode.
    """

    def __init__(
        self,
        sim: Simulation,
        cell: Cell,
        bodies: ItemBodies,
        dynamics: str,
        gripper: GripperConfig,
        field: geometry.CellField | None = None,
    ) -> None:
        if dynamics == "kinematic" and field is None:
            raise ValueError("the kinematic mode's heap needs the arms' distance field")
        self.sim, self.cell, self.items = sim, cell, bodies
        self.dynamics, self.gripper, self.field = dynamics, gripper, field
        m = len(bodies)
        self.kinds = [k.name for k in bodies.kinds]
        self.kind = bodies.kind_index.copy()
        #: (M,) the arm whose box each item belongs in (index into AGENTS).
        self.target_box = np.array([AGENTS.index(KIND_BOX[k]) for k in self.kinds])
        self.position = np.zeros((m, 3))
        self.orientation = np.tile([0.0, 0.0, 0.0, 1.0], (m, 1))
        self.place = np.full(m, POOL, dtype=np.int64)
        #: (M,) the box an item is in (index into AGENTS), -1 if none.
        self.box = np.full(m, -1, dtype=np.int64)
        #: (M,) the arm holding each item, -1 if none.
        self.holder = np.full(m, -1, dtype=np.int64)
        #: (M,) the last arm that held or pushed each item, -1 if none.
        self.last_arm = np.full(m, -1, dtype=np.int64)
        #: Items that came to lie in a box since the world last read them (it clears it).
        self.landed: list[int] = []
        self._landed = np.zeros(m, dtype=bool)
        # Per arm: the held item's pose in the tool's frame (kinematic mode).
        self._grip: dict[int, FloatArray] = {}
        self._spheres = [ITEM_KINDS[k].sphere_array for k in self.kinds]
        self._centres = np.array([ITEM_KINDS[k].centre for k in self.kinds])
        self._tool_links = [cell.robots[a].distance_links[-1] for a in AGENTS]

    # -- the items' places -------------------------------------------------------------------

    def reset(self) -> None:
        """Every item back in the pool, no arm holding any."""
        for arm in range(len(AGENTS)):
            self._let_go(arm)
        for i in range(len(self.kinds)):
            self.items.park(i)
        self.place[:] = POOL
        self.box[:] = -1
        self.holder[:] = -1
        self.last_arm[:] = -1
        self.landed.clear()
        self._landed[:] = False
        self._read()

    def in_play(self) -> npt.NDArray[np.bool_]:
        """(M,) whether each item has left the pool."""
        out: npt.NDArray[np.bool_] = self.place != POOL
        return out

    def account(self) -> dict[str, int]:
        """How many items of those in play are in each place but the pool (every item in
        exactly one)."""
        return {name: int((self.place == p).sum()) for p, name in enumerate(PLACES) if p}

    def centres(self) -> FloatArray:
        """(M, 3) each item's grip centre in the world."""
        return _points(_frames(self.position, self.orientation), self._centres)

    def grip_point(self, i: int) -> FloatArray:
        """(3,) where the tool's frame closes on item ``i``: over its top by
        :data:`TOOL_CLEARANCE`."""
        kind = ITEM_KINDS[self.kinds[i]]
        lift = kind.top - kind.centre_height + TOOL_CLEARANCE
        out: FloatArray = self.centres()[i] + np.array([0.0, 0.0, lift])
        return out

    def grip_points(self) -> FloatArray:
        """(M, 3) every item's grip point (see :meth:`grip_point`)."""
        lift = np.array(
            [ITEM_KINDS[k].top - ITEM_KINDS[k].centre_height + TOOL_CLEARANCE for k in self.kinds]
        )
        out: FloatArray = self.centres()
        out[:, 2] += lift
        return out

    def nearest_free(self, point: FloatArray, skip: int = -1) -> int:
        """The item free on the table (but ``skip``) whose grip point lies nearest
        ``point`` (3,), -1 if none is."""
        free = np.flatnonzero((self.place == TABLE) & (np.arange(len(self.place)) != skip))
        if not len(free):
            return -1
        grips = self.grip_points()[free]
        return int(free[int(np.argmin(np.linalg.norm(grips - point, axis=1)))])

    def held_by(self, arm: int) -> int:
        """The item arm ``arm`` holds, -1 if none."""
        held = np.flatnonzero(self.holder == arm)
        return int(held[0]) if len(held) else -1

    # -- putting items in play ---------------------------------------------------------------

    def free_items(self, kind: str) -> IntArray:
        """Pool items of ``kind``, in order."""
        out: IntArray = np.flatnonzero((self.place == POOL) & (self.kind == KIND_NAMES.index(kind)))
        return out

    def tip(
        self,
        rng: np.random.Generator,
        kinds: Sequence[str],
        centre: npt.ArrayLike,
        spread: float,
        dropped: bool = True,
        drop: tuple[float, float] = (0.05, 0.15),
        partial: bool = False,
        arms: FloatArray | None = None,
    ) -> list[int]:
        """Puts pool items of ``kinds`` onto the table in a pile about ``centre`` (x, y)
        of radius ``spread`` (m): ``dropped`` (the physics mode: a batch an operator
        tips), from ``drop`` metres over the table at random orientations, falling during
        the next periods; else laid at rest, no two touching (always in the kinematic
        mode: a heap that was dropped before the shift began is at rest, and lays out
        the same in both modes). Returns the items' indices; ValueError if the pool lacks
        enough of a kind or the pile does not fit on the table (``partial``: the items that
        find no room stay in the pool). ``arms``: (2, 6) the arms' joint angles now (the
        kinematic mode lays no item into an arm)."""
        chosen: list[int] = []
        for name in sorted(set(kinds)):
            need = sum(1 for k in kinds if k == name)
            free = self.free_items(name)
            if len(free) < need:
                raise ValueError(
                    f"the heap's pool has {len(free)} {name}s left, {need} asked for: raise "
                    "the shift's item capacity"
                )
            chosen += [int(i) for i in free[:need]]
        order = [chosen[j] for j in rng.permutation(len(chosen))]
        falls = dropped and self.dynamics == "physics"
        spot = np.asarray(centre, dtype=np.float64)
        placed = self._layout(rng, order, spot, spread, falls, partial, arms)
        order = [i for i, xy in zip(order, placed, strict=True) if xy is not None]
        for i, xy in zip(order, [xy for xy in placed if xy is not None], strict=True):
            kind = ITEM_KINDS[self.kinds[i]]
            yaw = float(rng.uniform(-math.pi, math.pi))
            orn = lying_orientation(kind, yaw)
            lift = float(rng.uniform(*drop)) if falls else 0.0
            centre_world = np.array([xy[0], xy[1], TABLE_TOP + kind.centre_height + lift])
            pos = centre_world - _rotate(orn, np.asarray(kind.centre))
            if falls:
                tilt = rng.uniform(-0.4, 0.4, 2)
                orn = multiply_quaternions(_tilt(float(tilt[0]), float(tilt[1])), orn)
            self.items.place(i, pos, orn)
            self.position[i], self.orientation[i] = pos, orn
            self.place[i] = TABLE
        if self.dynamics == "physics":
            for i in order:
                self.items.activate(i)
        return order

    def _layout(
        self,
        rng: np.random.Generator,
        order: Sequence[int],
        centre: FloatArray,
        spread: float,
        falls: bool,
        partial: bool,
        arms: FloatArray | None = None,
    ) -> list[FloatArray | None]:
        """Where each of ``order``'s items lands (x, y): uniform in the pile's disc, within
        :data:`REACH` of both arms, and (laid at rest, not ``falls``) clear of the other
        items on the table by :data:`SPACING` beyond their reaches, and of the table's
        edge; None for an item that finds no room (``partial``), else ValueError."""
        reach = {k: ITEM_KINDS[k].reach for k in KIND_NAMES}
        bases = np.array([self.cell.robots[a].base_position[:2] for a in AGENTS])
        taken = [
            (self.centres()[j][:2], reach[self.kinds[j]])
            for j in np.flatnonzero(self.place == TABLE)
        ]
        out: list[FloatArray | None] = []
        limit = np.array(TABLE_HALF) - 0.05
        for i in order:
            r = reach[self.kinds[i]]
            for attempt in range(400):
                # A pile that will not take another item widens.
                radius = spread * (1.0 + attempt / 100.0)
                a, d = rng.uniform(0, 2 * math.pi), radius * math.sqrt(rng.uniform())
                xy = centre + d * np.array([math.cos(a), math.sin(a)])
                if (np.abs(xy) > limit).any():
                    continue
                if (np.linalg.norm(bases - xy, axis=1) > REACH - r).any():
                    continue
                if arms is not None and self.field is not None:
                    at = np.array([[xy[0], xy[1], TABLE_TOP + 0.02]])
                    if self.field.distances(arms, at)[0, : len(AGENTS)].min() < r + SPACING:
                        continue
                if falls or all(np.linalg.norm(xy - p) >= r + q + SPACING for p, q in taken):
                    break
            else:
                if not partial:
                    raise ValueError(
                        f"a pile of {len(order)} items about {tuple(centre)} does not fit on "
                        "the table within both arms' reach"
                    )
                out.append(None)
                continue
            taken.append((xy, r))
            out.append(xy)
        return out

    def settle(self, steps: int) -> None:
        """Lets the physics run ``steps`` steps with the arms still (the physics mode: the
        items dropped by :meth:`tip` come to rest), then reads where they lie."""
        if self.dynamics != "physics":
            return
        for _ in range(steps):
            self.sim.step()
        self._read()
        self._classify()

    # -- the gripper -------------------------------------------------------------------------

    def try_grasp(
        self, arm: int, item: int, tool: FloatArray, speed: float, rng: np.random.Generator
    ) -> str | None:
        """Closes arm ``arm``'s gripper on ``item`` if it can, its tool's frame at ``tool``
        (4, 4) moving at ``speed`` (m/s): ``"grasped"``, ``"missed"`` (a failed closing:
        the item stays) or None (not there yet: too far or too fast, or the item is not
        free on the table, or the arm holds one already)."""
        if self.held_by(arm) >= 0 or self.place[item] != TABLE:
            return None
        if np.linalg.norm(tool[:3, 3] - self.grip_point(item)) > self.gripper.tolerance:
            return None
        if speed > self.gripper.speed:
            return None
        if rng.uniform() < self.gripper.failure:
            return "missed"
        self.place[item] = HELD
        self.holder[item] = self.last_arm[item] = arm
        robot = self.cell.robots[AGENTS[arm]]
        if self.dynamics == "physics":
            self.items.attach(item, robot.body, self._tool_links[arm])
        else:
            self._grip[arm] = np.linalg.inv(tool) @ self._pose(item)
        return "grasped"

    def try_release(self, arm: int, speed: float) -> int:
        """Opens arm ``arm``'s gripper if its item is over a box's opening, wholly inside
        it, and the tool is slow enough; the box (index into AGENTS) it falls into, -1 if
        the gripper stays closed."""
        item = self.held_by(arm)
        if item < 0 or speed > self.gripper.release_speed:
            return -1
        box = self._box_under(item)
        if box < 0:
            return -1
        self._let_go(arm)
        return box

    def _box_under(self, item: int) -> int:
        """The box whose opening ``item`` hangs over, wholly inside it and above its rim,
        -1 if none."""
        centre = self.centres()[item]
        reach = ITEM_KINDS[self.kinds[item]].reach
        if centre[2] - reach < BOX_HEIGHT + 0.005:
            return -1
        for b, agent in enumerate(AGENTS):
            offset = np.abs(centre[:2] - np.array(self.cell.box_xy(agent)))
            if (offset + reach <= np.array(BOX_INNER_HALF)).all():
                return b
        return -1

    def _let_go(self, arm: int) -> None:
        """Opens arm ``arm``'s gripper wherever it is (a release, or a reset): the item
        falls (physics) or drops straight down (kinematic)."""
        item = self.held_by(arm)
        if item < 0:
            return
        self.holder[item] = -1
        if self.dynamics == "physics":
            self.items.detach(item, self.cell.robots[AGENTS[arm]].body)
            self.place[item] = FALLING
        else:
            self._grip.pop(arm, None)
            self._fall(item)

    # -- after a period ----------------------------------------------------------------------

    def after_period(
        self, q_before: FloatArray, q_after: FloatArray, tools: FloatArray
    ) -> IntArray:
        """The items after a control period in which the arms went from joint angles
        ``q_before`` to ``q_after`` ((2, 6) each), their tools' frames now ``tools`` (2, 4,
        4): the physics mode reads them from PyBullet; the kinematic mode moves the held
        ones with their tools and finds and pushes the free ones the arms swept into.
        Returns (2,) item contacts per arm made in the kinematic mode this period (the
        physics mode counts its own)."""
        contacts = np.zeros(len(AGENTS), dtype=np.int64)
        if self.dynamics == "physics":
            self._read()
            self._classify()
            return contacts
        for arm, rel in self._grip.items():
            item = self.held_by(arm)
            pose = tools[arm] @ rel
            self.position[item] = pose[:3, 3]
            self.orientation[item] = geometry.matrix_to_pose(pose)[1]
        free = np.flatnonzero(self.place == TABLE)
        if len(free):
            contacts += self._sweep(free, q_before, q_after)
        self.sim.mark_stale(self._show)
        return contacts

    def _sweep(self, free: IntArray, q_before: FloatArray, q_after: FloatArray) -> IntArray:
        """Finds the free items the arms' solids reach along their joint-space paths,
        pushes each out of the deepest arm, and returns (2,) the contacts per arm."""
        assert self.field is not None
        s = np.linspace(0.0, 1.0, SWEEP_SAMPLES)[1:]
        qs = q_before[None] + s[:, None, None] * (q_after - q_before)[None]
        frames = _frames(self.position[free], self.orientation[free])
        spheres = [
            self._spheres[i][:, :3] @ f[:3, :3].T + f[:3, 3]
            for i, f in zip(free, frames, strict=True)
        ]
        radii = np.concatenate([self._spheres[i][:, 3] for i in free])
        owner = np.repeat(np.arange(len(free)), [len(p) for p in spheres])
        points = np.concatenate(spheres)
        d = self.field.distances(qs, np.broadcast_to(points, (len(s), *points.shape)).copy())
        gap = d[..., : len(AGENTS)] - radii[None, :, None]  # (S, N, 2)
        contacts = np.zeros(len(AGENTS), dtype=np.int64)
        for k, item in enumerate(free):
            g = gap[:, owner == k]  # (S, n_k, 2)
            if g.min() >= 0.0:
                continue
            first = int(np.argmax((g < 0.0).any(axis=(1, 2))))
            arm = int(np.unravel_index(int(np.argmin(g[first])), g[first].shape)[1])
            contacts[arm] += 1
            self.last_arm[item] = arm
            # Pushed along with the arm from where it met the item to where it stopped.
            for q in qs[first:]:
                # A tool pressing down squeezes the item out sideways in small steps.
                for _ in range(PUSHES):
                    if self.place[item] != TABLE or not self._push(int(item), q):
                        break
        return contacts

    def _push(self, item: int, q: FloatArray) -> bool:
        """Moves ``item`` out of the arms at joint angles ``q`` (2, 6), if they reach into
        it (whether they did): along the horizontal gradient of their distance at its
        deepest sphere, by the depth and a margin; off the table's edge, it falls."""
        assert self.field is not None
        frame = _frames(self.position[item], self.orientation[item])[0]
        spheres = self._spheres[item]
        points = spheres[:, :3] @ frame[:3, :3].T + frame[:3, 3]
        gaps = self.field.distances(q, points)[:, : len(AGENTS)].min(axis=1) - spheres[:, 3]
        deepest = int(np.argmin(gaps))
        if gaps[deepest] >= 0.0:
            return False
        h = 1e-3
        probe = points[deepest] + np.array([[h, 0, 0], [-h, 0, 0], [0, h, 0], [0, -h, 0]])
        d = self.field.distances(q, probe)[:, : len(AGENTS)].min(axis=1)
        grad = np.array([d[0] - d[1], d[2] - d[3], 0.0])
        norm = float(np.linalg.norm(grad))
        direction = grad / norm if norm > 1e-9 else np.array([1.0, 0.0, 0.0])
        self.position[item] += direction * (-float(gaps[deepest]) + PUSH_MARGIN)
        centre = self.centres()[item]
        if (np.abs(centre[:2]) > np.array(TABLE_HALF)).any():
            self._fall(item)
        return True

    def _fall(self, item: int) -> None:
        """The kinematic mode drops ``item`` straight down from where it is: into the box
        it is over, onto the table, or to the floor."""
        kind = ITEM_KINDS[self.kinds[item]]
        centre = self.centres()[item]
        box = self._box_under(item)
        on_table = (np.abs(centre[:2]) <= np.array(TABLE_HALF)).all() and centre[2] > TABLE_TOP
        surface = 0.01 if box >= 0 else (TABLE_TOP if on_table else 0.0)
        yaw = _yaw(self.orientation[item])
        orn = lying_orientation(kind, yaw)
        rest_centre = np.array([centre[0], centre[1], surface + kind.centre_height])
        self.position[item] = rest_centre - _rotate(orn, np.asarray(kind.centre))
        self.orientation[item] = orn
        self._put(item, BOX if box >= 0 else (TABLE if on_table else DROPPED), box)

    # -- reading and showing -----------------------------------------------------------------

    def _read(self) -> None:
        """The items' poses as PyBullet has them (the physics mode)."""
        if self.dynamics == "physics":
            self.position, self.orientation = self.items.poses()

    def _classify(self) -> None:
        free = np.flatnonzero((self.place != POOL) & (self.place != HELD))
        speeds = self.items.speeds()
        for i in free:
            self._classify_one(int(i), float(speeds[i]))

    def _classify_one(self, item: int, speed: float = 0.0) -> None:
        """Where a free item lies now, from its centre, moving at ``speed`` (m/s; the
        physics mode): off the table and still moving, it is falling."""
        centre = self.centres()[item]
        if not np.isfinite(centre).all() or np.abs(centre[:2]).max() > 20 or centre[2] < -0.5:
            self._put(item, LOST)
            return
        for b, agent in enumerate(AGENTS):
            offset = np.abs(centre[:2] - np.array(self.cell.box_xy(agent)))
            if (offset <= np.array(BOX_INNER_HALF)).all() and centre[2] < BOX_HEIGHT:
                self._put(item, BOX if speed < RESTING else FALLING, b)
                return
        on_table = (np.abs(centre[:2]) <= np.array(TABLE_HALF)).all() and centre[2] > TABLE_TOP
        if on_table:
            self._put(item, TABLE)
        else:
            self._put(item, DROPPED if speed < RESTING else FALLING)

    def _put(self, item: int, place: int, box: int = -1) -> None:
        """Records ``item``'s new place (``box``: which, for a box), noting its first
        landing in a box."""
        if place == BOX and not self._landed[item]:
            self.landed.append(item)
            self._landed[item] = True
        self.place[item], self.box[item] = place, (box if place == BOX else -1)

    def _show(self) -> None:
        """Puts the item bodies where the kinematic heap has them (when PyBullet is read)."""
        for i in np.flatnonzero(self.place != POOL):
            self.items.place(int(i), self.position[i], self.orientation[i])

    def _pose(self, item: int) -> FloatArray:
        return geometry.pose_to_matrix(self.position[item], self.orientation[item])


def _frames(position: FloatArray, orientation: FloatArray) -> FloatArray:
    """(M, 4, 4) the frames of M PyBullet poses."""
    out: FloatArray = geometry.poses_to_matrices(
        position.reshape(-1, 3), orientation.reshape(-1, 4)
    )
    return out


def _points(frames: FloatArray, local: FloatArray) -> FloatArray:
    """(M, 3) point ``local[m]`` (M, 3) of frame ``m`` in the world."""
    out: FloatArray = np.einsum("mij,mj->mi", frames[:, :3, :3], local) + frames[:, :3, 3]
    return out


def _rotate(quaternion: FloatArray, v: FloatArray) -> FloatArray:
    out: FloatArray = geometry.pose_to_matrix(np.zeros(3), quaternion)[:3, :3] @ v
    return out


def _yaw(quaternion: FloatArray) -> float:
    """The heading of an item's long axis (a lying bolt's) or of its x axis (a nut's)."""
    m = geometry.pose_to_matrix(np.zeros(3), quaternion)
    axis = m[:3, 2] if abs(m[2, 2]) < 0.7 else m[:3, 0]
    return math.atan2(axis[1], axis[0])


def _tilt(rx: float, ry: float) -> FloatArray:
    """(4,) the quaternion of a turn about x, then about y (fixed axes)."""
    qx = np.array([math.sin(rx / 2), 0.0, 0.0, math.cos(rx / 2)])
    qy = np.array([0.0, math.sin(ry / 2), 0.0, math.cos(ry / 2)])
    return multiply_quaternions(qy, qx)
