"""``mldenv/SharedWorkspace-v0``: one UR10 learning to place its item while the other arm
and a person move in the same cell.

The environment only joins the parts: :class:`~mldenv.cell.Cell` (the arms, table and
boxes), :class:`~mldenv.human.Person` (the walk), an obstacle source (exact geometry here;
camera-based ones come with perception) and the Rust kernels of :mod:`mldenv.geometry`
for the obstacle state and the paper's reward.

Action: ``Box(-1, 1, (6,))``, scaled by ``action_scale`` times each joint's velocity limit
(2.16, 2.16, 3.15, 3.2, 3.2, 3.2 rad/s), held for ``control_period`` seconds; values
outside [-1, 1] are clipped, a wrong shape, NaN or inf raises ``ValueError``.

Observation (``Dict`` of float32): ``joint_positions`` (6,), ``obstacle_points``
(K, 4, 3) in the arm's base frame, ``obstacle_distances`` (K, 4), ``obstacle_mask`` (K,),
obstacles ordered by ``D_min`` from farthest to closest, padding after them. With
``flat_observation=True`` the original's 90-vector instead: 6 joint angles then 28 points
(7 obstacles x 4) in the base frame, empty slots filled with 10.0.

Episodes end (``terminated``) when the tool is within ``goal_tolerance`` of its box
(default: the reward's l2 = 0.15 m). The original code ended them only at 0.10 m while
paying +2 from 0.15 m, and a prototype policy learned to hover in that band (higher return,
lower success); pass ``goal_tolerance=0.10`` to reproduce it. The registered id truncates
at 40 steps.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
import numpy.typing as npt
from gymnasium import spaces

from mldenv import geometry
from mldenv.cell import Cell, CellLayout
from mldenv.human import DEFAULT_LANES, Lane, Person, Walk
from mldenv.obstacles import PrivilegedObstacles
from mldenv.robot import UR10
from mldenv.sim import Simulation

__all__ = ["SharedWorkspaceEnv"]

FloatArray = npt.NDArray[np.float64]
Obs = dict[str, npt.NDArray[np.float32]] | npt.NDArray[np.float32]

#: Bound of the base-frame coordinates in the observation (points beyond are clipped).
POINT_BOUND = 10.0
#: Bound of the distances in the observation.
DISTANCE_BOUND = 20.0
#: The original's flat observation: 7 obstacle slots of 4 points.
FLAT_SLOTS = 7
MATE_POLICIES = ("idle", "random", "scripted")
OBSTACLE_SOURCES = ("privileged",)


class SharedWorkspaceEnv(gym.Env[Obs, npt.NDArray[np.float32]]):
    """One arm of the shared cell as a Gymnasium environment (see the module docstring).

    Args:
        agent: the learning arm, ``"robot_1"`` (near the person) or ``"robot_2"``.
        human: whether the person walks in the cell.
        obstacle_source: ``"privileged"``: the person's exact body and the mate's links.
        mate_policy: the other arm: ``"idle"``, ``"random"``, ``"scripted"`` (joint-space
            pursuit of a pose above its own box) or a callable from its observation to its
            action.
        render_mode: ``"rgb_array"`` or ``"human"`` (the PyBullet GUI).
        max_obstacles: obstacle slots K of the observation.
        weights, safety_radius, l1, l2: the reward's parameters (paper defaults).
        goal_tolerance: distance to the goal that ends an episode; default ``l2``.
        control_period: seconds an action is held.
        physics_hz: physics steps per second.
        action_scale: fraction of the velocity limits that an action of 1 commands.
        speed_range: the person's walking speed is drawn from it per episode, m/s.
        lanes: the paths the person's walk is drawn from.
        flat_observation: the original's 90-vector instead of the Dict.
    """

    # Gymnasium declares `metadata` on the instance type; a class-level dict is its idiom.
    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": 10}  # noqa: RUF012

    def __init__(
        self,
        agent: str = "robot_1",
        human: bool = True,
        obstacle_source: str = "privileged",
        mate_policy: str | Callable[[Obs], npt.ArrayLike] = "idle",
        render_mode: str | None = None,
        max_obstacles: int = 8,
        weights: Sequence[float] = geometry.DEFAULT_REWARD_WEIGHTS,
        safety_radius: float = 0.4,
        l1: float = 5.0,
        l2: float = 0.15,
        goal_tolerance: float | None = None,
        control_period: float = 0.3,
        physics_hz: float = 240.0,
        action_scale: float = 1.0,
        speed_range: tuple[float, float] = (0.3, 1.5),
        lanes: Sequence[Lane] = DEFAULT_LANES,
        flat_observation: bool = False,
    ) -> None:
        if agent not in ("robot_1", "robot_2"):
            raise ValueError(f"agent must be 'robot_1' or 'robot_2', got {agent!r}")
        if obstacle_source not in OBSTACLE_SOURCES:
            raise ValueError(
                f"obstacle_source must be one of {OBSTACLE_SOURCES}, got {obstacle_source!r}"
            )
        if not callable(mate_policy) and mate_policy not in MATE_POLICIES:
            raise ValueError(f"mate_policy must be one of {MATE_POLICIES} or a callable")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']}")
        if max_obstacles < 1:
            raise ValueError(f"max_obstacles must be >= 1, got {max_obstacles}")
        if not 0 < action_scale <= 1:
            raise ValueError(f"action_scale must be in (0, 1], got {action_scale}")
        substeps = round(control_period * physics_hz)
        if substeps < 1:
            raise ValueError("control_period * physics_hz must be at least one physics step")
        # Validates the reward parameters once, here, rather than at the first step.
        geometry.piecewise_reward(1.0, [np.inf] * 4, weights, safety_radius, l1, l2)
        self.agent = agent
        self.human = human
        self.mate_policy = mate_policy
        self.render_mode = render_mode
        self.weights = tuple(float(w) for w in weights)
        self.safety_radius, self.l1, self.l2 = float(safety_radius), float(l1), float(l2)
        self.goal_tolerance = l2 if goal_tolerance is None else float(goal_tolerance)
        self.substeps = substeps
        self.action_scale = action_scale
        self.speed_range = speed_range
        self.lanes = tuple(lanes)
        self.flat = flat_observation
        self.k_max = FLAT_SLOTS if flat_observation else max_obstacles

        self.sim = Simulation(gui=render_mode == "human", physics_hz=physics_hz)
        self.cell = Cell(self.sim, CellLayout())
        self.arm = self.cell.robots[agent]
        self.mate = self.cell.mate(agent)
        self.mate_agent = "robot_2" if agent == "robot_1" else "robot_1"
        self.person = Person(self.sim)
        self.obstacles = PrivilegedObstacles([self.person])
        self.walk: Walk | None = None
        self.t = 0.0
        self._mate_target = np.zeros(6)

        joint = spaces.Box(
            self.arm.lower.astype(np.float32), self.arm.upper.astype(np.float32), dtype=np.float32
        )
        if self.flat:
            low = np.concatenate([self.arm.lower, np.full(FLAT_SLOTS * 12, -POINT_BOUND)])
            high = np.concatenate([self.arm.upper, np.full(FLAT_SLOTS * 12, POINT_BOUND)])
            self.observation_space: spaces.Space[Any] = spaces.Box(
                low.astype(np.float32), high.astype(np.float32), dtype=np.float32
            )
        else:
            k = self.k_max
            self.observation_space = spaces.Dict(
                {
                    "joint_positions": joint,
                    "obstacle_points": spaces.Box(-POINT_BOUND, POINT_BOUND, (k, 4, 3), np.float32),
                    "obstacle_distances": spaces.Box(0.0, DISTANCE_BOUND, (k, 4), np.float32),
                    "obstacle_mask": spaces.Box(0.0, 1.0, (k,), np.float32),
                }
            )
        self.action_space = spaces.Box(-1.0, 1.0, (6,), np.float32)
        self._ready = False

    # -- observation -------------------------------------------------------------------

    def _features(
        self, arm: UR10, mate: UR10
    ) -> tuple[geometry.ObstacleFeatures, FloatArray, FloatArray]:
        """The obstacle state of ``arm`` and the per-joint distances to the person and to
        the mate separately (for the info)."""
        cloud, labels = self.obstacles.person_cloud()
        links = self.obstacles.mate_links(mate)
        joints = arm.distance_frame_positions()
        base = geometry.pose_to_matrix(arm.base_position, arm.base_orientation)
        pad = POINT_BOUND if self.flat else 0.0
        feats = geometry.obstacle_features(
            joints, base, cloud, labels, links, self.k_max, self.weights, pad
        )
        none = np.zeros((0, 3))
        person = geometry.obstacle_features(joints, base, cloud, labels, np.zeros((0, 1, 3)), 1)
        mate_only = geometry.obstacle_features(joints, base, none, np.zeros(0, np.int64), links, 1)
        return feats, person.joint_min_distances, mate_only.joint_min_distances

    def _observation(self, arm: UR10, feats: geometry.ObstacleFeatures) -> Obs:
        q = arm.joint_positions().astype(np.float32)
        points = np.clip(feats.points, -POINT_BOUND, POINT_BOUND).astype(np.float32)
        if self.flat:
            return np.concatenate([q, points.reshape(-1)])
        return {
            "joint_positions": q,
            "obstacle_points": points,
            "obstacle_distances": np.clip(feats.distances, 0.0, DISTANCE_BOUND).astype(np.float32),
            "obstacle_mask": feats.mask.astype(np.float32),
        }

    # -- the mate ----------------------------------------------------------------------

    def _mate_action(self) -> FloatArray:
        if callable(self.mate_policy):
            feats, _, _ = self._features(self.mate, self.arm)
            action: FloatArray = np.asarray(
                self.mate_policy(self._observation(self.mate, feats)), np.float64
            )
            if action.shape != (6,) or not np.isfinite(action).all():
                raise ValueError(f"mate_policy must return 6 finite values, got {action!r}")
        elif self.mate_policy == "random":
            action = self.np_random.uniform(-1.0, 1.0, 6)
        elif self.mate_policy == "scripted":
            gap = self._mate_target - self.mate.joint_positions()
            action = np.clip(2.0 * gap / self.mate.max_velocity, -1.0, 1.0)
        else:
            action = np.zeros(6)
        qdot: FloatArray = np.clip(action, -1.0, 1.0) * self.mate.max_velocity * self.action_scale
        return qdot

    # -- Gymnasium ---------------------------------------------------------------------

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Obs, dict[str, Any]]:
        super().reset(seed=seed)
        self.cell.reset(self.np_random)
        for arm in self.cell.robots.values():
            arm.command_velocities(np.zeros(6))
        self.t = 0.0
        if self.human:
            walk = Person.draw_walk(self.np_random, self.lanes, self.speed_range)
            self.walk = Walk(
                walk.lane, walk.speed, walk.pause, float(self.np_random.uniform(0.0, 3.0))
            )
            self.person.follow(self.walk, 0.0)
        else:
            self.walk = None
            self.person.place((0.0, 0.0), 0.0, present=False)
        goal = self.cell.goal(self.mate_agent)
        c = self.sim.client
        ik = c.calculateInverseKinematics(
            self.mate.body, self.mate.distance_links[-1], goal.tolist(), maxNumIterations=100
        )
        self._mate_target = np.clip(np.array(ik[:6]), self.mate.lower, self.mate.upper)
        self._ready = True
        feats, person_d, mate_d = self._features(self.arm, self.mate)
        info = self._info(feats, person_d, mate_d, {"arm_person": 0, "arm_arm": 0, "arm_table": 0})
        return self._observation(self.arm, feats), info

    def step(self, action: npt.ArrayLike) -> tuple[Obs, float, bool, bool, dict[str, Any]]:
        if not self._ready:
            raise RuntimeError("call reset() before step()")
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (6,):
            raise ValueError(f"action must have shape (6,), got {a.shape}")
        if not np.isfinite(a).all():
            raise ValueError(f"action must be finite, got {a}")
        qdot = np.clip(a, -1.0, 1.0) * self.arm.max_velocity * self.action_scale
        mate_qdot = self._mate_action()
        c = self.sim.client
        dt = 1.0 / self.sim.physics_hz
        collisions = {"arm_person": 0, "arm_arm": 0, "arm_table": 0}
        kinds = {
            self.person.body: "arm_person",
            self.mate.body: "arm_arm",
            self.cell.table: "arm_table",
        }
        for _ in range(self.substeps):
            if self.walk is not None:
                self.person.follow(self.walk, self.t)
            self.arm.command_velocities(qdot)
            self.mate.command_velocities(mate_qdot)
            self.sim.step()
            self.t += dt
            # Only points in contact count: PyBullet also reports near misses.
            for p in c.getContactPoints(self.arm.body):
                key = kinds.get(p[2])
                if key is not None and p[8] <= 0.0:
                    collisions[key] += 1
        # The action is held for the period, then zeroed, as in the original.
        self.arm.command_velocities(np.zeros(6))
        self.mate.command_velocities(np.zeros(6))
        feats, person_d, mate_d = self._features(self.arm, self.mate)
        info = self._info(feats, person_d, mate_d, collisions)
        reward, _ = self._reward(info["distance_to_goal"], feats.joint_min_distances)
        terminated = bool(info["is_success"])
        return self._observation(self.arm, feats), float(reward), terminated, False, info

    def _reward(self, d_goal: float, joint: FloatArray) -> tuple[float, geometry.RewardCase]:
        return geometry.piecewise_reward_case(
            d_goal, joint, self.weights, self.safety_radius, self.l1, self.l2
        )

    def _info(
        self,
        feats: geometry.ObstacleFeatures,
        person_d: FloatArray,
        mate_d: FloatArray,
        collisions: dict[str, int],
    ) -> dict[str, Any]:
        tool = self.arm.distance_frame_positions()[3]
        d_goal = float(np.linalg.norm(tool - self.cell.goal(self.agent)))
        _, case = self._reward(d_goal, feats.joint_min_distances)
        return {
            "distance_to_goal": d_goal,
            "person_distances": person_d,
            "mate_distances": mate_d,
            "collisions": collisions,
            "reward_case": case.name.lower(),
            "is_success": d_goal <= self.goal_tolerance,
        }

    def render(self) -> npt.NDArray[np.uint8] | None:
        if self.render_mode != "rgb_array":
            return None
        c = self.sim.client
        view = c.computeViewMatrix([2.6, -2.6, 2.4], [0.0, 0.0, 0.6], [0.0, 0.0, 1.0])
        proj = c.computeProjectionMatrixFOV(60.0, 4 / 3, 0.1, 10.0)
        _, _, rgba, _, _ = c.getCameraImage(320, 240, view, proj, renderer=c.ER_TINY_RENDERER)
        return np.asarray(rgba, dtype=np.uint8).reshape(240, 320, 4)[:, :, :3].copy()

    def close(self) -> None:
        self.sim.close()
        self._ready = False
