"""The camera obstacle sources in the environment: the person seen by the camera (with the
mask's labels or the shipped PointNet's), clustered by DBSCAN, gives the obstacle that the
exact body gives."""

from __future__ import annotations

from collections.abc import Iterator

import gymnasium as gym
import numpy as np
import pytest

import mldenv  # noqa: F401  (registers the env)
from mldenv import geometry
from mldenv.sensing.pointcloud import SensorNoise
from mldenv.world.config import WorkspaceConfig
from mldenv.world.workspace import Workspace

SOURCES = ("privileged", "camera_labels", "pointnet")
#: Beside robot-1, between its base and the grey box, facing the arm.
PERSON_AT = ((-1.05, -0.75), 1.4)


@pytest.fixture(scope="module")
def worlds() -> Iterator[dict[str, Workspace]]:
    out = {}
    for source in SOURCES:
        w = Workspace(WorkspaceConfig(obstacle_source=source))
        w.reset(np.random.default_rng(5))
        w.people[0].place(*PERSON_AT)
        out[source] = w
    yield out
    for w in out.values():
        w.close()


def person_obstacle(world: Workspace) -> geometry.ObstacleFeatures:
    arm = world.cell.robots["robot_1"]
    base = geometry.pose_to_matrix(arm.base_position, arm.base_orientation)
    cloud, labels = world.obstacles.person_cloud(world.dynamics.people_poses())
    return geometry.obstacle_features(
        arm.distance_frame_positions(), base, cloud, labels, np.zeros((0, 1, 3)), 4
    )


@pytest.mark.parametrize("source", ["camera_labels", "pointnet"])
def test_camera_sources_find_the_person_on_its_surface(
    worlds: dict[str, Workspace], source: str
) -> None:
    world = worlds[source]
    feats = person_obstacle(world)
    # One person, one cluster.
    assert int(feats.n_obstacles) == 1
    arm = world.cell.robots["robot_1"]
    base = geometry.pose_to_matrix(arm.base_position, arm.base_orientation)
    nearest = geometry.transform_points(base, feats.points[feats.mask].reshape(-1, 3))
    assert np.abs(world.people[0].surface_distance(nearest)).max() < 0.04
    # The camera sees the person's top and front, so its nearest points are at most a few
    # centimetres farther than the exact body's.
    exact = person_obstacle(worlds["privileged"])
    gap = feats.joint_min_distances - exact.joint_min_distances
    assert (gap > -0.04).all() and (gap < 0.10).all(), gap


def test_the_three_sources_agree_on_the_closest_joint(worlds: dict[str, Workspace]) -> None:
    closest = {s: int(np.argmin(person_obstacle(w).joint_min_distances)) for s, w in worlds.items()}
    assert len(set(closest.values())) == 1, closest


def test_both_camera_backends_give_the_same_person_obstacle() -> None:
    feats = {}
    for backend in ("rust", "pybullet"):
        w = Workspace(WorkspaceConfig(obstacle_source="camera_labels", camera_backend=backend))
        try:
            w.reset(np.random.default_rng(5))
            w.people[0].place(*PERSON_AT)
            feats[backend] = person_obstacle(w)
        finally:
            w.close()
    a, b = feats["rust"], feats["pybullet"]
    assert int(a.n_obstacles) == int(b.n_obstacles) == 1
    np.testing.assert_allclose(a.joint_min_distances, b.joint_min_distances, atol=0.02)
    # Where on the body the nearest point lies is ill-conditioned (the distance barely
    # changes along the surface): the two pixel grids (centres against TinyRenderer's
    # corners) and TinyRenderer's polyhedral capsules move it by up to 7 cm here.
    gap = np.linalg.norm(a.points[a.mask] - b.points[b.mask], axis=-1)
    assert gap.max() < 0.08, gap


def test_camera_labels_env_steps_and_sees_the_person_come_and_go() -> None:
    env = gym.make("mldenv/SharedWorkspace-v0", obstacle_source="camera_labels", fixed_path=True)
    try:
        env.reset(seed=1)
        seen = []
        for _ in range(40):
            obs, _, terminated, truncated, info = env.step(np.zeros(6, np.float32))
            assert env.observation_space.contains(obs)
            seen.append(np.isfinite(info["person_distances"]).all())
            if terminated or truncated:
                break
        # The original walk comes into the camera's view and leaves it again.
        assert any(seen) and not all(seen)
    finally:
        env.close()


def test_camera_sources_are_deterministic_with_noise() -> None:
    def rollout() -> list[np.ndarray]:
        env = gym.make(
            "mldenv/SharedWorkspace-v0",
            obstacle_source="camera_labels",
            sensor_noise=SensorNoise(depth_sigma=0.003, dropout=0.05),
            cloud_points=1500,
        )
        try:
            obs, _ = env.reset(seed=4)
            out = [obs["obstacle_points"]]
            for _ in range(12):
                obs, *_ = env.step(np.full(6, 0.3, np.float32))
                out.append(obs["obstacle_points"])
            return out
        finally:
            env.close()

    for a, b in zip(rollout(), rollout(), strict=True):
        np.testing.assert_array_equal(a, b)


def test_dbscan_parameters_reach_the_source() -> None:
    w = Workspace(WorkspaceConfig(obstacle_source="camera_labels", dbscan_eps=0.01))
    try:
        w.reset(np.random.default_rng(5))
        w.people[0].place(*PERSON_AT)
        # At 1 cm no pixel of a 160 x 120 frame has 5 neighbours: all noise, no obstacle.
        cloud, _ = w.obstacles.person_cloud(w.dynamics.people_poses())
        assert len(cloud) == 0
    finally:
        w.close()
