"""What the arms see of the heap: the second stage tells bolts from nuts by their
clusters' shape (on points sampled from the items' own cylinders), the camera over the
table finds the heap's items where they lie (the heap's poses the oracle), keys follow
items from frame to frame and an unseen item is remembered a while."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mldenv.sim.cell import TABLE_TOP
from mldenv.world.itemsight import MEMORY, CameraSight, detect_items
from mldenv.world.shift import ShiftConfig, ShiftWorld


def _top_points(kind: str, centre: np.ndarray, yaw: float, step: float = 0.0045) -> np.ndarray:
    """What a camera 4.5 mm a pixel sees from above of an item lying at ``centre``."""
    g = np.arange(-0.06, 0.06, step)
    xy = np.stack(np.meshgrid(g, g), -1).reshape(-1, 2)
    if kind == "nut":
        keep = np.linalg.norm(xy, axis=1) <= 0.018
        z = np.full(keep.sum(), 0.016)
    else:
        # Shaft (radius 1 cm) from -4.6 to +3.4 cm along x, head to +4.6 cm.
        along, across = xy[:, 0], xy[:, 1]
        shaft = (along >= -0.046) & (along <= 0.034) & (np.abs(across) <= 0.01)
        head = (along > 0.034) & (along <= 0.046) & (np.abs(across) <= 0.015)
        keep = shaft | head
        z = np.where(head[keep], 0.03, 0.015 + np.sqrt(np.maximum(0, 1e-4 - across[keep] ** 2)))
    c, s = math.cos(yaw), math.sin(yaw)
    turned = xy[keep] @ np.array([[c, s], [-s, c]])
    return np.column_stack([turned + centre[:2], TABLE_TOP + z])


@pytest.mark.parametrize("seed", range(5))
def test_the_second_stage_tells_bolts_from_nuts_by_their_shape(seed: int) -> None:
    rng = np.random.default_rng(seed)
    kinds = ["bolt", "nut", "nut", "bolt"]
    centres = np.array([[-0.2, 0.1, 0], [0.0, -0.1, 0], [0.2, 0.2, 0], [0.15, -0.2, 0]])
    points = np.concatenate(
        [
            _top_points(k, c, float(rng.uniform(0, math.pi)))
            for k, c in zip(kinds, centres, strict=True)
        ]
    )
    found, _, seen, _ = detect_items(points + rng.normal(0, 0.001, points.shape))
    assert len(found) == 4
    order = [int(np.argmin(np.linalg.norm(found[:, :2] - c[:2], axis=1))) for c in centres]
    assert sorted(order) == [0, 1, 2, 3]
    assert [seen[i] for i in order] == kinds
    # Centred on the item within a few millimetres.
    assert np.abs(found[order, :2] - centres[:, :2]).max() < 0.008


def test_nothing_seen_of_too_few_points() -> None:
    found, _, kinds, _ = detect_items(np.zeros((2, 3)))
    assert found.shape == (0, 3) and kinds == []


@pytest.fixture(scope="module")
def seen() -> ShiftWorld:
    w = ShiftWorld(
        ShiftConfig(
            scenario="none", world={"dynamics": "kinematic", "obstacle_source": "camera_labels"}
        )
    )
    yield w
    w.workspace.close()


@pytest.mark.parametrize("seed", [11, 12, 13])
def test_the_camera_over_the_table_finds_the_heap_where_it_lies(
    seen: ShiftWorld, seed: int
) -> None:
    seen.reset(seed)
    sight = seen.task.sight
    assert isinstance(sight, CameraSight)
    heap = seen.heap
    on = np.flatnonzero(heap.place == 1)
    assert len(sight.keys) == len(on)
    for i in on:
        d = np.linalg.norm(sight.centres[:, :2] - heap.centres()[i][:2], axis=1)
        j = int(np.argmin(d))
        assert d[j] < 0.01
        assert sight.kinds[j] == heap.kinds[i]
        assert abs(sight.grip_point(int(sight.keys[j]))[2] - heap.grip_point(int(i))[2]) < 0.01


def test_keys_follow_the_items_and_an_unseen_one_is_remembered(seen: ShiftWorld) -> None:
    seen.reset(14)
    sight = seen.task.sight
    keys = sight.keys.copy()
    sight.update()
    assert sorted(sight.keys) == sorted(keys)
    # An item hidden from the camera (parked out of view) keeps its last estimate a while.
    item = int(np.flatnonzero(seen.heap.place == 1)[0])
    centre = seen.heap.centres()[item]
    hidden = int(sight.keys[int(np.argmin(np.linalg.norm(sight.centres - centre, axis=1)))])
    seen.heap.items.park(item)
    for _ in range(MEMORY):
        sight.update()
        assert sight.index(hidden) >= 0
    sight.update()
    assert sight.index(hidden) < 0
    # What is not seen has no place, kind or grip point: asking is an error, not the
    # last item's answer.
    for ask in (sight.grip_point, sight.kind, sight.centre):
        with pytest.raises(KeyError, match="an item seen now"):
            ask(hidden)
    assert sight.nearest(centre, 0.01) < 0


def test_the_pointnet_source_sorts_through_the_table_segmenter() -> None:
    from mldenv.world.sorting import SortingCell

    w = ShiftWorld(
        ShiftConfig(
            duration=20.0,
            scenario="none",
            world={"dynamics": "kinematic", "obstacle_source": "pointnet"},
        )
    )
    try:
        cell = SortingCell(w, "turns")
        w.reset(15)
        cell.reset()
        sight = w.task.sight
        truth = w.heap.centres()[w.heap.place == 1]
        assert len(sight.keys) == len(truth)
        while not w.done:
            w.step(cell.actions())
        w.finish()
        records = w.records()
        assert sum(r["items_sorted"] for r in records) >= 4
        assert all(r["wrong_box"] == 0 for r in records)
    finally:
        w.workspace.close()
