"""What a segmenter reads and how it is saved: the self filter worked by hand, the
inputs' channels against the cell's field, model.pt formats 1 and 2, and bad arguments
named."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from mldenv.perception.generation import default_cell_field
from mldenv.sensing.labels import HUMAN, ITEM, ROBOT, TABLE
from mldenv.sensing.pointnet import PointNetSeg
from mldenv.sensing.segmenter import (
    DISTANCE_RANGE,
    Segmenter,
    apply_self_filter,
    input_channels,
    load_segmenter,
    point_features,
    save_segmenter,
)
from mldenv.world.cellfield import CHANNELS, ROBOT_CHANNELS
from tests.nets import SMALL

PREVIOUS = Path(__file__).parents[2] / "python/mldenv/assets/perception/previous/pointnet.pt"


def test_the_self_filter_overrules_human_labels_near_the_robot_only() -> None:
    labels = np.array([HUMAN, HUMAN, ITEM, HUMAN, TABLE])
    # Two robot bodies: a point counts by the nearer.
    distances = np.array([[0.5, 0.01], [0.03, 0.5], [0.0, 0.0], [0.02, 0.9], [0.0, 0.4]])
    out = apply_self_filter(labels.copy(), distances, 0.02)
    # Human within 2 cm: robot; human at 3 cm stays; an item inside the gripper and the
    # table an arm touches keep their labels.
    np.testing.assert_array_equal(out, [ROBOT, HUMAN, ITEM, ROBOT, TABLE])


def test_inputs_read_the_cell_fields_channels_clipped() -> None:
    field = default_cell_field()
    assert [input_channels(i, field) for i in ("xyz", "arms", "cell")] == [0, 2, len(CHANNELS)]
    points = np.array([[0.0, 0.0, 1.0], [5.0, 5.0, 1.0]])
    distances = np.array([[-0.5, 0.2, 3.0, 0.0, 0.1], [2.0, 2.0, 2.0, 2.0, 2.0]])
    feats = point_features(points, distances, 2)
    assert feats.dtype == np.float32 and feats.shape == (2, 5)
    np.testing.assert_allclose(feats[0], [0, 0, 1, DISTANCE_RANGE[0], 0.2], atol=1e-7)
    np.testing.assert_allclose(feats[1, 3:], [DISTANCE_RANGE[1]] * 2)
    with pytest.raises(ValueError, match="distances"):
        point_features(points, None, 2)
    with pytest.raises(ValueError, match="inputs"):
        input_channels("rgb", field)


def _saved(tmp_path: Path, inputs: str, in_features: int, self_filter: float | None) -> Path:
    torch.manual_seed(0)
    path = tmp_path / f"{inputs}-{in_features}.pt"
    save_segmenter(PointNetSeg(in_features=in_features, **SMALL), path, inputs, self_filter)
    return path


def test_models_name_what_they_need(tmp_path: Path) -> None:
    field = default_cell_field()
    cell = _saved(tmp_path, "cell", 3 + len(CHANNELS), 0.02)
    saved = load_segmenter(cell)
    assert (saved.inputs, saved.self_filter, saved.model.in_features) == ("cell", 0.02, 8)
    seg = Segmenter(cell, field=field, robot_channels=ROBOT_CHANNELS)
    points = np.random.default_rng(0).uniform(-1, 1, (3, 50, 3))
    joints = np.zeros((3, 2, 6))
    labels = seg.labels(points, joints)
    assert labels.shape == (3, 50)
    np.testing.assert_array_equal(labels[1], seg.labels(points[1], joints[1]))
    with pytest.raises(ValueError, match="give field"):
        Segmenter(cell)
    with pytest.raises(ValueError, match="joint angles"):
        seg.labels(points[0])
    # A network trained on other channels than the field gives.
    with pytest.raises(ValueError, match="trained on 3"):
        Segmenter(_saved(tmp_path, "cell", 6, None), field=field)
    with pytest.raises(ValueError, match="do not fit"):
        save_segmenter(PointNetSeg(in_features=5, **SMALL), tmp_path / "x.pt", "xyz")
    with pytest.raises(ValueError, match="self_filter"):
        save_segmenter(PointNetSeg(**SMALL), tmp_path / "x.pt", "xyz", float("nan"))
    for bad in ([], [len(CHANNELS)], [-1]):
        with pytest.raises(ValueError, match="robot_channels"):
            Segmenter(cell, field=field, robot_channels=bad)
    with pytest.raises(TypeError):
        Segmenter(cell, field=field, robot_channels=[1.5])  # type: ignore[list-item]
    with pytest.raises(ValueError, match="self_filter"):
        Segmenter(cell, field=field, self_filter="always")


def test_the_previous_format_1_model_reads_coordinates_without_a_filter() -> None:
    saved = load_segmenter(PREVIOUS)
    assert (saved.inputs, saved.self_filter, saved.model.in_features) == ("xyz", None, 3)
    # It needs no field, and labels from coordinates alone.
    seg = Segmenter(PREVIOUS)
    assert not seg.reads_arms
    assert seg.labels(np.zeros((10, 3))).shape == (10,)
    # A self filter given at run time needs the field and the joint angles.
    with pytest.raises(ValueError, match="give field"):
        Segmenter(PREVIOUS, self_filter=0.02)
    filtered = Segmenter(PREVIOUS, field=default_cell_field(), self_filter=0.02)
    assert filtered.reads_arms
