"""Frames against SciPy's Rotation (scalar-last [x, y, z, w], as PyBullet) and NumPy."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.spatial.transform import Rotation

from mldenv.geometry import (
    axis_frame,
    invert_transform,
    matrix_to_pose,
    pose_to_matrix,
    transform_points,
    world_to_base,
)

TOL = 1e-12

TRANSLATION = arrays(
    np.float64, (3,), elements=st.floats(-10.0, 10.0, allow_nan=False, allow_infinity=False)
)
# Any non-degenerate quaternion, deliberately unnormalised.
QUATERNION = arrays(
    np.float64, (4,), elements=st.floats(-3.0, 3.0, allow_nan=False, allow_infinity=False)
).filter(lambda q: np.linalg.norm(q) > 1e-3)


def scipy_matrix(position: np.ndarray, quaternion: np.ndarray) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = Rotation.from_quat(quaternion).as_matrix()  # scalar-last [x, y, z, w]
    m[:3, 3] = position
    return m


def random_rigid(seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return scipy_matrix(rng.uniform(-5, 5, 3), Rotation.random(random_state=seed).as_quat())


@settings(max_examples=100)
@given(position=TRANSLATION, quaternion=QUATERNION)
def test_pose_to_matrix_matches_scipy(position: np.ndarray, quaternion: np.ndarray) -> None:
    got = pose_to_matrix(position, quaternion)
    assert got.dtype == np.float64 and got.shape == (4, 4)
    np.testing.assert_allclose(got, scipy_matrix(position, quaternion), rtol=0, atol=TOL)
    np.testing.assert_array_equal(got[3], [0.0, 0.0, 0.0, 1.0])


def test_quarter_turn_about_z() -> None:
    s = np.sqrt(0.5)
    m = pose_to_matrix([1.0, 2.0, 3.0], [0.0, 0.0, s, s])
    want = np.array([[0, -1, 0, 1], [1, 0, 0, 2], [0, 0, 1, 3], [0, 0, 0, 1]], dtype=float)
    np.testing.assert_allclose(m, want, atol=TOL)
    np.testing.assert_allclose(transform_points(m, [[1.0, 0.0, 0.0]]), [[1.0, 3.0, 3.0]], atol=TOL)


@pytest.mark.parametrize("scale", [1e-6, 1e-3, 0.5, 2.0, 1e3, 1e6, 1e100, 1e200])
def test_quaternion_is_normalised_at_any_scale(scale: float) -> None:
    # The docstring says the quaternion is normalised here: any finite non-zero multiple of
    # a unit quaternion names the same rotation.
    q = Rotation.from_euler("xyz", [0.3, -1.1, 2.0]).as_quat()
    got = pose_to_matrix([0.5, -0.5, 1.0], q * scale)
    np.testing.assert_allclose(got, scipy_matrix(np.array([0.5, -0.5, 1.0]), q), atol=TOL)


@settings(max_examples=100)
@given(position=TRANSLATION, quaternion=QUATERNION)
def test_matrix_to_pose_round_trip(position: np.ndarray, quaternion: np.ndarray) -> None:
    m = scipy_matrix(position, quaternion)
    pos, quat = matrix_to_pose(m)
    assert pos.shape == (3,) and quat.shape == (4,)
    assert pos.dtype == np.float64 and quat.dtype == np.float64
    np.testing.assert_allclose(pos, position, rtol=0, atol=TOL)
    unit = quaternion / np.linalg.norm(quaternion)
    np.testing.assert_allclose(np.linalg.norm(quat), 1.0, atol=TOL)
    # q and -q are the same rotation.
    sign = 1.0 if float(quat @ unit) >= 0 else -1.0
    np.testing.assert_allclose(sign * quat, unit, rtol=0, atol=1e-9)
    np.testing.assert_allclose(pose_to_matrix(pos, quat), m, rtol=0, atol=TOL)


@settings(max_examples=100)
@given(position=TRANSLATION, quaternion=QUATERNION)
def test_invert_transform_matches_numpy(position: np.ndarray, quaternion: np.ndarray) -> None:
    m = scipy_matrix(position, quaternion)
    got = invert_transform(m)
    assert got.shape == (4, 4) and got.dtype == np.float64
    np.testing.assert_allclose(got, np.linalg.inv(m), rtol=0, atol=1e-11)
    np.testing.assert_allclose(got @ m, np.eye(4), rtol=0, atol=1e-11)


@settings(max_examples=100)
@given(
    position=TRANSLATION,
    quaternion=QUATERNION,
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(0, 50),
)
def test_transform_points_matches_numpy(
    position: np.ndarray, quaternion: np.ndarray, seed: int, n: int
) -> None:
    m = scipy_matrix(position, quaternion)
    pts = np.random.default_rng(seed).uniform(-5, 5, size=(n, 3))
    got = transform_points(m, pts)
    assert got.shape == (n, 3) and got.dtype == np.float64
    np.testing.assert_allclose(got, pts @ m[:3, :3].T + m[:3, 3], rtol=0, atol=1e-11)


@pytest.mark.parametrize("seed", [0, 1])
def test_transform_points_large_cloud(seed: int) -> None:
    # More points than one parallel chunk holds.
    m = random_rigid(seed)
    pts = np.random.default_rng(seed).uniform(-3, 3, size=(70_000, 3))
    np.testing.assert_allclose(
        transform_points(m, pts), pts @ m[:3, :3].T + m[:3, 3], rtol=0, atol=1e-11
    )


def test_transform_points_keeps_distances() -> None:
    m = random_rigid(3)
    pts = np.random.default_rng(3).uniform(-1, 1, size=(20, 3))
    moved = transform_points(m, pts)
    d0 = np.linalg.norm(pts[:, None] - pts[None], axis=-1)
    d1 = np.linalg.norm(moved[:, None] - moved[None], axis=-1)
    np.testing.assert_allclose(d1, d0, atol=1e-12)


@settings(max_examples=100)
@given(
    position=TRANSLATION,
    quaternion=QUATERNION,
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(0, 40),
)
def test_world_to_base_equals_inverse_pose_transform(
    position: np.ndarray, quaternion: np.ndarray, seed: int, n: int
) -> None:
    pts = np.random.default_rng(seed).uniform(-5, 5, size=(n, 3))
    got = world_to_base(pts, position, quaternion)
    assert got.shape == (n, 3) and got.dtype == np.float64
    via_matrix = transform_points(invert_transform(pose_to_matrix(position, quaternion)), pts)
    np.testing.assert_allclose(got, via_matrix, rtol=0, atol=1e-11)
    r = Rotation.from_quat(quaternion).as_matrix()
    np.testing.assert_allclose(got, (pts - position) @ r, rtol=0, atol=1e-11)


def test_world_to_base_hand_worked() -> None:
    # A base at (2, 0, 0.5) after a half turn about z faces -x: a world point 1 m in front
    # of it is at +x in the base frame, and the base origin maps to zero.
    pts = np.array([[2.0, 0.0, 0.5], [1.0, 0.0, 0.5]])
    got = world_to_base(pts, [2.0, 0.0, 0.5], [0.0, 0.0, 1.0, 0.0])
    np.testing.assert_allclose(got, [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]], atol=TOL)


@pytest.mark.parametrize(
    "convert",
    [
        pytest.param(lambda a: a.tolist(), id="list"),
        pytest.param(np.asfortranarray, id="fortran"),
        pytest.param(lambda a: np.repeat(a, 2, axis=0)[::2], id="view"),
        pytest.param(lambda a: a.astype(np.float32), id="float32"),
    ],
)
def test_transform_input_layouts(convert) -> None:
    m = random_rigid(9).astype(np.float32).astype(np.float64)
    pts = np.random.default_rng(9).uniform(-1, 1, size=(10, 3)).astype(np.float32)
    pts = pts.astype(np.float64)
    # A float32 copy of a rigid matrix is only rigid to about 1e-7, within tolerance.
    want = pts @ m[:3, :3].T + m[:3, 3]
    np.testing.assert_allclose(transform_points(convert(m), convert(pts)), want, atol=1e-6)


@pytest.mark.parametrize(
    "quaternion",
    [
        pytest.param([1.0, 0.0, 0.0, 0.0], id="x"),
        pytest.param([0.0, 1.0, 0.0, 0.0], id="y"),
        pytest.param([0.0, 0.0, 1.0, 0.0], id="z"),
        pytest.param([1.0, 1.0, 0.0, 0.0], id="xy"),
    ],
)
def test_exact_half_turns(quaternion: list[float]) -> None:
    # Half turns give exactly symmetric rotation matrices such as diag(-1, 1, -1).
    m = scipy_matrix(np.array([0.5, -1.0, 2.0]), np.array(quaternion))
    m[:3, :3] = np.round(m[:3, :3], 12)  # exact 0 and +-1 entries
    pts = np.array([[1.0, 2.0, 3.0], [-0.3, 0.2, 0.7]])
    want = pts @ m[:3, :3].T + m[:3, 3]
    np.testing.assert_allclose(transform_points(m, pts), want, rtol=0, atol=TOL)
    np.testing.assert_allclose(invert_transform(m), np.linalg.inv(m), rtol=0, atol=TOL)
    pos, quat = matrix_to_pose(m)
    np.testing.assert_allclose(pose_to_matrix(pos, quat), m, rtol=0, atol=TOL)
    np.testing.assert_allclose(pose_to_matrix(m[:3, 3], quaternion), m, rtol=0, atol=TOL)


@given(
    st.lists(st.floats(-10, 10, allow_nan=False), min_size=3, max_size=3).filter(
        lambda v: np.linalg.norm(v) > 1e-3
    )
)
def test_axis_frame_is_orthonormal_and_right_handed(axis: list[float]) -> None:
    f = axis_frame(axis)
    np.testing.assert_allclose(f @ f.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(f) == pytest.approx(1.0)
    np.testing.assert_allclose(f[0], np.asarray(axis) / np.linalg.norm(axis), atol=1e-12)
