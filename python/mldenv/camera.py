"""The overhead depth camera of the cell (:mod:`mldenv.pointcloud` turns its images into
point clouds), with two backends that render the same camera model:

- ``"rust"`` (:class:`~mldenv.raycam.RayCamera`, the default): ray casting of the
  physics' exact shapes in Rust, 10 to 35 times faster;
- ``"pybullet"`` (:class:`DepthCamera`): PyBullet's TinyRenderer, its depth buffer
  turned into metres.

The default camera hangs 4 m above the floor, looking straight down at a point between
the table and the person's lanes, with a Kinect-like 60 degree vertical field of view:
it sees both arms, both boxes, the table and the last 1.5 m of every default lane (a
person standing by the grey box shows about 250 to 450 points at 160 x 120). Farther
down a lane the person is out of view, as for a real ceiling camera.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import numpy.typing as npt

from mldenv.sim import Simulation

__all__ = [
    "CAMERA_BACKENDS",
    "TINYRENDERER_PIXEL_OFFSET",
    "Camera",
    "CameraConfig",
    "DepthCamera",
    "camera_to_world",
    "check_camera_backend",
    "make_camera",
]

CAMERA_BACKENDS = ("rust", "pybullet")
#: Where TinyRenderer samples each pixel, as image point ``(col + ox, row + oy)``: the
#: pixel's bottom-left corner (it rasterises at integer coordinates of an image whose rows
#: it then flips). De-projecting its images at pixel centres instead shifts every point by
#: half a pixel: the person's points then lay 1.7 cm from the body (median, 160 x 120)
#: instead of 0.7 cm.
TINYRENDERER_PIXEL_OFFSET = (0.0, 1.0)


@dataclass(frozen=True)
class CameraConfig:
    """A pinhole camera: image size, vertical field of view, clip planes and pose."""

    width: int = 160
    height: int = 120
    fov_y_deg: float = 60.0
    near: float = 0.1
    far: float = 5.0
    position: tuple[float, float, float] = (-0.2, -0.6, 4.0)
    target: tuple[float, float, float] = (-0.2, -0.6, 0.0)
    up: tuple[float, float, float] = (0.0, 1.0, 0.0)

    def __post_init__(self) -> None:
        if self.width < 1 or self.height < 1:
            raise ValueError(f"image size must be positive, got {self.width} x {self.height}")
        if not 0 < self.fov_y_deg < 180:
            raise ValueError(f"fov_y_deg must be in (0, 180), got {self.fov_y_deg}")
        if not 0 < self.near < self.far:
            raise ValueError(f"need 0 < near < far, got {self.near}, {self.far}")

    @property
    def intrinsics(self) -> tuple[float, float, float, float]:
        """(fx, fy, cx, cy) in pixels, for pixel centres at integer + 0.5."""
        fy = self.height / (2.0 * math.tan(math.radians(self.fov_y_deg) / 2.0))
        return fy, fy, self.width / 2.0, self.height / 2.0


class Camera(Protocol):
    """What a depth camera backend offers (:class:`DepthCamera`, ``RayCamera``)."""

    config: CameraConfig
    camera_to_world: npt.NDArray[np.float64]
    pixel_offset: tuple[float, float]
    """Pixel (row, col) looks through image point ``(col + ox, row + oy)``."""

    def capture(self) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.int32]]: ...


def camera_to_world(sim: Simulation, config: CameraConfig) -> npt.NDArray[np.float64]:
    """(4, 4) pose of the camera frame (x right, y down, z along the optical axis, the
    convention of depth-image de-projection) in the world, from PyBullet's view matrix."""
    c = sim.client
    view = c.computeViewMatrix(list(config.position), list(config.target), list(config.up))
    # PyBullet's matrices are column-major; the eye looks along its -z with y up.
    world_to_eye = np.array(view, dtype=np.float64).reshape(4, 4).T
    pose = np.linalg.inv(world_to_eye) @ np.diag([1.0, -1.0, -1.0, 1.0])
    return np.asarray(pose, dtype=np.float64)


def check_camera_backend(backend: str) -> None:
    """Raises ``ValueError`` unless ``backend`` is one of :data:`CAMERA_BACKENDS`."""
    if backend not in CAMERA_BACKENDS:
        raise ValueError(f"camera_backend must be one of {CAMERA_BACKENDS}, got {backend!r}")


def make_camera(sim: Simulation, config: CameraConfig, backend: str = "rust") -> Camera:
    """The camera of ``backend`` (see the module docstring). The Rust camera reads the
    simulation's bodies now: make it after every body is loaded."""
    check_camera_backend(backend)
    if backend == "pybullet":
        return DepthCamera(sim, config)
    from mldenv.raycam import RayCamera

    return RayCamera(sim, config)


class DepthCamera:
    """Renders metric depth and PyBullet's segmentation mask of a :class:`Simulation` with
    PyBullet's TinyRenderer."""

    pixel_offset = TINYRENDERER_PIXEL_OFFSET

    def __init__(self, sim: Simulation, config: CameraConfig | None = None) -> None:
        self.sim = sim
        self.config = config = config or CameraConfig()
        c = sim.client
        self.view = c.computeViewMatrix(list(config.position), list(config.target), list(config.up))
        self.projection = c.computeProjectionMatrixFOV(
            config.fov_y_deg, config.width / config.height, config.near, config.far
        )
        self.camera_to_world = camera_to_world(sim, config)

    def capture(self) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.int32]]:
        """Depth along the optical axis in metres (H, W) and the segmentation mask (H, W),
        ``body + ((link + 1) << 24)`` per pixel, -1 where nothing was hit."""
        c = self.sim.client
        cfg = self.config
        _, _, _, depth, seg = c.getCameraImage(
            cfg.width,
            cfg.height,
            self.view,
            self.projection,
            renderer=c.ER_TINY_RENDERER,
            flags=c.ER_SEGMENTATION_MASK_OBJECT_AND_LINKINDEX,
        )
        d = np.asarray(depth, dtype=np.float64).reshape(cfg.height, cfg.width)
        # OpenGL's depth buffer is non-linear in distance; this inverts the projection.
        z = cfg.far * cfg.near / (cfg.far - (cfg.far - cfg.near) * d)
        return z.astype(np.float32), np.asarray(seg, dtype=np.int32).reshape(cfg.height, cfg.width)
