"""obstacle_features / obstacle_features_batch against a NumPy brute-force pipeline."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from mldenv.geometry import ObstacleFeatures, obstacle_features, obstacle_features_batch

FIELDS = ObstacleFeatures._fields
TOL = 1e-12


def rigid(position, quaternion) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = Rotation.from_quat(quaternion).as_matrix()
    m[:3, 3] = position
    return m


def nearest_of(points: np.ndarray, joints: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per joint the nearest of `points` (lowest index on ties) and its distance."""
    d = points[None, :, :] - joints[:, None, :]
    d2 = d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1] + d[..., 2] * d[..., 2]
    idx = np.argmin(d2, axis=1)
    return points[idx], np.sqrt(d2[np.arange(len(joints)), idx])


def brute_features(
    joints,
    base_transform,
    cloud,
    labels,
    mate_links,
    k_max=8,
    weights=(0.25, 0.25, 0.25, 0.25),
    pad_value=0.0,
) -> dict[str, np.ndarray]:
    joints = np.asarray(joints, dtype=np.float64)
    cloud = np.asarray(cloud, dtype=np.float64).reshape(-1, 3)
    labels = np.asarray(labels, dtype=np.int64)
    mate_links = np.asarray(mate_links, dtype=np.float64)
    n_clusters = int(labels.max()) + 1 if labels.size and labels.max() >= 0 else 0
    obstacles = [nearest_of(cloud[labels == c], joints) for c in range(n_clusters)]
    obstacles += [nearest_of(link, joints) for link in mate_links]
    # D_min = w . d, summed in joint order.
    d_mins = [
        sum(float(w) * float(x) for w, x in zip(weights, d, strict=True)) for _, d in obstacles
    ]
    person_min = np.full(4, np.inf)
    for _, d in obstacles[:n_clusters]:
        person_min = np.minimum(person_min, d)
    mate_min = np.full(4, np.inf)
    for _, d in obstacles[n_clusters:]:
        mate_min = np.minimum(mate_min, d)
    # Keep the k_max smallest D_min (ties by obstacle id), then order them descending.
    kept = sorted(range(len(obstacles)), key=lambda i: (d_mins[i], i))[:k_max][::-1]
    world_to_base = np.linalg.inv(np.asarray(base_transform, dtype=np.float64))
    out = {
        "points": np.full((k_max, 4, 3), pad_value),
        "distances": np.full((k_max, 4), pad_value),
        "d_min": np.full(k_max, pad_value),
        "mask": np.zeros(k_max, dtype=bool),
        "sources": np.full(k_max, -1, dtype=np.int64),
        "joint_min_distances": np.minimum(person_min, mate_min),
        "person_min_distances": person_min,
        "mate_min_distances": mate_min,
        "n_obstacles": np.array(len(obstacles), dtype=np.int64),
    }
    for slot, oid in enumerate(kept):
        pts, d = obstacles[oid]
        out["points"][slot] = pts @ world_to_base[:3, :3].T + world_to_base[:3, 3]
        out["distances"][slot] = d
        out["d_min"][slot] = d_mins[oid]
        out["mask"][slot] = True
        out["sources"][slot] = oid
    return out


def assert_features_equal(got: ObstacleFeatures, want: dict[str, np.ndarray]) -> None:
    assert isinstance(got, ObstacleFeatures)
    for name in FIELDS:
        g, w = np.asarray(getattr(got, name)), want[name]
        assert g.shape == w.shape, name
    assert got.points.dtype == np.float64 and got.distances.dtype == np.float64
    assert got.d_min.dtype == np.float64 and got.mask.dtype == np.bool_
    assert got.sources.dtype == np.int64 and got.n_obstacles.dtype == np.int64
    np.testing.assert_array_equal(got.mask, want["mask"])
    np.testing.assert_array_equal(got.sources, want["sources"])
    np.testing.assert_array_equal(got.n_obstacles, want["n_obstacles"])
    # Distances are computed in the world frame: equal up to the last bits (a fused or
    # vectorised kernel may round differently); padding and inf exactly.
    np.testing.assert_allclose(got.distances, want["distances"], rtol=1e-13, atol=0)
    np.testing.assert_allclose(got.d_min, want["d_min"], rtol=1e-13, atol=0)
    for name in ("joint_min_distances", "person_min_distances", "mate_min_distances"):
        np.testing.assert_allclose(getattr(got, name), want[name], rtol=1e-13, atol=0)
    np.testing.assert_allclose(got.points, want["points"], rtol=0, atol=TOL)


def assert_features_identical(a: ObstacleFeatures, b: ObstacleFeatures) -> None:
    for name in FIELDS:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


