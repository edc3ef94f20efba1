"""The ray-cast camera in the cell: `RayCamera` against PyBullet's TinyRenderer
(`DepthCamera`) and PyBullet's own ray casts on seeded random states of the cell."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest

from mldenv.sensing.camera import CameraConfig
from mldenv.sensing.raycam import TINYRENDERER_PIXEL_OFFSET, RayCamera
from mldenv.sensing.tinyrenderer import DepthCamera
from mldenv.world.config import WorkspaceConfig
from mldenv.world.workspace import Workspace

BODY = (1 << 24) - 1


def body_of(seg: np.ndarray) -> np.ndarray:
    """Object-level labels: the body id of each pixel, -1 for none."""
    return np.where(seg < 0, -1, seg & BODY)


# --- RayCamera in the cell ----------------------------------------------------------------


@pytest.fixture(scope="module")
def world() -> Iterator[Workspace]:
    w = Workspace(WorkspaceConfig())
    w.reset(np.random.default_rng(0))
    yield w
    w.sim.close()


def random_states(w: Workspace, seed: int, n: int) -> Iterator[int]:
    """Seeded random joint angles within the limits for both arms and the person at a
    random place and heading within the camera's view."""
    rng = np.random.default_rng(seed)
    w.reset(rng)
    for i in range(n):
        for arm in w.cell.robots.values():
            arm.reset(rng.uniform(arm.lower, arm.upper))
        w.people[0].place(rng.uniform([-1.8, -1.8], [1.4, 0.6]), rng.uniform(-np.pi, np.pi))
        yield i


def agreement(a: tuple[np.ndarray, np.ndarray], b: tuple[np.ndarray, np.ndarray]):  # type: ignore[no-untyped-def]
    """Object-level label agreement and the median depth error where the labels agree."""
    same = body_of(a[1]) == body_of(b[1])
    return same.mean(), float(np.median(np.abs(a[0] - b[0])[same]))


@pytest.mark.parametrize(("size", "frames"), [((160, 120), 4), ((640, 480), 2)])
def test_visual_geometry_agrees_with_tinyrenderer(
    world: Workspace, size: tuple[int, int], frames: int
) -> None:
    cfg = CameraConfig(width=size[0], height=size[1])
    tiny = DepthCamera(world.sim, cfg)
    ray = RayCamera(world.sim, cfg, geometry="visual")
    np.testing.assert_allclose(ray.camera_to_world, tiny.camera_to_world, atol=1e-12)
    for _ in random_states(world, size[0], frames):
        labels, depth_error = agreement(tiny.capture(), ray.capture())
        # Measured: 99.80-99.88% of the labels, median depth error below 1e-6 m.
        assert labels >= 0.997
        assert depth_error <= 1e-3


@pytest.mark.parametrize(("size", "frames"), [((160, 120), 3), ((640, 480), 1)])
def test_collision_geometry_is_close_to_tinyrenderer(
    world: Workspace, size: tuple[int, int], frames: int
) -> None:
    # The default camera: TinyRenderer draws the arms' visual cylinders, the physics
    # collides capsules, so the images differ at the links' ends.
    cfg = CameraConfig(width=size[0], height=size[1])
    tiny = DepthCamera(world.sim, cfg)
    ray = RayCamera(world.sim, cfg)
    assert ray.geometry == "collision" and ray.pixel_offset == TINYRENDERER_PIXEL_OFFSET
    for _ in random_states(world, size[0] + 1, frames):
        labels, depth_error = agreement(tiny.capture(), ray.capture())
        # Measured: 99.6-99.8%.
        assert labels >= 0.995
        assert depth_error <= 1e-3


def test_collision_geometry_agrees_with_physics_ray_casts(world: Workspace) -> None:
    cfg = CameraConfig()
    ray = RayCamera(world.sim, cfg)
    c = world.sim.client
    fx, fy, cx, cy = cfg.intrinsics
    ox, oy = ray.pixel_offset
    rows, cols = np.mgrid[0 : cfg.height, 0 : cfg.width]
    d = np.stack([(cols + ox - cx) / fx, (rows + oy - cy) / fy, np.ones(rows.shape)], -1)
    rot, eye = ray.camera_to_world[:3, :3], ray.camera_to_world[:3, 3]
    ends = (eye + cfg.far * d.reshape(-1, 3) @ rot.T).tolist()
    for _ in random_states(world, 7, 3):
        c.performCollisionDetection()
        hits = []
        for i in range(0, len(ends), 4096):
            part = ends[i : i + 4096]
            hits += c.rayTestBatch([eye.tolist()] * len(part), part)
        body, link, fraction = (np.array([h[i] for h in hits]) for i in range(3))
        seg = np.where(body < 0, -1, body + ((link + 1) << 24)).reshape(rows.shape)
        depth = np.where(body < 0, cfg.far, fraction * cfg.far).reshape(rows.shape)
        got_depth, got_seg = ray.capture()
        same = got_seg == seg
        # Measured: 99.8-99.95% of the (body, link) labels; PyBullet's ray casts add the
        # shapes' 1 mm collision margin, which the 99th percentile shows.
        assert same.mean() >= 0.995
        err = np.abs(got_depth - depth)[same]
        assert np.median(err) <= 1e-4 and np.percentile(err, 99) <= 2e-3


