"""``mldenv/SharedWorkspace-v0``: one UR10 learning to place its item while the other arm
and a person move in the same cell.

The environment is a thin shell over :class:`~mldenv.world.workspace.Workspace` (the arms,
the person, the obstacle source and the Rust kernels of :mod:`mldenv.geometry`) and its
task (:mod:`mldenv.world.task`), with a policy for the other arm.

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

Reward (:mod:`mldenv.world.rewards`): by default ``"wait"``, Eq. 1's distance term with
the goal bonus withheld while a person is inside a safety sphere, and costs for a person's
nearness, for moving near them and for contacts; ``reward="paper"`` is the paper's Eq. 1
exactly.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
import numpy.typing as npt

from mldenv import geometry
from mldenv.sensing.camera import CameraConfig
from mldenv.sensing.pointcloud import SensorNoise
from mldenv.sim.cell import AGENTS
from mldenv.sim.people import DEFAULT_LANES, Lane
from mldenv.world.config import WorkspaceConfig
from mldenv.world.controllers import scripted_action
from mldenv.world.observation import Obs
from mldenv.world.rewards import WaitTerms
from mldenv.world.separation import SsmConfig
from mldenv.world.workspace import Workspace

__all__ = ["MATE_POLICIES", "SharedWorkspaceEnv"]

MATE_POLICIES = ("idle", "random", "scripted")


class SharedWorkspaceEnv(gym.Env[Obs, npt.NDArray[np.float32]]):
    """One arm of the shared cell as a Gymnasium environment (see the module docstring).

    Args:
        agent: the learning arm, ``"robot_1"`` (near the person) or ``"robot_2"``.
        dynamics: ``"physics"`` (PyBullet steps the cell, the default) or ``"kinematic"``
            (the commanded velocities integrated exactly in Rust, every contact found, a
            protective stop 1 mm before an arm's own motion touches anything; about 20
            times faster; :mod:`mldenv.world.kinematic`).
        human: whether people walk in the cell.
        people: how many (each on a walk of its own, one obstacle cluster each).
        scenario: what the people do (:mod:`mldenv.world.scenarios`): ``"default"``,
            ``"in_the_way"``, ``"crossing"``, ``"lingering"``, ``"two_people"``, or a
            sequence of them (a mix, one drawn per walk).
        fixed_path: the original's walk (one lane at 0.9 m/s) in every episode.
        obstacle_source: ``"privileged"`` (the person's exact body), ``"camera_labels"``
            (the camera's cloud, human points from the segmentation mask, DBSCAN) or
            ``"pointnet"`` (the same with a trained PointNet's labels); the mate is always
            its two sampled long links (:mod:`mldenv.world.obstacles`).
        mate_policy: the other arm: ``"idle"``, ``"random"``, ``"scripted"`` (joint-space
            pursuit of a pose above its own box) or a callable from its observation to its
            action.
        render_mode: ``"rgb_array"`` or ``"human"`` (the PyBullet GUI).
        max_obstacles: obstacle slots K of the observation.
        reward: ``"wait"`` (the default: no goal bonus with a person inside a sphere,
            moving near a person and contacts cost) or ``"paper"`` (Eq. 1 exactly);
            :mod:`mldenv.world.rewards`.
        wait_terms: the ``"wait"`` reward's weights
            (:class:`~mldenv.world.rewards.WaitTerms`).
        weights, safety_radius, l1, l2: Eq. 1's parameters (paper defaults).
        goal_tolerance: distance to the goal that ends an episode; default ``l2``.
        control_period: seconds an action is held.
        physics_hz: physics steps per second.
        action_scale: fraction of the velocity limits that an action of 1 commands.
        speed_range: the person's walking speed is drawn from it per episode, m/s.
        lanes: the paths the person's walk is drawn from.
        flat_observation: the original's 90-vector instead of the Dict.
        camera: the overhead depth camera (:class:`~mldenv.sensing.camera.CameraConfig`).
        camera_backend: ``"rust"`` (ray casting of the physics' shapes, the default) or
            ``"pybullet"`` (TinyRenderer).
        cloud_points: points a camera source keeps per frame (None: all valid pixels).
        sensor_noise: seeded depth noise, dropout, quantisation
            (:class:`~mldenv.sensing.pointcloud.SensorNoise`).
        dbscan_eps, dbscan_min_samples: DBSCAN's parameters for the camera sources.
        segmenter: the ``pointnet`` source's ``model.pt`` (None: the shipped segmenter,
            which reads the cell's known bodies besides the coordinates).
        shield: None, or ``"ssm"``: speed and separation monitoring (ISO/TS 15066) scales
            both arms' commands, whatever gave them, to keep every person beyond the
            protective separation distance (:mod:`mldenv.world.separation`); ``info``
            carries ``shield_scale``, ``shield_stop`` and ``shield_intervened``.
        ssm: the monitor's terms (:class:`~mldenv.world.separation.SsmConfig`).
    """

    # Gymnasium declares `metadata` on the instance type; a class-level dict is its idiom.
    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": 10}  # noqa: RUF012

    def __init__(
        self,
        agent: str = "robot_1",
        dynamics: str = "physics",
        human: bool = True,
        people: int = 1,
        scenario: str | Sequence[str] = "default",
        fixed_path: bool = False,
        obstacle_source: str = "privileged",
        mate_policy: str | Callable[[Obs], npt.ArrayLike] = "idle",
        render_mode: str | None = None,
        max_obstacles: int = 8,
        reward: str = "wait",
        wait_terms: WaitTerms | None = None,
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
        camera: CameraConfig | None = None,
        camera_backend: str = "rust",
        cloud_points: int | None = None,
        sensor_noise: SensorNoise | None = None,
        dbscan_eps: float = 0.2,
        dbscan_min_samples: int = 5,
        segmenter: str | None = None,
        shield: str | None = None,
        ssm: SsmConfig | None = None,
    ) -> None:
        if agent not in AGENTS:
            raise ValueError(f"agent must be 'robot_1' or 'robot_2', got {agent!r}")
        if not callable(mate_policy) and mate_policy not in MATE_POLICIES:
            raise ValueError(f"mate_policy must be one of {MATE_POLICIES} or a callable")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']}")
        config = WorkspaceConfig(
            dynamics=dynamics,
            human=human,
            people=people,
            scenario=scenario,
            fixed_path=fixed_path,
            obstacle_source=obstacle_source,
            max_obstacles=max_obstacles,
            reward=reward,
            wait_terms=wait_terms or WaitTerms(),
            weights=weights,
            safety_radius=safety_radius,
            l1=l1,
            l2=l2,
            goal_tolerance=goal_tolerance,
            control_period=control_period,
            physics_hz=physics_hz,
            action_scale=action_scale,
            speed_range=speed_range,
            lanes=lanes,
            flat_observation=flat_observation,
            camera=camera or CameraConfig(),
            camera_backend=camera_backend,
            cloud_points=cloud_points,
            sensor_noise=sensor_noise or SensorNoise(),
            dbscan_eps=dbscan_eps,
            dbscan_min_samples=dbscan_min_samples,
            segmenter=segmenter,
            shield=shield,
            ssm=ssm or SsmConfig(),
        )
        self.agent = agent
        self.mate_agent = "robot_2" if agent == "robot_1" else "robot_1"
        self.mate_policy = mate_policy
        self.render_mode = render_mode
        self.world = Workspace(config, gui=render_mode == "human")
        self.arm = self.world.cell.robots[agent]
        self.mate = self.world.cell.robots[self.mate_agent]
        self.observation_space = self.world.observation_space
        self.action_space = self.world.action_space
        self._ready = False

    @property
    def walk(self) -> Any:
        """This episode's walk of the first person (None without people)."""
        return self.world.walks[0] if self.world.walks else None

    def _mate_velocities(self) -> npt.NDArray[np.float64]:
        if callable(self.mate_policy):
            obs = self.world.observation(self.mate_agent, self.world.state(self.mate_agent))
            action = np.asarray(self.mate_policy(obs), dtype=np.float64)
        elif self.mate_policy == "random":
            action = self.np_random.uniform(-1.0, 1.0, 6)
        elif self.mate_policy == "scripted":
            action = scripted_action(self.world, self.mate_agent)
        else:
            action = np.zeros(6)
        return self.world.velocities(self.mate_agent, action)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Obs, dict[str, Any]]:
        super().reset(seed=seed)
        self.world.reset(self.np_random)
        self._ready = True
        s = self.world.state(self.agent)
        _, info = self.world.task.reward_and_info(self.agent, s)
        return self.world.observation(self.agent, s), info

    def step(self, action: npt.ArrayLike) -> tuple[Obs, float, bool, bool, dict[str, Any]]:
        if not self._ready:
            raise RuntimeError("call reset() before step()")
        qdots = {
            self.agent: self.world.velocities(self.agent, action),
            self.mate_agent: self._mate_velocities(),
        }
        collisions = self.world.advance(qdots)
        s = self.world.state(self.agent, collisions[self.agent])
        reward, info = self.world.task.reward_and_info(self.agent, s)
        return self.world.observation(self.agent, s), reward, bool(info["is_success"]), False, info

    # Gymnasium 1.2 (which RLlib pins) types render() with an unbound RenderFrame; 1.4 not.
    def render(self) -> npt.NDArray[np.uint8] | None:  # type: ignore[override,unused-ignore]
        return self.world.render() if self.render_mode == "rgb_array" else None

    def close(self) -> None:
        self.world.close()
        self._ready = False
