"""The items a shift sorts: bolts and nuts as PyBullet bodies, and what each kind is made of.

Every item is its own rigid body (``assets/cell/bolt.urdf``, ``nut.urdf``): in the physics
mode PyBullet drops it, lets it rest and lets the arms push it; a gripped item hangs from
the tool by a fixed constraint. In the kinematic mode the world keeps the items' poses
itself (:mod:`mldenv.world.heap`) and only puts these bodies where it has them when
something reads PyBullet (a camera, a render). Items not in play wait parked far below
the floor, out of every sensor's and arm's reach.

An item's contact model is a few spheres in its own frame (:attr:`ItemKind.spheres`): what
the kinematic mode measures the arms against, within a millimetre or two of the URDF's
cylinders.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from mldenv import geometry
from mldenv.sim.shapes import inertial_frame
from mldenv.sim.simulation import Simulation

__all__ = [
    "ITEM_KINDS",
    "KIND_NAMES",
    "ItemBodies",
    "ItemKind",
    "lying_orientation",
    "multiply_quaternions",
]

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class ItemKind:
    """One kind of item: its body, how it rests and where the gripper takes it.

    Attributes:
        name: ``"bolt"`` or ``"nut"``.
        urdf: the asset, relative to the package's assets.
        spheres: (S, 4) the contact model, rows ``(x, y, z, radius)`` in the item's frame.
        centre: (3,) the point the gripper closes on, in the item's frame.
        rest_height: height of the item's frame above the surface it rests on, metres.
        lying: rests on its side (its z axis horizontal), as a bolt does; else upright.
        top: height of the item's highest point above the surface it rests on, metres.
    """

    name: str
    urdf: str
    spheres: tuple[tuple[float, float, float, float], ...]
    centre: tuple[float, float, float]
    rest_height: float
    lying: bool
    top: float

    @property
    def sphere_array(self) -> FloatArray:
        """(S, 4) :attr:`spheres` as an array."""
        return np.array(self.spheres, dtype=np.float64)

    @property
    def centre_height(self) -> float:
        """Height of :attr:`centre` above the surface the item rests on, metres."""
        return self.rest_height if self.lying else self.rest_height + self.centre[2]

    @property
    def reach(self) -> float:
        """How far any part of the item lies from :attr:`centre`, metres."""
        s = self.sphere_array
        return float(np.max(np.linalg.norm(s[:, :3] - self.centre, axis=1) + s[:, 3]))


#: The kinds, by name. A bolt (8 cm shaft of radius 1 cm under a 1.2 cm head of radius
#: 1.5 cm, its frame at the shaft's tip) lies on its side, resting on its head's rim; a nut
#: (a disc 1.6 cm high of radius 1.8 cm, its frame at its underside's centre) lies flat.
ITEM_KINDS: dict[str, ItemKind] = {
    "bolt": ItemKind(
        name="bolt",
        urdf="cell/bolt.urdf",
        spheres=(
            (0.0, 0.0, 0.01, 0.01),
            (0.0, 0.0, 0.03, 0.01),
            (0.0, 0.0, 0.05, 0.01),
            (0.0, 0.0, 0.07, 0.01),
            (0.0, 0.0, 0.086, 0.015),
        ),
        centre=(0.0, 0.0, 0.046),
        rest_height=0.015,
        lying=True,
        top=0.03,
    ),
    "nut": ItemKind(
        name="nut",
        urdf="cell/nut.urdf",
        spheres=(
            (0.0, 0.0, 0.008, 0.012),
            (0.009, 0.0, 0.008, 0.009),
            (-0.009, 0.0, 0.008, 0.009),
            (0.0, 0.009, 0.008, 0.009),
            (0.0, -0.009, 0.008, 0.009),
        ),
        centre=(0.0, 0.0, 0.008),
        rest_height=0.0,
        lying=False,
        top=0.016,
    ),
}
#: The kinds in the order :class:`ItemBodies` numbers them.
KIND_NAMES = tuple(ITEM_KINDS)
#: Where parked items wait: far below the floor, one metre apart.
PARK_DEPTH = -20.0


def lying_orientation(kind: ItemKind, yaw: float) -> FloatArray:
    """(4,) PyBullet ``[x, y, z, w]`` quaternion of an item of ``kind`` at rest, turned
    by ``yaw`` (rad) about the vertical: a bolt on its side (its axis along the yawed x
    axis), a nut flat."""
    if not kind.lying:
        return np.array([0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)])
    # Yaw about z after a quarter turn about y (the item's z axis onto x).
    half = math.pi / 4
    qy = np.array([0.0, math.sin(half), 0.0, math.cos(half)])
    qz = np.array([0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)])
    return multiply_quaternions(qz, qy)


def multiply_quaternions(a: npt.ArrayLike, b: npt.ArrayLike) -> FloatArray:
    """The quaternion product ``a * b`` (``b`` turned first), ``[x, y, z, w]`` order."""
    ax, ay, az, aw = np.asarray(a, dtype=np.float64)
    bx, by, bz, bw = np.asarray(b, dtype=np.float64)
    return np.array(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ]
    )


class ItemBodies:
    """A pool of item bodies in a :class:`Simulation`: ``count[k]`` of each kind, loaded
    once, parked until placed.

    Args:
        sim: the simulation to load into.
        kinds: the kind of each item, by name (M,).
    """

    def __init__(self, sim: Simulation, kinds: Sequence[str]) -> None:
        unknown = sorted(set(kinds) - set(ITEM_KINDS))
        if unknown:
            raise ValueError(f"item kinds must be among {KIND_NAMES}, got {unknown}")
        self.sim = sim
        self.kinds = [ITEM_KINDS[k] for k in kinds]
        self.kind_index = np.array([KIND_NAMES.index(k) for k in kinds], dtype=np.int64)
        self.bodies = [
            sim.load_urdf(kind.urdf, basePosition=self.park_position(i))
            for i, kind in enumerate(self.kinds)
        ]
        c = sim.client
        self._mass = [float(c.getDynamicsInfo(b, -1)[0]) for b in self.bodies]
        # PyBullet's base pose is the inertial frame's (the centre of mass): the items'
        # poses here are their URDF frames', converted in place() and poses().
        self._inertial = [inertial_frame(sim, b, -1) for b in self.bodies]
        self._frame = [geometry.invert_transform(m) for m in self._inertial]
        for b in self.bodies:
            # Steel on wood: a dropped bolt settles where it lands instead of rolling off.
            # Never asleep: a body's sleep is not part of PyBullet's saved state, so a heap
            # that slept in one shift would step differently from the next shift's start.
            c.changeDynamics(
                b,
                -1,
                lateralFriction=0.8,
                rollingFriction=0.002,
                spinningFriction=0.002,
                activationState=c.ACTIVATION_STATE_DISABLE_SLEEPING,
            )
        self._constraints: dict[int, int] = {}
        for i in range(len(self.bodies)):
            self.park(i)

    def __len__(self) -> int:
        return len(self.bodies)

    @staticmethod
    def park_position(i: int) -> list[float]:
        """Where item ``i`` waits out of play."""
        return [float(i), 0.0, PARK_DEPTH]

    def park(self, i: int) -> None:
        """Puts item ``i`` out of play, at rest and static (massless: the physics leaves it
        where it is, below the floor)."""
        self.sim.client.changeDynamics(self.bodies[i], -1, mass=0.0)
        self.place(i, self.park_position(i), (0.0, 0.0, 0.0, 1.0))

    def activate(self, i: int) -> None:
        """Gives item ``i`` its mass back: the physics moves it from now on."""
        self.sim.client.changeDynamics(self.bodies[i], -1, mass=self._mass[i])

    def place(self, i: int, position: npt.ArrayLike, orientation: npt.ArrayLike) -> None:
        """Puts item ``i``'s URDF frame at a pose ((3,) position, (4,) ``[x, y, z, w]``), at
        rest."""
        c = self.sim.client
        frame = geometry.pose_to_matrix(position, orientation)
        pos, orn = geometry.matrix_to_pose(frame @ self._inertial[i])
        c.resetBasePositionAndOrientation(self.bodies[i], pos.tolist(), orn.tolist())
        c.resetBaseVelocity(self.bodies[i], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0])

    def poses(self) -> tuple[FloatArray, FloatArray]:
        """(M, 3) positions and (M, 4) ``[x, y, z, w]`` orientations of the items' URDF
        frames, as PyBullet has the bodies."""
        c = self.sim.client
        states = [c.getBasePositionAndOrientation(b) for b in self.bodies]
        if not states:
            return np.zeros((0, 3)), np.zeros((0, 4))
        bases = geometry.poses_to_matrices([s[0] for s in states], [s[1] for s in states])
        frames = bases @ np.array(self._frame)
        out = [geometry.matrix_to_pose(f) for f in frames]
        return np.array([p for p, _ in out]), np.array([q for _, q in out])

    def speeds(self) -> FloatArray:
        """(M,) each item's speed, m/s (its centre of mass's)."""
        c = self.sim.client
        return np.array(
            [float(np.linalg.norm(c.getBaseVelocity(b)[0])) for b in self.bodies], dtype=np.float64
        )

    def attach(self, i: int, arm_body: int, link: int) -> None:
        """Holds item ``i`` where it is now relative to ``arm_body``'s ``link``, by a
        fixed constraint (the physics mode's grip); the arm's links stop colliding with
        it while it is held."""
        c = self.sim.client
        state = c.getLinkState(arm_body, link, computeForwardKinematics=True)
        link_pos, link_orn = state[4], state[5]
        pos, orn = c.getBasePositionAndOrientation(self.bodies[i])
        inv_pos, inv_orn = c.invertTransform(link_pos, link_orn)
        rel_pos, rel_orn = c.multiplyTransforms(inv_pos, inv_orn, pos, orn)
        self._constraints[i] = c.createConstraint(
            arm_body,
            link,
            self.bodies[i],
            -1,
            c.JOINT_FIXED,
            [0, 0, 0],
            rel_pos,
            [0, 0, 0],
            rel_orn,
            [0, 0, 0, 1],
        )
        c.changeConstraint(self._constraints[i], maxForce=500.0)
        for j in range(-1, c.getNumJoints(arm_body)):
            c.setCollisionFilterPair(arm_body, self.bodies[i], j, -1, 0)

    def detach(self, i: int, arm_body: int) -> None:
        """Lets go of item ``i`` (the physics mode): it falls from where it hangs."""
        c = self.sim.client
        constraint = self._constraints.pop(i, None)
        if constraint is not None:
            c.removeConstraint(constraint)
        for j in range(-1, c.getNumJoints(arm_body)):
            c.setCollisionFilterPair(arm_body, self.bodies[i], j, -1, 1)

    def holding(self, i: int) -> bool:
        """Whether item ``i`` hangs from an arm by a constraint."""
        return i in self._constraints
