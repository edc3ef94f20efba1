"""Fixtures of the segmenter's training tests: one torch thread, and a tiny dataset whose
label is the strip of x a point lies in."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from mldenv.perception.dataset import write_manifest, write_shard
from tests.nets import one_thread  # noqa: F401  (an autouse fixture)


def strip_clouds(m: int, n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Clouds in the cell's extent whose label is the strip of x a point lies in."""
    rng = np.random.default_rng(seed)
    low, high = np.array([-3.0, -3.0, 0.0]), np.array([3.0, 3.0, 2.0])
    points = rng.uniform(low, high, size=(m, n, 3)).astype(np.float32)
    labels = np.digitize(points[..., 0], [-1.8, -0.6, 0.6, 1.8]).astype(np.uint8)
    return points, labels


@pytest.fixture
def clouds() -> Callable[[int, int, int], tuple[np.ndarray, np.ndarray]]:
    """:func:`strip_clouds`, for tests that make clouds of their own."""
    return strip_clouds


@pytest.fixture(scope="module")
def dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """16 clouds of 256 points in two shards."""
    directory = tmp_path_factory.mktemp("dataset")
    points, labels = strip_clouds(16, 256, seed=1)
    entries = [
        write_shard(directory, i, points[8 * i : 8 * i + 8], labels[8 * i : 8 * i + 8])
        for i in range(2)
    ]
    write_manifest(directory, entries, source="test")
    return directory
