"""The ray-cast depth and segmentation camera, and depth images back to point clouds."""

from __future__ import annotations

import enum
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from mldenv import _core
from mldenv.geometry._types import ArrayLike, FloatArray, IntArray

__all__ = [
    "PinholeCamera",
    "PlanarScanner",
    "PrimitiveKind",
    "RayScene",
    "deproject",
    "render_depth",
]


def deproject(
    depth: ArrayLike,
    intrinsics: ArrayLike,
    camera_to_world: ArrayLike,
    max_depth: float,
    lower: ArrayLike,
    upper: ArrayLike,
    pixel_offset: ArrayLike = (0.5, 0.5),
) -> tuple[IntArray, FloatArray, FloatArray]:
    """A depth image as a cropped point cloud, in one pass.

    Args:
        depth: (H, W) metres along the optical axis; values that are not finite, not
            positive or not below ``max_depth`` are pixels without a return.
        intrinsics: (fx, fy, cx, cy) in pixels.
        camera_to_world: (4, 4) pose of the camera frame (x right, y down, z forward).
        lower, upper: (3,) corners of the kept world box (inclusive).
        pixel_offset: (2,) where in its pixel the camera sampled: pixel (row, col) is
            de-projected at image coordinates ``(col + ox, row + oy)``; ``(0.5, 0.5)`` the
            centre, ``(0, 1)`` the bottom-left corner (TinyRenderer's and the Rust
            camera's default, :data:`mldenv.camera.TINYRENDERER_PIXEL_OFFSET`).

    Returns:
        Flat pixel indices ``row * W + col`` (N,), camera-frame points (N, 3) and world
        points (N, 3), in pixel order.
    """
    return _core.deproject(
        depth, intrinsics, camera_to_world, max_depth, lower, upper, pixel_offset
    )


class PrimitiveKind(enum.IntEnum):
    """The solids :func:`render_depth` draws, each in its own frame, with its row of
    ``params``. Capsules and cylinders run along the local z axis (PyBullet's convention)."""

    PLANE = 0
    """The plane ``z = 0``, seen from both sides; ``params`` unused."""
    BOX = 1
    """``params`` = half extents ``(hx, hy, hz)``."""
    SPHERE = 2
    """``params`` = ``(radius, -, -)``."""
    CAPSULE = 3
    """``params`` = ``(radius, half_height, -)``: hemispheres of ``radius`` capping a
    cylinder from ``z = -half_height`` to ``+half_height`` (PyBullet's ``height`` is the
    cylinder part alone, ``2 * half_height``)."""
    CYLINDER = 4
    """``params`` = ``(radius, half_height, -)``, flat caps at ``z = +-half_height``."""


class PinholeCamera:
    """A pinhole camera for :func:`render_depth` and :meth:`RayScene.render`, checked once
    when it is made.

    Args:
        width, height: image size, pixels, >= 1.
        intrinsics: (fx, fy, cx, cy) in pixels, fx and fy > 0.
        camera_to_world: (4, 4) pose of the camera frame (x right, y down, z forward).
        near, far: clip planes, metres along the optical axis, ``0 < near < far``.
        pixel_offset: (2,) where in its pixel each ray passes: pixel (row, col) looks
            through image point ``(col + ox, row + oy)``; (0.5, 0.5) is the pixel's centre,
            as :func:`deproject` assumes.

    Raises:
        ValueError: a wrong shape, a NaN or inf, a size < 1, intrinsics or clip planes out
            of range, or a pose that is not rigid, naming the argument.
    """

    __slots__ = ("_camera",)

    def __init__(
        self,
        width: int,
        height: int,
        intrinsics: ArrayLike,
        camera_to_world: ArrayLike,
        near: float,
        far: float,
        pixel_offset: ArrayLike = (0.5, 0.5),
    ) -> None:
        self._camera = _core.PinholeCamera(
            width, height, intrinsics, camera_to_world, near, far, pixel_offset
        )

    @property
    def width(self) -> int:
        return self._camera.width

    @property
    def height(self) -> int:
        return self._camera.height

    @property
    def intrinsics(self) -> tuple[float, float, float, float]:
        """(fx, fy, cx, cy), pixels."""
        return self._camera.intrinsics

    @property
    def camera_to_world(self) -> FloatArray:
        """(4, 4) pose of the camera frame in the world."""
        return self._camera.camera_to_world

    @property
    def near(self) -> float:
        return self._camera.near

    @property
    def far(self) -> float:
        return self._camera.far

    @property
    def pixel_offset(self) -> tuple[float, float]:
        return self._camera.pixel_offset

    def with_pixel_offset(self, pixel_offset: ArrayLike) -> PinholeCamera:
        """The same camera with its rays through another point of each pixel."""
        out = object.__new__(PinholeCamera)
        out._camera = self._camera.with_pixel_offset(pixel_offset)
        return out


