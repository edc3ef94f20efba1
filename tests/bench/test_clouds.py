"""The synthetic cell clouds the benchmarks run on."""

from __future__ import annotations

import numpy as np
import pytest

from mldenv.bench.clouds import cell_cloud


def test_shape_dtype_and_determinism() -> None:
    a = cell_cloud(5000, seed=3)
    assert a.shape == (5000, 3)
    assert a.dtype == np.float64
    np.testing.assert_array_equal(a, cell_cloud(5000, seed=3))
    assert not np.array_equal(a, cell_cloud(5000, seed=4))


def test_surfaces_are_where_the_cell_has_them() -> None:
    cloud = cell_cloud(20_000, seed=0)
    # Floor within 4 x 4 m at z ~ 0, nothing below it beyond the depth noise, the person's
    # head top at about 1.8 m.
    assert np.abs(cloud[:, :2]).max() <= 2.0 + 1e-9
    assert cloud[:, 2].min() > -0.02
    assert 1.7 < cloud[:, 2].max() < 1.9
    floor = np.abs(cloud[:, 2]) < 0.02
    table = np.abs(cloud[:, 2] - 0.75) < 0.02
    assert 0.35 < floor.mean() < 0.45
    assert table.mean() > 0.2


def test_zero_points_and_bad_count() -> None:
    assert cell_cloud(0).shape == (0, 3)
    with pytest.raises(ValueError, match="n must be >= 0"):
        cell_cloud(-1)
