"""Generating annotated point-cloud datasets for the segmentation network.

Two kinds of samples, both rendered by the cell's depth camera and labelled from its
segmentation mask (:mod:`mldenv.sensing.pointcloud`):

- ``scene``: the whole cell as the environments build it, with seeded random joint
  configurations of both arms, 0 to 2 people at random places and headings (a share of
  them standing right next to an arm, where segmentation is hardest) and loose bolts and
  nuts on the table;
- ``composite``: the paper's recipe: every object (the table, each box, each arm on its
  stand in a random configuration, each person at a random place and heading, the loose
  items) captured alone, and the per-object clouds combined into one new annotated
  scene. The table, boxes and stands stay where the cell has them: the camera is fixed to
  the cell, which never looks otherwise to its camera. Objects may overlap and
  occlusions between them are absent, as in the paper.

Every sample also records the joint angles of both arms as captured (``joints``: what a
segmenter that knows the arms' geometry reads). Every sample is drawn from
``SeedSequence([seed, shard, sample])`` and sets every pose it needs, so a shard's
contents depend only on the seed and its index: generation is deterministic and an
interrupted run resumes at the first shard the manifest lacks.

The dataset's format is :mod:`~mldenv.perception.dataset`'s.
"""

from __future__ import annotations

import functools
import json
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from mldenv.geometry import CellField
from mldenv.perception.dataset import (
    FORMAT_VERSION,
    MANIFEST,
    read_manifest,
    write_manifest,
    write_shard,
)
from mldenv.records import Options
from mldenv.sensing.backends import make_camera
from mldenv.sensing.camera import CameraConfig, check_camera_backend
from mldenv.sensing.labels import ITEM
from mldenv.sensing.pointcloud import CloudConfig, PointCloudSensor, SensorNoise, downsample
from mldenv.sim.cell import AGENTS
from mldenv.sim.people import Person
from mldenv.world.cellfield import cell_field
from mldenv.world.config import WorkspaceConfig
from mldenv.world.task import pose_above_box
from mldenv.world.workspace import Workspace

__all__ = ["ARM_POSES", "DatasetConfig", "SceneGenerator", "default_cell_field", "generate"]


@dataclass(frozen=True)
class DatasetConfig(Options):
    """What :func:`generate` writes."""

    scenes: int = 240
    """Whole-cell samples."""
    composites: int = 240
    """Samples of the paper's recipe (objects captured alone, combined)."""
    num_points: int = 2048
    """Points per cloud (uniformly downsampled; repeats when a frame has fewer)."""
    shard_size: int = 40
    seed: int = 0
    close_fraction: float = 0.5
    """Share of the scenes' people placed 0.2 to 0.6 m from an arm's links."""
    arm_poses: str = "mixed"
    """The scenes' arm configurations: ``uniform`` within the joint limits (any pose,
    reaching to the floor where people stand), ``task`` (somewhere between a seeded start
    pose and the pose above the own box, plus 0.15 rad of noise per joint: what the
    environments' episodes show) or ``mixed`` (either, half and half)."""
    camera: CameraConfig = field(default_factory=CameraConfig)
    camera_backend: str = "rust"
    """``"rust"`` or ``"pybullet"`` (:mod:`mldenv.sensing.backends`)."""
    noise: SensorNoise = field(default_factory=SensorNoise)
    pixel_jitter: bool = False
    """Every capture samples its pixels at a seeded random point of each pixel instead of
    the camera's fixed one (the Rust camera only): a segmenter trained on the clouds then
    depends on no one lattice of rays. One at the fixed corner lost 1.5 points of accuracy
    on clouds sampled half a pixel away."""

    def __post_init__(self) -> None:
        # As read back from a manifest or a config file: nested tables become the classes.
        if isinstance(self.camera, dict):
            camera: dict[str, Any] = {
                k: tuple(v) if isinstance(v, list) else v for k, v in self.camera.items()
            }
            object.__setattr__(self, "camera", CameraConfig(**camera))
        if isinstance(self.noise, dict):
            object.__setattr__(self, "noise", SensorNoise(**self.noise))
        if self.scenes < 0 or self.composites < 0 or self.scenes + self.composites < 1:
            raise ValueError(
                f"scenes and composites must be >= 0 with at least one sample, got "
                f"{self.scenes} and {self.composites}"
            )
        if self.num_points < 1 or self.shard_size < 1:
            raise ValueError(
                f"num_points and shard_size must be >= 1, got {self.num_points}, {self.shard_size}"
            )
        if not 0 <= self.close_fraction <= 1:
            raise ValueError(f"close_fraction must be in [0, 1], got {self.close_fraction}")
        if self.arm_poses not in ARM_POSES:
            raise ValueError(f"arm_poses must be one of {ARM_POSES}, got {self.arm_poses!r}")
        check_camera_backend(self.camera_backend)
        _check_pixel_jitter(self.pixel_jitter, self.camera_backend)

    def shards(self) -> list[tuple[str, int]]:
        """(kind, samples) of every shard in order: the scenes' shards, then the
        composites'."""
        out = []
        for kind, total in (("scene", self.scenes), ("composite", self.composites)):
            for start in range(0, total, self.shard_size):
                out.append((kind, min(self.shard_size, total - start)))
        return out


