"""Choosing a camera backend by name (``camera_backend=`` of the envs and the dataset
generator): ``"rust"`` (:class:`~mldenv.sensing.raycam.RayCamera`) or ``"pybullet"``
(:class:`~mldenv.sensing.tinyrenderer.DepthCamera`)."""

from __future__ import annotations

from mldenv.sensing.camera import Camera, CameraConfig, check_camera_backend
from mldenv.sensing.raycam import RayCamera
from mldenv.sensing.tinyrenderer import DepthCamera
from mldenv.sim.simulation import Simulation

__all__ = ["make_camera"]


def make_camera(sim: Simulation, config: CameraConfig, backend: str = "rust") -> Camera:
    """The camera of ``backend``. The Rust camera reads the simulation's bodies now: make
    it after every body is loaded."""
    check_camera_backend(backend)
    if backend == "pybullet":
        return DepthCamera(sim, config)
    return RayCamera(sim, config)
