"""The overhead depth camera sees the cell at the right distances."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mldenv.sensing.camera import CameraConfig
from mldenv.sensing.tinyrenderer import DepthCamera
from mldenv.sim.cell import Cell
from mldenv.sim.simulation import Simulation


def test_overhead_view_measures_table_and_floor() -> None:
    sim = Simulation()
    try:
        cell = Cell(sim)
        camera = DepthCamera(sim)
        depth, seg = camera.capture()
        h, w = depth.shape
        assert (h, w) == (120, 160) and depth.dtype == np.float32
        # Straight down from 4 m: the table top (0.75 m high) and the floor 4 m down along
        # the optical axis; the camera looks at (-0.2, -0.6), off the table's -y edge, so
        # the table's centre (the world origin) is 0.6 m up the image from its centre.
        fx, fy, cx, cy = camera.config.intrinsics
        row, col = int(cy - 0.6 * fy / 3.25), int(cx + 0.2 * fx / 3.25)
        assert depth[row, col] == pytest.approx(4.0 - 0.75, abs=0.01)
        assert seg[row, col] & ((1 << 24) - 1) == cell.table
        assert depth[h // 2, w // 2] == pytest.approx(4.0, abs=0.02)
        assert seg[h // 2, w // 2] == cell.floor
        # Both arms are in view.
        bodies = set(np.unique(seg & ((1 << 24) - 1)).tolist())
        assert {a.body for a in cell.robots.values()} <= bodies
    finally:
        sim.close()


def test_intrinsics_follow_the_field_of_view() -> None:
    cfg = CameraConfig(width=640, height=480, fov_y_deg=60.0)
    fx, fy, cx, cy = cfg.intrinsics
    assert fy == pytest.approx(240 / math.tan(math.radians(30)))
    assert (fx, cx, cy) == (fy, 320.0, 240.0)


def test_bad_cameras_are_rejected() -> None:
    for bad in ({"width": 0}, {"fov_y_deg": 190.0}, {"near": 2.0, "far": 1.0}):
        with pytest.raises(ValueError):
            CameraConfig(**bad)
