"""The overhead depth camera of the cell: its model (:class:`CameraConfig`), its pose, and
what a renderer of it offers (:class:`Camera`; :mod:`~mldenv.sensing.pointcloud` turns
its images into point clouds). Two backends render the same camera model
(:func:`~mldenv.sensing.backends.make_camera` picks one):

- ``"rust"`` (:class:`~mldenv.sensing.raycam.RayCamera`, the default): ray casting of the
  physics' exact shapes in Rust, 10 to 35 times faster;
- ``"pybullet"`` (:class:`~mldenv.sensing.tinyrenderer.DepthCamera`): PyBullet's
  TinyRenderer, its depth buffer turned into metres.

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

from mldenv.sim.simulation import Simulation

__all__ = [
    "CAMERA_BACKENDS",
    "TINYRENDERER_PIXEL_OFFSET",
    "Camera",
    "CameraConfig",
    "camera_to_world",
    "check_camera_backend",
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
    """What a depth camera backend offers (``DepthCamera``, ``RayCamera``)."""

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
