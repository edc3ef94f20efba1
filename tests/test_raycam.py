"""The ray-cast camera: `geometry.render_depth` against a sphere-tracing oracle and by
hand, and `RayCamera` against PyBullet's TinyRenderer (`DepthCamera`) and PyBullet's own
ray casts on seeded random states of the cell."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from mldenv import geometry
from mldenv.camera import CameraConfig, DepthCamera
from mldenv.geometry import PrimitiveKind as K
from mldenv.raycam import TINYRENDERER_PIXEL_OFFSET, RayCamera
from mldenv.workspace import Workspace, WorkspaceConfig

NAN, INF = float("nan"), float("inf")
BODY = (1 << 24) - 1


def body_of(seg: np.ndarray) -> np.ndarray:
    """Object-level labels: the body id of each pixel, -1 for none."""
    return np.where(seg < 0, -1, seg & BODY)


# --- render_depth -------------------------------------------------------------------------


def sdf(kind: int, prm: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Exact signed distance of local points (N, 3) to a primitive; a plane's is positive
    on its +z side."""
    if kind == K.PLANE:
        return p[:, 2]
    if kind == K.BOX:
        q = np.abs(p) - prm
        return np.linalg.norm(np.maximum(q, 0), axis=1) + np.minimum(q.max(axis=1), 0)
    if kind == K.SPHERE:
        return np.linalg.norm(p, axis=1) - prm[0]
    if kind == K.CAPSULE:
        axis = np.zeros_like(p)
        axis[:, 2] = np.clip(p[:, 2], -prm[1], prm[1])
        return np.linalg.norm(p - axis, axis=1) - prm[0]
    dx, dz = np.hypot(p[:, 0], p[:, 1]) - prm[0], np.abs(p[:, 2]) - prm[1]
    return np.minimum(np.maximum(dx, dz), 0) + np.hypot(np.maximum(dx, 0), np.maximum(dz, 0))


def sphere_trace(w, h, k, pose, far, kinds, params, poses):  # type: ignore[no-untyped-def]
    """Depth, primitive index and a trust mask per pixel centre, by marching each ray by
    the scene's distance field: independent of the kernel's ray-solid algebra."""
    fx, fy, cx, cy = k
    rows, cols = np.mgrid[0:h, 0:w]
    d_cam = np.stack([(cols + 0.5 - cx) / fx, (rows + 0.5 - cy) / fy, np.ones((h, w))], -1)
    d_cam = d_cam.reshape(-1, 3) / np.linalg.norm(d_cam.reshape(-1, 3), axis=1)[:, None]
    dirs, origin = d_cam @ pose[:3, :3].T, pose[:3, 3]
    inv = np.linalg.inv(poses)
    # Planes signed positive on the camera's side, so that a step past one steps back.
    side = [
        np.sign(m[2, :3] @ origin + m[2, 3]) if kd == K.PLANE else 1.0
        for kd, m in zip(kinds, inv, strict=True)
    ]
    t = np.zeros(len(dirs))

    def field(t: np.ndarray) -> np.ndarray:
        p = origin + t[:, None] * dirs
        return np.stack(
            [
                s * sdf(kd, pr, p @ m[:3, :3].T + m[:3, 3])
                for kd, pr, m, s in zip(kinds, params, inv, side, strict=True)
            ],
            1,
        )

    for _ in range(600):
        # Rays that miss everything stop at 3 far planes: escaped.
        t = np.minimum(t + field(t).min(axis=1), 3 * far)
    dist = np.sort(np.abs(field(t)), axis=1)
    depth = t * d_cam[:, 2]
    hit = dist[:, 0] < 1e-9
    # Trusted: converged on one primitive clear of the others, or well past the far plane.
    second = dist[:, 1] if dist.shape[1] > 1 else np.full(len(t), INF)
    trust = (hit & (second > 1e-4)) | (~hit & (depth > far * 1.01))
    index = np.where(hit, np.abs(field(t)).argmin(axis=1), -1)
    return depth.reshape(h, w), index.reshape(h, w), trust.reshape(h, w)


