"""The ray-cast renderer: `geometry.render_depth` against a sphere-tracing oracle and by
hand, `RayScene` against `render_depth` at the poses NumPy composes, and `PinholeCamera`'s
checks."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from mldenv import geometry
from mldenv.geometry import PinholeCamera
from mldenv.geometry import PrimitiveKind as K

NAN, INF = float("nan"), float("inf")


def camera(
    w: int, h: int, k: tuple[float, ...], far: float, pixel_offset: Any = (0.5, 0.5)
) -> PinholeCamera:
    """A camera at the origin looking along +z, near plane 0.1 m."""
    return PinholeCamera(w, h, k, np.eye(4), 0.1, far, pixel_offset)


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
    depth, seg = geometry.render_depth(camera(w, h, k, far), kinds, params, poses, seg_ids)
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
        depth, seg = geometry.render_depth(camera(3, 3, k, 10.0), [kind], [prm], [ahead(3.0)], [7])
        assert depth[1, 1] == pytest.approx(want, abs=1e-6) and seg[1, 1] == 7
    # Nothing: far and -1 everywhere; a nearer ball hides a farther one, in either order.
    none = np.zeros(0, np.int64)
    depth, seg = geometry.render_depth(
        camera(3, 3, k, 10.0), none, np.zeros((0, 3)), np.zeros((0, 4, 4)), none
    )
    assert (depth == 10.0).all() and (seg == -1).all()
    for order in ([0, 1], [1, 0]):
        poses, ids = np.stack([ahead(2.0), ahead(4.0)])[order], np.array([1, 2])[order]
        depth, seg = geometry.render_depth(
            camera(3, 3, k, 10.0), [K.SPHERE] * 2, [(0.5, 0, 0)] * 2, poses, ids
        )
        assert depth[1, 1] == pytest.approx(1.5) and seg[1, 1] == 1


def test_pixel_offset_moves_the_sample_point() -> None:
    # A box edge at camera x = 0 in front of a 1 x 1 image with cx = 0.5: sampled at the
    # pixel's centre the ray passes at x = 0 (on the edge, inside); at offset 0.4, left.
    pose = np.eye(4)
    pose[:3, 3] = (0.5, 0.0, 3.0)
    box = {"kinds": [K.BOX], "params": [(0.5, 0.5, 0.5)], "poses": [pose], "seg_ids": [3]}
    centre = camera(1, 1, (10.0, 10.0, 0.5, 0.5), 5.0)
    assert geometry.render_depth(centre, **box)[1][0, 0] == 3
    moved = centre.with_pixel_offset((0.4, 0.5))
    assert moved.pixel_offset == (0.4, 0.5) and centre.pixel_offset == (0.5, 0.5)
    assert geometry.render_depth(moved, **box)[1][0, 0] == -1


def ahead(z: float) -> np.ndarray:
    m = np.eye(4)
    m[2, 3] = z
    return m


GOOD_CAMERA: dict[str, Any] = {
    "width": 4,
    "height": 3,
    "intrinsics": (4.0, 4.0, 2.0, 1.5),
    "camera_to_world": np.eye(4),
    "near": 0.1,
    "far": 5.0,
}
GOOD: dict[str, Any] = {
    "kinds": [K.SPHERE, K.PLANE],
    "params": [(0.5, 0.0, 0.0), (0.0, 0.0, 0.0)],
    "poses": np.stack([ahead(3.0), ahead(4.0)]),
    "seg_ids": [1, 2],
}
SHEAR = np.eye(4)
SHEAR[0, 1] = 0.5

BAD_CAMERA: list[tuple[str, Any]] = [
    ("width", 0),
    ("height", -2),
    ("width", 1 << 25),
    ("intrinsics", (4.0, 4.0, 2.0)),
    ("intrinsics", (0.0, 4.0, 2.0, 1.5)),
    ("intrinsics", (4.0, NAN, 2.0, 1.5)),
    ("camera_to_world", np.eye(3)),
    ("camera_to_world", SHEAR),
    ("near", 0.0),
    ("near", NAN),
    ("far", 0.1),
    ("far", INF),
    ("pixel_offset", (0.5,)),
    ("pixel_offset", (NAN, 0.5)),
]
BAD: list[tuple[str, Any]] = [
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
]


@pytest.mark.parametrize(("name", "value"), BAD_CAMERA)
def test_pinhole_camera_names_bad_arguments(name: str, value: Any) -> None:
    PinholeCamera(**GOOD_CAMERA)
    with pytest.raises(ValueError, match=rf"^{name}\b"):
        PinholeCamera(**{**GOOD_CAMERA, name: value})


def test_pinhole_camera_keeps_what_it_was_given() -> None:
    pose = geometry.pose_to_matrix([0.1, -0.2, 3.0], [0.0, 0.0, 0.3826834, 0.9238795])
    cam = PinholeCamera(4, 3, (4.0, 5.0, 2.0, 1.5), pose, 0.1, 5.0, (0.0, 1.0))
    assert (cam.width, cam.height, cam.near, cam.far) == (4, 3, 0.1, 5.0)
    assert cam.intrinsics == (4.0, 5.0, 2.0, 1.5) and cam.pixel_offset == (0.0, 1.0)
    np.testing.assert_allclose(cam.camera_to_world, pose, atol=1e-12)
    with pytest.raises(ValueError, match=r"^pixel_offset\b"):
        cam.with_pixel_offset((INF, 0.0))


@pytest.mark.parametrize(("name", "value"), BAD)
def test_render_depth_names_bad_arguments(name: str, value: Any) -> None:
    cam = PinholeCamera(**GOOD_CAMERA)
    geometry.render_depth(cam, **GOOD)
    with pytest.raises(ValueError, match=rf"^{name}\b"):
        geometry.render_depth(cam, **{**GOOD, name: value})


def test_render_takes_only_a_pinhole_camera() -> None:
    scene = geometry.RayScene([K.SPHERE], [(0.5, 0, 0)], [ahead(3.0)], [0], [1], 1)
    with pytest.raises(TypeError, match=r"^camera must be a PinholeCamera, got dict"):
        geometry.render_depth(GOOD_CAMERA, **GOOD)  # type: ignore[arg-type]
    with pytest.raises(TypeError, match=r"^camera must be a PinholeCamera"):
        scene.render(None, [((0, 0, 0), (0, 0, 0, 1))])  # type: ignore[arg-type]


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
) -> tuple[geometry.RayScene, list[Any], PinholeCamera, dict[str, Any]]:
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
    cam = camera(40, 30, (36.0, 36.0, 20.0, 15.0), 8.0)
    world = {"kinds": kinds, "params": params, "poses": frames[frame_of] @ local}
    return scene, poses, cam, {**world, "seg_ids": seg_ids}


@pytest.mark.parametrize("seed", range(3))
def test_ray_scene_renders_what_render_depth_does_at_the_composed_poses(seed: int) -> None:
    scene, poses, cam, world = moving_scene(seed)
    assert len(scene) == len(world["kinds"]) and scene.frames == 3
    depth, seg = scene.render(cam, poses)
    want_depth, want_seg = geometry.render_depth(cam, **world)
    # The two compose the same rigid transforms in different orders of rounding: a pixel
    # exactly on a silhouette may flip, nothing more.
    same = seg == want_seg
    assert same.mean() > 0.995 and len(np.unique(seg)) > 3
    np.testing.assert_allclose(depth[same], want_depth[same], atol=1e-6)
    # Arrays do as well as tuples, and pixel_offset is the camera's.
    arrays = [(np.asarray(p), np.asarray(q)) for p, q in poses]
    np.testing.assert_array_equal(scene.render(cam, arrays)[1], seg)
    corner = cam.with_pixel_offset((0.0, 1.0))
    moved = scene.render(corner, poses)[1]
    want = geometry.render_depth(corner, **world)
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
    scene, good, cam, _ = moving_scene(0)
    scene.render(cam, good)
    with pytest.raises(ValueError, match=rf"^{message}"):
        scene.render(cam, poses)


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
