"""DBSCAN of point clouds into obstacles."""

from __future__ import annotations

from mldenv import _core
from mldenv.geometry._types import ArrayLike, IntArray

__all__ = [
    "dbscan",
]


def dbscan(points: ArrayLike, eps: float, min_samples: int) -> IntArray:
    """DBSCAN with exactly scikit-learn's semantics, on a parallel spatial grid.

    Args:
        points: (N, 3) coordinates, metres.
        eps: neighbourhood radius, > 0; ``|p - q| <= eps`` makes neighbours.
        min_samples: neighbours (the point itself included) that make a core point, >= 1.

    Returns:
        (N,) int64 labels: -1 for noise, ``0..K-1`` for clusters, numbered and assigned as
        ``sklearn.cluster.DBSCAN(eps=eps, min_samples=min_samples).fit_predict`` does, with
        distances summed coordinate by coordinate as its KD-tree sums them. (For inputs of
        11 points or fewer scikit-learn's default search switches to the expanded formula
        ``|x|^2 - 2 x.y + |y|^2``, which can round a pair at exactly ``eps`` the other way.)

    Raises:
        ValueError: points not (N, 3), not finite or beyond 1e150 m; ``eps`` not finite
            and > 0, or so small against the cloud's extent that the grid would need more
            than 2^50 cells per axis; ``min_samples < 1``.
    """
    return _core.dbscan(points, eps, min_samples)