JOINTS = np.array([[0.0, 0.0, 0.5], [0.5, 0.0, 1.0], [1.0, 0.0, 1.0], [1.2, 0.0, 0.8]])


def gapless_labels(rng: np.random.Generator, n: int, k: int) -> np.ndarray:
    raw = rng.integers(-1, k, size=n) if k else np.full(n, -1)
    ids = np.unique(raw[raw >= 0])
    out = np.full(n, -1, dtype=np.int64)
    out[raw >= 0] = np.searchsorted(ids, raw[raw >= 0])
    return out


def scenario(seed: int, n: int, k: int, n_links: int, samples: int):
    rng = np.random.default_rng(seed)
    joints = rng.uniform(-1.0, 1.5, size=(4, 3))
    base = rigid(rng.uniform(-2, 2, 3), Rotation.random(random_state=seed).as_quat())
    cloud = rng.uniform(-2.0, 2.0, size=(n, 3))
    labels = gapless_labels(rng, n, k)
    starts = rng.uniform(-2, 2, size=(n_links, 3))
    ends = rng.uniform(-2, 2, size=(n_links, 3))
    t = np.linspace(0.0, 1.0, samples)[None, :, None]
    links = starts[:, None, :] * (1 - t) + ends[:, None, :] * t
    return joints, base, cloud, labels, links.reshape(n_links, samples, 3)


@settings(max_examples=100)
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(0, 200),
    k=st.integers(0, 6),
    n_links=st.integers(0, 4),
    samples=st.integers(1, 20),
    k_max=st.integers(1, 10),
    weights=st.tuples(*[st.floats(0.0, 1.0)] * 4),
    pad_value=st.sampled_from([0.0, -1.0, 99.5]),
)
def test_matches_brute_force(seed, n, k, n_links, samples, k_max, weights, pad_value) -> None:
    joints, base, cloud, labels, links = scenario(seed, n, k, n_links, samples)
    got = obstacle_features(joints, base, cloud, labels, links, k_max, weights, pad_value)
    want = brute_features(joints, base, cloud, labels, links, k_max, weights, pad_value)
    assert_features_equal(got, want)


def test_hand_worked_person_cluster_and_mate_link() -> None:
    cloud = np.array([[1.0, 0.3, 1.0], [5.0, 5.0, 5.0], [9.0, 9.0, 9.0]])
    labels = np.array([0, 0, -1])
    z = np.linspace(0.0, 1.0, 100)
    link = np.stack([np.zeros(100), np.full(100, 3.0), z], axis=1)[None]
    f = obstacle_features(JOINTS, np.eye(4), cloud, labels, link, k_max=3)
    assert int(f.n_obstacles) == 2
    np.testing.assert_array_equal(f.mask, [True, True, False])
    # The mate link (source 1) is farther, so it comes first; the person last.
    np.testing.assert_array_equal(f.sources, [1, 0, -1])
    # Joint 3 at (1, 0, 1): nearest person point (1, 0.3, 1), 0.3 m away.
    assert f.distances[1, 2] == pytest.approx(0.3, abs=TOL)
    np.testing.assert_array_equal(f.points[1, 2], [1.0, 0.3, 1.0])
    # Joint 1 at (0, 0, 0.5): the nearest link samples are at z = 49/99 and 50/99.
    assert f.distances[0, 0] == pytest.approx(np.sqrt(9.0 + (0.5 - 49 / 99) ** 2), abs=TOL)
    assert f.joint_min_distances[2] == pytest.approx(0.3, abs=TOL)
    assert f.d_min[1] == pytest.approx(0.25 * f.distances[1].sum(), abs=TOL)
    np.testing.assert_array_equal(f.d_min[2], 0.0)
    assert_features_equal(f, brute_features(JOINTS, np.eye(4), cloud, labels, link, k_max=3))


@pytest.mark.parametrize(
    ("cloud", "labels"),
    [
        pytest.param(np.zeros((0, 3)), np.zeros(0, dtype=np.int64), id="empty-cloud"),
        pytest.param(np.ones((5, 3)), np.full(5, -1), id="all-noise"),
    ],
)
@pytest.mark.parametrize("pad_value", [0.0, -3.25])
def test_zero_obstacles(cloud, labels, pad_value: float) -> None:
    f = obstacle_features(
        JOINTS, np.eye(4), cloud, labels, np.zeros((0, 10, 3)), 4, pad_value=pad_value
    )
    assert int(f.n_obstacles) == 0
    assert f.n_obstacles.shape == ()
    assert not f.mask.any()
    np.testing.assert_array_equal(f.sources, [-1] * 4)
    np.testing.assert_array_equal(f.joint_min_distances, [np.inf] * 4)
    np.testing.assert_array_equal(f.points, np.full((4, 4, 3), pad_value))
    np.testing.assert_array_equal(f.distances, np.full((4, 4), pad_value))
    np.testing.assert_array_equal(f.d_min, np.full(4, pad_value))
    want = brute_features(
        JOINTS, np.eye(4), cloud, labels, np.zeros((0, 10, 3)), 4, pad_value=pad_value
    )
    assert_features_equal(f, want)


