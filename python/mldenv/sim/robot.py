"""The UR10 arm: its joints, how it is commanded, and the frames the obstacle state reads.

The paper measures obstacle distances from 4 of the arm's frames (upper arm, forearm,
wrist 1, tool) and rebuilds the other arm's two long links (upper arm, forearm) as sampled
centre lines; :class:`UR10` gives both from one call to PyBullet.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from mldenv import geometry
from mldenv.sim.simulation import ASSETS, Simulation

__all__ = ["DISTANCE_FRAMES", "JOINT_NAMES", "UR10", "long_links"]

#: The 6 actuated joints, base to tool.
JOINT_NAMES = (
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
)
#: Frames whose distances to obstacles enter the state and the reward (the original's).
DISTANCE_FRAMES = ("upper_arm_link", "forearm_link", "wrist_1_link", "tool0")

FloatArray = npt.NDArray[np.float64]


def _urdf_holding(item: str | None) -> str:
    """The UR10's URDF text, with ``item``'s base link fixed to ``tool0`` when given."""
    arm = ET.parse(ASSETS / "ur10" / "ur10.urdf").getroot()
    if item is not None:
        link = ET.parse(ASSETS / item).getroot().find("link")
        if link is None:
            raise ValueError(f"{item} has no link to hold")
        link.set("name", "item")
        for material in ET.parse(ASSETS / item).getroot().findall("material"):
            material.set("name", f"item_{material.get('name')}")
            arm.append(material)
        for ref in link.iter("material"):
            if ref.get("name") is not None and ref.find("color") is None:
                ref.set("name", f"item_{ref.get('name')}")
        joint = ET.fromstring(
            '<joint name="item_fixed_joint" type="fixed"><parent link="tool0"/>'
            '<child link="item"/><origin xyz="0 0 0" rpy="0 0 0"/></joint>'
        )
        arm.extend([link, joint])
    return ET.tostring(arm, encoding="unicode")


class UR10:
    """One velocity-controlled UR10 in a :class:`Simulation`.

    Args:
        sim: the simulation to load into.
        base_position: (3,) world position of the base, metres.
        base_orientation: (4,) PyBullet ``[x, y, z, w]`` quaternion of the base.
        held_item: an asset (e.g. ``"cell/bolt.urdf"``) fixed to the tool as a link
            ``item`` of the arm itself: an item held by a constraint between two bodies
            cost the physics about a third more per step.
    """

    def __init__(
        self,
        sim: Simulation,
        base_position: Sequence[float] = (0.0, 0.0, 0.0),
        base_orientation: Sequence[float] = (0.0, 0.0, 0.0, 1.0),
        held_item: str | None = None,
    ) -> None:
        self.sim = sim
        #: The URDF the arm was loaded from (with its held item), for models built from it.
        self.urdf = _urdf_holding(held_item)
        self.body = sim.load_urdf_text(
            self.urdf,
            basePosition=list(base_position),
            baseOrientation=list(base_orientation),
            useFixedBase=True,
            flags=sim.client.URDF_USE_INERTIA_FROM_FILE,
        )
        c = sim.client
        by_name: dict[str, int] = {}
        links: dict[str, int] = {}
        for j in range(c.getNumJoints(self.body)):
            info = c.getJointInfo(self.body, j)
            by_name[info[1].decode()] = j
            links[info[12].decode()] = j
        self.joints = [by_name[n] for n in JOINT_NAMES]
        self.item_link = links.get("item")
        self.distance_links = [links[n] for n in DISTANCE_FRAMES]
        infos = [c.getJointInfo(self.body, j) for j in self.joints]
        self.lower = np.array([i[8] for i in infos])
        self.upper = np.array([i[9] for i in infos])
        self.max_effort = np.array([i[10] for i in infos])
        self.max_velocity = np.array([i[11] for i in infos])
        self.base_position = np.asarray(base_position, dtype=np.float64)
        self.base_orientation = np.asarray(base_orientation, dtype=np.float64)

    def restrict_limits(self, lower: npt.ArrayLike, upper: npt.ArrayLike) -> None:
        """Narrows the joint position limits (6,) each, within the URDF's: the physics
        enforces them from now on, as a cell's configured safety limits would."""
        lo, hi = np.asarray(lower, dtype=np.float64), np.asarray(upper, dtype=np.float64)
        if (
            lo.shape != (6,)
            or hi.shape != (6,)
            or not (np.isfinite(lo).all() and np.isfinite(hi).all())
        ):
            raise ValueError(f"joint limits must be 6 finite (lower, upper) pairs, got {lo}, {hi}")
        if (lo >= hi).any() or (lo < self.lower - 1e-9).any() or (hi > self.upper + 1e-9).any():
            raise ValueError(
                f"joint limits must satisfy lower < upper within the URDF's {self.lower} .. "
                f"{self.upper}, got {lo} .. {hi}"
            )
        for j, a, b in zip(self.joints, lo, hi, strict=True):
            self.sim.client.changeDynamics(
                self.body, j, jointLowerLimit=float(a), jointUpperLimit=float(b)
            )
        self.lower, self.upper = lo, hi

    def reset(self, q: npt.ArrayLike, qdot: npt.ArrayLike | None = None) -> None:
        """Puts the arm at joint angles ``q`` (6,), at rest (or moving at joint velocities
        ``qdot`` (6,)); raises outside the limits."""
        angles = np.asarray(q, dtype=np.float64)
        if angles.shape != (6,) or not np.isfinite(angles).all():
            raise ValueError(f"q must be 6 finite joint angles, got {angles!r}")
        if (angles < self.lower).any() or (angles > self.upper).any():
            raise ValueError(f"q {angles} lies outside the joint limits")
        speeds = np.zeros(6) if qdot is None else np.asarray(qdot, dtype=np.float64)
        if speeds.shape != (6,) or not np.isfinite(speeds).all():
            raise ValueError(f"qdot must be 6 finite joint velocities, got {speeds!r}")
        for j, v, w in zip(self.joints, angles, speeds, strict=True):
            self.sim.client.resetJointState(self.body, j, float(v), float(w))

    def joint_positions(self) -> FloatArray:
        """(6,) joint angles, rad."""
        states = self.sim.client.getJointStates(self.body, self.joints)
        return np.array([s[0] for s in states])

    def joint_velocities(self) -> FloatArray:
        """(6,) joint velocities, rad/s."""
        states = self.sim.client.getJointStates(self.body, self.joints)
        return np.array([s[1] for s in states])

    def command_velocities(self, qdot: npt.ArrayLike) -> None:
        """Drives the joints towards velocities ``qdot`` (6,) with the URDF's effort limits;
        speeds beyond the URDF's velocity limits are clipped to them."""
        wanted = np.asarray(qdot, dtype=np.float64)
        if wanted.shape != (6,) or not np.isfinite(wanted).all():
            raise ValueError(f"qdot must be 6 finite joint velocities, got {wanted!r}")
        clipped = np.clip(wanted, -self.max_velocity, self.max_velocity)
        self.sim.client.setJointMotorControlArray(
            self.body,
            self.joints,
            controlMode=self.sim.client.VELOCITY_CONTROL,
            targetVelocities=clipped.tolist(),
            forces=self.max_effort.tolist(),
        )

    def distance_frame_positions(self) -> FloatArray:
        """(4, 3) world positions of :data:`DISTANCE_FRAMES`."""
        states = self.sim.client.getLinkStates(
            self.body, self.distance_links, computeForwardKinematics=True
        )
        return np.array([s[4] for s in states])

    def link_poses(self) -> FloatArray:
        """(J, 4, 4) world frames of every link (URDF frames, PyBullet's link order)."""
        c = self.sim.client
        states = c.getLinkStates(
            self.body, list(range(c.getNumJoints(self.body))), computeForwardKinematics=True
        )
        return geometry.poses_to_matrices([s[4] for s in states], [s[5] for s in states])

    def long_links(self) -> FloatArray:
        """(2, 2, 3) start and end of the upper arm and the forearm, world frame: the two
        links the paper rebuilds as 100-point samples when this arm is the mate."""
        return long_links(self.distance_frame_positions())


def long_links(frames: npt.ArrayLike) -> FloatArray:
    """(2, 2, 3) the upper arm and the forearm as (start, end) pairs, from the (4, 3) world
    positions of :data:`DISTANCE_FRAMES`."""
    shoulder, elbow, wrist = np.asarray(frames, dtype=np.float64)[:3]
    return np.array([[shoulder, elbow], [elbow, wrist]])
