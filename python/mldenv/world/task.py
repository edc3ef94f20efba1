"""The task each arm is given: bring the item it holds to its own box. It owns the goal
(the centre of the box's opening), the joint-space pose above the box that a scripted
controller pursues, and what a step is worth (:mod:`~mldenv.world.rewards`: the default
``"wait"`` reward or the paper's Eq. 1, a Rust kernel, on the step's per-joint obstacle
distances), success, and the step's ``info``.

A new reward or success criterion touches this module only; the world that steps
(:mod:`~mldenv.world.workspace`) hands it each arm's state after a step.

``info`` keeps what the arm perceived (``person_distances``, ``mate_distances``: the
observation source's points) apart from the simulation's truth (``true_person_distance``,
``true_person_gaps``, ``true_in_spheres``, ``arm_speed``, and the person contacts split by
whether the arm was moving where it met the person, :attr:`~mldenv.world.truth.Truth.moving`:
``person_contacts_moving``, ``person_contacts_resting``, and that speed:
``person_contact_speed``).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from mldenv.geometry import RewardCase
from mldenv.sim.cell import AGENTS, Cell
from mldenv.sim.robot import UR10
from mldenv.sim.simulation import Simulation
from mldenv.world.config import WorkspaceConfig
from mldenv.world.observation import ArmState
from mldenv.world.rewards import step_rewards

__all__ = ["PlaceTask", "pose_above_box", "reaching_pose", "state_reward"]

FloatArray = npt.NDArray[np.float64]


def pose_above_box(sim: Simulation, cell: Cell, agent: str) -> FloatArray:
    """(6,) joint angles that put ``agent``'s tool at its goal (:func:`reaching_pose`)."""
    return reaching_pose(sim, cell.robots[agent], cell.goal(agent))


def reaching_pose(
    sim: Simulation,
    arm: UR10,
    point: npt.ArrayLike,
    orientation: Sequence[float] | None = None,
    start: npt.ArrayLike | None = None,
) -> FloatArray:
    """(6,) joint angles that put ``arm``'s tool at ``point`` (and, given, its frame at
    the ``[x, y, z, w]`` ``orientation``): PyBullet's inverse kinematics from the arm's
    current pose, clipped to its limits; or from joint angles ``start`` (6,): the arm is
    put there for the solve and back where it was, at its speeds, after it (PyBullet's
    ``currentPositions`` does not start the solve there)."""
    if start is not None:
        q, qdot = arm.joint_positions(), arm.joint_velocities()
        arm.reset(np.clip(np.asarray(start, dtype=np.float64), arm.lower, arm.upper))
        try:
            return reaching_pose(sim, arm, point, orientation)
        finally:
            arm.reset(q, qdot)
    where = np.asarray(point, dtype=float).tolist()
    c, link = sim.client, arm.distance_links[-1]
    if orientation is None:
        ik = c.calculateInverseKinematics(arm.body, link, where, maxNumIterations=100)
    else:
        ik = c.calculateInverseKinematics(
            arm.body, link, where, list(orientation), maxNumIterations=100
        )
    target: FloatArray = np.clip(np.array(ik[:6]), arm.lower, arm.upper)
    return target


def state_reward(
    config: WorkspaceConfig, state: ArmState, distance_to_goal: float
) -> tuple[float, RewardCase]:
    """The config's step reward (:attr:`~mldenv.world.config.WorkspaceConfig.reward`) of an
    arm in ``state`` whose tool stands ``distance_to_goal`` (m) from its goal, and its
    case; a person's contact counts only while the arm moves."""
    truth, hits = state.truth, state.collisions
    contacts = [
        [
            hits["arm_person"] if truth.moving else 0,
            hits["arm_arm"],
            hits["arm_table"],
            hits["arm_fixture"],
        ]
    ]
    rewards, cases = step_rewards(
        config.reward,
        config.wait_terms,
        [distance_to_goal],
        [state.features.joint_min_distances],
        [state.features.person_min_distances],
        [truth.speed],
        contacts,
        config.weights,
        config.safety_radius,
        config.l1,
        config.l2,
    )
    return float(rewards[0]), RewardCase(int(cases[0]))


class PlaceTask:
    """Both arms' place task in one cell.

    Args:
        sim: the simulation (for the inverse kinematics of the pose above each box).
        cell: the cell whose arms and boxes the task is about.
        config: the reward's parameters and the goal tolerance.
    """

    def __init__(self, sim: Simulation, cell: Cell, config: WorkspaceConfig) -> None:
        self.sim = sim
        self.cell = cell
        self.config = config
        self._targets: dict[tuple[str, int], FloatArray] = {}

    def reset_arm(self, agent: str, cell: int = 0) -> None:
        """A new episode of ``agent`` (in copy ``cell`` of the cell) starts from its pose
        in the simulation now: the pose above its box is worked out from there, once."""
        self._targets[(agent, cell)] = pose_above_box(self.sim, self.cell, agent)

    def goal(self, agent: str) -> FloatArray:
        """(3,) world point the tool must reach."""
        return self.cell.goal(agent)

    def target_pose(self, agent: str, cell: int = 0) -> FloatArray:
        """(6,) the pose above ``agent``'s box from the start of its episode."""
        if (agent, cell) not in self._targets:
            raise RuntimeError(f"{agent} has no episode yet: reset the workspace first")
        return self._targets[(agent, cell)]

    def reward_and_info(self, agent: str, state: ArmState) -> tuple[float, dict[str, Any]]:
        """The step's reward (the config's :attr:`~mldenv.world.config.WorkspaceConfig.reward`)
        on ``state``, and the step's info."""
        if agent not in AGENTS:
            raise ValueError(f"agent must be one of {AGENTS}, got {agent!r}")
        d_goal = float(np.linalg.norm(state.joints[3] - self.cell.goal(agent)))
        cfg = self.config
        truth = state.truth
        touched = state.collisions["arm_person"]
        moving = truth.moving
        reward, case = state_reward(cfg, state, d_goal)
        return reward, {
            "distance_to_goal": d_goal,
            "person_distances": state.features.person_min_distances,
            "mate_distances": state.features.mate_min_distances,
            "collisions": state.collisions,
            "reward_case": case.name.lower(),
            "is_success": d_goal <= cfg.tolerance,
            "true_person_distance": truth.person_distance,
            "true_person_gaps": truth.person_gaps,
            "true_in_spheres": truth.in_spheres,
            "arm_speed": truth.speed,
            "person_contact_speed": truth.contact_speed,
            "person_contacts_moving": touched if moving else 0,
            "person_contacts_resting": 0 if moving else touched,
            "shield_scale": state.shield[0],
            "shield_stop": state.shield[1],
            "shield_intervened": state.shield[2],
            **state.sensor.info(),
        }
