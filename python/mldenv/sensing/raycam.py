"""A depth and segmentation camera that ray casts the simulation's primitive shapes in
Rust (:class:`mldenv.geometry.RayScene`) instead of rasterising them with PyBullet's
TinyRenderer: the images of :class:`~mldenv.sensing.tinyrenderer.DepthCamera`, 10 to 35 times faster
(``python -m mldenv.bench camera``).

Every body's shapes are read once, at construction, and checked once, into a
:class:`~mldenv.geometry.RayScene`: planes, boxes, spheres, capsules and cylinders, what the
cell is built of. Each frame then reads the poses (one PyBullet call per body with a shape
on its base, one per articulated body for all its links; PyBullet has no call for several
bodies' bases, bullet3 issue #4153) and renders in one call into Rust, which composes the
shapes' poses from PyBullet's pose tuples as they come. Bodies must not be added or removed
afterwards (:meth:`RayCamera.capture` raises if they are); moving, resetting and
articulating them is what the camera is for.

Two geometries can be drawn:

- ``"collision"`` (the default): the shapes the physics collides, those obstacle
  distances and contacts are computed from: the arms are capsules. PyBullet loads a URDF
  cylinder as a 32-sided convex prism, drawn here as the cylinder it approximates (within
  0.5% of its radius). The images agree with PyBullet's own ray casts
  (``rayTestBatch``) on about 99.9% of the pixels.
- ``"visual"``: the shapes TinyRenderer draws (the arms as cylinders), for images that
  agree with :class:`~mldenv.sensing.tinyrenderer.DepthCamera`'s on 99.8 to 99.9% of the
  pixels. What remains are TinyRenderer's approximations: it draws every curved shape as a coarse
  convex polyhedron (capsule caps as cones, the person's head and torso visibly smaller).

Each pixel is sampled where TinyRenderer samples it, at its bottom-left corner, image
point ``(col, row + 1)`` (:data:`TINYRENDERER_PIXEL_OFFSET`), so that both backends see the
cell on the same lattice of rays: their labels then agree on 99.5 to 99.8% of the pixels
(at pixel centres, :data:`PIXEL_CENTRES`, 98.5% at 160 x 120), and a segmenter trained on
one backend's clouds reads the other's. De-projection follows the camera's
``pixel_offset`` (:class:`~mldenv.sensing.pointcloud.PointCloudSensor`), so clouds stay exact for
any offset, including one changed between captures.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from mldenv import geometry
from mldenv.geometry import PinholeCamera, RayScene
from mldenv.sensing.camera import TINYRENDERER_PIXEL_OFFSET, CameraConfig, camera_to_world
from mldenv.sim.shapes import BOX, CAPSULE, CYLINDER, PLANE, SPHERE, TYPE_NAMES, collision_shapes
from mldenv.sim.simulation import Simulation

__all__ = ["GEOMETRIES", "PIXEL_CENTRES", "TINYRENDERER_PIXEL_OFFSET", "BodyScene", "RayCamera"]

FloatArray = npt.NDArray[np.float64]

GEOMETRIES = ("collision", "visual")
#: Rays through pixel centres: what de-projection assumes.
PIXEL_CENTRES = (0.5, 0.5)

#: Relative tolerance of a convex hull read as the cylinder PyBullet built it from.
_HULL_TOL = 1e-3


@dataclass(frozen=True)
class _Shape:
    """One primitive: kind, dimensions, the link it moves with and its pose there."""

    kind: geometry.PrimitiveKind
    params: tuple[float, float, float]
    body: int
    link: int
    local: FloatArray


class BodyScene:
    """Every body's primitive shapes in a :class:`Simulation`, read once, and their poses
    read again at each :meth:`poses` (see the module docstring): what the camera and the
    floor scanner (:mod:`~mldenv.sensing.scanner`) cast their rays at.

    Args:
        sim: the simulation whose bodies are read (now: bodies must not be added or
            removed afterwards).
        geometry: ``"collision"`` or ``"visual"`` (see the module docstring).

    Raises:
        ValueError: an unknown ``geometry``, or a shape other than a plane, box, sphere,
            capsule or cylinder (a mesh, say), naming its body and link.
    """

    def __init__(self, sim: Simulation, geometry: str = "collision") -> None:
        if geometry not in GEOMETRIES:
            raise ValueError(f"geometry must be one of {GEOMETRIES}, got {geometry!r}")
        self.sim, self.geometry = sim, geometry
        c = sim.client
        self._n_bodies = c.getNumBodies()
        shapes: list[_Shape] = []
        for i in range(self._n_bodies):
            shapes += self._read_body(c.getBodyUniqueId(i))
        self.shapes = tuple(shapes)
        # The frames read per capture: each body's base if it carries a shape, then, per
        # articulated body, all of its links that do, in one call.
        self._bases = sorted({s.body for s in shapes if s.link == -1})
        self._links: dict[int, list[int]] = {}
        for s in shapes:
            if s.link >= 0 and s.link not in self._links.setdefault(s.body, []):
                self._links[s.body].append(s.link)
        for links in self._links.values():
            links.sort()
        frames = [(b, -1) for b in self._bases]
        frames += [(b, link) for b, links in self._links.items() for link in links]
        index = {f: i for i, f in enumerate(frames)}
        #: The shapes fixed to their frames, checked once.
        self.scene = RayScene(
            np.array([s.kind for s in shapes], dtype=np.int64),
            np.array([s.params for s in shapes], dtype=np.float64).reshape(-1, 3),
            np.array([s.local for s in shapes], dtype=np.float64).reshape(-1, 4, 4),
            np.array([index[(s.body, s.link)] for s in shapes], dtype=np.int64),
            np.array([s.body + ((s.link + 1) << 24) for s in shapes], dtype=np.int32),
            len(frames),
        )
        # Bound once: BulletClient resolves every attribute through a Python wrapper.
        self._base_pose = c.getBasePositionAndOrientation
        self._link_states = c.getLinkStates
        self._num_bodies = c.getNumBodies
        # Collision shapes sit in their link's inertial frame (a link state's first pose),
        # visual shapes in its URDF frame (the second).
        self._state = slice(0, 2) if geometry == "collision" else slice(4, 6)

    def _read_body(self, body: int) -> list[_Shape]:
        c = self.sim.client
        name = c.getBodyInfo(body)[1].decode() or "unnamed"
        out: list[_Shape] = []
        if self.geometry == "collision":
            # The base pose PyBullet reports is the base's inertial frame too.
            for shape in collision_shapes(self.sim, body):
                where = (body, name, shape.link)
                local = shape.local
                if shape.vertices is not None:
                    kind, params = _hull_cylinder(shape.vertices, where)
                else:
                    kind, params, local = _primitive(shape.geometry, shape.dimensions, local, where)
                out.append(_Shape(kind, params, body, shape.link, local))
            return out
        # The base's URDF frame is its inertial frame (the base pose) moved back by the
        # inertial offset.
        inertial = c.getDynamicsInfo(body, -1)
        base_from_com = geometry.invert_transform(geometry.pose_to_matrix(*inertial[3:5]))
        for s in c.getVisualShapeData(body):
            link = s[1]
            local = geometry.pose_to_matrix(s[5], s[6])
            if link == -1:
                local = base_from_com @ local
            dims = s[3]
            if s[2] == PLANE and not any(dims):
                # A body without a visual shape is drawn from its collision shape, and a
                # plane's normal is reported with that alone.
                col = c.getCollisionShapeData(body, link)
                dims = col[0][3] if col else (0.0, 0.0, 1.0)
            kind, params, local = _primitive(s[2], dims, local, (body, name, link))
            out.append(_Shape(kind, params, body, link, local))
        return out

    def poses(self) -> list[tuple[Sequence[float], Sequence[float]]]:
        """Every frame's PyBullet pose now, in :attr:`scene`'s order.

        Raises:
            RuntimeError: bodies were added or removed since the scene was read.
        """
        # The methods are bound once; the bodies must be up to date all the same.
        self.sim.refresh()
        if self._num_bodies() != self._n_bodies:
            raise RuntimeError(
                "bodies were added or removed since this scene was read; read a new one"
            )
        poses = [self._base_pose(b) for b in self._bases]
        state = self._state
        for b, links in self._links.items():
            poses += [s[state] for s in self._link_states(b, links, computeForwardKinematics=1)]
        return poses


class RayCamera:
    """Renders metric depth and PyBullet's segmentation mask of a :class:`Simulation` by
    ray casting, with the interface of :class:`~mldenv.sensing.tinyrenderer.DepthCamera`.

    Args:
        sim: the simulation whose bodies are drawn (read now; see the module docstring).
        config: image size, field of view, clip planes and pose.
        geometry: ``"collision"`` or ``"visual"`` (see the module docstring).
        pixel_offset: where each pixel's ray passes: pixel (row, col) looks through image
            point ``(col + ox, row + oy)``; TinyRenderer's corner
            (:data:`TINYRENDERER_PIXEL_OFFSET`) by default, :data:`PIXEL_CENTRES` for
            centres. An attribute: it may be changed between captures.

    Raises:
        ValueError: as :class:`BodyScene`.
    """

    def __init__(
        self,
        sim: Simulation,
        config: CameraConfig | None = None,
        geometry: str = "collision",
        pixel_offset: tuple[float, float] = TINYRENDERER_PIXEL_OFFSET,
    ) -> None:
        self.bodies = BodyScene(sim, geometry)
        self.sim = sim
        self.config = config = config or CameraConfig()
        self.geometry = geometry
        self.shapes = self.bodies.shapes
        self.pixel_offset = (float(pixel_offset[0]), float(pixel_offset[1]))
        self.camera_to_world = camera_to_world(sim, config)
        self.intrinsics = np.array(config.intrinsics, dtype=np.float64)
        self._pinhole = PinholeCamera(
            config.width,
            config.height,
            self.intrinsics,
            self.camera_to_world,
            config.near,
            config.far,
            self.pixel_offset,
        )

    def capture(self) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.int32]]:
        """Depth along the optical axis in metres (H, W) and the segmentation mask (H, W),
        ``body + ((link + 1) << 24)`` per pixel; ``far`` and -1 where nothing was hit up
        to the far plane, as ``DepthCamera.capture`` returns them.

        Raises:
            RuntimeError: bodies were added or removed since the camera was built.
        """
        poses = self.bodies.poses()
        if self._pinhole.pixel_offset != self.pixel_offset:
            self._pinhole = self._pinhole.with_pixel_offset(self.pixel_offset)
        return self.bodies.scene.render(self._pinhole, poses)


def _hull_cylinder(
    v: FloatArray, where: tuple[int, str, int]
) -> tuple[geometry.PrimitiveKind, tuple[float, float, float]]:
    """The cylinder whose 32-sided prism PyBullet collides for a URDF cylinder (``v``: the
    hull's vertices in the shape's frame), or ValueError for any other mesh."""
    if len(v) == 0:
        raise ValueError(_unsupported(where, "a mesh"))
    radii = np.hypot(v[:, 0], v[:, 1])
    r, h = float(radii.max()), float(np.abs(v[:, 2]).max())
    # The prism: every vertex on the rim of one of the two caps.
    if not (
        len(v) >= 12
        and r > 0
        and h > 0
        and np.allclose(radii, r, rtol=_HULL_TOL, atol=0)
        and np.allclose(np.abs(v[:, 2]), h, rtol=_HULL_TOL, atol=0)
    ):
        raise ValueError(_unsupported(where, "a mesh that is not a cylinder's prism"))
    return geometry.PrimitiveKind.CYLINDER, (r, h, 0.0)


def _unsupported(where: tuple[int, str, int], what: str) -> str:
    body, name, link = where
    part = "base" if link == -1 else f"link {link}"
    return (
        f"RayCamera draws planes, boxes, spheres, capsules and cylinders; body {body} "
        f"({name}) {part} has {what}"
    )


def _z_to(normal: Sequence[float]) -> FloatArray:
    """(4, 4) a rotation taking +z to the direction of ``normal``."""
    u, v, w = geometry.axis_frame(normal)
    m = np.eye(4)
    # Columns v, w, u: right-handed, as w = u x v.
    m[:3, :3] = np.column_stack([v, w, u])
    return m


def _primitive(
    shape_type: int, dims: Sequence[float], local: FloatArray, where: tuple[int, str, int]
) -> tuple[geometry.PrimitiveKind, tuple[float, float, float], FloatArray]:
    """A PyBullet shape (type, dimensions, pose in its link) as a primitive. PyBullet
    reports, from its visual and its collision shapes alike, a box's full extents, a
    capsule's and a cylinder's (length of the cylindrical part, radius), a sphere's radius
    first and a plane's normal (the plane through the shape's origin)."""
    kinds = geometry.PrimitiveKind
    d = [float(x) for x in dims]
    if shape_type == BOX:
        return kinds.BOX, (d[0] / 2, d[1] / 2, d[2] / 2), local
    if shape_type == SPHERE:
        return kinds.SPHERE, (d[0], 0.0, 0.0), local
    if shape_type == CAPSULE:
        return kinds.CAPSULE, (d[1], d[0] / 2, 0.0), local
    if shape_type == CYLINDER:
        return kinds.CYLINDER, (d[1], d[0] / 2, 0.0), local
    if shape_type == PLANE:
        return kinds.PLANE, (0.0, 0.0, 0.0), local @ _z_to(d)
    what = f"a {TYPE_NAMES[shape_type]}" if shape_type in TYPE_NAMES else f"type {shape_type}"
    raise ValueError(_unsupported(where, what))