class PlanarScanner:
    """A planar laser scanner for :meth:`RayScene.scan`, checked once when it is made.

    Args:
        scanner_to_world: (4, 4) pose of the scanner's frame: its origin the mirror's
            centre, its ``xy`` plane the scan plane.
        start: the first beam's angle about the frame's z axis from its x axis, radians.
        step: the angle between two beams, radians, > 0.
        beams: how many, >= 1.
        min_range, max_range: ranges returned lie in ``[min_range, max_range]``, metres,
            ``0 <= min_range < max_range``.

    Raises:
        ValueError: a wrong shape, a NaN or inf, a range or count out of range, or a pose
            that is not rigid, naming the argument.
    """

    __slots__ = ("_scanner",)

    def __init__(
        self,
        scanner_to_world: ArrayLike,
        start: float,
        step: float,
        beams: int,
        min_range: float,
        max_range: float,
    ) -> None:
        self._scanner = _core.PlanarScanner(
            scanner_to_world, start, step, beams, min_range, max_range
        )

    @property
    def scanner_to_world(self) -> FloatArray:
        return self._scanner.scanner_to_world

    @property
    def beams(self) -> int:
        return self._scanner.beams

    @property
    def start(self) -> float:
        return self._scanner.start

    @property
    def step(self) -> float:
        return self._scanner.step

    @property
    def min_range(self) -> float:
        return self._scanner.min_range

    @property
    def max_range(self) -> float:
        return self._scanner.max_range

    def angles(self) -> FloatArray:
        """(B,) each beam's angle in the scanner's frame, radians."""
        out: FloatArray = self.start + self.step * np.arange(self.beams)
        return out


def _native_camera(camera: PinholeCamera) -> _core.PinholeCamera:
    if not isinstance(camera, PinholeCamera):
        raise TypeError(f"camera must be a PinholeCamera, got {type(camera).__name__}")
    return camera._camera


class RayScene:
    """P primitives fixed to F moving frames (bodies and links), checked once; each
    :meth:`render` then reads only the frames' poses, as a camera does once per frame.

    Args:
        kinds, params, seg_ids: as for :func:`render_depth`.
        local_poses: (P, 4, 4) rigid pose of each primitive in its frame.
        frame_of: (P,) integer index of each primitive's frame, in ``[0, frames)``.
        frames: F, the number of frames.

    Raises:
        ValueError: as :func:`render_depth` for the primitives, or a ``frame_of`` entry
            outside ``[0, frames)``, naming the argument.
    """

    __slots__ = ("_scene",)

    def __init__(
        self,
        kinds: ArrayLike,
        params: ArrayLike,
        local_poses: ArrayLike,
        frame_of: ArrayLike,
        seg_ids: ArrayLike,
        frames: int,
    ) -> None:
        self._scene = _core.RayScene(kinds, params, local_poses, frame_of, seg_ids, frames)

    def __len__(self) -> int:
        """P, the number of primitives."""
        return len(self._scene)

    @property
    def frames(self) -> int:
        """F, the number of frames :meth:`render` takes a pose for."""
        return self._scene.frames

    def render(
        self, camera: PinholeCamera, poses: Sequence[tuple[Sequence[float], Sequence[float]]]
    ) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.int32]]:
        """:func:`render_depth` of the primitives, frame ``f`` at ``poses[f]``.

        Args:
            camera: the camera.
            poses: F PyBullet poses ``(position (3,), quaternion [x, y, z, w] (4,))``, as
                ``getBasePositionAndOrientation`` returns them (quaternions normalised
                here). Tuples are read item by item, faster than any array conversion.

        Raises:
            ValueError: not F poses, a NaN or inf, or a zero quaternion, naming the
                argument.
            TypeError: ``camera`` is not a :class:`PinholeCamera`.
        """
        return self._scene.render(_native_camera(camera), poses)

    def scan(
        self, scanner: PlanarScanner, poses: Sequence[tuple[Sequence[float], Sequence[float]]]
    ) -> tuple[FloatArray, npt.NDArray[np.int32]]:
        """The returns of ``scanner``'s beams among the primitives, frame ``f`` at
        ``poses[f]``.

        Returns:
            ``(ranges (B,) float64, seg (B,) int32)``: per beam the first surface it meets
            between ``min_range`` and ``max_range`` (a beam from inside a solid returns
            where it leaves it), the lower primitive index at equal ranges; ``max_range``
            and -1 where it meets none.

        Raises:
            ValueError: as :meth:`render` for ``poses``.
            TypeError: ``scanner`` is not a :class:`PlanarScanner`.
        """
        if not isinstance(scanner, PlanarScanner):
            raise TypeError(f"scanner must be a PlanarScanner, got {type(scanner).__name__}")
        return self._scene.scan(scanner._scanner, poses)


def render_depth(
    camera: PinholeCamera,
    kinds: ArrayLike,
    params: ArrayLike,
    poses: ArrayLike,
    seg_ids: ArrayLike,
) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.int32]]:
    """Depth and segmentation images of P primitives by ray casting (on rayon's threads
    from 32768 pixels on, e.g. 320 x 240).

    Args:
        camera: the camera.
        kinds: (P,) :class:`PrimitiveKind` codes.
        params: (P, 3) dimensions per kind, metres, > 0 where used.
        poses: (P, 4, 4) rigid pose of each primitive's frame in the world.
        seg_ids: (P,) int32 value each primitive writes to ``seg``.

    Returns:
        ``(depth (H, W) float32, seg (H, W) int32)``: per pixel the nearest surface at or
        beyond ``near`` (where the near plane cuts a solid, its inside shows), depth along
        the optical axis; ``far`` and -1 where nothing is seen up to ``far``, as PyBullet
        writes them. Equal depths go to the lower primitive index.

    Raises:
        ValueError: a wrong shape, a NaN or inf, an unknown kind, a dimension <= 0 or a
            pose that is not rigid, naming the argument.
        TypeError: ``camera`` is not a :class:`PinholeCamera`.
    """
    return _core.render_depth(_native_camera(camera), kinds, params, poses, seg_ids)
