"""Rigid transforms: PyBullet poses, matrices, and points into an arm's base frame."""

from __future__ import annotations

from mldenv import _core
from mldenv.geometry._types import ArrayLike, FloatArray

__all__ = [
    "invert_transform",
    "matrix_to_pose",
    "pose_to_matrix",
    "poses_to_matrices",
    "transform_points",
    "world_to_base",
]


def transform_points(transform: ArrayLike, points: ArrayLike) -> FloatArray:
    """Applies a rigid (4, 4) homogeneous transform to (N, 3) points.

    The transform must be rigid (orthonormal rotation with det +1, last row
    ``[0, 0, 0, 1]``): a scale or shear would silently change distances.
    """
    return _core.transform_points(transform, points)


def pose_to_matrix(position: ArrayLike, quaternion: ArrayLike) -> FloatArray:
    """The (4, 4) matrix of a PyBullet pose: ``position`` (3,) and ``quaternion`` (4,)
    in PyBullet's ``[x, y, z, w]`` order (normalised here)."""
    return _core.pose_to_matrix(position, quaternion)


def poses_to_matrices(positions: ArrayLike, quaternions: ArrayLike) -> FloatArray:
    """:func:`pose_to_matrix` for N poses at once: ``positions`` (N, 3) and ``quaternions``
    (N, 4), ``[x, y, z, w]``, to (N, 4, 4)."""
    return _core.poses_to_matrices(positions, quaternions)


def matrix_to_pose(transform: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """The PyBullet pose ``(position (3,), quaternion [x, y, z, w] (4,))`` of a rigid
    (4, 4) matrix."""
    return _core.matrix_to_pose(transform)


def invert_transform(transform: ArrayLike) -> FloatArray:
    """The inverse of a rigid (4, 4) transform."""
    return _core.invert_transform(transform)


def world_to_base(
    points: ArrayLike, base_position: ArrayLike, base_orientation: ArrayLike
) -> FloatArray:
    """World-frame (N, 3) points in the frame of a robot base at PyBullet pose
    ``(base_position (3,), base_orientation [x, y, z, w] (4,))``."""
    return _core.world_to_base(points, base_position, base_orientation)
