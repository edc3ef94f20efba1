"""Datasets of the camera over the table (:data:`mldenv.world.itemsight.TABLE_CAMERA`):
what the ``pointnet`` source's item segmenter learns from.

Each sample is a frame of a shift as it runs (:class:`~mldenv.world.shift.ShiftWorld`,
the kinematic mode, the scripted cell ``turns`` or ``blind``, the operator tipping
batches, the ``paper`` or the ``shared`` layout, drawn per shift): the cloud over the
table's top (:data:`~mldenv.world.itemsight.TABLE_CROP`) labelled by the segmentation
mask (the items, the arms reaching in, their held items as items, an operator's hands),
downsampled to ``num_points``, with both arms' joint angles. A shift's frames are taken
every ``every`` control periods from its start, so they cover the heap's every state:
whole, picked at, knocked, dwindling, refilled. Shift ``k`` of shard ``s`` is seeded
``SeedSequence([seed, s, k])``: the dataset depends only on its configuration, and an
interrupted run resumes at the first shard the manifest lacks.

The format is :mod:`~mldenv.perception.dataset`'s.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from mldenv.perception.dataset import MANIFEST, read_manifest, write_manifest, write_shard
from mldenv.records import Options
from mldenv.sensing.backends import make_camera
from mldenv.sensing.pointcloud import PointCloudSensor, SensorNoise, downsample
from mldenv.sim.cell import AGENTS
from mldenv.world.itemsight import TABLE_CAMERA, CameraSight
from mldenv.world.shift import ShiftConfig, ShiftWorld
from mldenv.world.sorting import SortingCell

__all__ = ["TableDatasetConfig", "generate_table"]


@dataclass(frozen=True)
class TableDatasetConfig(Options):
    """What :func:`generate_table` writes."""

    shifts: int = 40
    """Shifts run (each ``frames`` frames)."""
    frames: int = 10
    """Frames taken per shift."""
    every: int = 12
    """Control periods between two frames (12: one every 3.6 s)."""
    num_points: int = 1024
    shard_shifts: int = 4
    """Shifts per shard."""
    seed: int = 0
    noise: SensorNoise = field(default_factory=SensorNoise)

    def __post_init__(self) -> None:
        for name in ("shifts", "frames", "every", "num_points", "shard_shifts"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
        if not isinstance(self.noise, SensorNoise):
            raise ValueError(f"noise must be a SensorNoise, got {type(self.noise).__name__}")

    def shards(self) -> list[int]:
        """The shifts of each shard."""
        full, rest = divmod(self.shifts, self.shard_shifts)
        return [self.shard_shifts] * full + ([rest] if rest else [])

    @property
    def duration(self) -> float:
        """Seconds each shift runs: long enough for its frames."""
        return (self.frames * self.every + 1) * 0.3


class _Cells:
    """One world per layout, each with its scripted cells and a table camera."""

    def __init__(self, config: TableDatasetConfig) -> None:
        self.worlds: dict[str, ShiftWorld] = {}
        self.cells: dict[tuple[str, str], SortingCell] = {}
        self.sensors: dict[str, PointCloudSensor] = {}
        for layout in ("paper", "shared"):
            shift = ShiftConfig(
                duration=config.duration,
                visit_every=config.duration / 2,
                layout=layout,
                world={"dynamics": "kinematic"},
            )
            world = ShiftWorld(shift)
            self.worlds[layout] = world
            for coordination in ("turns", "blind"):
                self.cells[(layout, coordination)] = SortingCell(world, coordination)
            camera = make_camera(world.sim, TABLE_CAMERA)
            self.sensors[layout] = PointCloudSensor(
                camera, world.workspace.body_classes(), CameraSight.cloud_config(config.noise)
            )

    def close(self) -> None:
        for world in self.worlds.values():
            world.workspace.close()


def _shift_frames(
    cells: _Cells, rng: np.random.Generator, config: TableDatasetConfig
) -> list[tuple[npt.NDArray[np.float32], npt.NDArray[np.uint8], npt.NDArray[np.float32]]]:
    layout = ("paper", "shared")[int(rng.integers(2))]
    coordination = ("turns", "blind")[int(rng.integers(2))]
    world, sensor = cells.worlds[layout], cells.sensors[layout]
    cell = cells.cells[(layout, coordination)]
    world.reset(int(rng.integers(2**31)))
    cell.reset()
    sensor.seed(int(rng.integers(2**31)))
    out = []
    for _ in range(config.frames):
        for _ in range(config.every):
            world.step(cell.actions())
        cloud = sensor.capture()
        if len(cloud.points) == 0:
            continue
        idx = downsample(len(cloud.points), config.num_points, rng)
        joints = np.stack([world.workspace.joint_positions(a) for a in AGENTS])
        out.append(
            (
                cloud.points[idx].astype(np.float32),
                cloud.labels[idx].astype(np.uint8),
                joints.astype(np.float32),
            )
        )
    return out


def generate_table(
    directory: str | Path, config: TableDatasetConfig, progress: bool = True
) -> dict[str, Any]:
    """Writes (or completes) the table dataset of ``config`` in ``directory``; returns the
    manifest. A directory holding another configuration's dataset is refused."""
    from tqdm import tqdm

    directory = Path(directory)
    meta = {"config": json.loads(json.dumps(config.to_dict())), "camera": "table"}
    done: list[dict[str, Any]] = []
    if (directory / MANIFEST).is_file():
        manifest = read_manifest(directory)
        if manifest.get("config") != meta["config"]:
            raise ValueError(
                f"{directory} holds a dataset of another configuration: {manifest.get('config')}"
            )
        done = [e for e in manifest["shards"] if (directory / e["file"]).is_file()]
    plan = config.shards()
    cells = _Cells(config)
    try:
        with tqdm(
            total=sum(plan),
            initial=sum(plan[: len(done)]),
            disable=not progress,
            desc="table dataset",
            unit="shift",
        ) as bar:
            for index in range(len(done), len(plan)):
                samples = []
                for k in range(plan[index]):
                    rng = np.random.default_rng(np.random.SeedSequence([config.seed, index, k]))
                    samples += _shift_frames(cells, rng, config)
                    bar.update(1)
                points, labels, joints = (np.stack(x) for x in zip(*samples, strict=True))
                entry = write_shard(directory, index, points, labels, joints)
                done.append({**entry, "kind": "table"})
                write_manifest(directory, done, num_points=config.num_points, **meta)
    finally:
        cells.close()
    return read_manifest(directory)
