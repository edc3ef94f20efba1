"""The kinematic mode's dynamics: the cell stepped in Rust, without the physics engine.

The model is read once from what PyBullet loaded: each arm's chain from the URDF it was
loaded from (joint origins and axes, mapped onto PyBullet's link order by name), every
body's collision shapes as PyBullet built them (:mod:`mldenv.sim.shapes`: capsules,
boxes, spheres and the convex prisms of URDF cylinders), the fixtures where they stand,
and a person's capsules. Then :class:`mldenv.geometry.KinematicCells` steps whole control
periods in one call: the commanded velocities integrated exactly (held at the limits),
the people on their walks, conservative advancement so that no contact is skipped
however fast anything moves, and a protective stop 1 mm before whatever an arm's own
motion would touch (:mod:`mldenv.geometry` documents the kernel).

PyBullet's bodies are not moved while the cell steps: the simulation is marked stale
(:meth:`mldenv.sim.simulation.Simulation.mark_stale`), and whatever reads PyBullet next
through it (a camera, a render, the inverse kinematics of a scripted target, a user's own
query) first puts the bodies where the kinematic state has them.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from mldenv import geometry
from mldenv.sim.cell import AGENTS, Cell
from mldenv.sim.people import Person, Walk
from mldenv.sim.robot import UR10
from mldenv.sim.shapes import (
    BOX,
    CAPSULE,
    MESH,
    SPHERE,
    TYPE_NAMES,
    CollisionShape,
    collision_shapes,
    inertial_frame,
    urdf_base_frame,
)
from mldenv.sim.simulation import Simulation
from mldenv.world.physics import NO_CONTACTS

__all__ = ["KinematicDynamics", "arm_model", "body_solids", "cell_fixtures", "solid"]

FloatArray = npt.NDArray[np.float64]
_KINDS = geometry.CONTACT_KINDS
#: The collision margin PyBullet's shapes here carry, metres (measured: a ball's distance
#: to a box's face is exact and to its corner 1 mm x (sqrt 3 - 1) longer; to a URDF
#: cylinder's hull 1 mm shorter all round). Boxes keep it inside their extents, hulls grow
#: by it; capsules and spheres are exact.
PYBULLET_MARGIN = 1e-3


def solid(shape: CollisionShape) -> geometry.Solid:
    """The kernel's solid of a PyBullet collision shape; ValueError, naming the shape, for
    one the kinematic mode cannot collide (a plane, a native cylinder)."""
    d = shape.dimensions
    if shape.geometry == BOX:
        return geometry.Solid("box", (d[0] / 2, d[1] / 2, d[2] / 2), margin=PYBULLET_MARGIN)
    if shape.geometry == SPHERE:
        return geometry.Solid("ball", (d[0], 0.0, 0.0))
    if shape.geometry == CAPSULE:
        return geometry.Solid("capsule", (d[1], d[0] / 2, 0.0))
    if shape.geometry == MESH and shape.vertices is not None and len(shape.vertices) >= 4:
        return geometry.Solid("convex", vertices=shape.vertices, margin=PYBULLET_MARGIN)
    kind = TYPE_NAMES.get(shape.geometry, f"type {shape.geometry}")
    raise ValueError(
        f"the kinematic mode collides boxes, spheres, capsules and convex meshes; "
        f"{shape.where()} has a {kind}: use dynamics='physics'"
    )


def _origin(element: ET.Element | None) -> FloatArray:
    """(4, 4) a URDF ``<origin xyz rpy>``: roll about x, pitch about y, yaw about z, in
    fixed axes."""
    xyz = [0.0, 0.0, 0.0]
    rpy = [0.0, 0.0, 0.0]
    if element is not None:
        xyz = [float(v) for v in element.get("xyz", "0 0 0").split()]
        rpy = [float(v) for v in element.get("rpy", "0 0 0").split()]
    (cr, sr), (cp, sp), (cy, sy) = ((math.cos(a), math.sin(a)) for a in rpy)
    m = np.eye(4)
    m[:3, :3] = [
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ]
    m[:3, 3] = xyz
    return m


def arm_model(sim: Simulation, arm: UR10) -> geometry.ArmModel:
    """The kernel's model of ``arm`` as loaded: its chain from the URDF it was loaded from,
    in PyBullet's link order, its limits as the simulation enforces them, its collision
    shapes."""
    c = sim.client
    body = arm.body
    names = [c.getJointInfo(body, j)[12].decode() for j in range(c.getNumJoints(body))]
    index = {name: j for j, name in enumerate(names)}
    joints = {}
    for joint in ET.fromstring(arm.urdf).iter("joint"):
        child = joint.find("child")
        if child is not None:
            joints[child.get("link", "")] = joint
    parents, origins, axes = [], [], []
    for name in names:
        joint = joints[name]
        parent = joint.find("parent")
        parents.append(index.get(parent.get("link", "") if parent is not None else "", -1))
        origins.append(_origin(joint.find("origin")))
        axis = joint.find("axis")
        revolute = joint.get("type") in ("revolute", "continuous")
        xyz = axis.get("xyz", "1 0 0") if axis is not None else "1 0 0"
        axes.append([float(v) for v in xyz.split()] if revolute else [0.0, 0.0, 0.0])
    parts = [
        (s.link, inertial_frame(sim, body, s.link) @ s.local, solid(s))
        for s in collision_shapes(sim, body)
    ]
    return geometry.ArmModel(
        base=urdf_base_frame(sim, body),
        parents=np.array(parents, dtype=np.int64),
        origins=np.array(origins),
        axes=np.array(axes, dtype=np.float64),
        actuated=np.array(arm.joints, dtype=np.int64),
        lower=arm.lower.copy(),
        upper=arm.upper.copy(),
        parts=parts,
    )


def body_solids(sim: Simulation, body: int) -> list[tuple[FloatArray, geometry.Solid]]:
    """A fixed body's solids where they stand: (pose (4, 4) in the world, solid) each."""
    pos, orn = sim.client.getBasePositionAndOrientation(body)
    com = geometry.pose_to_matrix(pos, orn)
    return [(com @ s.local, solid(s)) for s in collision_shapes(sim, body)]