ARM_POSES = ("uniform", "task", "mixed")


def _check_pixel_jitter(pixel_jitter: bool, camera_backend: str) -> None:
    if pixel_jitter and camera_backend != "rust":
        raise ValueError(
            "pixel_jitter needs camera_backend 'rust': TinyRenderer samples one fixed "
            "point of each pixel"
        )


#: Loose items on the table per scene, drawn from 0 to this.
MAX_LOOSE_ITEMS = 6
#: How far a person's body reaches from their axis, metres (the arms held out).
BODY_REACH = 0.3
#: Where bodies wait while a composite captures another object alone.
_PARKED = (0.0, 0.0, -50.0)
_UPRIGHT = (0.0, 0.0, 0.0, 1.0)


def _yaw(angle: float) -> tuple[float, float, float, float]:
    return (0.0, 0.0, math.sin(angle / 2), math.cos(angle / 2))


def _lying(angle: float) -> tuple[float, float, float, float]:
    """An item on its side (its axis horizontal) turned by ``angle`` about z."""
    half = math.sqrt(0.5)
    sy, cy = math.sin(angle / 2), math.cos(angle / 2)
    # yaw(angle) * rot_x(90 deg), as an xyzw quaternion.
    return (cy * half, sy * half, sy * half, cy * half)