@pytest.mark.parametrize("k_max", [1, 2, 3, 5])
def test_truncation_keeps_the_closest(k_max: int) -> None:
    # Six single-point clusters along x at growing distance, in shuffled label order, and
    # two mate links.
    xs = np.array([6.0, 1.0, 9.0, 3.0, 1.5, 12.0])
    cloud = np.stack([xs, np.zeros(6), np.ones(6)], axis=1)
    labels = np.arange(6)
    links = np.array([[[0.0, 2.0, 1.0], [0.0, 2.5, 1.0]], [[0.0, 20.0, 0.0], [0.0, 21.0, 0.0]]])
    f = obstacle_features(JOINTS, np.eye(4), cloud, labels, links, k_max)
    want = brute_features(JOINTS, np.eye(4), cloud, labels, links, k_max)
    assert_features_equal(f, want)
    assert int(f.n_obstacles) == 8
    assert f.mask.all()
    # Closest last, ordered by D_min descending.
    assert (np.diff(f.d_min) <= 0).all()
    # Every obstacle counts in the per-joint minimum, kept or not.
    np.testing.assert_array_equal(f.joint_min_distances, want["joint_min_distances"])
    assert f.joint_min_distances[2] == pytest.approx(0.0, abs=TOL)


def test_truncation_drops_the_farthest_hand_worked() -> None:
    cloud = np.array([[1.0, 0.0, 1.0], [3.0, 0.0, 1.0], [6.0, 0.0, 1.0]])
    f = obstacle_features(JOINTS, np.eye(4), cloud, [0, 1, 2], np.zeros((0, 1, 3)), k_max=2)
    assert int(f.n_obstacles) == 3
    np.testing.assert_array_equal(f.sources, [1, 0])
    assert f.joint_min_distances[2] == pytest.approx(0.0, abs=TOL)


def test_ties_are_broken_by_obstacle_id() -> None:
    # Clusters 0, 1 and 2 hold the same point, and the single-sample mate link too: all four
    # obstacles have the same D_min. The closest-first order by id is 0, 1, 2, 3; keeping
    # three and reversing gives 2, 1, 0.
    p = [0.7, 0.2, 0.9]
    cloud = np.array([p, p, p, [5.0, 5.0, 5.0]])
    labels = np.array([0, 1, 2, -1])
    links = np.array([[p]])
    f = obstacle_features(JOINTS, np.eye(4), cloud, labels, links, k_max=3)
    np.testing.assert_array_equal(f.sources, [2, 1, 0])
    assert_features_equal(f, brute_features(JOINTS, np.eye(4), cloud, labels, links, k_max=3))
    f = obstacle_features(JOINTS, np.eye(4), cloud, labels, links, k_max=6)
    np.testing.assert_array_equal(f.sources, [3, 2, 1, 0, -1, -1])


def test_pad_value_fills_only_empty_slots() -> None:
    joints, base, cloud, labels, links = scenario(3, 50, 2, 1, 10)
    f = obstacle_features(joints, base, cloud, labels, links, k_max=6, pad_value=-7.5)
    n = int(f.n_obstacles)
    assert n == int(labels.max()) + 2
    assert f.mask[:n].all() and not f.mask[n:].any()
    np.testing.assert_array_equal(f.points[n:], -7.5)
    np.testing.assert_array_equal(f.distances[n:], -7.5)
    np.testing.assert_array_equal(f.d_min[n:], -7.5)
    np.testing.assert_array_equal(f.sources[n:], -1)
    assert (f.distances[:n] >= 0).all()
    assert_features_equal(f, brute_features(joints, base, cloud, labels, links, 6, pad_value=-7.5))


@pytest.mark.parametrize(
    "quaternion",
    [
        pytest.param([0.0, 0.0, 0.0, 1.0], id="identity"),
        pytest.param([0.0, 0.0, np.sqrt(0.5), np.sqrt(0.5)], id="yaw-90"),
        pytest.param([0.0, 0.0, 1.0, 0.0], id="yaw-180"),
        pytest.param([0.0, 1.0, 0.0, 0.0], id="pitch-180"),
        pytest.param([0.3, -0.2, 0.5, 0.8], id="general"),
    ],
)
def test_points_are_in_the_base_frame(quaternion) -> None:
    base = rigid([2.0, -1.0, 0.2], quaternion)
    base[:3, :3] = np.round(base[:3, :3], 15)
    cloud = np.array([[1.0, 0.3, 1.0], [0.2, -0.4, 0.1]])
    f = obstacle_features(JOINTS, base, cloud, [0, 1], np.zeros((0, 1, 3)))
    inv = np.linalg.inv(base)
    for slot, src in enumerate(f.sources[f.mask]):
        nearest = nearest_of(cloud[[src]], JOINTS)[0]
        want = nearest @ inv[:3, :3].T + inv[:3, 3]
        np.testing.assert_allclose(f.points[slot], want, rtol=0, atol=TOL)
    assert_features_equal(f, brute_features(JOINTS, base, cloud, [0, 1], np.zeros((0, 1, 3))))


