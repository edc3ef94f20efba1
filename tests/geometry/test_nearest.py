"""nearest_points, nearest_points_per_cluster and the segment/capsule distances against
NumPy brute force, SciPy's cKDTree and a closed-form projection."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial import cKDTree

from mldenv.geometry import (
    body_distances,
    nearest_points,
    nearest_points_per_cluster,
    point_capsule_distance,
    point_segment_distance,
)

# parry3d works in single precision.
F32_TOL = 1e-5


def squared_distances(cloud: np.ndarray, queries: np.ndarray) -> np.ndarray:
    """(Q, N) squared distances, summed x, y, z in that order."""
    d = cloud[None, :, :] - queries[:, None, :]
    return d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1] + d[..., 2] * d[..., 2]


def brute_nearest(cloud: np.ndarray, queries: np.ndarray):
    d2 = squared_distances(cloud, queries)
    idx = np.argmin(d2, axis=1)  # the first (lowest) index of the minimum
    return cloud[idx], np.sqrt(d2[np.arange(len(queries)), idx]), idx


def assert_nearest_equal(got, cloud: np.ndarray, queries: np.ndarray) -> None:
    pts, dist, idx = got
    want_pts, want_dist, want_idx = brute_nearest(cloud, queries)
    q = len(queries)
    assert pts.shape == (q, 3) and dist.shape == (q,) and idx.shape == (q,)
    assert pts.dtype == np.float64 and dist.dtype == np.float64 and idx.dtype == np.int64
    np.testing.assert_array_equal(idx, want_idx)
    np.testing.assert_array_equal(pts, want_pts)
    np.testing.assert_allclose(dist, want_dist, rtol=1e-14, atol=0)


@st.composite
def cloud_and_queries(draw: st.DrawFn, max_points: int = 300):
    seed = draw(st.integers(0, 2**32 - 1))
    n = draw(st.integers(1, max_points))
    q = draw(st.integers(1, 8))
    rng = np.random.default_rng(seed)
    if draw(st.booleans()):
        # A coarse lattice: duplicates and equidistant points make ties.
        cloud = rng.integers(-4, 5, size=(n, 3)) * 0.25
        queries = rng.integers(-4, 5, size=(q, 3)) * 0.125
    else:
        cloud = rng.uniform(-2.0, 2.0, size=(n, 3))
        queries = rng.uniform(-2.5, 2.5, size=(q, 3))
    return cloud, queries


@settings(max_examples=100)
@given(cq=cloud_and_queries())
def test_nearest_points_matches_brute_force(cq) -> None:
    cloud, queries = cq
    assert_nearest_equal(nearest_points(cloud, queries), cloud, queries)


def test_ties_go_to_the_lowest_index() -> None:
    cloud = np.array([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    pts, dist, idx = nearest_points(cloud, np.zeros((1, 3)))
    np.testing.assert_array_equal(idx, [0])
    np.testing.assert_array_equal(dist, [1.0])
    np.testing.assert_array_equal(pts, [[1.0, 0.0, 0.0]])


@pytest.fixture(scope="module")
def big_cloud() -> np.ndarray:
    # Over 100k points: the parallel path, in several chunks.
    return np.random.default_rng(42).uniform(-2.0, 2.0, size=(110_000, 3))


@pytest.mark.parametrize("q", range(1, 9))
def test_large_cloud_matches_brute_force(big_cloud: np.ndarray, q: int) -> None:
    queries = np.random.default_rng(100 + q).uniform(-2.5, 2.5, size=(q, 3))
    assert_nearest_equal(nearest_points(big_cloud, queries), big_cloud, queries)


def test_large_cloud_ties_across_chunks_go_to_lowest_index(big_cloud: np.ndarray) -> None:
    cloud = big_cloud.copy()
    target = np.array([0.123, -0.456, 0.789])
    # Copies in different parallel chunks, the lowest one in the middle of the cloud.
    for i in (109_999, 70_001, 33_000, 65_536, 98_304):
        cloud[i] = target
    queries = np.array([target, target + 1e-9, [5.0, 5.0, 5.0]])
    _, dist, idx = nearest_points(cloud, queries)
    assert idx[0] == 33_000 and dist[0] == 0.0
    assert idx[1] == 33_000
    assert_nearest_equal(nearest_points(cloud, queries), cloud, queries)


@pytest.mark.parametrize("q", [1, 4, 8])
def test_matches_ckdtree(big_cloud: np.ndarray, q: int) -> None:
    queries = np.random.default_rng(200 + q).uniform(-2.5, 2.5, size=(q, 3))
    want_dist, want_idx = cKDTree(big_cloud).query(queries)
    pts, dist, idx = nearest_points(big_cloud, queries)
    np.testing.assert_array_equal(idx, want_idx)
    np.testing.assert_allclose(dist, want_dist, rtol=1e-12)
    np.testing.assert_array_equal(pts, big_cloud[want_idx])


@settings(max_examples=50)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 2000), q=st.integers(1, 8))
def test_small_clouds_match_ckdtree(seed: int, n: int, q: int) -> None:
    rng = np.random.default_rng(seed)
    cloud = rng.uniform(-1.0, 1.0, size=(n, 3))
    queries = rng.uniform(-1.5, 1.5, size=(q, 3))
    want_dist, want_idx = cKDTree(cloud).query(queries)
    _, dist, idx = nearest_points(cloud, queries)
    np.testing.assert_array_equal(idx, want_idx)
    np.testing.assert_allclose(dist, want_dist, rtol=1e-12)


def test_zero_queries() -> None:
    pts, dist, idx = nearest_points(np.ones((5, 3)), np.zeros((0, 3)))
    assert pts.shape == (0, 3) and dist.shape == (0,) and idx.shape == (0,)


def test_input_layouts_give_same_result(big_cloud: np.ndarray) -> None:
    cloud = big_cloud[:5000].astype(np.float32).astype(np.float64)
    queries = np.random.default_rng(5).uniform(-2, 2, size=(4, 3))
    want = nearest_points(cloud, queries)
    for c in (
        cloud.astype(np.float32),
        np.asfortranarray(cloud),
        cloud.tolist(),
    ):
        got = nearest_points(c, queries.tolist())
        for g, w in zip(got, want, strict=True):
            np.testing.assert_array_equal(g, w)
    view = big_cloud[::2]
    assert_nearest_equal(nearest_points(view, queries), np.ascontiguousarray(view), queries)


def brute_per_cluster(cloud: np.ndarray, labels: np.ndarray, queries: np.ndarray):
    k = int(labels.max()) + 1 if len(labels) else 0
    pts = np.zeros((k, len(queries), 3))
    dist = np.zeros((k, len(queries)))
    idx = np.zeros((k, len(queries)), dtype=np.int64)
    for c in range(k):
        members = np.flatnonzero(labels == c)
        p, d, i = brute_nearest(cloud[members], queries)
        pts[c], dist[c], idx[c] = p, d, members[i]
    return pts, dist, idx


def assert_per_cluster_equal(got, cloud, labels, queries) -> None:
    want = brute_per_cluster(cloud, labels, queries)
    pts, dist, idx = got
    assert pts.shape == want[0].shape and dist.shape == want[1].shape
    assert idx.shape == want[2].shape and idx.dtype == np.int64
    np.testing.assert_array_equal(idx, want[2])
    np.testing.assert_array_equal(pts, want[0])
    np.testing.assert_allclose(dist, want[1], rtol=1e-14, atol=0)


def gapless_labels(rng: np.random.Generator, n: int, k: int) -> np.ndarray:
    """Labels in -1..k-1 in which every cluster that appears is renumbered without gaps."""
    raw = rng.integers(-1, k, size=n)
    ids = np.unique(raw[raw >= 0])
    out = np.full(n, -1, dtype=np.int64)
    out[raw >= 0] = np.searchsorted(ids, raw[raw >= 0])
    return out


@settings(max_examples=100)
@given(cq=cloud_and_queries(), k=st.integers(1, 6), seed=st.integers(0, 2**32 - 1))
def test_per_cluster_matches_brute_force(cq, k: int, seed: int) -> None:
    cloud, queries = cq
    labels = gapless_labels(np.random.default_rng(seed), len(cloud), k)
    got = nearest_points_per_cluster(cloud, labels, queries)
    assert_per_cluster_equal(got, cloud, labels, queries)


@pytest.mark.parametrize("q", [1, 4, 8])
def test_per_cluster_large_cloud(big_cloud: np.ndarray, q: int) -> None:
    rng = np.random.default_rng(7 + q)
    labels = gapless_labels(rng, len(big_cloud), 5)
    queries = rng.uniform(-2.5, 2.5, size=(q, 3))
    got = nearest_points_per_cluster(big_cloud, labels, queries)
    assert_per_cluster_equal(got, big_cloud, labels, queries)


def test_per_cluster_ties_across_chunks(big_cloud: np.ndarray) -> None:
    cloud = big_cloud.copy()
    labels = np.zeros(len(cloud), dtype=np.int64)
    labels[::3] = 1
    labels[1::7] = -1
    target = np.array([0.5, 0.5, 0.5])
    for i in (100_002, 66_000, 40_001, 99_999):
        cloud[i] = target
    got = nearest_points_per_cluster(cloud, labels, target[None])
    assert_per_cluster_equal(got, cloud, labels, target[None])


def test_per_cluster_all_noise_gives_no_clusters() -> None:
    pts, dist, idx = nearest_points_per_cluster(np.ones((4, 3)), [-1] * 4, np.zeros((4, 3)))
    assert pts.shape == (0, 4, 3) and dist.shape == (0, 4) and idx.shape == (0, 4)


def test_per_cluster_hand_worked() -> None:
    cloud = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 2.0], [0.0, 0.0, 0.5], [0.0, 0.0, -3.0]])
    labels = np.array([1, 0, -1, 1])
    pts, dist, idx = nearest_points_per_cluster(cloud, labels, [[0.0, 0.0, 0.0]])
    np.testing.assert_array_equal(idx, [[1], [0]])
    np.testing.assert_array_equal(dist, [[2.0], [1.0]])
    np.testing.assert_array_equal(pts, [[[0.0, 0.0, 2.0]], [[0.0, 0.0, 1.0]]])


def segment_distance(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ab = b - a
    denom = float(ab @ ab)
    t = np.zeros(len(points)) if denom == 0.0 else np.clip((points - a) @ ab / denom, 0, 1)
    closest = a + t[:, None] * ab
    return np.linalg.norm(points - closest, axis=1)


COORD = st.floats(-2.0, 2.0, allow_nan=False, allow_infinity=False)


@st.composite
def segment_case(draw: st.DrawFn):
    seed = draw(st.integers(0, 2**32 - 1))
    n = draw(st.integers(0, 200))
    rng = np.random.default_rng(seed)
    a = rng.uniform(-1.5, 1.5, 3)
    b = a.copy() if draw(st.integers(0, 9)) == 0 else rng.uniform(-1.5, 1.5, 3)
    return rng.uniform(-2.0, 2.0, size=(n, 3)), a, b


@settings(max_examples=100)
@given(case=segment_case())
def test_point_segment_distance_matches_projection(case) -> None:
    points, a, b = case
    got = point_segment_distance(points, a, b)
    assert got.dtype == np.float64 and got.shape == (len(points),)
    np.testing.assert_allclose(got, segment_distance(points, a, b), rtol=0, atol=F32_TOL)


@settings(max_examples=100)
@given(case=segment_case(), radius=st.floats(0.0, 1.0))
def test_point_capsule_distance_matches_projection(case, radius: float) -> None:
    points, a, b = case
    got = point_capsule_distance(points, a, b, radius)
    assert got.dtype == np.float64 and got.shape == (len(points),)
    want = segment_distance(points, a, b) - radius
    np.testing.assert_allclose(got, want, rtol=0, atol=F32_TOL)


def _random_pose(rng: np.random.Generator) -> np.ndarray:
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    pose = np.eye(4)
    pose[:3, :3] = q * np.sign(np.linalg.det(q))
    pose[:3, 3] = rng.uniform(-1, 1, 3)
    return pose


@pytest.mark.parametrize("per_pose", [False, True])
def test_body_distances_match_numpy(per_pose: bool) -> None:
    # The oracle: every capsule moved into the world, the float64 projection onto it.
    rng = np.random.default_rng(3)
    caps = np.hstack([rng.uniform(-0.5, 0.5, (5, 6)), rng.uniform(0.0, 0.2, (5, 1))])
    caps[2, 3:6] = caps[2, :3]  # a ball: a capsule of zero length
    poses = np.stack([_random_pose(rng) for _ in range(4)])
    points = rng.uniform(-1.5, 1.5, (4, 30, 3) if per_pose else (30, 3))
    got = body_distances(poses, points, caps)
    assert got.shape == (4, 30) and got.dtype == np.float64
    for k, pose in enumerate(poses):
        pts = points[k] if per_pose else points
        ends = caps[:, :6].reshape(-1, 2, 3) @ pose[:3, :3].T + pose[:3, 3]
        want = np.min(
            [segment_distance(pts, a, b) - r for (a, b), r in zip(ends, caps[:, 6], strict=True)],
            axis=0,
        )
        np.testing.assert_allclose(got[k], want, rtol=0, atol=1e-12)


def test_body_distances_name_a_bad_pose_and_radius() -> None:
    cap = [[0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.1]]
    sheared = np.eye(4)
    sheared[0, 1] = 0.5
    with pytest.raises(ValueError, match=r"poses\[1\] must be rigid"):
        body_distances(np.stack([np.eye(4), sheared]), np.zeros((1, 3)), cap)
    with pytest.raises(ValueError, match="radius of row 0 must be >= 0"):
        body_distances(np.eye(4)[None], np.zeros((1, 3)), [[0.0] * 6 + [-0.1]])
    assert body_distances(np.zeros((0, 4, 4)), np.zeros((2, 3)), cap).shape == (0, 2)


def test_segment_and_capsule_hand_worked() -> None:
    pts = np.array([[0.0, 1.0, 0.5], [0.0, 0.0, 2.0], [0.0, 0.0, -1.0], [0.3, 0.4, 0.7]])
    a, b = [0.0, 0.0, 0.0], [0.0, 0.0, 1.0]
    np.testing.assert_allclose(point_segment_distance(pts, a, b), [1, 1, 1, 0.5], atol=F32_TOL)
    np.testing.assert_allclose(
        point_capsule_distance(pts, a, b, 0.75), [0.25, 0.25, 0.25, -0.25], atol=F32_TOL
    )
    # On the surface: zero.
    np.testing.assert_allclose(point_capsule_distance(pts[:1], a, b, 1.0), [0.0], atol=F32_TOL)


@pytest.mark.parametrize("scale", [1e150, 1e200, 1e300])
def test_finite_far_cloud_gives_the_true_nearest_point(scale: float) -> None:
    # Squared distances overflow to inf, but the points are finite, so they are valid input:
    # the nearest one (index 1, at `scale` from the origin) must come back, or a ValueError.
    cloud = np.array([[0.0, 2.0 * scale, 0.0], [scale, 0.0, 0.0], [0.0, 0.0, -3.0 * scale]])
    queries = np.zeros((2, 3))
    try:
        pts, dist, idx = nearest_points(cloud, queries)
    except ValueError as e:
        assert "cloud" in str(e)
        return
    np.testing.assert_array_equal(idx, [1, 1])
    np.testing.assert_array_equal(pts, cloud[[1, 1]])
    assert (dist >= scale * (1 - 1e-12)).all()


@pytest.mark.parametrize("scale", [1e200])
def test_finite_far_cluster_gives_the_true_nearest_point(scale: float) -> None:
    cloud = np.array([[0.0, 2.0 * scale, 0.0], [scale, 0.0, 0.0], [0.0, 0.0, 0.5]])
    labels = np.array([0, 0, 1])
    try:
        pts, _, idx = nearest_points_per_cluster(cloud, labels, np.zeros((1, 3)))
    except ValueError as e:
        assert "cloud" in str(e)
        return
    np.testing.assert_array_equal(idx, [[1], [2]])
    np.testing.assert_array_equal(pts[:, 0], cloud[[1, 2]])