class SceneGenerator:
    """Renders annotated samples of the cell (see the module docstring).

    Args:
        camera: the depth camera (the environments' default unless given).
        noise: sensor noise of the captures.
        camera_backend: ``"rust"`` or ``"pybullet"`` (:mod:`mldenv.sensing.backends`).
        pixel_jitter: as in :class:`DatasetConfig`.
    """

    def __init__(
        self,
        camera: CameraConfig | None = None,
        noise: SensorNoise | None = None,
        camera_backend: str = "rust",
        pixel_jitter: bool = False,
    ) -> None:
        _check_pixel_jitter(pixel_jitter, camera_backend)
        self.pixel_jitter = pixel_jitter

        self.world = Workspace(
            WorkspaceConfig(human=False, people=2, camera=camera or CameraConfig())
        )
        sim, cell = self.world.sim, self.world.cell
        self.client = sim.client
        self.items = [
            sim.load_urdf(f"cell/{name}.urdf", basePosition=_PARKED, useFixedBase=True)
            for name in ("bolt", "nut") * (MAX_LOOSE_ITEMS // 2)
        ]
        classes = self.world.body_classes([(b, ITEM) for b in self.items])
        self.sensor = PointCloudSensor(
            # Made after the loose items: the Rust camera reads the bodies once.
            make_camera(sim, self.world.config.camera, camera_backend),
            classes,
            CloudConfig(noise=noise or SensorNoise()),
        )
        robots = list(cell.robots.values())
        # Nominal poses, restored before every sample.
        self._home = {
            body: self.client.getBasePositionAndOrientation(body)
            for body in [cell.table, *cell.boxes.values(), *cell.stands, *(r.body for r in robots)]
        }
        self.footprint = self._footprint()

    def _footprint(self) -> tuple[float, float, float, float]:
        """(x0, x1, y0, y1) of where a person may stand: the floor the camera sees, grown
        by a body's reach (a superset of where part of a person is in view). Why: people
        walk in from outside the view, and a segmenter that only ever saw whole bodies
        (placed where the camera sees their heads) took the legs of one entering at the
        image's edge for a box or a stand, in 4 of 249 steps of the ``crossing`` scenario."""
        cam = self.world.config.camera
        half_y = cam.position[2] * math.tan(math.radians(cam.fov_y_deg) / 2) + BODY_REACH
        half_x = (half_y - BODY_REACH) * cam.width / cam.height + BODY_REACH
        x, y = cam.target[0], cam.target[1]
        return (x - half_x, x + half_x, y - half_y, y + half_y)

    def close(self) -> None:
        self.world.close()

    def _restore(self) -> None:
        """The cell's bodies at their nominal poses; no loose item, nobody in the cell."""
        for body, (pos, orn) in self._home.items():
            self.client.resetBasePositionAndOrientation(body, pos, orn)
        self._park_loose()

    def _park_loose(self) -> None:
        for item in self.items:
            self.client.resetBasePositionAndOrientation(item, _PARKED, _UPRIGHT)
        for person in self.world.people:
            person.place((0.0, 0.0), 0.0, present=False)

    def _random_arm_poses(self, rng: np.random.Generator) -> None:
        for arm in self.world.cell.robots.values():
            arm.reset(rng.uniform(arm.lower, arm.upper))

    def _task_arm_poses(self, rng: np.random.Generator) -> None:
        self.world.cell.reset(rng)
        for agent, arm in self.world.cell.robots.items():
            start = arm.joint_positions()
            target = pose_above_box(self.world.sim, self.world.cell, agent)
            q = start + rng.uniform() * (target - start) + rng.normal(0.0, 0.15, 6)
            arm.reset(np.clip(q, arm.lower, arm.upper))

    def _floor_xy(self, rng: np.random.Generator) -> tuple[float, float]:
        x0, x1, y0, y1 = self.footprint
        return float(rng.uniform(x0, x1)), float(rng.uniform(y0, y1))

    def _person_xy(self, rng: np.random.Generator, close: bool) -> tuple[float, float]:
        if close:
            arm = list(self.world.cell.robots.values())[int(rng.integers(2))]
            links = arm.long_links()
            point = links[int(rng.integers(2))]
            p = point[0] + rng.uniform() * (point[1] - point[0])
            r, phi = rng.uniform(0.2, 0.6), rng.uniform(0, 2 * math.pi)
            return float(p[0] + r * math.cos(phi)), float(p[1] + r * math.sin(phi))
        return self._floor_xy(rng)

    def _place_person(self, person: Person, rng: np.random.Generator, close: bool) -> None:
        """Places ``person`` where its body touches nothing (no one stands inside an arm,
        a stand, the table, a box or another person); parked after 100 tries."""
        cell = self.world.cell
        others = [p.body for p in self.world.people if p is not person and p.present]
        solid = [cell.table, *cell.stands, *cell.boxes.values(), *others]
        solid += [r.body for r in cell.robots.values()]
        for _ in range(100):
            person.place(self._person_xy(rng, close), float(rng.uniform(0, 2 * math.pi)))
            if not any(self.client.getClosestPoints(person.body, b, 0.0) for b in solid):
                return
        person.place((0.0, 0.0), 0.0, present=False)

    def _loose_items(self, rng: np.random.Generator, centre: Sequence[float], yaw: float) -> None:
        for item in self.items[: int(rng.integers(MAX_LOOSE_ITEMS + 1))]:
            u, v = rng.uniform(-0.55, 0.55), rng.uniform(-0.35, 0.35)
            c, s = math.cos(yaw), math.sin(yaw)
            pos = (centre[0] + c * u - s * v, centre[1] + s * u + c * v, 0.77 + 0.015)
            self.client.resetBasePositionAndOrientation(
                item, pos, _lying(float(rng.uniform(0, 2 * math.pi)))
            )

    def _joints(self) -> npt.NDArray[np.float64]:
        """(A, D) the arms' joint angles now, in :data:`~mldenv.sim.cell.AGENTS` order."""
        robots = self.world.cell.robots
        return np.stack([robots[a].joint_positions() for a in AGENTS])

    def _capture(
        self, rng: np.random.Generator
    ) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.int64]]:
        self.sensor.seed(int(rng.integers(2**63)))
        if self.pixel_jitter:
            self.sensor.camera.pixel_offset = (float(rng.uniform()), float(rng.uniform()))
        cloud = self.sensor.capture()
        keep = cloud.labels >= 0
        return cloud.points[keep], cloud.labels[keep]

    def scene(
        self, rng: np.random.Generator, close_fraction: float = 0.5, arm_poses: str = "mixed"
    ) -> tuple[Any, Any, Any]:
        """One whole-cell sample: (P, 3) world points, (P,) labels and (A, D) the arms'
        joint angles (``arm_poses`` as in :class:`DatasetConfig`)."""
        if arm_poses not in ARM_POSES:
            raise ValueError(f"arm_poses must be one of {ARM_POSES}, got {arm_poses!r}")
        self._restore()
        if arm_poses == "mixed":
            arm_poses = "task" if rng.uniform() < 0.5 else "uniform"
        if arm_poses == "task":
            self._task_arm_poses(rng)
        else:
            self._random_arm_poses(rng)
        people = int(rng.choice(3, p=[0.15, 0.65, 0.2]))
        for person in self.world.people[:people]:
            self._place_person(person, rng, close=bool(rng.uniform() < close_fraction))
        self._loose_items(rng, (0.0, 0.0), 0.0)
        return (*self._capture(rng), self._joints())

    def composite(self, rng: np.random.Generator) -> tuple[Any, Any, Any]:
        """One sample of the paper's recipe: objects captured alone, clouds combined; with
        the joint angles each arm was captured at."""
        c = self.client
        cell = self.world.cell
        parts: list[tuple[Any, Any]] = []

        def alone(*bodies: int) -> None:
            """Captures ``bodies`` at their nominal poses, everything else parked."""
            self._park_all()
            for body in bodies:
                c.resetBasePositionAndOrientation(body, *self._home[body])
            parts.append(self._capture(rng))

        # The static objects where the cell has them (the camera is fixed to the cell),
        # each captured alone.
        for body in [cell.table, *cell.boxes.values()]:
            alone(body)
        for stand, arm in zip(cell.stands, cell.robots.values(), strict=True):
            arm.reset(rng.uniform(arm.lower, arm.upper))
            alone(stand, arm.body)
        for person in self.world.people[: int(rng.integers(1, 3))]:
            self._park_all()
            person.place(self._floor_xy(rng), float(rng.uniform(0, 2 * math.pi)))
            parts.append(self._capture(rng))
        self._park_all()
        self._loose_items(rng, (0.0, 0.0), 0.0)
        parts.append(self._capture(rng))
        return (
            np.vstack([p for p, _ in parts]),
            np.concatenate([lab for _, lab in parts]),
            self._joints(),
        )

    def _park_all(self) -> None:
        """Every body out of the camera's view."""
        for body in self._home:
            self.client.resetBasePositionAndOrientation(body, _PARKED, _UPRIGHT)
        self._park_loose()