def test_far_cloud_point_does_not_break_the_pipeline() -> None:
    # A finite point far enough that its squared distance overflows: cluster 1 must still
    # be an obstacle with its (only) point as nearest, or the call must raise ValueError.
    cloud = np.array([[1.0, 0.3, 1.0], [1e200, 0.0, 0.0]])
    try:
        f = obstacle_features(JOINTS, np.eye(4), cloud, [0, 1], np.zeros((0, 1, 3)))
    except ValueError as e:
        assert "cloud" in str(e)
        return
    assert int(f.n_obstacles) == 2
    slot = int(np.flatnonzero(f.sources == 1)[0])
    np.testing.assert_array_equal(f.points[slot], np.tile([1e200, 0.0, 0.0], (4, 1)))


def batch_scenario(seed: int, sizes: list[int], n_links: int, samples: int):
    rng = np.random.default_rng(seed)
    b = len(sizes)
    joints = rng.uniform(-1.0, 1.5, size=(b, 4, 3))
    bases = np.stack(
        [
            rigid(rng.uniform(-2, 2, 3), Rotation.random(random_state=seed + e).as_quat())
            for e in range(b)
        ]
    )
    cloud = rng.uniform(-2.0, 2.0, size=(sum(sizes), 3))
    labels = np.concatenate(
        [gapless_labels(rng, n, int(rng.integers(0, 5))) for n in sizes]
    ).astype(np.int64)
    offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
    links = rng.uniform(-2.0, 2.0, size=(b, n_links, samples, 3))
    return joints, bases, cloud, labels, offsets, links


@pytest.mark.parametrize(
    ("seed", "sizes", "n_links", "samples", "k_max"),
    [
        (0, [30, 0, 100, 1, 55], 2, 10, 4),
        (1, [0], 0, 5, 8),
        (2, [0, 0, 0], 3, 1, 2),
        (3, [200, 150, 0, 10, 80, 5, 60, 1], 1, 100, 8),
        (4, [40, 40], 0, 1, 1),
    ],
)
def test_batch_equals_per_env(seed, sizes, n_links, samples, k_max) -> None:
    joints, bases, cloud, labels, offsets, links = batch_scenario(seed, sizes, n_links, samples)
    weights = (0.1, 0.4, 0.2, 0.3)
    got = obstacle_features_batch(
        joints, bases, cloud, labels, offsets, links, k_max, weights, pad_value=-2.0
    )
    b = len(sizes)
    assert got.points.shape == (b, k_max, 4, 3)
    assert got.distances.shape == (b, k_max, 4)
    assert got.d_min.shape == got.mask.shape == got.sources.shape == (b, k_max)
    assert got.joint_min_distances.shape == (b, 4)
    assert got.n_obstacles.shape == (b,)
    for e in range(b):
        lo, hi = offsets[e], offsets[e + 1]
        args = (joints[e], bases[e], cloud[lo:hi], labels[lo:hi], links[e], k_max, weights, -2.0)
        single = obstacle_features(*args)
        env = ObstacleFeatures(*(getattr(got, name)[e] for name in FIELDS))
        assert_features_identical(env, single)
        assert_features_equal(env, brute_features(*args))


def test_input_layouts_give_same_features() -> None:
    joints, base, cloud, labels, links = scenario(8, 120, 3, 2, 7)
    cloud = cloud.astype(np.float32).astype(np.float64)
    want = obstacle_features(joints, base, cloud, labels, links)
    variants = [
        (joints.tolist(), base.tolist(), cloud.tolist(), labels.tolist(), links.tolist()),
        (joints, base, cloud.astype(np.float32), labels.astype(np.int32), links),
        (
            np.asfortranarray(joints),
            np.asfortranarray(base),
            np.asfortranarray(cloud),
            labels,
            np.asfortranarray(links),
        ),
        (joints, base, np.repeat(cloud, 2, axis=0)[::2], np.repeat(labels, 2)[::2], links),
    ]
    for v in variants:
        assert_features_identical(obstacle_features(*v), want)
