"""sample_link / sample_links against numpy.linspace."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from mldenv.geometry import DEFAULT_LINK_SAMPLES, sample_link, sample_links

COORD = st.floats(-3.0, 3.0, allow_nan=False, allow_infinity=False)
VEC3 = arrays(np.float64, (3,), elements=COORD)


def linspace_link(start: np.ndarray, end: np.ndarray, n: int) -> np.ndarray:
    return np.stack([np.linspace(start[k], end[k], n) for k in range(3)], axis=1)


@settings(max_examples=100)
@given(start=VEC3, end=VEC3, n=st.integers(2, 300))
def test_sample_link_matches_linspace(start: np.ndarray, end: np.ndarray, n: int) -> None:
    got = sample_link(start, end, n)
    assert got.dtype == np.float64
    assert got.shape == (n, 3)
    np.testing.assert_allclose(got, linspace_link(start, end, n), rtol=0, atol=1e-12)
    # Both endpoints exactly.
    np.testing.assert_array_equal(got[0], start)
    np.testing.assert_array_equal(got[-1], end)


@settings(max_examples=50)
@given(start=VEC3, end=VEC3)
def test_default_is_100_samples(start: np.ndarray, end: np.ndarray) -> None:
    assert DEFAULT_LINK_SAMPLES == 100
    got = sample_link(start, end)
    assert got.shape == (100, 3)
    np.testing.assert_allclose(got, linspace_link(start, end, 100), rtol=0, atol=1e-12)
    np.testing.assert_array_equal(got[0], start)
    np.testing.assert_array_equal(got[-1], end)


def test_hand_worked_link() -> None:
    got = sample_link([0.0, 0.0, 0.0], [0.0, 0.0, 0.99])
    np.testing.assert_allclose(got[:, 2], 0.01 * np.arange(100), rtol=0, atol=1e-12)
    np.testing.assert_array_equal(got[:, :2], 0.0)
    assert got[-1, 2] == 0.99


def test_two_samples_are_the_endpoints() -> None:
    got = sample_link([1.5, -2.0, 0.25], [0.1, 0.2, 0.3], 2)
    np.testing.assert_array_equal(got, [[1.5, -2.0, 0.25], [0.1, 0.2, 0.3]])


def test_degenerate_link_repeats_the_point() -> None:
    got = sample_link([0.1, 0.2, 0.3], [0.1, 0.2, 0.3], 7)
    np.testing.assert_allclose(got, np.tile([0.1, 0.2, 0.3], (7, 1)), rtol=0, atol=1e-15)


@settings(max_examples=30)
@given(start=VEC3, end=VEC3, n=st.integers(3, 60))
def test_spacing_is_uniform(start: np.ndarray, end: np.ndarray, n: int) -> None:
    got = sample_link(start, end, n)
    steps = np.diff(got, axis=0)
    np.testing.assert_allclose(steps, np.tile((end - start) / (n - 1), (n - 1, 1)), atol=1e-12)


@settings(max_examples=60)
@given(
    links=st.integers(0, 6).flatmap(
        lambda n_links: st.tuples(
            arrays(np.float64, (n_links, 3), elements=COORD),
            arrays(np.float64, (n_links, 3), elements=COORD),
        )
    ),
    n=st.integers(2, 120),
)
def test_batched_equals_per_link(links: tuple[np.ndarray, np.ndarray], n: int) -> None:
    starts, ends = links
    got = sample_links(starts, ends, n)
    assert got.dtype == np.float64
    assert got.shape == (len(starts), n, 3)
    for i in range(len(starts)):
        np.testing.assert_array_equal(got[i], sample_link(starts[i], ends[i], n))
        np.testing.assert_allclose(got[i], linspace_link(starts[i], ends[i], n), atol=1e-12)


def test_sample_links_default_n() -> None:
    rng = np.random.default_rng(0)
    starts, ends = rng.uniform(-1, 1, (3, 3)), rng.uniform(-1, 1, (3, 3))
    got = sample_links(starts, ends)
    assert got.shape == (3, 100, 3)
    for i in range(3):
        np.testing.assert_allclose(got[i], linspace_link(starts[i], ends[i], 100), atol=1e-12)


@pytest.mark.parametrize(
    "convert",
    [
        pytest.param(lambda a: a.tolist(), id="list"),
        pytest.param(lambda a: a.astype(np.float32), id="float32"),
        pytest.param(lambda a: np.asfortranarray(a), id="fortran"),
        pytest.param(lambda a: np.repeat(a, 2, axis=0)[::2], id="view"),
    ],
)
def test_input_layouts(convert) -> None:
    rng = np.random.default_rng(1)
    starts = rng.uniform(-1, 1, (4, 3)).astype(np.float32).astype(np.float64)
    ends = rng.uniform(-1, 1, (4, 3)).astype(np.float32).astype(np.float64)
    want = sample_links(starts, ends, 9)
    np.testing.assert_array_equal(sample_links(convert(starts), convert(ends), 9), want)
    np.testing.assert_array_equal(sample_link(convert(starts[0]), convert(ends[0]), 9), want[0])