@functools.cache
def default_cell_field() -> CellField:
    """The cell's known bodies as the segmenter measures points against them (what a
    dataset's joint angles move), read once per process from a cell built for it."""
    world = Workspace(WorkspaceConfig(human=False))
    try:
        return cell_field(world.sim, world.cell)
    finally:
        world.close()


def _sample(
    gen: SceneGenerator, kind: str, rng: np.random.Generator, config: DatasetConfig
) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.uint8], npt.NDArray[np.float32]]:
    if kind == "scene":
        points, labels, joints = gen.scene(rng, config.close_fraction, config.arm_poses)
    else:
        points, labels, joints = gen.composite(rng)
    idx = downsample(len(points), config.num_points, rng)
    return points[idx].astype(np.float32), labels[idx].astype(np.uint8), joints.astype(np.float32)


def generate(
    directory: str | os.PathLike[str], config: DatasetConfig, progress: bool = True
) -> dict[str, Any]:
    """Writes (or completes) the dataset of ``config`` in ``directory``; returns the
    manifest. A directory holding another configuration's dataset is refused."""
    from tqdm import tqdm

    directory = Path(directory)
    meta = {"config": json.loads(json.dumps(config.to_dict()))}
    done: list[dict[str, Any]] = []
    if (directory / MANIFEST).is_file():
        manifest = read_manifest(directory)
        if manifest["version"] != FORMAT_VERSION:
            raise ValueError(
                f"{directory} holds a format-{manifest['version']} dataset (shards without "
                f"joint angles): write the format-{FORMAT_VERSION} one to another directory"
            )
        if manifest.get("config") != meta["config"]:
            raise ValueError(
                f"{directory} holds a dataset of another configuration: {manifest.get('config')}"
            )
        # Shards the manifest names are complete (written before it was); a shard file it
        # does not name yet is rewritten, with the same contents.
        done = [e for e in manifest["shards"] if (directory / e["file"]).is_file()]
    plan = config.shards()
    gen = SceneGenerator(config.camera, config.noise, config.camera_backend, config.pixel_jitter)
    try:
        with tqdm(
            total=sum(n for _, n in plan),
            initial=sum(e["samples"] for e in done),
            disable=not progress,
            desc="dataset",
            unit="cloud",
        ) as bar:
            for index in range(len(done), len(plan)):
                kind, samples = plan[index]
                points, labels, joints = [], [], []
                for i in range(samples):
                    rng = np.random.default_rng(np.random.SeedSequence([config.seed, index, i]))
                    p, lab, q = _sample(gen, kind, rng, config)
                    points.append(p)
                    labels.append(lab)
                    joints.append(q)
                    bar.update(1)
                entry = write_shard(
                    directory, index, np.stack(points), np.stack(labels), np.stack(joints)
                )
                done.append({**entry, "kind": kind})
                write_manifest(directory, done, num_points=config.num_points, **meta)
    finally:
        gen.close()
    return read_manifest(directory)