def random_scene(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    kinds = np.concatenate([[K.PLANE], rng.integers(1, 5, n)])
    params = rng.uniform(0.1, 0.5, (n + 1, 3))
    poses = np.tile(np.eye(4), (n + 1, 1, 1))
    poses[1:, :3, :3] = Rotation.random(n, random_state=rng).as_matrix()
    poses[1:, :3, 3] = rng.uniform([-1.5, -1.2, 2.0], [1.5, 1.2, 6.0], (n, 3))
    # A background plane, tilted, 7 m ahead.
    poses[0, :3, :3] = Rotation.from_rotvec(rng.uniform(-0.3, 0.3, 3)).as_matrix()
    poses[0, :3, 3] = (0.0, 0.0, 7.0)
    return kinds, params, poses


@pytest.mark.parametrize("seed", range(4))
def test_render_depth_matches_a_sphere_tracing_oracle(seed: int) -> None:
    rng = np.random.default_rng(seed)
    w, h, k, far = 40, 30, (36.0, 36.0, 20.0, 15.0), 8.0
    kinds, params, poses = random_scene(rng, 8)
    seg_ids = 100 + np.arange(len(kinds), dtype=np.int32)
    depth, seg = geometry.render_depth(w, h, k, np.eye(4), 0.1, far, kinds, params, poses, seg_ids)
    assert depth.shape == seg.shape == (h, w)
    assert depth.dtype == np.float32 and seg.dtype == np.int32
    want, index, trust = sphere_trace(w, h, k, np.eye(4), far, kinds, params, poses)
    assert trust.mean() > 0.9
    hit = trust & (index >= 0) & (want <= far)
    np.testing.assert_array_equal(seg[hit], seg_ids[index[hit]])
    np.testing.assert_allclose(depth[hit], want[hit], atol=1e-5)
    none = trust & ~hit
    assert (seg[none] == -1).all() and (depth[none] == np.float32(far)).all()
    assert len(np.unique(seg)) > 3


def test_render_depth_by_hand() -> None:
    # 3 x 3 pixels, the centre one's ray along the optical axis: a ball of radius 0.5 at
    # 3 m is hit at 2.5 m; a capsule along the axis (radius 0.2, cylinder part 1 m) at its
    # cap 2.3 m, the cylinder of the same size at its flat end 2.5 m.
    k = (10.0, 10.0, 1.5, 1.5)
    for kind, prm, want in [
        (K.SPHERE, (0.5, 0, 0), 2.5),
        (K.CAPSULE, (0.2, 0.5, 0), 2.3),
        (K.CYLINDER, (0.2, 0.5, 0), 2.5),
        (K.BOX, (0.1, 0.1, 0.4), 2.6),
    ]:
        depth, seg = geometry.render_depth(
            3, 3, k, np.eye(4), 0.1, 10.0, [kind], [prm], [ahead(3.0)], [7]
        )
        assert depth[1, 1] == pytest.approx(want, abs=1e-6) and seg[1, 1] == 7
    # Nothing: far and -1 everywhere; a nearer ball hides a farther one, in either order.
    none = np.zeros(0, np.int64)
    depth, seg = geometry.render_depth(
        3, 3, k, np.eye(4), 0.1, 10.0, none, np.zeros((0, 3)), np.zeros((0, 4, 4)), none
    )
    assert (depth == 10.0).all() and (seg == -1).all()
    for order in ([0, 1], [1, 0]):
        poses, ids = np.stack([ahead(2.0), ahead(4.0)])[order], np.array([1, 2])[order]
        depth, seg = geometry.render_depth(
            3, 3, k, np.eye(4), 0.1, 10.0, [K.SPHERE] * 2, [(0.5, 0, 0)] * 2, poses, ids
        )
        assert depth[1, 1] == pytest.approx(1.5) and seg[1, 1] == 1


def test_pixel_offset_moves_the_sample_point() -> None:
    # A box edge at camera x = 0 in front of a 1 x 1 image with cx = 0.5: sampled at the
    # pixel's centre the ray passes at x = 0 (on the edge, inside); at offset 0.4, left.
    pose = np.eye(4)
    pose[:3, 3] = (0.5, 0.0, 3.0)
    args: dict[str, Any] = {
        "width": 1,
        "height": 1,
        "intrinsics": (10.0, 10.0, 0.5, 0.5),
        "camera_to_world": np.eye(4),
        "near": 0.1,
        "far": 5.0,
        "kinds": [K.BOX],
        "params": [(0.5, 0.5, 0.5)],
        "poses": [pose],
        "seg_ids": [3],
    }
    assert geometry.render_depth(**args)[1][0, 0] == 3
    assert geometry.render_depth(**args, pixel_offset=(0.4, 0.5))[1][0, 0] == -1


def ahead(z: float) -> np.ndarray:
    m = np.eye(4)
    m[2, 3] = z
    return m


GOOD: dict[str, Any] = {
    "width": 4,
    "height": 3,
    "intrinsics": (4.0, 4.0, 2.0, 1.5),
    "camera_to_world": np.eye(4),
    "near": 0.1,
    "far": 5.0,
    "kinds": [K.SPHERE, K.PLANE],
    "params": [(0.5, 0.0, 0.0), (0.0, 0.0, 0.0)],
    "poses": np.stack([ahead(3.0), ahead(4.0)]),
    "seg_ids": [1, 2],
}
SHEAR = np.eye(4)
SHEAR[0, 1] = 0.5

BAD: list[tuple[str, Any]] = [
    ("width", 0),
    ("height", -2),
    ("intrinsics", (4.0, 4.0, 2.0)),
    ("intrinsics", (0.0, 4.0, 2.0, 1.5)),
    ("intrinsics", (4.0, NAN, 2.0, 1.5)),
    ("camera_to_world", np.eye(3)),
    ("camera_to_world", SHEAR),
    ("near", 0.0),
    ("near", NAN),
    ("far", 0.1),
    ("far", INF),
    ("kinds", [K.SPHERE, 9]),
    ("kinds", [[0, 1]]),
    ("kinds", [1.0, 2.0]),
    ("params", np.zeros((2, 2))),
    ("params", [(-0.5, 0.0, 0.0), (0.0, 0.0, 0.0)]),
    ("params", [(0.5, 0.0, 0.0), (NAN, 0.0, 0.0)]),
    ("poses", np.zeros((2, 3, 4))),
    ("poses", np.stack([np.eye(4), SHEAR])),
    ("poses", np.stack([np.eye(4), np.full((4, 4), NAN)])),
    ("seg_ids", [1]),
    ("seg_ids", [1, 2**40]),
    ("pixel_offset", (0.5,)),
    ("pixel_offset", (NAN, 0.5)),
]


@pytest.mark.parametrize(("name", "value"), BAD)
def test_render_depth_names_bad_arguments(name: str, value: Any) -> None:
    geometry.render_depth(**GOOD)
    with pytest.raises(ValueError, match=rf"^{name}\b"):
        geometry.render_depth(**{**GOOD, name: value})


def test_poses_to_matrices_matches_pose_to_matrix() -> None:
    rng = np.random.default_rng(5)
    pos, quat = rng.normal(size=(6, 3)), rng.normal(size=(6, 4))
    m = geometry.poses_to_matrices(pos, quat)
    for i in range(6):
        np.testing.assert_allclose(m[i], geometry.pose_to_matrix(pos[i], quat[i]), atol=1e-15)
    with pytest.raises(ValueError, match=r"^quaternions\[1\]"):
        geometry.poses_to_matrices(pos[:2], [[0, 0, 0, 1], [0, 0, 0, 0]])
    with pytest.raises(ValueError, match=r"^quaternions"):
        geometry.poses_to_matrices(pos, quat[:5])


# --- RayScene -----------------------------------------------------------------------------


def moving_scene(
    seed: int,
) -> tuple[geometry.RayScene, list[Any], dict[str, Any], dict[str, Any]]:
    """A RayScene of `random_scene`'s primitives spread over 3 frames, the frames' random
    PyBullet poses, the camera, and `render_depth`'s arguments for the same primitives at
    the world poses NumPy composes."""
    rng = np.random.default_rng(seed)
    kinds, params, world0 = random_scene(rng, 9)
    frame_of = rng.integers(0, 3, len(kinds))
    # Frame poses near the identity, so that the scene stays in view.
    pos = rng.uniform(-0.3, 0.3, (3, 3))
    quat = Rotation.from_rotvec(rng.uniform(-0.2, 0.2, (3, 3))).as_quat()
    frames = geometry.poses_to_matrices(pos, quat)
    local = np.linalg.inv(frames)[frame_of] @ world0
    seg_ids = 100 + np.arange(len(kinds), dtype=np.int32)
    scene = geometry.RayScene(kinds, params, local, frame_of, seg_ids, 3)
    # As PyBullet hands them out: tuples of floats.
    poses = [(tuple(p), tuple(q)) for p, q in zip(pos, quat, strict=True)]
    camera = {
        "width": 40,
        "height": 30,
        "intrinsics": (36.0, 36.0, 20.0, 15.0),
        "camera_to_world": np.eye(4),
        "near": 0.1,
        "far": 8.0,
    }
    world = {"kinds": kinds, "params": params, "poses": frames[frame_of] @ local}
    return scene, poses, camera, {**world, "seg_ids": seg_ids}


@pytest.mark.parametrize("seed", range(3))
def test_ray_scene_renders_what_render_depth_does_at_the_composed_poses(seed: int) -> None:
    scene, poses, camera, world = moving_scene(seed)
    assert len(scene) == len(world["kinds"]) and scene.frames == 3
    depth, seg = scene.render(**camera, poses=poses)
    want_depth, want_seg = geometry.render_depth(**camera, **world)
    # The two compose the same rigid transforms in different orders of rounding: a pixel
    # exactly on a silhouette may flip, nothing more.
    same = seg == want_seg
    assert same.mean() > 0.995 and len(np.unique(seg)) > 3
    np.testing.assert_allclose(depth[same], want_depth[same], atol=1e-6)
    # Arrays do as well as tuples, and pixel_offset is the camera's.
    arrays = [(np.asarray(p), np.asarray(q)) for p, q in poses]
    np.testing.assert_array_equal(scene.render(**camera, poses=arrays)[1], seg)
    moved = scene.render(**camera, poses=poses, pixel_offset=(0.0, 1.0))[1]
    want = geometry.render_depth(**camera, **world, pixel_offset=(0.0, 1.0))
    assert (moved == want[1]).mean() > 0.995 and (moved != seg).any()


REST = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))


