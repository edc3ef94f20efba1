"""The shared workspace as both environments see it: the cell, the walking people and the
obstacle source, stepped with one velocity command per arm.

:class:`Workspace` holds everything an environment needs per arm (its observation, its
reward and info from the step's distances) so that the one-arm Gymnasium env and the
two-arm PettingZoo env are thin shells around the same world.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt
from gymnasium import spaces

from mldenv import geometry
from mldenv.camera import Camera, CameraConfig, check_camera_backend, make_camera
from mldenv.cell import Cell, CellLayout
from mldenv.human import DEFAULT_LANES, ORIGINAL_WALK, Lane, Person, Walk
from mldenv.labels import BOX, HUMAN, ITEM, ROBOT, TABLE
from mldenv.obstacles import (
    CameraObstacles,
    ObstacleSource,
    PrivilegedObstacles,
    check_dbscan_parameters,
)
from mldenv.pointcloud import BodyClasses, CloudConfig, PointCloudSensor, SensorNoise
from mldenv.robot import UR10
from mldenv.sim import Simulation

__all__ = ["AGENTS", "Workspace", "WorkspaceConfig"]

FloatArray = npt.NDArray[np.float64]
Obs = dict[str, npt.NDArray[np.float32]] | npt.NDArray[np.float32]

AGENTS = ("robot_1", "robot_2")
#: Bound of the base-frame coordinates in the observation (points beyond are clipped).
POINT_BOUND = 10.0
#: Bound of the distances in the observation.
DISTANCE_BOUND = 20.0
#: The original's flat observation: 7 obstacle slots of 4 points.
FLAT_SLOTS = 7
OBSTACLE_SOURCES = ("privileged", "camera_labels", "pointnet")


@dataclass(frozen=True)
class WorkspaceConfig:
    """Everything about the world that the environments expose as keyword arguments."""

    human: bool = True
    people: int = 1
    """People walking in the cell when ``human`` is on, each on a walk of their own."""
    fixed_path: bool = False
    """The original's walk instead of drawn ones: one straight lane at 0.9 m/s, the same
    every episode (:data:`~mldenv.human.ORIGINAL_WALK`)."""
    obstacle_source: str = "privileged"
    """``"privileged"``, ``"camera_labels"`` or ``"pointnet"`` (:mod:`mldenv.obstacles`)."""
    camera: CameraConfig = field(default_factory=CameraConfig)
    """The overhead depth camera the camera sources see the cell with."""
    camera_backend: str = "rust"
    """``"rust"`` (ray casting of the physics' shapes) or ``"pybullet"`` (TinyRenderer)."""
    cloud_points: int | None = None
    """Points the camera sources keep per frame (None: every valid pixel)."""
    sensor_noise: SensorNoise = field(default_factory=SensorNoise)
    dbscan_eps: float = 0.2
    dbscan_min_samples: int = 5
    segmenter: str | None = None
    """The PointNet (a ``model.pt``) of the ``pointnet`` source; None: the shipped one."""
    max_obstacles: int = 8
    weights: Sequence[float] = geometry.DEFAULT_REWARD_WEIGHTS
    safety_radius: float = 0.4
    l1: float = 5.0
    l2: float = 0.15
    goal_tolerance: float | None = None
    control_period: float = 0.3
    physics_hz: float = 240.0
    action_scale: float = 1.0
    speed_range: tuple[float, float] = (0.3, 1.5)
    lanes: Sequence[Lane] = field(default=DEFAULT_LANES)
    flat_observation: bool = False
    joint_limits: Sequence[tuple[float, float]] | None = None
    """Six (lower, upper) joint position limits for both arms, within the URDF's (None:
    the URDF's). Training narrows the shoulder lift to [-pi, 0.5]
    (:data:`~mldenv.training.TRAINING_JOINT_LIMITS`)."""

    def __post_init__(self) -> None:
        # Frozen, so hashable and safe to share: sequences given by callers become tuples.
        object.__setattr__(self, "weights", tuple(float(w) for w in self.weights))
        if self.joint_limits is not None:
            limits = tuple((float(lo), float(hi)) for lo, hi in self.joint_limits)
            if len(limits) != 6:
                raise ValueError(f"joint_limits must hold 6 (lower, upper) pairs, got {limits}")
            object.__setattr__(self, "joint_limits", limits)
        object.__setattr__(self, "lanes", tuple(self.lanes))
        if self.obstacle_source not in OBSTACLE_SOURCES:
            raise ValueError(
                f"obstacle_source must be one of {OBSTACLE_SOURCES}, got {self.obstacle_source!r}"
            )
        if not isinstance(self.camera, CameraConfig):
            raise ValueError(f"camera must be a CameraConfig, got {type(self.camera).__name__}")
        check_camera_backend(self.camera_backend)
        if not isinstance(self.sensor_noise, SensorNoise):
            raise ValueError(
                f"sensor_noise must be a SensorNoise, got {type(self.sensor_noise).__name__}"
            )
        # Fails here, not at the first frame.
        CloudConfig(num_points=self.cloud_points)
        check_dbscan_parameters(self.dbscan_eps, self.dbscan_min_samples)
        if self.people < 1:
            raise ValueError(f"people must be >= 1 (use human=False for none), got {self.people}")
        if self.max_obstacles < 1:
            raise ValueError(f"max_obstacles must be >= 1, got {self.max_obstacles}")
        if not 0 < self.action_scale <= 1:
            raise ValueError(f"action_scale must be in (0, 1], got {self.action_scale}")
        if self.substeps < 1:
            raise ValueError("control_period * physics_hz must be at least one physics step")
        if len(self.weights) != 4:
            raise ValueError(f"weights must hold 4 values, got {self.weights}")
        # The kernel validates the reward parameters; fail here rather than at a step.
        geometry.piecewise_reward(
            1.0, [np.inf] * 4, self.weights, self.safety_radius, self.l1, self.l2
        )

    @property
    def substeps(self) -> int:
        return round(self.control_period * self.physics_hz)

    @property
    def k_max(self) -> int:
        return FLAT_SLOTS if self.flat_observation else self.max_obstacles

    @property
    def tolerance(self) -> float:
        return self.l2 if self.goal_tolerance is None else self.goal_tolerance


@dataclass
class ArmState:
    """One arm's view of the world after a step."""

    features: geometry.ObstacleFeatures
    joints: FloatArray
    """(4, 3) world positions of the arm's distance frames (the tool last)."""
    collisions: dict[str, int]


class Workspace:
    """The simulated cell with its person, stepped by joint-velocity commands."""

    def __init__(self, config: WorkspaceConfig, gui: bool = False) -> None:
        self.config = config
        self.sim = Simulation(gui=gui, physics_hz=config.physics_hz)
        self.cell = Cell(self.sim, CellLayout())
        if config.joint_limits is not None:
            lower, upper = np.array(config.joint_limits).T
            for robot in self.cell.robots.values():
                robot.restrict_limits(lower, upper)
        self.people = [Person(self.sim) for _ in range(config.people)]
        # A person moves kinematically: touching the floor, the table, stands or boxes
        # makes no force, and those contacts cost every physics step. Only the arms
        # collide with people.
        c = self.sim.client
        static = [self.cell.floor, self.cell.table, *self.cell.stands, *self.cell.boxes.values()]
        for person in self.people:
            for body in static:
                c.setCollisionFilterPair(person.body, body, -1, -1, 0)
        self.sensor: PointCloudSensor | None = None
        self._camera: Camera | None = None
        self.obstacles: ObstacleSource
        if config.obstacle_source == "privileged":
            self.obstacles = PrivilegedObstacles(self.people)
        else:
            cloud = CloudConfig(num_points=config.cloud_points, noise=config.sensor_noise)
            self.sensor = PointCloudSensor(self.camera, self.body_classes(), cloud)
            self.obstacles = CameraObstacles(
                self.sensor,
                config.dbscan_eps,
                config.dbscan_min_samples,
                self._segmenter() if config.obstacle_source == "pointnet" else None,
            )
        self.walks: list[Walk] = []
        self._walk_starts: list[float] = []
        self._targets: dict[str, FloatArray] = {}
        self._cloud: tuple[FloatArray, npt.NDArray[np.int64]] | None = None
        self.t = 0.0
        arm = self.cell.robots["robot_1"]
        self.observation_space = self._observation_space(arm)
        self.action_space = spaces.Box(-1.0, 1.0, (6,), np.float32)

    @property
    def camera(self) -> Camera:
        """The overhead depth camera, made on first use (after the cell and the people are
        loaded: the Rust camera reads the bodies once)."""
        if self._camera is None:
            self._camera = make_camera(self.sim, self.config.camera, self.config.camera_backend)
        return self._camera

    def _segmenter(self) -> Any:
        # Imported here: torch is needed only by the PointNet source.
        from mldenv.segmentation import Segmenter
        from mldenv.shipped import shipped_segmenter

        path = self.config.segmenter
        return Segmenter(shipped_segmenter() if path is None else path).labels

    def body_classes(self, extra: Sequence[tuple[int, int]] = ()) -> BodyClasses:
        """The cell's bodies as the five classes: the stands count as robot, the held
        items (links of the arms) as item, the floor as nothing; ``extra`` adds
        (body, class) pairs of bodies loaded beside the cell."""
        cell = self.cell
        bodies = [(cell.table, TABLE), *extra]
        bodies += [(b, BOX) for b in cell.boxes.values()]
        bodies += [(s, ROBOT) for s in cell.stands]
        bodies += [(r.body, ROBOT) for r in cell.robots.values()]
        bodies += [(p.body, HUMAN) for p in self.people]
        links = [
            (r.body, r.item_link, ITEM) for r in cell.robots.values() if r.item_link is not None
        ]
        return BodyClasses(bodies, links)

    def _observation_space(self, arm: UR10) -> spaces.Space[Any]:
        lo, hi = arm.lower.astype(np.float32), arm.upper.astype(np.float32)
        k = self.config.k_max
        if self.config.flat_observation:
            bound = np.full(FLAT_SLOTS * 12, POINT_BOUND, np.float32)
            return spaces.Box(np.concatenate([lo, -bound]), np.concatenate([hi, bound]))
        return spaces.Dict(
            {
                "joint_positions": spaces.Box(lo, hi, dtype=np.float32),
                "obstacle_points": spaces.Box(-POINT_BOUND, POINT_BOUND, (k, 4, 3), np.float32),
                "obstacle_distances": spaces.Box(0.0, DISTANCE_BOUND, (k, 4), np.float32),
                "obstacle_mask": spaces.Box(0.0, 1.0, (k,), np.float32),
            }
        )

    def reset(self, rng: np.random.Generator) -> None:
        """Seeded start poses, items in hand, new walks for the people."""
        self.cell.reset(rng)
        for arm in self.cell.robots.values():
            arm.command_velocities(np.zeros(6))
        self.t = 0.0
        self._cloud = None
        self.walks = [self._draw_walk(rng) for _ in self.people] if self.config.human else []
        self._walk_starts = [0.0] * len(self.walks)
        for i, person in enumerate(self.people):
            if i < len(self.walks):
                person.follow(self.walks[i], 0.0)
            else:
                person.place((0.0, 0.0), 0.0, present=False)
        self._targets = {agent: self.pose_above_box(agent) for agent in AGENTS}
        if self.sensor is not None:
            # Drawn last, so the privileged source's episodes are the same draws as ever.
            self.sensor.seed(int(rng.integers(2**63)))

    def reset_arm(self, agent: str, rng: np.random.Generator) -> None:
        """A new start for one arm only (its pose drawn as at :meth:`reset`, its item back
        in hand) while the other arm and the people carry on: how each arm's episodes run
        on their own clock in a world that two learners share."""
        self.cell.reset_arm(agent, rng)
        self.cell.robots[agent].command_velocities(np.zeros(6))
        self._cloud = None
        self._targets[agent] = self.pose_above_box(agent)

    def renew_walks(self, rng: np.random.Generator) -> None:
        """Gives every person whose walk is over a new one starting now, so that people
        keep coming in a world whose arms reset on their own (see :meth:`reset_arm`)."""
        for i, walk in enumerate(self.walks):
            if self.t - self._walk_starts[i] > walk.duration:
                self.walks[i] = self._draw_walk(rng)
                self._walk_starts[i] = self.t

    def _draw_walk(self, rng: np.random.Generator) -> Walk:
        if self.config.fixed_path:
            return ORIGINAL_WALK
        walk = Person.draw_walk(rng, self.config.lanes, self.config.speed_range)
        return Walk(walk.lane, walk.speed, walk.pause, float(rng.uniform(0.0, 3.0)))

    def pose_above_box(self, agent: str) -> FloatArray:
        """Joint angles (IK from the arm's current pose) that put the tool at its goal."""
        arm = self.cell.robots[agent]
        ik = self.sim.client.calculateInverseKinematics(
            arm.body, arm.distance_links[-1], self.cell.goal(agent).tolist(), maxNumIterations=100
        )
        target: FloatArray = np.clip(np.array(ik[:6]), arm.lower, arm.upper)
        return target

    def scripted_action(self, agent: str) -> FloatArray:
        """The scripted controller's action for ``agent``: joint-space pursuit of the pose
        above its box computed at its last reset, in [-1, 1]^6."""
        arm = self.cell.robots[agent]
        gap = self._targets[agent] - arm.joint_positions()
        action: FloatArray = np.clip(2.0 * gap / arm.max_velocity, -1.0, 1.0)
        return action

    def velocities(self, agent: str, action: npt.ArrayLike) -> FloatArray:
        """The joint velocities an action in [-1, 1]^6 commands (clipped there first);
        raises on a wrong shape or a non-finite value."""
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (6,):
            raise ValueError(f"action must have shape (6,), got {a.shape}")
        if not np.isfinite(a).all():
            raise ValueError(f"action must be finite, got {a}")
        arm = self.cell.robots[agent]
        qdot: FloatArray = np.clip(a, -1.0, 1.0) * arm.max_velocity * self.config.action_scale
        return qdot

    def advance(self, qdots: dict[str, FloatArray]) -> dict[str, dict[str, int]]:
        """Holds the velocities for one control period, moving the people every physics
        step; returns per arm the contact points with penetration, by what they touch."""
        c = self.sim.client
        dt = 1.0 / self.sim.physics_hz
        arms = {self.cell.robots[a].body: a for a in AGENTS}
        kinds = {
            agent: {
                **{p.body: "arm_person" for p in self.people},
                self.cell.mate(agent).body: "arm_arm",
                self.cell.table: "arm_table",
            }
            for agent in AGENTS
        }
        collisions = {a: {"arm_person": 0, "arm_arm": 0, "arm_table": 0} for a in AGENTS}
        # Velocity targets persist in PyBullet's motors: set once for the whole period.
        for agent, qdot in qdots.items():
            self.cell.robots[agent].command_velocities(qdot)
        contacts = c.getContactPoints
        for _ in range(self.config.substeps):
            for person, walk, start in zip(
                self.people, self.walks, self._walk_starts, strict=False
            ):
                person.follow(walk, self.t - start)
            self.sim.step()
            self.t += dt
            # One query for every contact of the step; only points in contact count, as
            # PyBullet also reports near misses.
            for p in contacts():
                if p[8] > 0.0:
                    continue
                for arm_body, other in ((p[1], p[2]), (p[2], p[1])):
                    owner = arms.get(arm_body)
                    key = kinds[owner].get(other) if owner is not None else None
                    if owner is not None and key is not None:
                        collisions[owner][key] += 1
        # The action is held for the period, then zeroed, as in the original.
        for arm in self.cell.robots.values():
            arm.command_velocities(np.zeros(6))
        self._cloud = None
        return collisions

    def _person_cloud(self) -> tuple[FloatArray, npt.NDArray[np.int64]]:
        """The people's surface points, built once per world state: both arms (and a
        callable mate policy) read the same cloud; reset and advance invalidate it."""
        if self._cloud is None:
            self._cloud = self.obstacles.person_cloud()
        return self._cloud

    def state(self, agent: str, collisions: dict[str, int] | None = None) -> ArmState:
        """The obstacle state of ``agent`` now, and its distances to the person and to the
        mate separately."""
        arm, mate = self.cell.robots[agent], self.cell.mate(agent)
        cloud, labels = self._person_cloud()
        links = self.obstacles.mate_links(mate)
        joints = arm.distance_frame_positions()
        base = geometry.pose_to_matrix(arm.base_position, arm.base_orientation)
        cfg = self.config
        pad = POINT_BOUND if cfg.flat_observation else 0.0
        feats = geometry.obstacle_features(
            joints, base, cloud, labels, links, cfg.k_max, cfg.weights, pad
        )
        return ArmState(
            feats, joints, collisions or {"arm_person": 0, "arm_arm": 0, "arm_table": 0}
        )

    def observation(self, agent: str, s: ArmState) -> Obs:
        q = self.cell.robots[agent].joint_positions().astype(np.float32)
        points = np.clip(s.features.points, -POINT_BOUND, POINT_BOUND).astype(np.float32)
        if self.config.flat_observation:
            return np.concatenate([q, points.reshape(-1)])
        return {
            "joint_positions": q,
            "obstacle_points": points,
            "obstacle_distances": np.clip(s.features.distances, 0.0, DISTANCE_BOUND).astype(
                np.float32
            ),
            "obstacle_mask": s.features.mask.astype(np.float32),
        }

    def reward_and_info(self, agent: str, s: ArmState) -> tuple[float, dict[str, Any]]:
        """The paper's reward on this step's distances, and the step's info."""
        d_goal = float(np.linalg.norm(s.joints[3] - self.cell.goal(agent)))
        cfg = self.config
        reward, case = geometry.piecewise_reward_case(
            d_goal, s.features.joint_min_distances, cfg.weights, cfg.safety_radius, cfg.l1, cfg.l2
        )
        return reward, {
            "distance_to_goal": d_goal,
            "person_distances": s.features.person_min_distances,
            "mate_distances": s.features.mate_min_distances,
            "collisions": s.collisions,
            "reward_case": case.name.lower(),
            "is_success": d_goal <= cfg.tolerance,
        }

    def render(self) -> npt.NDArray[np.uint8]:
        """A 320 x 240 RGB image of the cell from a fixed corner view."""
        c = self.sim.client
        view = c.computeViewMatrix([2.6, -2.6, 2.4], [0.0, 0.0, 0.6], [0.0, 0.0, 1.0])
        proj = c.computeProjectionMatrixFOV(60.0, 4 / 3, 0.1, 10.0)
        _, _, rgba, _, _ = c.getCameraImage(320, 240, view, proj, renderer=c.ER_TINY_RENDERER)
        return np.asarray(rgba, dtype=np.uint8).reshape(240, 320, 4)[:, :, :3].copy()

    def close(self) -> None:
        self.sim.close()