def test_tinyrenderer_samples_the_bottom_left_corner_of_each_pixel(world: Workspace) -> None:
    cfg = CameraConfig()
    tiny = DepthCamera(world.sim, cfg)
    offsets = [TINYRENDERER_PIXEL_OFFSET, (0.5, 0.5), (0.0, 0.0), (1.0, 1.0), (0.0, 0.5)]
    cams = [RayCamera(world.sim, cfg, "visual", o) for o in offsets]
    scores = np.zeros(len(offsets))
    for _ in random_states(world, 11, 3):
        want = tiny.capture()
        scores += [agreement(want, cam.capture())[0] for cam in cams]
    assert scores.argmax() == 0, dict(zip(offsets, scores / 3, strict=True))


def test_nothing_in_view_is_far_and_no_segment(world: Workspace) -> None:
    # Looking up from 1 m: nothing but sky. TinyRenderer's cleared depth buffer holds
    # 1 - 2^-24, which reads as far * (1 - 3e-6); the ray caster writes far itself.
    cfg = CameraConfig(position=(0.0, 0.0, 1.0), target=(0.0, 0.0, 5.0), up=(0.0, 1.0, 0.0))
    want_depth, want_seg = DepthCamera(world.sim, cfg).capture()
    for geom in ("collision", "visual"):
        depth, seg = RayCamera(world.sim, cfg, geom).capture()
        assert (seg == -1).all() and (want_seg == -1).all()
        assert (depth == np.float32(cfg.far)).all()
        np.testing.assert_allclose(depth, want_depth, rtol=1e-5)


def test_capture_is_deterministic_and_shaped_like_depth_camera(world: Workspace) -> None:
    cfg = CameraConfig(width=96, height=64)
    next(random_states(world, 3, 1))
    a, b = RayCamera(world.sim, cfg), RayCamera(world.sim, cfg)
    first = a.capture()
    for again in (a.capture(), b.capture()):
        np.testing.assert_array_equal(first[0], again[0])
        np.testing.assert_array_equal(first[1], again[1])
    want = DepthCamera(world.sim, cfg).capture()
    for got, ref in zip(first, want, strict=True):
        assert got.shape == ref.shape == (64, 96) and got.dtype == ref.dtype
    assert a.config is cfg


def test_moved_fixed_bodies_are_seen_where_they_are(world: Workspace) -> None:
    c = world.sim.client
    table = world.cell.table
    cfg = CameraConfig()
    tiny = DepthCamera(world.sim, cfg)
    ray = RayCamera(world.sim, cfg, "visual")
    before = body_of(ray.capture()[1]) == table
    pos, orn = c.getBasePositionAndOrientation(table)
    try:
        c.resetBasePositionAndOrientation(table, (pos[0] + 0.4, pos[1] - 0.3, pos[2]), orn)
        got = ray.capture()
        assert not np.array_equal(before, body_of(got[1]) == table)
        assert agreement(tiny.capture(), got)[0] >= 0.995
    finally:
        c.resetBasePositionAndOrientation(table, pos, orn)


def test_bodies_added_later_are_refused(world: Workspace) -> None:
    c = world.sim.client
    ray = RayCamera(world.sim, CameraConfig(width=16, height=12))
    ball = c.createMultiBody(0, c.createCollisionShape(c.GEOM_SPHERE, radius=0.1))
    try:
        with pytest.raises(RuntimeError, match="added or removed"):
            ray.capture()
    finally:
        c.removeBody(ball)
    ray.capture()


def test_unsupported_shapes_and_geometries_are_named(world: Workspace) -> None:
    with pytest.raises(ValueError, match="geometry must be one of"):
        RayCamera(world.sim, geometry="mesh")
    c = world.sim.client
    tetra = [[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0], [0, 0, 0.1]]
    body = c.createMultiBody(0, c.createCollisionShape(c.GEOM_MESH, vertices=tetra))
    try:
        with pytest.raises(ValueError, match=rf"body {body} .*base has a mesh"):
            RayCamera(world.sim)
    finally:
        c.removeBody(body)
