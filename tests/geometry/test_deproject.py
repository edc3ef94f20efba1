"""The Rust de-projection against a NumPy oracle of the pinhole model."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from mldenv import geometry


def oracle(depth, k, pose, max_depth, lower, upper, offset=(0.5, 0.5)):  # type: ignore[no-untyped-def]
    h, w = depth.shape
    fx, fy, cx, cy = k
    rows, cols = np.mgrid[0:h, 0:w]
    z = depth.reshape(-1)
    cam = np.column_stack(
        [
            (cols.reshape(-1) + offset[0] - cx) * z / fx,
            (rows.reshape(-1) + offset[1] - cy) * z / fy,
            z,
        ]
    )
    with np.errstate(invalid="ignore"):
        world = cam @ pose[:3, :3].T + pose[:3, 3]
        ok = np.isfinite(z) & (z > 0) & (z < max_depth)
        ok &= np.all((world >= lower) & (world <= upper), axis=1)
    pix = np.flatnonzero(ok)
    return pix, cam[pix], world[pix]


def random_pose(rng: np.random.Generator) -> np.ndarray:
    pose = np.eye(4)
    pose[:3, :3] = Rotation.random(random_state=rng).as_matrix()
    pose[:3, 3] = rng.uniform(-2, 2, 3)
    return pose


@pytest.mark.parametrize(("w", "h"), [(7, 5), (160, 120), (640, 480)])
def test_matches_the_pinhole_oracle(w: int, h: int) -> None:
    rng = np.random.default_rng(w)
    depth = rng.uniform(0.2, 6.0, (h, w))
    # Pixels without a return, as sensors write them.
    holes = rng.choice(depth.size, depth.size // 10, replace=False)
    depth.reshape(-1)[holes] = rng.choice([0.0, -1.0, np.nan, np.inf], len(holes))
    k = (w * 0.9, w * 0.9, w / 2, h / 2)
    pose = random_pose(rng)
    lower, upper = np.array([-3.0, -3.0, -1.0]), np.array([3.0, 3.0, 2.0])
    pix, cam, world = geometry.deproject(depth, k, pose, 5.0, lower, upper)
    want = oracle(depth, k, pose, 5.0, lower, upper)
    np.testing.assert_array_equal(pix, want[0])
    np.testing.assert_allclose(cam, want[1], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(world, want[2], rtol=1e-12, atol=1e-12)
    assert 0 < len(pix) < depth.size


@pytest.mark.parametrize("offset", [(0.0, 1.0), (0.0, 0.0), (0.25, 0.8)])
def test_pixel_offset_moves_the_sampled_point(offset: tuple[float, float]) -> None:
    rng = np.random.default_rng(3)
    depth = rng.uniform(0.2, 6.0, (120, 160))
    k = (144.0, 144.0, 80.0, 60.0)
    pose = random_pose(rng)
    lower, upper = np.full(3, -50.0), np.full(3, 50.0)
    pix, cam, world = geometry.deproject(depth, k, pose, 10.0, lower, upper, offset)
    want = oracle(depth, k, pose, 10.0, lower, upper, offset)
    np.testing.assert_array_equal(pix, want[0])
    np.testing.assert_allclose(cam, want[1], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(world, want[2], rtol=1e-12, atol=1e-12)


def test_float32_depth_and_empty_results() -> None:
    depth = np.full((3, 4), 2.0, np.float32)
    pix, cam, world = geometry.deproject(depth, (10, 10, 2, 1.5), np.eye(4), 1.0, [-9] * 3, [9] * 3)
    assert pix.shape == (0,) and cam.shape == (0, 3) and world.shape == (0, 3)
    pix, *_ = geometry.deproject(depth, (10, 10, 2, 1.5), np.eye(4), 3.0, [-9] * 3, [9] * 3)
    np.testing.assert_array_equal(pix, np.arange(12))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"depth": np.ones((3, 4, 1))}, "depth"),
        ({"depth": np.array(["a"] * 12).reshape(3, 4)}, "depth"),
        ({"intrinsics": (1.0, 1.0, 0.0)}, "intrinsics"),
        ({"intrinsics": (0.0, 1.0, 0.0, 0.0)}, "intrinsics"),
        ({"intrinsics": (np.nan, 1.0, 0.0, 0.0)}, "intrinsics"),
        ({"camera_to_world": np.diag([2.0, 1.0, 1.0, 1.0])}, "camera_to_world"),
        ({"camera_to_world": np.eye(3)}, "camera_to_world"),
        ({"max_depth": 0.0}, "max_depth"),
        ({"lower": (0.0, 0.0, 5.0)}, "lower"),
        ({"upper": (1.0, 1.0)}, "upper"),
        ({"lower": (np.nan, 0.0, 0.0)}, "lower"),
    ],
)
def test_bad_arguments_are_named(kwargs: dict, match: str) -> None:
    args = {
        "depth": np.ones((3, 4)),
        "intrinsics": (10.0, 10.0, 2.0, 1.5),
        "camera_to_world": np.eye(4),
        "max_depth": 5.0,
        "lower": (-1.0, -1.0, -1.0),
        "upper": (1.0, 1.0, 2.0),
    } | kwargs
    with pytest.raises(ValueError, match=match):
        geometry.deproject(**args)
