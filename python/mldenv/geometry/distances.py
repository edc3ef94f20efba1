"""Link sampling, nearest points and distances to segments, capsules and bodies."""

from __future__ import annotations

from mldenv import _core
from mldenv.geometry._types import ArrayLike, FloatArray, IntArray

__all__ = [
    "DEFAULT_LINK_SAMPLES",
    "body_distances",
    "nearest_points",
    "nearest_points_per_cluster",
    "point_capsule_distance",
    "point_segment_distance",
    "sample_link",
    "sample_links",
]

#: Samples per mate link in the paper.
DEFAULT_LINK_SAMPLES = 100


def sample_link(start: ArrayLike, end: ArrayLike, n: int = DEFAULT_LINK_SAMPLES) -> FloatArray:
    """``n`` points uniformly spaced on the segment from ``start`` to ``end``.

    Args:
        start: (3,) first joint position.
        end: (3,) second joint position.
        n: number of samples, >= 2; both endpoints are included.

    Returns:
        (n, 3) float64 points, ``start`` first and ``end`` last.
    """
    return _core.sample_link(start, end, n)


def sample_links(starts: ArrayLike, ends: ArrayLike, n: int = DEFAULT_LINK_SAMPLES) -> FloatArray:
    """:func:`sample_link` for L links at once: (L, 3) starts and ends to (L, n, 3)."""
    return _core.sample_links(starts, ends, n)


def nearest_points(cloud: ArrayLike, queries: ArrayLike) -> tuple[FloatArray, FloatArray, IntArray]:
    """The nearest cloud point to each query, in one fused pass over the cloud.

    Args:
        cloud: (N, 3) points, N >= 1.
        queries: (Q, 3) query points (the arm's joints).

    Returns:
        ``(points (Q, 3), distances (Q,), indices (Q,))``; the lowest index wins a tie.
    """
    return _core.nearest_points(cloud, queries)


def nearest_points_per_cluster(
    cloud: ArrayLike, labels: ArrayLike, queries: ArrayLike
) -> tuple[FloatArray, FloatArray, IntArray]:
    """:func:`nearest_points` within each cluster of DBSCAN ``labels``.

    Args:
        cloud: (N, 3) points.
        labels: (N,) integer labels, -1 for noise (skipped), clusters numbered ``0..K-1``
            without gaps.
        queries: (Q, 3) query points.

    Returns:
        ``(points (K, Q, 3), distances (K, Q), indices (K, Q))``.
    """
    return _core.nearest_points(cloud, queries, labels)


def point_segment_distance(points: ArrayLike, a: ArrayLike, b: ArrayLike) -> FloatArray:
    """Distance of each of (N, 3) points to the segment ``a``-``b`` (parry3d, single
    precision: about 1e-6 m at cell scale). Returns (N,)."""
    return _core.point_segment_distance(points, a, b)


def point_capsule_distance(
    points: ArrayLike, a: ArrayLike, b: ArrayLike, radius: float
) -> FloatArray:
    """Signed distance of each of (N, 3) points to the capsule of ``radius`` around the
    segment ``a``-``b``: negative inside, zero on the surface. Returns (N,)."""
    return _core.point_capsule_distance(points, a, b, radius)


def body_distances(poses: ArrayLike, points: ArrayLike, capsules: ArrayLike) -> FloatArray:
    """Signed distance (P, N) from points to a body made of capsules, at each of its P
    rigid (4, 4) ``poses``: the least over the capsules of the distance to the capsule's
    surface, negative inside. ``points``: (N, 3) world points shared by every pose, or
    (P, N, 3), one set per pose; ``capsules``: (C, 7) rows of start (3), end (3) and
    radius in the body's frame. Double precision."""
    return _core.body_distances(poses, points, capsules)
