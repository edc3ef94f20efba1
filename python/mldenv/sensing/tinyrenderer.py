"""The ``"pybullet"`` camera backend: PyBullet's TinyRenderer rasterises the cell's visual
shapes, and its non-linear depth buffer is turned into metres along the optical axis."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from mldenv.sensing.camera import TINYRENDERER_PIXEL_OFFSET, CameraConfig, camera_to_world
from mldenv.sim.simulation import Simulation

__all__ = ["DepthCamera"]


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
