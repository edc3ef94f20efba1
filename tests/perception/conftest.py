"""Fixtures of the segmenter's training tests: one torch thread, and tiny datasets whose
label is the strip of x a point lies in (with the arms' joint angles per cloud, and
without: format 1)."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from mldenv.perception.dataset import write_manifest, write_shard
from tests.nets import one_thread  # noqa: F401  (an autouse fixture)


def random_joints(m: int, seed: int) -> np.ndarray:
    """(m, 2, 6) joint angles of both arms within the UR10's limits."""
    return np.random.default_rng(seed).uniform(-np.pi, np.pi, (m, 2, 6)).astype(np.float32)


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
    """16 clouds of 256 points in two shards, with joint angles."""
    directory = tmp_path_factory.mktemp("dataset")
    points, labels = strip_clouds(16, 256, seed=1)
    joints = random_joints(16, seed=1)
    entries = [
        write_shard(directory, i, *(a[8 * i : 8 * i + 8] for a in (points, labels, joints)))
        for i in range(2)
    ]
    write_manifest(directory, entries, source="test")
    return directory


@pytest.fixture(scope="module")
def old_dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """8 clouds of 256 points without joint angles, as format 1 wrote them."""
    directory = tmp_path_factory.mktemp("old_dataset")
    points, labels = strip_clouds(8, 256, seed=2)
    write_manifest(directory, [write_shard(directory, 0, points, labels)], source="test")
    manifest = json.loads((directory / "manifest.json").read_text())
    (directory / "manifest.json").write_text(json.dumps({**manifest, "version": 1}))
    return directory
