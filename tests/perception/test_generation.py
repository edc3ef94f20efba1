"""The segmentation dataset: deterministic, resumable, labelled like the cell."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from mldenv.perception import dataset, generation
from mldenv.perception.dataset import read_dataset, read_manifest
from mldenv.perception.generation import DatasetConfig, SceneGenerator, generate
from mldenv.sensing.labels import BOX, HUMAN, ROBOT, TABLE
from mldenv.world.cellfield import CHANNELS, cell_field

SMALL = DatasetConfig(scenes=3, composites=2, num_points=256, shard_size=2, seed=7)


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("reference")
    generate(out, SMALL, progress=False)
    return out


def digests(directory: Path) -> list[str]:
    return [e["sha256"] for e in read_manifest(directory)["shards"]]


def test_layout_of_a_generated_dataset(reference: Path) -> None:
    manifest = read_manifest(reference)
    kinds = [e["kind"] for e in manifest["shards"]]
    assert kinds == ["scene", "scene", "composite"]
    assert [e["samples"] for e in manifest["shards"]] == [2, 1, 2]
    points, labels, joints = read_dataset(reference)
    assert points.shape == (5, 256, 3) and points.dtype == np.float32
    assert labels.shape == (5, 256) and labels.dtype == np.uint8
    assert joints is not None and joints.shape == (5, 2, 6) and joints.dtype == np.float32
    assert manifest["config"]["seed"] == 7 and manifest["num_points"] == 256
    assert manifest["version"] == dataset.FORMAT_VERSION == 2


def test_each_cloud_carries_the_joint_angles_it_was_captured_at() -> None:
    gen = SceneGenerator()
    field = cell_field(gen.world.sim, gen.world.cell)
    stand = CHANNELS.index("stand")
    try:
        for seed, kind in ((0, "scene"), (1, "composite"), (2, "composite")):
            rng = np.random.default_rng(seed)
            points, labels, joints = gen.scene(rng, 1.0) if kind == "scene" else gen.composite(rng)
            assert joints.shape == (2, 6)
            # Every robot point lies on an arm at the recorded angles (the Rust camera's
            # truth is the collision geometry), or on a stand.
            d = field.distances(joints, points[labels == ROBOT])
            on_arm = np.abs(d[:, :2]).min(axis=1) < 1e-3
            assert on_arm.sum() > 100 and np.all(on_arm | (d[:, stand] < 1e-3)), kind
    finally:
        gen.close()


def test_format_1_datasets_still_load_without_joint_angles(tmp_path: Path) -> None:
    points = np.zeros((2, 4, 3), np.float32)
    labels = np.zeros((2, 4), np.uint8)
    entry = dataset.write_shard(tmp_path, 0, points, labels)
    dataset.write_manifest(tmp_path, [entry])
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    (tmp_path / "manifest.json").write_text(json.dumps({**manifest, "version": 1}))
    data = read_dataset(tmp_path)
    assert data.joints is None and data.points.shape == (2, 4, 3)
    # Resuming one with the format-2 writer is refused, naming the format.
    config = {**manifest, "version": 1, "config": json.loads(json.dumps(SMALL.to_dict()))}
    (tmp_path / "manifest.json").write_text(json.dumps(config))
    with pytest.raises(ValueError, match="format-1"):
        generate(tmp_path, SMALL, progress=False)


def test_shards_with_and_without_joint_angles_do_not_mix(tmp_path: Path) -> None:
    points = np.zeros((2, 4, 3), np.float32)
    labels = np.zeros((2, 4), np.uint8)
    entries = [
        dataset.write_shard(tmp_path, 0, points, labels, np.zeros((2, 2, 6))),
        dataset.write_shard(tmp_path, 1, points, labels),
    ]
    dataset.write_manifest(tmp_path, entries)
    with pytest.raises(ValueError, match="1 of 2 shards carry joint angles"):
        read_dataset(tmp_path)


def test_same_seed_same_bytes_other_seed_other_clouds(reference: Path, tmp_path: Path) -> None:
    generate(tmp_path / "again", SMALL, progress=False)
    assert digests(tmp_path / "again") == digests(reference)
    other = DatasetConfig(**{**SMALL.to_dict(), "seed": 8})
    generate(tmp_path / "other", other, progress=False)
    assert not set(digests(tmp_path / "other")) & set(digests(reference))


def test_an_interrupted_run_resumes_without_loss_or_duplicates(
    reference: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    real = generation._sample
    calls = {"n": 0}

    def dies_on_the_fourth(*args: Any) -> Any:
        calls["n"] += 1
        if calls["n"] == 4:
            raise KeyboardInterrupt
        return real(*args)

    monkeypatch.setattr(generation, "_sample", dies_on_the_fourth)
    with pytest.raises(KeyboardInterrupt):
        generate(tmp_path, SMALL, progress=False)
    # Two shards (3 samples) were complete; the third was not written.
    assert len(read_manifest(tmp_path)["shards"]) == 2
    assert not (tmp_path / dataset.shard_name(2)).exists()
    monkeypatch.setattr(generation, "_sample", real)
    generate(tmp_path, SMALL, progress=False)
    assert digests(tmp_path) == digests(reference)
    files = sorted(p.name for p in tmp_path.iterdir())
    assert files == ["manifest.json"] + [dataset.shard_name(i) for i in range(3)]


def test_another_configuration_is_refused(reference: Path) -> None:
    with pytest.raises(ValueError, match="another configuration"):
        generate(reference, DatasetConfig(**{**SMALL.to_dict(), "num_points": 128}))


def test_corrupted_shard_is_detected(reference: Path, tmp_path: Path) -> None:
    for f in reference.iterdir():
        (tmp_path / f.name).write_bytes(f.read_bytes())
    shard = tmp_path / dataset.shard_name(1)
    shard.write_bytes(shard.read_bytes()[:-10] + b"0123456789")
    with pytest.raises(ValueError, match="digest"):
        read_dataset(tmp_path)


def test_scenes_show_the_cell_and_people_close_to_arms() -> None:
    gen = SceneGenerator()
    cell = gen.world.cell
    solid = [
        cell.table,
        *cell.stands,
        *cell.boxes.values(),
        *(r.body for r in cell.robots.values()),
    ]
    try:
        seen_close = False
        for seed in range(6):
            poses = ("task", "uniform")[seed % 2]
            points, labels, _ = gen.scene(np.random.default_rng(seed), 1.0, poses)
            # Nobody stands inside an arm, a stand, the table or a box.
            for person in gen.world.people:
                if person.present:
                    assert not any(gen.client.getClosestPoints(person.body, b, 0.0) for b in solid)
            counts = np.bincount(labels, minlength=5)
            assert counts[TABLE] > 500 and counts[ROBOT] > 300 and counts[BOX] > 30
            human, robot = points[labels == HUMAN], points[labels == ROBOT]
            if len(human):
                gap = np.linalg.norm(human[:, None] - robot[None], axis=2).min()
                seen_close |= gap < 0.3
        assert seen_close
        # A composite holds every object captured alone: one table, boxes, arms, people.
        points, labels, _ = gen.composite(np.random.default_rng(0))
        assert set(np.unique(labels).tolist()) >= {TABLE, HUMAN, BOX, ROBOT}
        # Task poses lie between the start pose and the pose above the box; uniform ones
        # anywhere within the limits: over many draws their spread differs.
        spread = {}
        for poses in ("task", "uniform"):
            qs = []
            for seed in range(12):
                gen.scene(np.random.default_rng(seed), 0.5, poses)
                qs.append(cell.robots["robot_1"].joint_positions())
            spread[poses] = np.std(qs, axis=0).mean()
        assert spread["task"] < 0.5 * spread["uniform"], spread
        with pytest.raises(ValueError, match="arm_poses"):
            gen.scene(np.random.default_rng(0), 0.5, "random")
    finally:
        gen.close()


def test_pixel_jitter_moves_each_capture_to_another_lattice() -> None:
    gen = SceneGenerator(pixel_jitter=True)
    try:
        offsets = set()
        for seed in range(3):
            gen.scene(np.random.default_rng(seed))
            offsets.add(gen.sensor.camera.pixel_offset)
            assert all(0 <= o < 1 for o in gen.sensor.camera.pixel_offset)
        assert len(offsets) == 3
        # Seeded: the same sample draws the same lattice.
        first = gen.scene(np.random.default_rng(0))
        np.testing.assert_array_equal(first[0], gen.scene(np.random.default_rng(0))[0])
    finally:
        gen.close()


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"scenes": 0, "composites": 0}, "at least one"),
        ({"scenes": -1}, "scenes"),
        ({"num_points": 0}, "num_points"),
        ({"close_fraction": 1.5}, "close_fraction"),
        ({"arm_poses": "random"}, "arm_poses"),
        ({"pixel_jitter": True, "camera_backend": "pybullet"}, "pixel_jitter"),
    ],
)
def test_bad_configurations_are_rejected(kwargs: dict[str, Any], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        DatasetConfig(**kwargs)


def test_bad_shards_and_manifests_are_rejected(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="shape"):
        dataset.write_shard(tmp_path, 0, np.zeros((2, 5)), np.zeros((2, 5)))
    with pytest.raises(ValueError, match="labels must lie"):
        dataset.write_shard(tmp_path, 0, np.zeros((1, 5, 3)), np.full((1, 5), 9))
    with pytest.raises(ValueError, match="finite"):
        dataset.write_shard(tmp_path, 0, np.full((1, 5, 3), np.nan), np.zeros((1, 5)))
    with pytest.raises(ValueError, match="joints must have shape"):
        dataset.write_shard(tmp_path, 0, np.zeros((1, 5, 3)), np.zeros((1, 5)), np.zeros((2, 6)))
    with pytest.raises(ValueError, match="joints must be finite"):
        dataset.write_shard(
            tmp_path, 0, np.zeros((1, 5, 3)), np.zeros((1, 5)), np.full((1, 2, 6), np.inf)
        )
    with pytest.raises(FileNotFoundError, match="manifest"):
        read_dataset(tmp_path / "nothing")
    (tmp_path / "manifest.json").write_text(json.dumps({"version": 99}))
    with pytest.raises(ValueError, match="version"):
        read_manifest(tmp_path)
