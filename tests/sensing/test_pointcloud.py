"""Camera point clouds: de-projection against the simulation's exact geometry, labels from
the mask, cropping, downsampling and seeded sensor noise."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest

from mldenv import geometry
from mldenv.sensing.backends import make_camera
from mldenv.sensing.camera import CameraConfig
from mldenv.sensing.labels import BOX, CLASSES, FLOOR_CROP, HUMAN, ITEM, ROBOT, TABLE
from mldenv.sensing.pointcloud import (
    BodyClasses,
    CloudConfig,
    PointCloudSensor,
    SensorNoise,
    depth_edges,
)
from mldenv.world.config import WorkspaceConfig
from mldenv.world.workspace import Workspace


@pytest.fixture(scope="module")
def world() -> Iterator[Workspace]:
    w = Workspace(WorkspaceConfig())
    # Seed 0 starts robot-1 with its bolt in view of the camera (held under the tool, an
    # item is often hidden).
    w.reset(np.random.default_rng(0))
    # By the grey box, next to robot-1: in view of the default camera.
    w.people[0].place((-1.2, -1.1), 1.2)
    yield w
    w.close()


def sensor(
    world: Workspace, config: CloudConfig | None = None, backend: str = "rust", **camera: Any
) -> PointCloudSensor:
    cam = make_camera(world.sim, CameraConfig(**camera), backend)
    return PointCloudSensor(cam, world.body_classes(), config, seed=0)


@pytest.mark.parametrize("backend", ["rust", "pybullet"])
@pytest.mark.parametrize("size", [(160, 120), (640, 480)])
def test_person_points_lie_on_the_persons_capsules(
    world: Workspace, size: tuple[int, int], backend: str
) -> None:
    cloud = sensor(world, backend=backend, width=size[0], height=size[1]).capture()
    person = cloud.points[cloud.labels == HUMAN]
    assert len(person) > 200
    d = np.abs(world.people[0].surface_distance(person))
    if backend == "rust":
        # Ray casting of the physics' own capsules: exact up to float rounding.
        assert d.max() < 1e-4
    else:
        # TinyRenderer draws capsules as coarse inscribed polyhedra (measured medians:
        # 6.6 mm at 160 x 120, 6.3 mm at 640 x 480); de-projecting its images at pixel
        # centres instead of where it samples gave 1.7 cm at 160 x 120.
        assert np.median(d) < 0.009
        assert np.percentile(d, 95) < 0.05


def test_clouds_stay_on_the_surfaces_when_the_pixel_offset_changes(world: Workspace) -> None:
    s = sensor(world, width=320, height=240)
    seen = []
    for offset in [(0.0, 1.0), (0.5, 0.5), (0.13, 0.77)]:
        s.camera.pixel_offset = offset
        cloud = s.capture()
        person = cloud.points[cloud.labels == HUMAN]
        assert len(person) > 500
        assert np.abs(world.people[0].surface_distance(person)).max() < 1e-4
        seen.append(cloud.points)
    # Other rays, other points.
    assert not np.array_equal(seen[0], seen[1]) and not np.array_equal(seen[1], seen[2])


@pytest.mark.parametrize("backend", ["rust", "pybullet"])
def test_table_top_is_flat_at_its_height_and_inside_its_extent(
    world: Workspace, backend: str
) -> None:
    cloud = sensor(world, backend=backend, width=320, height=240).capture()
    top = cloud.points[(cloud.labels == TABLE) & (cloud.points[:, 2] > 0.7)]
    assert len(top) > 1000
    np.testing.assert_allclose(top[:, 2], 0.75, atol=2e-3)
    # 1.2 x 0.8 m top, centred on the origin: a pixel at its depth spans 1.6 cm, so each
    # edge lies within a pixel inside the true one (TinyRenderer's images de-projected at
    # pixel centres put the -x edge 4 cm in).
    for axis, half in ((0, 0.6), (1, 0.4)):
        lo, hi = top[:, axis].min(), top[:, axis].max()
        assert -half - 0.001 <= lo < -half + 0.017 and half - 0.017 < hi <= half + 0.001


def test_camera_frame_and_world_agree(world: Workspace) -> None:
    s = sensor(world)
    depth, seg = s.camera.capture()
    cloud = s.cloud(depth, seg)
    np.testing.assert_allclose(
        geometry.transform_points(s.camera.camera_to_world, cloud.camera_points),
        cloud.points,
        atol=1e-9,
    )
    # z of the camera frame is the depth image at each point's pixel.
    np.testing.assert_allclose(
        cloud.camera_points[:, 2], depth.reshape(-1)[cloud.pixels], rtol=1e-6
    )
    # Straight down: the camera's z axis is the world's -z.
    np.testing.assert_allclose(s.camera.camera_to_world[:3, 2], [0.0, 0.0, -1.0], atol=1e-9)


def test_every_class_is_seen_and_the_floor_is_cropped(world: Workspace) -> None:
    cloud = sensor(world, width=320, height=240).capture()
    counts = np.bincount(cloud.labels[cloud.labels >= 0], minlength=len(CLASSES))
    assert (counts > 0).all(), dict(zip(CLASSES, counts, strict=True))
    assert (cloud.labels >= 0).all()
    assert cloud.points[:, 2].min() >= FLOOR_CROP
    # The held items are at the tools.
    tools = np.array([r.distance_frame_positions()[3] for r in world.cell.robots.values()])
    items = cloud.points[cloud.labels == ITEM]
    assert np.linalg.norm(items[:, None] - tools[None], axis=2).min(axis=1).max() < 0.15


def test_workspace_box_crops(world: Workspace) -> None:
    cfg = CloudConfig(lower=(-3.0, -3.0, 0.5), upper=(0.0, 3.0, 2.5))
    cloud = sensor(world, cfg).capture()
    assert len(cloud.points) > 0
    assert cloud.points[:, 0].max() <= 0.0 and cloud.points[:, 2].min() >= 0.5


def test_body_classes_decode_pybullets_mask() -> None:
    classes = BodyClasses([(2, TABLE), (5, ROBOT)], links=[(5, 7, ITEM)])
    seg = np.array([-1, 2, 2 + (3 << 24), 5, 5 + (1 << 24), 5 + (8 << 24), 9, 0])
    np.testing.assert_array_equal(classes(seg), [-1, TABLE, TABLE, ROBOT, ROBOT, ITEM, -1, -1])
    with pytest.raises(ValueError, match="class"):
        BodyClasses([(1, 7)])


def test_downsampling_keeps_exactly_n_points_of_the_frame(world: Workspace) -> None:
    s = sensor(world)
    depth, seg = s.camera.capture()
    full = s.cloud(depth, seg)
    n = len(full.points)
    for want in (500, n + 700):
        s.seed(1)
        few = PointCloudSensor(s.camera, s.classes, CloudConfig(num_points=want), seed=1)
        cloud = few.cloud(depth, seg)
        assert cloud.points.shape == (want, 3) and cloud.labels.shape == (want,)
        # Every point is a point of the full frame, with the same label.
        assert set(cloud.pixels.tolist()) <= set(full.pixels.tolist())
        lookup = dict(zip(full.pixels.tolist(), full.labels.tolist(), strict=True))
        assert [lookup[p] for p in cloud.pixels.tolist()] == cloud.labels.tolist()
        if want > n:
            # Too few valid pixels: all of them, some repeated.
            assert set(cloud.pixels.tolist()) == set(full.pixels.tolist())
        again = PointCloudSensor(s.camera, s.classes, CloudConfig(num_points=want), seed=1)
        np.testing.assert_array_equal(again.cloud(depth, seg).points, cloud.points)


def test_sensor_noise_is_seeded_and_as_configured(world: Workspace) -> None:
    s = sensor(world)
    depth, seg = s.camera.capture()
    ideal = s.cloud(depth, seg)

    def noisy(noise: SensorNoise, seed: int) -> object:
        return PointCloudSensor(s.camera, s.classes, CloudConfig(noise=noise), seed=seed).cloud(
            depth, seg
        )

    sigma = SensorNoise(depth_sigma=0.002)
    a, b, c = noisy(sigma, 4), noisy(sigma, 4), noisy(sigma, 5)
    np.testing.assert_array_equal(a.points, b.points)
    assert not np.array_equal(a.points, c.points)
    # Table-top pixels: depth error std = sigma * z^2 (z = 3.25 m).
    top = np.intersect1d(ideal.pixels[ideal.labels == TABLE], a.pixels)
    z = depth.reshape(-1)
    err = a.camera_points[np.searchsorted(a.pixels, top), 2] - z[top]
    assert np.std(err) == pytest.approx(0.002 * 3.25**2, rel=0.15)

    dropped = noisy(SensorNoise(dropout=0.3), 4)
    assert len(dropped.points) / len(ideal.points) == pytest.approx(0.7, abs=0.03)
    q = noisy(SensorNoise(quantisation=0.01), 4)
    np.testing.assert_allclose(
        q.camera_points[:, 2] / 0.01, np.round(q.camera_points[:, 2] / 0.01), atol=1e-6
    )


def test_edge_dropout_removes_silhouette_pixels_only(world: Workspace) -> None:
    s = sensor(world, width=320, height=240)
    depth, seg = s.camera.capture()
    ideal = s.cloud(depth, seg)
    # Oracle: a pixel is an edge pixel when a 4-neighbour's depth differs by > 5 cm.
    d = depth.astype(np.float64)
    pad = np.pad(d, 1, mode="edge")
    jumps = [
        np.abs(pad[1 + dr : 1 + dr + d.shape[0], 1 + dc : 1 + dc + d.shape[1]] - d)
        for dr, dc in ((-1, 0), (1, 0), (0, -1), (0, 1))
    ]
    edge = (np.max(jumps, axis=0) > 0.05).reshape(-1)
    np.testing.assert_array_equal(depth_edges(d, 0.05), edge.reshape(d.shape))
    assert 0.01 < edge.mean() < 0.3
    full = PointCloudSensor(
        s.camera, s.classes, CloudConfig(noise=SensorNoise(edge_dropout=1.0)), seed=1
    ).cloud(depth, seg)
    assert set(full.pixels.tolist()) == set(ideal.pixels[~edge[ideal.pixels]].tolist())
    # The person's silhouette against the floor is an edge: some of their points go.
    assert (ideal.labels == HUMAN).sum() > (full.labels == HUMAN).sum() > 0
    half = [
        PointCloudSensor(
            s.camera, s.classes, CloudConfig(noise=SensorNoise(edge_dropout=0.5)), seed=seed
        ).cloud(depth, seg)
        for seed in (2, 2, 3)
    ]
    np.testing.assert_array_equal(half[0].pixels, half[1].pixels)
    assert not np.array_equal(half[0].pixels, half[2].pixels)
    kept = np.isin(ideal.pixels[edge[ideal.pixels]], half[0].pixels).mean()
    assert kept == pytest.approx(0.5, abs=0.05)


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda: SensorNoise(depth_sigma=-1.0), "depth_sigma"),
        (lambda: SensorNoise(depth_sigma=float("nan")), "depth_sigma"),
        (lambda: SensorNoise(dropout=1.0), "dropout"),
        (lambda: SensorNoise(quantisation=-0.1), "quantisation"),
        (lambda: SensorNoise(edge_dropout=1.5), "edge_dropout"),
        (lambda: SensorNoise(edge_threshold=0.0), "edge_threshold"),
        (lambda: CloudConfig(num_points=0), "num_points"),
        (lambda: CloudConfig(lower=(0.0, 0.0, 1.0), upper=(1.0, 1.0, 0.5)), "lower < upper"),
        (lambda: WorkspaceConfig(obstacle_source="kinect"), "obstacle_source"),
        (lambda: WorkspaceConfig(dbscan_eps=0.0), "dbscan_eps"),
        (lambda: WorkspaceConfig(dbscan_min_samples=0), "dbscan_min_samples"),
        (lambda: WorkspaceConfig(cloud_points=-5), "num_points"),
    ],
)
def test_bad_sensor_settings_are_rejected(make: object, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        make()  # type: ignore[operator]


def test_frames_of_the_wrong_shape_are_rejected(world: Workspace) -> None:
    s = sensor(world)
    with pytest.raises(ValueError, match="shape"):
        s.cloud(np.zeros((10, 10)), np.zeros((10, 10), np.int32))


def test_boxes_and_robots_are_where_the_cell_puts_them(world: Workspace) -> None:
    cloud = sensor(world).capture()
    boxes = cloud.points[cloud.labels == BOX]
    # Every box point is near one of the two boxes (0.25 m high, about 0.5 m wide).
    centres = np.array([[*world.cell.layout.grey_box_xy], [*world.cell.layout.white_box_xy]])
    near = np.linalg.norm(boxes[:, None, :2] - centres[None], axis=2).min(axis=1)
    assert near.max() < 0.45 and boxes[:, 2].max() < 0.3
    robot = cloud.points[cloud.labels == ROBOT]
    bases = np.array([r.base_position for r in world.cell.robots.values()])
    assert np.linalg.norm(robot[:, None, :2] - bases[None, :, :2], axis=2).min(axis=1).max() < 1.5


@pytest.mark.parametrize("backend", ["rust", "pybullet"])
def test_sees_what_the_frame_showed_and_nothing_behind_it(world: Workspace, backend: str) -> None:
    s = sensor(world, backend=backend)
    assert not s.sees(np.zeros((1, 3))).any(), "no frame yet"
    cloud = s.capture()
    # Every point of the cloud is a place the frame saw; so is the air in front of it.
    assert s.sees(cloud.points).all()
    up = np.array([0.0, 0.0, 1.0])
    lifted = cloud.points[::50] + 0.2 * up
    assert s.sees(lifted).mean() > 0.95
    # Under the table top, behind the person's head, outside the view: not seen.
    top = cloud.points[(cloud.labels == TABLE) & (cloud.points[:, 2] > 0.7)][::20]
    assert not s.sees(top - 0.2 * up).any()
    head = cloud.points[(cloud.labels == HUMAN) & (cloud.points[:, 2] > 1.55)]
    assert len(head) and not s.sees(head - 0.3 * up).any()
    assert not s.sees([[5.0, 5.0, 1.0], [-0.2, -0.6, 4.5]]).any()
