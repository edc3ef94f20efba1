"""The collision shapes of a body as PyBullet loaded them, read once.

PyBullet reports each shape's pose in its link's *inertial* frame (the frame
``getLinkState`` and ``getBasePositionAndOrientation`` give first), a box's full
extents, a capsule's and a cylinder's (length of the cylindrical part, radius), a sphere's
radius and a plane's normal; a URDF cylinder is loaded as a convex hull (a prism of 32
rim vertices), reported as a mesh whose vertices :func:`collision_shapes` hands over in
the shape's own frame. Both the ray-cast camera and the kinematic world read bodies
through here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from mldenv import geometry
from mldenv.sim.simulation import Simulation

__all__ = [
    "BOX",
    "CAPSULE",
    "CYLINDER",
    "MESH",
    "PLANE",
    "SPHERE",
    "CollisionShape",
    "collision_shapes",
    "inertial_frame",
    "urdf_base_frame",
]

FloatArray = npt.NDArray[np.float64]

# PyBullet's shape types (pybullet.GEOM_*).
SPHERE, BOX, CYLINDER, MESH, PLANE, CAPSULE = 2, 3, 4, 5, 6, 7
TYPE_NAMES = {
    SPHERE: "sphere",
    BOX: "box",
    CYLINDER: "cylinder",
    MESH: "mesh",
    PLANE: "plane",
    CAPSULE: "capsule",
}


@dataclass(frozen=True)
class CollisionShape:
    """One collision shape of a body."""

    body: int
    body_name: str
    link: int
    """-1 for the base."""
    geometry: int
    """PyBullet's type (:data:`BOX`, :data:`MESH`, ...)."""
    dimensions: tuple[float, float, float]
    """As PyBullet reports them (see the module docstring)."""
    local: FloatArray
    """(4, 4) the shape's frame in its link's inertial frame."""
    vertices: FloatArray | None
    """(V, 3) a mesh's vertices in the shape's frame; None for the other types."""

    def where(self) -> str:
        """The shape's body and link, as errors name them."""
        part = "base" if self.link == -1 else f"link {self.link}"
        return f"body {self.body} ({self.body_name}) {part}"


def collision_shapes(sim: Simulation, body: int) -> list[CollisionShape]:
    """Every collision shape of ``body``, base first, then link by link."""
    c = sim.client
    name = c.getBodyInfo(body)[1].decode() or "unnamed"
    out = []
    for link in range(-1, c.getNumJoints(body)):
        for index, s in enumerate(c.getCollisionShapeData(body, link)):
            local = geometry.pose_to_matrix(s[5], s[6])
            vertices = None
            if s[2] == MESH:
                _, v = c.getMeshData(body, link, collisionShapeIndex=index)
                # They come in the link's inertial frame.
                v = np.asarray(v, dtype=np.float64).reshape(-1, 3)
                vertices = geometry.transform_points(geometry.invert_transform(local), v)
            dims = (float(s[3][0]), float(s[3][1]), float(s[3][2]))
            out.append(CollisionShape(body, name, link, int(s[2]), dims, local, vertices))
    return out


def inertial_frame(sim: Simulation, body: int, link: int) -> FloatArray:
    """(4, 4) the inertial frame of ``body``'s ``link`` (-1: the base) in the link's
    URDF frame."""
    info = sim.client.getDynamicsInfo(body, link)
    return geometry.pose_to_matrix(info[3], info[4])


def urdf_base_frame(sim: Simulation, body: int) -> FloatArray:
    """(4, 4) the URDF frame of ``body``'s base in the world now (PyBullet's base pose is
    its inertial frame)."""
    pos, orn = sim.client.getBasePositionAndOrientation(body)
    com = geometry.pose_to_matrix(pos, orn)
    return com @ geometry.invert_transform(inertial_frame(sim, body, -1))
