"""mldenv.geometry.dbscan against scikit-learn's DBSCAN: identical label arrays.

scikit-learn picks its neighbour search by input size: with its default ``n_neighbors=5``
and ``algorithm="auto"``, inputs of up to 11 points go through the brute-force search
(distances by the ``|x|^2 - 2 x.y + |y|^2`` expansion), larger ones through the KD-tree
(distances summed coordinate by coordinate). Away from exact ``|p - q| == eps`` ties the
two agree; on the lattice clouds below, built to produce such ties, inputs of fewer than
12 points are compared with ``algorithm="kd_tree"`` and larger ones with the default.
``test_tiny_exact_tie_follows_the_summed_squares`` pins the one documented difference.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial import cKDTree
from sklearn.cluster import DBSCAN

from mldenv.geometry import dbscan

LATTICE = 0.05
# Below this many points scikit-learn's default search is brute force (see the docstring).
SKLEARN_TREE_MIN_POINTS = 12


def sklearn_labels(
    points: npt.ArrayLike, eps: float, min_samples: int, algorithm: str = "auto"
) -> np.ndarray:
    pts = np.asarray(points, dtype=np.float64)
    return DBSCAN(eps=eps, min_samples=min_samples, algorithm=algorithm).fit_predict(pts)


def assert_same_labels(got: np.ndarray, want: np.ndarray) -> None:
    assert got.dtype == np.int64
    assert got.shape == want.shape
    np.testing.assert_array_equal(got, want)


def blobs(seed: int, n_blobs: int, per_blob: int, spread: float, n_noise: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    centers = rng.uniform(-2.0, 2.0, size=(n_blobs, 3))
    members = centers[rng.integers(0, n_blobs, size=n_blobs * per_blob)]
    pts = members + rng.normal(0.0, spread, size=members.shape)
    noise = rng.uniform(-2.5, 2.5, size=(n_noise, 3))
    out = np.concatenate([pts, noise])
    return out[rng.permutation(len(out))]


@pytest.mark.parametrize(
    ("seed", "n_blobs", "per_blob", "spread", "n_noise", "eps", "min_samples"),
    [
        (0, 3, 40, 0.05, 20, 0.05, 5),
        (1, 3, 40, 0.05, 20, 0.1, 3),
        (2, 5, 60, 0.05, 50, 0.06, 6),
        (3, 4, 100, 0.03, 100, 0.02, 4),
        (4, 2, 200, 0.2, 30, 0.3, 20),
        (5, 8, 400, 0.08, 300, 0.06, 8),
        (6, 10, 300, 0.05, 500, 0.04, 6),
        (7, 6, 500, 0.15, 200, 0.1, 15),
    ],
)
def test_random_blobs_match_sklearn(
    seed: int,
    n_blobs: int,
    per_blob: int,
    spread: float,
    n_noise: int,
    eps: float,
    min_samples: int,
) -> None:
    pts = blobs(seed, n_blobs, per_blob, spread, n_noise)
    want = sklearn_labels(pts, eps, min_samples)
    # The cases must exercise clusters and noise, or they would test little.
    assert want.max() >= 1
    assert (want == -1).any()
    assert_same_labels(dbscan(pts, eps, min_samples), want)


@st.composite
def lattice_clouds(draw: st.DrawFn, min_size: int, max_size: int) -> np.ndarray:
    # A small side makes duplicates common; a large one spreads points into noise.
    side = draw(st.sampled_from([3, 6, 12, 40]))
    coords = st.tuples(*[st.integers(0, side - 1)] * 3)
    rows = draw(st.lists(coords, min_size=min_size, max_size=max_size))
    return np.array(rows, dtype=np.float64).reshape(-1, 3) * LATTICE


ARBITRARY_EPS = st.floats(0.02, 0.6, allow_nan=False, allow_infinity=False)
LATTICE_EPS = st.integers(1, 7).map(lambda k: k * LATTICE)
MIN_SAMPLES = st.integers(1, 7)


@settings(max_examples=100)
@given(
    pts=lattice_clouds(SKLEARN_TREE_MIN_POINTS, 150),
    eps=st.one_of(ARBITRARY_EPS, LATTICE_EPS),
    min_samples=MIN_SAMPLES,
)
def test_lattice_clouds_match_sklearn(pts: np.ndarray, eps: float, min_samples: int) -> None:
    assert_same_labels(dbscan(pts, eps, min_samples), sklearn_labels(pts, eps, min_samples))


@settings(max_examples=60)
@given(pts=lattice_clouds(SKLEARN_TREE_MIN_POINTS, 150), k=st.integers(1, 7), ms=MIN_SAMPLES)
def test_lattice_clouds_with_lattice_eps_match_sklearn(pts: np.ndarray, k: int, ms: int) -> None:
    eps = k * LATTICE
    assert_same_labels(dbscan(pts, eps, ms), sklearn_labels(pts, eps, ms))


@settings(max_examples=60)
@given(
    pts=lattice_clouds(1, SKLEARN_TREE_MIN_POINTS - 1),
    eps=st.one_of(ARBITRARY_EPS, LATTICE_EPS),
    min_samples=MIN_SAMPLES,
)
def test_small_lattice_clouds_match_sklearn_kd_tree(
    pts: np.ndarray, eps: float, min_samples: int
) -> None:
    want = sklearn_labels(pts, eps, min_samples, algorithm="kd_tree")
    assert_same_labels(dbscan(pts, eps, min_samples), want)


@settings(max_examples=40)
@given(pts=lattice_clouds(SKLEARN_TREE_MIN_POINTS, 120), ms=st.integers(1, 5))
def test_far_from_origin_matches_sklearn(pts: np.ndarray, ms: int) -> None:
    shifted = pts + 1000.125
    assert_same_labels(dbscan(shifted, 0.13, ms), sklearn_labels(shifted, 0.13, ms))


@settings(max_examples=50)
@given(
    n=st.integers(1, SKLEARN_TREE_MIN_POINTS - 1),
    seed=st.integers(0, 2**32 - 1),
    eps=st.floats(0.05, 1.0),
    ms=st.integers(1, 4),
)
def test_small_random_clouds_match_sklearn_default(n: int, seed: int, eps: float, ms: int) -> None:
    # Continuous coordinates: exact eps ties have probability zero, so the default
    # (brute-force) search of scikit-learn must agree too.
    pts = np.random.default_rng(seed).uniform(0.0, 1.0, size=(n, 3))
    assert_same_labels(dbscan(pts, eps, ms), sklearn_labels(pts, eps, ms))


def test_tiny_exact_tie_follows_the_summed_squares() -> None:
    # |p - q| is 0.25 up to rounding. mldenv sums squared coordinate differences, as
    # scikit-learn's KD-tree does; exact rational arithmetic puts the pair beyond eps too.
    # scikit-learn's default search for <= 11 points (the expanded formula) rounds it the
    # other way: the documented exception.
    from fractions import Fraction

    pts = np.array([[0.05, 0.05, 0.05], [0.05, 0.2, 0.25]])
    exact = sum((Fraction(a) - Fraction(b)) ** 2 for a, b in zip(pts[0], pts[1], strict=True))
    assert exact > Fraction(0.25) ** 2
    labels = dbscan(pts, 0.25, 1)
    np.testing.assert_array_equal(labels, [0, 1])
    assert_same_labels(labels, sklearn_labels(pts, 0.25, 1, algorithm="kd_tree"))


def test_empty_input_gives_empty_int64_labels() -> None:
    labels = dbscan(np.zeros((0, 3)), 0.1, 5)
    assert labels.dtype == np.int64
    assert labels.shape == (0,)


@pytest.mark.parametrize("min_samples", [1, 2, 30, 50, 51, 100])
def test_all_duplicates(min_samples: int) -> None:
    pts = np.tile([[0.3, -1.2, 2.5]], (50, 1))
    want = sklearn_labels(pts, 1e-6, min_samples)
    np.testing.assert_array_equal(want, np.zeros(50) if min_samples <= 50 else -np.ones(50))
    assert_same_labels(dbscan(pts, 1e-6, min_samples), want)


def test_neighbour_at_exactly_eps_counts() -> None:
    pts = np.array([[0.0, 0.0, 0.0], [0.5, 0.0, 0.0], [2.0, 0.0, 0.0]] + [[5.0, 5.0, 5.0]] * 9)
    want = sklearn_labels(pts, 0.5, 2)
    np.testing.assert_array_equal(want[:3], [0, 0, -1])
    assert_same_labels(dbscan(pts, 0.5, 2), want)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_min_samples_one_makes_every_point_core(seed: int) -> None:
    pts = blobs(seed, 4, 100, 0.1, 100)
    want = sklearn_labels(pts, 0.05, 1)
    assert (want >= 0).all()
    assert_same_labels(dbscan(pts, 0.05, 1), want)


def test_border_point_joins_lowest_cluster() -> None:
    # Two dense chains; the point between them reaches a core point of each but is not core
    # itself. The right chain holds the lowest indices, so it is cluster 0.
    right = [[0.6 + 0.05 * i, 0.0, 0.0] for i in range(5)]
    left = [[0.05 * i, 0.0, 0.0] for i in range(5)]
    pts = np.array([*right, [0.4, 0.0, 0.0], *left, [9.0, 9.0, 9.0]])
    want = sklearn_labels(pts, 0.2, 5)
    np.testing.assert_array_equal(want, [0] * 6 + [1] * 5 + [-1])
    assert_same_labels(dbscan(pts, 0.2, 5), want)


@pytest.mark.parametrize("seed", [0, 2])
def test_border_points_shared_between_clusters(seed: int) -> None:
    # Two blobs whose fringes overlap, with a high min_samples: some border points reach
    # core points of both clusters and must join the lower-numbered one.
    rng = np.random.default_rng(seed)
    a = rng.normal([0.0, 0.0, 0.0], 0.1, size=(400, 3))
    b = rng.normal([0.45, 0.0, 0.0], 0.1, size=(400, 3))
    pts = np.concatenate([a, b])[rng.permutation(800)]
    model = DBSCAN(eps=0.06, min_samples=25).fit(pts)
    want = model.labels_
    core = np.zeros(len(pts), dtype=bool)
    core[model.core_sample_indices_] = True
    reach = cKDTree(pts).query_ball_point(pts, 0.06)
    shared = [
        i
        for i in range(len(pts))
        if not core[i] and len({want[j] for j in reach[i] if core[j]}) > 1
    ]
    assert shared, "the case must contain border points shared by two clusters"
    assert_same_labels(dbscan(pts, 0.06, 25), want)


def test_one_huge_cluster() -> None:
    # A dense plane grid of 20,000 points: one cluster.
    i = np.arange(20_000)
    pts = np.stack([(i % 100) * 0.01, (i // 100) * 0.01, np.zeros(20_000)], axis=1)
    want = sklearn_labels(pts, 0.015, 5)
    np.testing.assert_array_equal(want, np.zeros(20_000))
    assert_same_labels(dbscan(pts, 0.015, 5), want)


def test_noise_only() -> None:
    g = np.arange(8, dtype=np.float64)
    pts = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3)
    want = sklearn_labels(pts, 0.5, 2)
    np.testing.assert_array_equal(want, -np.ones(len(pts)))
    assert_same_labels(dbscan(pts, 0.5, 2), want)


@pytest.fixture(scope="module")
def reference_cloud() -> tuple[np.ndarray, np.ndarray]:
    pts = blobs(11, 4, 150, 0.08, 80)
    return pts, sklearn_labels(pts, 0.07, 6)


def test_output_dtype_and_shape(reference_cloud: tuple[np.ndarray, np.ndarray]) -> None:
    pts, want = reference_cloud
    got = dbscan(pts, 0.07, 6)
    assert isinstance(got, np.ndarray)
    assert got.dtype == np.int64
    assert got.shape == (len(pts),)
    np.testing.assert_array_equal(got, want)


@pytest.mark.parametrize(
    "convert",
    [
        pytest.param(lambda p: np.asfortranarray(p), id="fortran"),
        pytest.param(lambda p: np.repeat(p, 2, axis=0)[::2], id="strided-view"),
        pytest.param(lambda p: np.concatenate([p, p], axis=1)[:, :3], id="column-view"),
        pytest.param(lambda p: p.tolist(), id="list"),
        pytest.param(lambda p: p[::-1].copy()[::-1], id="negative-stride"),
    ],
)
def test_input_layouts_give_same_labels(
    reference_cloud: tuple[np.ndarray, np.ndarray], convert
) -> None:
    pts, want = reference_cloud
    assert_same_labels(dbscan(convert(pts), 0.07, 6), want)


def test_every_other_row_view(reference_cloud: tuple[np.ndarray, np.ndarray]) -> None:
    pts, _ = reference_cloud
    view = pts[::2]
    assert not view.flags.c_contiguous
    want = sklearn_labels(np.ascontiguousarray(view), 0.07, 6)
    assert_same_labels(dbscan(view, 0.07, 6), want)


def test_float32_input_equals_its_float64_copy(
    reference_cloud: tuple[np.ndarray, np.ndarray],
) -> None:
    pts32 = reference_cloud[0].astype(np.float32)
    as64 = pts32.astype(np.float64)
    want = sklearn_labels(as64, 0.07, 6)
    assert_same_labels(dbscan(pts32, 0.07, 6), want)
    assert_same_labels(dbscan(as64, 0.07, 6), want)


def test_integer_input_is_read_as_float() -> None:
    pts = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [5, 5, 5]] * 3, dtype=np.int32)
    want = sklearn_labels(pts.astype(np.float64), 1.0, 2)
    assert_same_labels(dbscan(pts, 1.0, 2), want)