@pytest.mark.parametrize(
    ("message", "poses"),
    [
        (r"poses must hold one pose per frame \(3\), got 2", [REST, REST]),
        (r"poses must be a sequence", 3.0),
        (r"poses\[1\] must be a \(position", [REST, ((0, 0), (0, 0, 0, 1)), REST]),
        (r"poses\[0\] position must be finite", [((NAN, 0, 0), (0, 0, 0, 1)), REST, REST]),
        (
            r"poses\[2\] quaternion must have a non-zero norm",
            [REST, REST, ((0, 0, 0), (0, 0, 0, 0))],
        ),
        (r"poses\[1\] quaternion must be finite", [REST, ((0, 0, 0), (INF, 0, 0, 1)), REST]),
    ],
)
def test_ray_scene_names_bad_poses(message: str, poses: Any) -> None:
    scene, good, camera, _ = moving_scene(0)
    scene.render(**camera, poses=good)
    with pytest.raises(ValueError, match=rf"^{message}"):
        scene.render(**camera, poses=poses)


def test_ray_scene_names_bad_construction() -> None:
    kinds, params, seg_ids = [K.SPHERE, K.BOX], [(0.5, 0, 0), (0.2, 0.2, 0.2)], [1, 2]
    local = np.stack([ahead(3.0), ahead(4.0)])
    geometry.RayScene(kinds, params, local, [0, 1], seg_ids, 2)
    for frame_of, frames, name in [
        ([0, 2], 2, "frame_of"),
        ([0, -1], 2, "frame_of"),
        ([0], 2, "frame_of"),
        ([0, 0], -1, "frames"),
    ]:
        with pytest.raises(ValueError, match=rf"^{name}\b"):
            geometry.RayScene(kinds, params, local, frame_of, seg_ids, frames)
    with pytest.raises(ValueError, match=r"^local_poses\[1\]"):
        geometry.RayScene(kinds, params, np.stack([ahead(3.0), SHEAR]), [0, 1], seg_ids, 2)
    with pytest.raises(ValueError, match=r"^local_poses\b"):
        geometry.RayScene(kinds, params, local[:1], [0, 1], seg_ids, 2)
    scene = geometry.RayScene(kinds, params, local, [0, 1], seg_ids, 2)
    camera = {
        k: GOOD[k] for k in ("width", "height", "intrinsics", "camera_to_world", "near", "far")
    }
    for name, value in [("width", 0), ("camera_to_world", SHEAR), ("far", INF)]:
        with pytest.raises(ValueError, match=rf"^{name}\b"):
            scene.render(**{**camera, name: value}, poses=[((0, 0, 0), (0, 0, 0, 1))] * 2)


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