def cell_fixtures(sim: Simulation, cell: Cell) -> list[tuple[bool, FloatArray, geometry.Solid]]:
    """The cell's fixed solids where they stand: the table's, and the floor's, the
    stands' and the boxes'."""
    return [
        (body == cell.table, pose, s)
        for body in [cell.table, cell.floor, *cell.stands, *cell.boxes.values()]
        for pose, s in body_solids(sim, body)
    ]


def _body(sim: Simulation, person: Person) -> list[tuple[FloatArray, geometry.Solid]]:
    """A person's solids in the body's frame (its base, which has no inertial offset)."""
    return [(s.local, solid(s)) for s in collision_shapes(sim, person.body)]


def walk_tuple(
    walk: Walk, begins: float
) -> tuple[tuple[float, float], tuple[float, float], float, float, float, float]:
    """A walk as the kernel takes it."""
    return walk.lane.start, walk.lane.end, walk.speed, walk.pause, walk.delay, begins


class KinematicDynamics:
    """Steps ``cell`` and ``people`` in Rust (see the module docstring), in ``cells``
    independent copies; the one-cell methods read and write cell ``0`` unless told.

    Args:
        sim: the simulation whose bodies the model is read from (now, once).
        cell, people: the cell and its people in ``sim``.
        control_period: seconds a command is held.
        substeps: the physics mode's steps per period: the grid contacts are counted on.
        cells: independent copies of the cell.
    """

    name = "kinematic"

    def __init__(
        self,
        sim: Simulation,
        cell: Cell,
        people: Sequence[Person],
        control_period: float,
        substeps: int,
        cells: int = 1,
    ) -> None:
        self.sim, self.cell, self.people = sim, cell, list(people)
        self.period, self.substeps = control_period, substeps
        self.kernel = geometry.KinematicCells(
            [arm_model(sim, cell.robots[a]) for a in AGENTS],
            cell_fixtures(sim, cell),
            _body(sim, self.people[0]) if self.people else [],
            cells=cells,
            people=len(self.people),
        )
        self._links = np.array(cell.robots["robot_1"].distance_links, dtype=np.int64)
        self._angles = self.kernel.angles()
        self._frames: list[FloatArray] | None = None

    # -- the one-cell face the workspace uses -----------------------------------------------

    def arms_reset(self, cell: int = 0, agents: Sequence[str] = AGENTS) -> None:
        """``agents`` were put at new poses in PyBullet (a reset of ``cell``): the kernel
        takes them, and PyBullet shows cell 0 again when it is next read."""
        for agent in agents:
            q = self.cell.robots[agent].joint_positions()
            self.kernel.set_angles(cell, AGENTS.index(agent), q)
        self._changed()
        self.sim.mark_stale(self._update_bodies)

    def walks_changed(self, walks: Sequence[Walk], starts: Sequence[float], cell: int = 0) -> None:
        """The people's walks (begun at world times ``starts``); slots without a walk hold
        no one."""
        for slot in range(len(self.people)):
            w = walk_tuple(walks[slot], starts[slot]) if slot < len(walks) else None
            self.kernel.set_walk(cell, slot, w)
        self.sim.mark_stale(self._update_bodies)

    def set_time(self, t: float, cell: int = 0) -> None:
        self.kernel.set_time(cell, t)
        self.sim.mark_stale(self._update_bodies)

    def sync(self) -> None:
        """Puts PyBullet's arms and people where cell 0 has them, if they are not."""
        self.sim.refresh()

    def _update_bodies(self) -> None:
        for a, agent in enumerate(AGENTS):
            self.cell.robots[agent].reset(self._angles[0, a])
        poses, present = self.kernel.people_poses()
        for person, pose, here in zip(self.people, poses[0], present[0], strict=True):
            heading = math.atan2(pose[1, 0], pose[0, 0])
            person.place((pose[0, 3], pose[1, 3]), heading, bool(here))

    def advance(
        self,
        qdots: dict[str, FloatArray],
        walks: Sequence[Walk],
        starts: Sequence[float],
        t: float,
    ) -> tuple[dict[str, dict[str, int]], float]:
        """One control period of cell 0 (the other cells stand still); returns per arm the
        ticks in contact by kind, and the world time after the period."""
        qdot = np.zeros((len(self.kernel), 2, self.kernel.dof))
        for a, agent in enumerate(AGENTS):
            if agent in qdots:
                qdot[0, a] = qdots[agent]
        contacts, _, _ = self.advance_all(qdot)
        return contact_counts(contacts[0]), t + self.period

    def joint_positions(self, agent: str, cell: int = 0) -> FloatArray:
        out: FloatArray = self._angles[cell, AGENTS.index(agent)].copy()
        return out

    def distance_frames(self, agent: str, cell: int = 0) -> FloatArray:
        if self._frames is None:
            self._frames = [self.kernel.link_positions(a, self._links) for a in range(2)]
        out: FloatArray = self._frames[AGENTS.index(agent)][cell]
        return out

    def link_poses(self) -> FloatArray:
        """(N, 2, J, 4, 4) both arms' link frames in every cell."""
        return np.stack([self.kernel.link_poses(a) for a in range(len(AGENTS))], axis=1)

    def people_poses(self, cell: int = 0) -> list[FloatArray]:
        """(4, 4) body frames of the people present in ``cell``."""
        return list(self.people_frames(cell))

    def all_angles(self, cells: Sequence[int]) -> FloatArray:
        """(C, 2, 6) both arms' joint angles in ``cells``."""
        out: FloatArray = self._angles[list(cells)]
        return out

    def people_frames(self, cell: int = 0) -> FloatArray:
        """(P, 4, 4) the same as one array."""
        poses, present = self.kernel.people_poses()
        out: FloatArray = poses[cell][present[cell]]
        return out

    def person_gaps(self, agent: str, cell: int = 0) -> FloatArray:
        """(P,) the true gap from ``agent``'s solids to each person's body, metres (infinite
        for a person not in the scene): the kernel's exact distances."""
        out: FloatArray = self.kernel.person_gaps()[cell, AGENTS.index(agent)]
        return out

    # -- every cell at once ------------------------------------------------------------------

    def advance_all(
        self, qdot: FloatArray
    ) -> tuple[npt.NDArray[np.int64], FloatArray, npt.NDArray[np.int64]]:
        """One control period of every cell at joint velocities ``qdot`` (N, 2, 6); the
        kernel's contacts, stop times and stop kinds."""
        out = self.kernel.advance(qdot, self.period, self.substeps)
        self._changed()
        self.sim.mark_stale(self._update_bodies)
        return out

    def _changed(self) -> None:
        self._angles = self.kernel.angles()
        self._frames = None


def contact_counts(contacts: npt.ArrayLike) -> dict[str, dict[str, int]]:
    """The kernel's (2, 4) ticks in contact as ``info["collisions"]`` per arm."""
    c = np.asarray(contacts)
    out = {}
    for a, agent in enumerate(AGENTS):
        counts = dict(NO_CONTACTS)
        counts.update({k: int(v) for k, v in zip(_KINDS, c[a], strict=True)})
        out[agent] = counts
    return out
